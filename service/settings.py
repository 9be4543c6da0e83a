"""One settings object for the service, read from HNS_* environment variables.

| variable                 | default      | meaning                                                   |
|--------------------------|--------------|-----------------------------------------------------------|
| HNS_HOST                 | 127.0.0.1    | address uvicorn binds                                     |
| HNS_PORT                 | 8000         | port                                                      |
| HNS_WORKERS              | 2            | uvicorn worker processes                                  |
| HNS_MAX_BODY_BYTES       | 67108864     | request bodies above this get 413 (64 MiB)                |
| HNS_MAX_FILES            | 64           | files per upload request                                  |
| HNS_MAX_FRAMES           | 2000000      | frames per trajectory (JSON or file)                      |
| HNS_RNEA_THREADS         | 1            | threads for Pinocchio's batched RNEA within one request   |
| HNS_LOG_LEVEL            | info         | uvicorn log level                                         |
| HNS_MAX_FRAMES_IN_FLIGHT | 4000000      | frames a worker computes at once; more waits as a 503 with Retry-After |
| HNS_MAX_BODY_BYTES_IN_FLIGHT | 536870912 | request bytes a worker receives at once (512 MiB); more is a 503 |
| HNS_BODY_TIMEOUT_SECONDS | 30           | a request body that sends nothing for this long is closed (408) |
| HNS_MAX_CONNECTIONS      | 256          | requests in progress per worker; more: 503 (not /livez, /readyz) |
| HNS_HEADER_TIMEOUT_SECONDS | 10         | a request's line and headers not in within this: 408      |
| HNS_MAX_HEADER_BYTES     | 65536        | request line and headers above this get 431 (64 KiB)      |
| HNS_MAX_HEADERS          | 100          | header fields per request; more get 431                   |
| HNS_MAX_PENDING_PER_CLIENT | 16         | connections of one address awaiting a head, per worker    |
| HNS_MAX_PENDING_CONNECTIONS | 1024      | connections awaiting a head, per worker                   |
| HNS_WORKER_HEALTHCHECK_SECONDS | 20     | a worker silent to uvicorn's health check this long is restarted |
| HNS_ALLOWED_ORIGINS      | (none)       | web origins (comma-separated) that may POST from a browser; CORS |
| HNS_ALLOWED_HOSTS        | (none)       | Host names answered besides loopback and own addresses; else 421 |
| HNS_METRICS_DIR          | (temporary)  | prometheus multiprocess directory, wiped at start         |
| HNS_GRACEFUL_SHUTDOWN_SECONDS | 60      | on SIGTERM, how long in-flight requests may finish (the drain) |
| HNS_MAX_STREAMS          | 64           | open /v1/stream WebSockets per worker; more: 503 at the handshake |
| HNS_STREAM_IDLE_SECONDS  | 30           | a stream silent this long is answered to its end and closed |
| HNS_STREAM_MAX_UNSENT_BYTES | 4194304   | answers a client has not read (4 MiB); over it its next message waits |
| HNS_STREAM_STALL_SECONDS | 10           | a stream so paused whose answers do not drain this long is closed (1013) |
| HNS_STREAM_MAX_MESSAGE_BYTES | 1048576  | largest message a stream may send (uvicorn's ws_max_size) |
| HNS_STREAM_PATH          | direct       | data messages: `direct` (protocol to stream, service/ws.py) or `asgi` |
| HNS_NUMBA_CACHE_SEED     | (none)       | a prebuilt kernel cache copied into NUMBA_CACHE_DIR at start (the image's) |
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, fields

__all__ = ["Settings"]


@dataclass(frozen=True)
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int = 2
    max_body_bytes: int = 64 * 1024 * 1024
    max_files: int = 64
    max_frames: int = 2_000_000
    rnea_threads: int = 1
    log_level: str = "info"
    max_frames_in_flight: int = 4_000_000
    max_body_bytes_in_flight: int = 512 * 1024 * 1024
    body_timeout_seconds: int = 30
    max_connections: int = 256
    header_timeout_seconds: int = 10
    max_header_bytes: int = 64 * 1024
    max_headers: int = 100
    max_pending_per_client: int = 16
    max_pending_connections: int = 1024
    worker_healthcheck_seconds: int = 20
    allowed_origins: str = ""
    allowed_hosts: str = ""

    @property
    def origins(self) -> tuple[str, ...]:
        """HNS_ALLOWED_ORIGINS as a tuple of origins (scheme://host[:port], no trailing slash)."""
        return tuple(o.strip().rstrip("/") for o in self.allowed_origins.split(",") if o.strip())

    @property
    def hosts(self) -> tuple[str, ...]:
        """HNS_ALLOWED_HOSTS as a tuple of host patterns (service/hosts.py)."""
        return tuple(h.strip() for h in self.allowed_hosts.split(",") if h.strip())
    metrics_dir: str = ""  # empty: PROMETHEUS_MULTIPROC_DIR, else a fresh temporary directory per launch
    graceful_shutdown_seconds: int = 60  # the image, the manifests and docs/deploy.md state the same drain
    max_streams: int = 64
    stream_idle_seconds: int = 30
    stream_max_unsent_bytes: int = 4 * 1024 * 1024
    stream_stall_seconds: int = 10  # under uvicorn's ping timeout (20 s): the client's pong waits while paused
    stream_max_message_bytes: int = 1024 * 1024
    stream_path: str = "direct"
    numba_cache_seed: str = ""  # empty: none (the workers compile the kernels, or load NUMBA_CACHE_DIR's)

    def __post_init__(self) -> None:
        if self.stream_path not in ("direct", "asgi"):
            raise ValueError(f"HNS_STREAM_PATH must be direct or asgi, got {self.stream_path!r}")

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None) -> Settings:
        """Read HNS_<FIELD> variables; a malformed value stops start-up with a clear message."""
        env = os.environ if env is None else env
        values: dict[str, object] = {}
        for f in fields(cls):
            raw = env.get(f"HNS_{f.name.upper()}")
            if raw is None or raw == "":
                continue
            if f.type in ("int", int):
                try:
                    value = int(raw)
                except ValueError:
                    raise ValueError(f"HNS_{f.name.upper()} must be an integer, got {raw!r}") from None
                if value < (0 if f.name == "port" else 1):
                    raise ValueError(f"HNS_{f.name.upper()} must be positive, got {value}")
                values[f.name] = value
            else:
                values[f.name] = raw
        return cls(**values)  # type: ignore[arg-type]

"""Run the service: ``python -m service [--host H] [--port P] [--workers N]``.

Defaults come from the HNS_* environment variables (service/settings.py); command-line
options override them.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
from pathlib import Path

import uvicorn
from uvicorn.config import STARTUP_FAILURE

from .observability import configure_logging, log_config, multiprocess_dir
from .settings import Settings
from .supervisor import ServerConfig, Supervisor


def main(argv: list[str] | None = None) -> None:
    env = Settings.from_env()
    ap = argparse.ArgumentParser(prog="python -m service", description="Run the hns inverse-dynamics service.")
    ap.add_argument("--host", default=env.host, help=f"bind address (HNS_HOST, default {env.host})")
    ap.add_argument("--port", type=int, default=env.port, help=f"port (HNS_PORT, default {env.port})")
    ap.add_argument("--workers", type=int, default=env.workers,
                    help=f"worker processes (HNS_WORKERS, default {env.workers})")
    ap.add_argument("--log-level", default=env.log_level, help="uvicorn log level (HNS_LOG_LEVEL)")
    args = ap.parse_args(argv)
    # Workers are separate processes that build their app from the environment: pass the
    # effective values on, so every worker runs with the settings this command reports.
    os.environ.update(HNS_HOST=args.host, HNS_PORT=str(args.port), HNS_WORKERS=str(args.workers),
                      HNS_LOG_LEVEL=args.log_level)
    _open_files_limit(env)
    _seed_kernel_cache(env, args.log_level)
    # http: uvicorn's httptools protocol with the request head bounded (service/protocol.py: its time,
    # bytes and fields, pending connections per client, HNS_MAX_CONNECTIONS requests in progress); the
    # request body's own read timeout is BodyLimitMiddleware's (service/limits.py).
    # timeout_worker_healthcheck: uvicorn kills a worker whose health-check thread does not answer in
    # time; no call of ours holds the interpreter for more than about a second (long work goes in
    # chunks), and the margin covers a machine shared with other work.
    # Metrics from every worker: the multiprocess directory exists, empty, before any worker starts.
    with multiprocess_dir(env.metrics_dir or os.environ.get("PROMETHEUS_MULTIPROC_DIR")) as metrics:
        config = ServerConfig("service.app:app", host=args.host, port=args.port, workers=args.workers,
                              log_level=args.log_level, loop="auto", http="service.protocol:HnsHttpProtocol",
                              timeout_graceful_shutdown=env.graceful_shutdown_seconds, timeout_keep_alive=5,
                              timeout_worker_healthcheck=env.worker_healthcheck_seconds,
                              # /v1/stream: no per-message compression (answers are small and frequent: deflate
                              # would cost more CPU than it saves bytes on loopback), a cap on one message's size;
                              # uvicorn's sans-I/O protocol with a stream's data messages handed over directly
                              ws="service.ws:StreamProtocol", ws_per_message_deflate=False,
                              ws_max_size=env.stream_max_message_bytes,
                              log_config=log_config(args.log_level), access_log=False)  # JSON lines: hns.access
        serve(config, metrics)


def serve(config: uvicorn.Config, metrics_dir: Path) -> None:
    """uvicorn.run's two ways, with hns's supervisor for several workers (service/supervisor.py: a dead
    worker's lost requests logged and counted, its metric files merged)."""
    if config.workers > 1:
        sock = config.bind_socket()
        try:
            Supervisor(config, sockets=[sock], metrics_dir=metrics_dir).run()
        except KeyboardInterrupt:
            pass
        return
    config.load_app()
    server = uvicorn.Server(config)
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    if not server.started:
        sys.exit(STARTUP_FAILURE)


def _seed_kernel_cache(env: Settings, log_level: str) -> None:
    """HNS_NUMBA_CACHE_SEED's files copied into NUMBA_CACHE_DIR where they are missing there, before any
    worker starts: the image builds the kernels' cache once (Dockerfile) where the root filesystem is
    read-only at run time, while numba must be able to write where it reads its cache. A file already in
    NUMBA_CACHE_DIR is kept (a restarted container's /tmp, or a cache the workers wrote). Nothing to copy,
    or a copy that fails, only costs the compilation: a warning says so, and the workers compile."""
    seed, cache = env.numba_cache_seed, os.environ.get("NUMBA_CACHE_DIR", "")
    if not seed:
        return
    configure_logging(log_level)  # a JSON line like every other (before uvicorn configures its own)
    log = logging.getLogger("hns.start")
    if not cache:
        log.warning("HNS_NUMBA_CACHE_SEED=%s is ignored: NUMBA_CACHE_DIR is not set", seed)
        return
    if not Path(seed).is_dir():
        log.warning("HNS_NUMBA_CACHE_SEED=%s is not a directory: the workers compile the kernels", seed)
        return

    def copy_if_missing(src: str, dst: str) -> str:
        return dst if os.path.exists(dst) else shutil.copy2(src, dst)  # keeps the files' times

    try:
        shutil.copytree(seed, cache, dirs_exist_ok=True, copy_function=copy_if_missing)
    except OSError as e:
        log.warning("could not copy the kernel cache %s into %s (%s): the workers compile the kernels", seed, cache, e)


def _open_files_limit(env: Settings) -> None:
    """The soft limit on open files raised to the hard one: a worker may hold its pending connections
    and its requests at once (HNS_MAX_PENDING_CONNECTIONS + HNS_MAX_CONNECTIONS), which a default soft
    limit of 1024 would not allow."""
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        want = env.max_pending_connections + env.max_connections + 256
        if soft != resource.RLIM_INFINITY and soft < want:
            resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    except (ImportError, ValueError, OSError):  # not POSIX, or not allowed: the system's limit stands
        pass


if __name__ == "__main__":
    main()

"""Fixtures shared by all tests: a real uvicorn server on loopback, and where the third-party samples are."""

from __future__ import annotations

import functools
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = Path(os.environ.get("HNS_SHARED_DIR") or ROOT.parent / "shared")
"""The third-party samples (``../shared`` beside the project, or ``$HNS_SHARED_DIR``): read in place,
never copied; the tests that need them skip when the folder is absent."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@functools.cache
def compile_kernels_once() -> None:
    """Run a worker's own warm-up (service.runtime.Runtime.warm_up: the default chain and every compiled
    kernel's signatures) once in this process, so that numba's cache (the package's ``__pycache__``) holds
    the kernels before a server starts and its workers load them. On a fresh clone each worker would
    otherwise compile them itself, ~40 s of CPU each with two on two cores: a server took 62 s to be
    ready on a quiet 2-core machine, past the 60 s its start is given."""
    from service.runtime import Runtime
    from service.settings import Settings

    Runtime(Settings()).warm_up()


@contextmanager
def running_server(log_path: Path, **settings: str) -> Iterator[tuple[str, subprocess.Popen]]:
    """A real `python -m service` on a free loopback port (2 workers unless HNS_WORKERS is given),
    with HNS_* settings; its output goes to ``log_path``. Yields (url, process). Its drain is 5 s unless
    HNS_GRACEFUL_SHUTDOWN_SECONDS is given, so that stopping it never waits long. The kernels are
    compiled into numba's cache first (compile_kernels_once), so its 60 s to be ready are the start's."""
    compile_kernels_once()
    port = free_port()
    env = {**os.environ, "HNS_HOST": "127.0.0.1", "HNS_PORT": str(port), "HNS_WORKERS": "2",
           "HNS_LOG_LEVEL": "warning", "HNS_GRACEFUL_SHUTDOWN_SECONDS": "5", **settings}
    drain = int(env["HNS_GRACEFUL_SHUTDOWN_SECONDS"])
    url = f"http://127.0.0.1:{port}"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=log,
                                stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the service did not start: {log_path.read_text(errors='replace')}")
                time.sleep(0.2)
            yield url, proc
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=drain + 15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


async def stream_messages(ws, into: list | None = None) -> list:
    """Every message of a /v1/stream WebSocket until the server closes it, text as JSON and binary as bytes,
    appended to ``into`` (a new list if None), which is returned; the close is ``ws.close_code``."""
    import json

    from websockets.exceptions import ConnectionClosed

    out = [] if into is None else into
    try:
        async for m in ws:
            out.append(m if isinstance(m, bytes) else json.loads(m))
    except ConnectionClosed:
        pass
    return out


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A real `python -m service` with 2 worker processes on a free loopback port."""
    with running_server(tmp_path_factory.mktemp("server") / "server.log") as (url, _):
        yield url

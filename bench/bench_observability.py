"""What the observability middleware costs per request, measured in process.

bench_service.py measures it over HTTP, where run-to-run noise on a shared 2-CPU machine is
larger than the cost itself. Here the same app is called straight through ASGI (no sockets),
with and without ``ObservabilityMiddleware``, alternating in small batches so that both see the
same machine, in prometheus-client's multiprocess mode (memory-mapped files, as under
``python -m service``) and with the JSON access line written to a file (as a container's
stderr would be). It prints the median time per request with and without, the difference,
and the difference as a share of the request's own median, for ``GET /livez`` (nothing but
overhead) and a 1000-frame ``POST /v1/inverse-dynamics``.

    .venv/bin/python bench/bench_observability.py [--rounds 40] [--batch 25]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
_tmp = tempfile.TemporaryDirectory(prefix="hns-bench-metrics-")
os.environ["PROMETHEUS_MULTIPROC_DIR"] = _tmp.name  # before service.metrics is imported

import numpy as np  # noqa: E402

from service.app import create_app  # noqa: E402
from service.settings import Settings  # noqa: E402


def body(n: int) -> bytes:
    t = np.arange(n) / 100.0
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    th = A * np.sin(w * t[:, None])
    return json.dumps({"time": t.tolist(), "include_mass_matrix": True,
                       **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}}).encode()


def scope(method: str, path: str, payload: bytes) -> dict:
    headers = [(b"host", b"bench")]
    if payload:
        headers += [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode())]
    return {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method, "scheme": "http",
            "path": path, "raw_path": path.encode(), "root_path": "", "query_string": b"", "headers": headers,
            "client": ("127.0.0.1", 5000), "server": ("127.0.0.1", 8000), "state": {}}


async def call(app, method: str, path: str, payload: bytes) -> float:
    sent = False

    async def receive() -> dict:
        nonlocal sent
        if sent:
            return {"type": "http.disconnect"}
        sent = True
        return {"type": "http.request", "body": payload, "more_body": False}

    status = 0

    async def send(message: dict) -> None:
        nonlocal status
        if message["type"] == "http.response.start":
            status = message["status"]

    t0 = time.perf_counter()
    await app(scope(method, path, payload), receive, send)
    elapsed = time.perf_counter() - t0
    assert status == 200, status
    return elapsed


async def run(args: argparse.Namespace) -> None:
    with_mw = create_app(Settings())
    without = create_app(Settings())
    # The same app, its middleware stack built the way Starlette builds it, without ours.
    without.build_middleware_stack = type(without).build_middleware_stack.__get__(without)  # type: ignore[method-assign]
    for app in (with_mw, without):
        app.state.runtime.warm_up()
    cases = [("GET /livez", "GET", "/livez", b""), ("POST 1000 frames", "POST", "/v1/inverse-dynamics", body(1000))]
    print(f"{os.cpu_count()} CPU(s); multiprocess mode, access log to a file; {args.rounds} rounds x {args.batch} "
          "requests each way, alternating")
    print(f"{'request':18s} {'without µs':>11s} {'with µs':>9s} {'cost µs':>8s} {'share':>7s}")
    for label, method, path, payload in cases:
        times: dict[str, list[float]] = {"with": [], "without": []}
        for app in (with_mw, without):  # warm both
            for _ in range(20):
                await call(app, method, path, payload)
        for _ in range(args.rounds):
            for name, app in (("without", without), ("with", with_mw)):
                for _ in range(args.batch):
                    times[name].append(await call(app, method, path, payload))
        a, b = statistics.median(times["without"]), statistics.median(times["with"])
        print(f"{label:18s} {a * 1e6:11.1f} {b * 1e6:9.1f} {(b - a) * 1e6:8.1f} {(b - a) / a:7.1%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--batch", type=int, default=25)
    args = ap.parse_args()
    log = tempfile.TemporaryFile(mode="w")
    stderr, sys.stderr = sys.stderr, log  # the access lines: written, as to a container's log
    try:
        asyncio.run(run(args))
    finally:
        sys.stderr = stderr
        log.close()
        _tmp.cleanup()


if __name__ == "__main__":
    main()

"""Memory per frame and event-loop stalls of the real server, for sizing a deployment.

Starts ``python -m service`` as the image runs it (2 workers) and, for each request size, resets
the workers' peak-RSS counters (``/proc/PID/clear_refs``), sends one request and reads the
serving worker's peak (``VmHWM``). It prints, per request, the worker's RSS before, its peak,
the increment and the increment per frame, with the body and answer sizes and the end-to-end
time. Requests: ``POST /v1/inverse-dynamics`` with θ only (default smoothing and
differentiation) and M included, which gives the largest answer; and one generic-CSV upload
to ``POST /v1/inverse-dynamics/files`` (JSON answer).

Then, on a 1-worker server (so that every probe reaches the busy worker): the longest
``GET /livez`` latency while the largest request is in flight. That is how long the worker's
event loop could not answer: the readiness and liveness probes' ``timeoutSeconds`` must exceed
it, and so must uvicorn's worker healthcheck (its supervisor kills a worker that does not
answer its ping within ``timeout_worker_healthcheck``, 5 s by default).

Finally, two of the largest requests at once on that worker: their peak against twice one
request's, which checks that memory adds up per frame in flight (the rule docs/deploy.md
sizes the pods with).

    .venv/bin/python bench/bench_memory.py [--sizes 1000,100000,1000000] [--csv-frames 1000000]

Needs Linux /proc and, for the 1M-frame requests, about 10 GiB of free memory.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``python -m service`` with ``workers`` worker processes, started from the repository."""

    def __init__(self, workers: int) -> None:
        self.n = workers
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = tempfile.TemporaryFile()
        env = {**os.environ, "HNS_HOST": "127.0.0.1", "HNS_PORT": str(self.port), "HNS_WORKERS": str(workers),
               "HNS_LOG_LEVEL": "warning"}
        self.proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=self.log,
                                     stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200 and len(self.workers()) >= workers:
                    break
            except httpx.HTTPError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.log.seek(0)
                raise RuntimeError(self.log.read().decode(errors="replace"))
            time.sleep(0.2)
        for _ in range(4 * workers):  # warm every worker's code paths
            httpx.post(self.url + "/v1/inverse-dynamics", content=json_body(1000),
                       headers={"content-type": "application/json"}, timeout=60)

    def workers(self) -> list[int]:
        """The serving processes: uvicorn runs a single worker in the launcher's own process, more
        as its spawned children (beside them the launcher has a multiprocessing resource tracker)."""
        if self.n == 1:
            return [self.proc.pid]
        out = subprocess.run(["pgrep", "-P", str(self.proc.pid)], capture_output=True, text=True).stdout
        return [int(p) for p in out.split() if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


def status_kib(pid: int) -> dict[str, int]:
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])
    return out


def reset_peaks(pids: list[int]) -> dict[int, int]:
    """Reset each process's peak RSS to its current RSS (Linux: write 5 to clear_refs); returns RSS KiB."""
    for pid in pids:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    return {pid: status_kib(pid)["VmRSS"] for pid in pids}


def motion(n: int, fps: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / fps
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    return t, A * np.sin(w * t[:, None])


def json_body(n: int) -> bytes:
    """θ in degrees with 6 decimals (as a tracker exports them): 1M frames stay under the 64 MiB limit."""
    t, th = motion(n)
    return json.dumps({"time": np.round(t, 6).tolist(), "include_mass_matrix": True,
                       **{f"theta{j + 1}": np.round(th[:, j], 6).tolist() for j in range(3)}}).encode()


def csv_body(n: int) -> bytes:
    t, th = motion(n)
    rows = np.column_stack([t, th])
    lines = "\n".join(",".join(f"{v:.6f}" for v in row) for row in rows)
    return ("time_s,trunk_deg,neck_deg,head_deg\n" + lines + "\n").encode()


def measure(server: Server, label: str, frames: int, send) -> dict[str, float]:
    pids = server.workers()
    before = reset_peaks(pids)
    t0 = time.perf_counter()
    r = send()
    elapsed = time.perf_counter() - t0
    assert r.status_code == 200, r.text[:300]
    peaks = {pid: status_kib(pid)["VmHWM"] for pid in pids}
    pid = max(pids, key=lambda p: peaks[p] - before[p])  # the worker that served it
    grew = (peaks[pid] - before[pid]) * 1024
    row = {"frames": frames, "rss_before_mib": before[pid] / 1024, "peak_mib": peaks[pid] / 1024,
           "increment_mib": grew / 2**20, "bytes_per_frame": grew / frames, "answer_mib": len(r.content) / 2**20,
           "seconds": elapsed}
    print(f"{label:28s} {frames:>9d} {row['rss_before_mib']:9.0f} {row['peak_mib']:9.0f} "
          f"{row['increment_mib']:9.0f} {row['bytes_per_frame']:9.0f} {row['answer_mib']:9.1f} {elapsed:8.2f}",
          flush=True)
    return row


def post_json(url: str, payload: bytes):
    return lambda: httpx.post(url + "/v1/inverse-dynamics", content=payload,
                              headers={"content-type": "application/json"}, timeout=600)


def livez_stall(server: Server, payload: bytes) -> tuple[float, float, int]:
    """(longest, median) /livez latency in s while one request of ``payload`` runs; probes sent."""
    done = threading.Event()
    result: list[httpx.Response] = []

    def big() -> None:
        try:
            result.append(post_json(server.url, payload)())
        finally:
            done.set()

    worker = threading.Thread(target=big)
    worker.start()
    latencies = []
    with httpx.Client(timeout=600) as c:
        while not done.is_set():
            t0 = time.perf_counter()
            c.get(server.url + "/livez")
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.05)
    worker.join()
    assert result and result[0].status_code == 200
    return max(latencies), statistics.median(latencies), len(latencies)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,100000,1000000", help="JSON request sizes, frames")
    ap.add_argument("--csv-frames", type=int, default=1_000_000, help="rows of the CSV upload (0: skip)")
    ap.add_argument("--skip-stall", action="store_true", help="skip the 1-worker measurements")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s]

    print(f"{os.cpu_count()} CPU(s); python -m service, 2 workers; peak RSS of the serving worker, reset "
          "before each request")
    print(f"{'request':28s} {'frames':>9s} {'RSS MiB':>9s} {'peak MiB':>9s} {'+MiB':>9s} {'B/frame':>9s} "
          f"{'answer MiB':>9s} {'s':>8s}")
    server = Server(2)
    try:
        for n in sizes:
            payload = json_body(n)
            measure(server, f"JSON, body {len(payload) / 2**20:.1f} MiB", n, post_json(server.url, payload))
        if args.csv_frames:
            data = csv_body(args.csv_frames)
            measure(server, f"CSV upload, {len(data) / 2**20:.1f} MiB", args.csv_frames,
                    lambda: httpx.post(server.url + "/v1/inverse-dynamics/files", timeout=600,
                                       files=[("files", ("trial.csv", data, "text/csv"))]))
        print("worker RSS after these requests, MiB: "
              + ", ".join(f"{status_kib(p)['VmRSS'] / 1024:.0f}" for p in server.workers()))
    finally:
        server.close()

    if args.skip_stall or not sizes:
        return
    largest = json_body(max(sizes))
    server = Server(1)
    try:
        worst, median, count = livez_stall(server, largest)
        print(f"1 worker, one {max(sizes)}-frame request in flight: /livez latency longest {worst:.2f} s, "
              f"median {median * 1e3:.1f} ms over {count} probes")
        pid = server.workers()[0]
        reset_peaks([pid])
        single = measure(server, "1 worker, one request", max(sizes), post_json(server.url, largest))
        before = reset_peaks([pid])[pid]
        with __import__("concurrent.futures").futures.ThreadPoolExecutor(2) as ex:
            answers = list(ex.map(lambda _: post_json(server.url, largest)(), range(2)))
        assert all(a.status_code == 200 for a in answers)
        both = (status_kib(pid)["VmHWM"] - before) / 1024
        print(f"1 worker, two requests at once: +{both:.0f} MiB, {both / single['increment_mib']:.2f}x one "
              f"request's +{single['increment_mib']:.0f} MiB")
    finally:
        server.close()


if __name__ == "__main__":
    main()

"""/metrics and the JSON logs of a real `python -m service` with 2 workers.

The counts must add up across the workers whichever of them answers the scrape
(prometheus-client's multiprocess mode), the directory must start empty, a worker that dies
must keep its counts and drop its requests in flight, every answer must carry its request id
and every request must have exactly one JSON access line on the server's stderr.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from prometheus_client.parser import text_string_to_metric_families

from tests.conftest import ROOT, compile_kernels_once, free_port

pytestmark = pytest.mark.server

FRAMES = 200
MAX_FRAMES = 5000
MAX_BODY = 1_000_000
DYN = "/v1/inverse-dynamics"
FILES = "/v1/inverse-dynamics/files"


class Server:
    def __init__(self, tmp: Path) -> None:
        compile_kernels_once()
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.metrics_dir = tmp / "metrics"
        self.stderr_path = tmp / "stderr.log"
        self.stale_run(self.metrics_dir)
        env = {**os.environ, "HNS_HOST": "127.0.0.1", "HNS_PORT": str(self.port), "HNS_WORKERS": "2",
               "HNS_LOG_LEVEL": "info", "HNS_METRICS_DIR": str(self.metrics_dir),
               "HNS_MAX_FRAMES": str(MAX_FRAMES), "HNS_MAX_BODY_BYTES": str(MAX_BODY)}
        env.pop("PROMETHEUS_MULTIPROC_DIR", None)
        self.stderr = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env,
                                     stdout=subprocess.DEVNULL, stderr=self.stderr)
        deadline = time.monotonic() + 120
        while len(self.ready_pids()) < 2:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the service did not start: {self.stderr_path.read_text(errors='replace')}")
            time.sleep(0.2)

    @staticmethod
    def stale_run(path: Path) -> None:
        """What an earlier run left in the directory: 1000 answered requests. The launcher must wipe them."""
        path.mkdir()
        code = ("from service import metrics\n"
                f"metrics.REQUESTS.labels('POST', '{DYN}', '200').inc(1000)\n")
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True,
                       env={**os.environ, "PROMETHEUS_MULTIPROC_DIR": str(path)})
        assert any(path.glob("counter_*.db"))

    def records(self) -> list[dict]:
        """Every line of the server's stderr, parsed; a line that is not JSON comes back as
        ``{"raw": line}`` (test_every_request_has_one_json_access_line_with_its_id fails on it)."""
        out = []
        for line in self.stderr_path.read_text(errors="replace").splitlines():
            if line.strip():
                try:
                    out.append(json.loads(line))
                except ValueError:
                    out.append({"raw": line, "logger": "", "message": line, "request_id": None, "pid": None})
        return out

    def ready_pids(self) -> set[int]:
        return {r["pid"] for r in self.records() if r["message"] == "Application startup complete."}

    def served_by(self, request_id: str) -> int | None:
        return next((r["pid"] for r in self.records()
                     if r["logger"] == "hns.access" and r["request_id"] == request_id), None)

    def close(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = Server(tmp_path_factory.mktemp("metrics-server"))
    try:
        yield srv
    finally:
        srv.close()


def body(n: int) -> dict:
    t = np.arange(n) / 100
    th = 10 * np.sin(2 * np.pi * 0.5 * t)
    return {"time": t.tolist(), "theta1": th.tolist(), "theta2": (2 * th).tolist(), "theta3": (3 * th).tolist()}


def csv_file(n: int) -> bytes:
    t = np.arange(n) / 50
    rows = [f"{a:.4f},{5 * np.sin(a):.5f},{10 * np.sin(a):.5f},{15 * np.sin(a):.5f}" for a in t]
    return ("time_s,trunk_deg,neck_deg,head_deg\n" + "\n".join(rows) + "\n").encode()


def fresh(server: Server) -> httpx.Client:
    """A client that opens a new connection per request, so that both workers get some."""
    return httpx.Client(base_url=server.url, timeout=60, limits=httpx.Limits(max_keepalive_connections=0))


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    return {(s.name, tuple(sorted(s.labels.items()))): s.value
            for fam in text_string_to_metric_families(text) for s in fam.samples}


def value(scrape: dict, name: str, **labels: str) -> float:
    return scrape.get((name, tuple(sorted(labels.items()))), 0.0)


def raw_post(port: int, path: str, declared: int) -> tuple[int, dict[str, str]]:
    """A POST that declares a body over the limit and sends none: the body limit answers at once."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  f"Content-Length: {declared}\r\nX-Request-ID: too-big-body\r\n\r\n".encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head = data.split(b"\r\n\r\n")[0].decode().split("\r\n")
    headers = dict(line.split(": ", 1) for line in head[1:])
    return int(head[0].split()[1]), {k.lower(): v for k, v in headers.items()}


def wait_logged(server: Server, ids: set[str]) -> None:
    """Until every request of ``ids`` has its access line. A worker counts a request and writes
    that line just after sending the answer, so a client may see the answer first; scrapes
    that follow the line see the request counted and no longer in flight."""
    deadline = time.monotonic() + 60  # a bound for a loaded machine, not a speed requirement
    while time.monotonic() < deadline:
        if ids <= {r["request_id"] for r in server.records() if r["logger"] == "hns.access"}:
            return
        time.sleep(0.02)
    raise AssertionError(f"no access line for {sorted(ids - {r['request_id'] for r in server.records()})}")


@pytest.fixture(scope="module")
def traffic(server: Server) -> dict:
    """Good requests until both workers have served some (at most 400), then one of each refusal."""
    sent: list[str] = []
    with fresh(server) as c, concurrent.futures.ThreadPoolExecutor(8) as pool:
        def good(i: int) -> str:
            rid = f"good-{i}"
            r = c.post(DYN, json=body(FRAMES), headers={"X-Request-ID": rid})
            assert r.status_code == 200 and r.headers["x-request-id"] == rid, r.text[:300]
            assert len(r.json()["F1"]) == FRAMES
            return rid

        while len(sent) < 400:
            sent += pool.map(good, range(len(sent), len(sent) + 40))
            if len({server.served_by(rid) for rid in sent} - {None}) == 2:
                break
        invalid = c.post(DYN, json={**body(20), "subject": {"height": -1}}, headers={"X-Request-ID": "invalid-1"})
        too_many = c.post(DYN, json=body(MAX_FRAMES + 1), headers={"X-Request-ID": "too-many-frames"})
        upload = c.post(FILES, files=[("files", ("a.csv", csv_file(150))), ("files", ("b.csv", csv_file(90)))],
                        headers={"X-Request-ID": "upload-1"})
    too_big = raw_post(server.port, DYN, MAX_BODY + 1)
    wait_logged(server, set(sent) | {"invalid-1", "too-many-frames", "upload-1", "too-big-body"})
    return {"good": sent, "invalid": invalid, "too_many": too_many, "too_big": too_big, "upload": upload}


def scrapes_from_both_workers(server: Server) -> dict[int, dict]:
    """Scrapes on new connections until each worker has answered one (at most 200 tries)."""
    seen: dict[int, dict] = {}
    with fresh(server) as c:
        for i in range(200):
            r = c.get("/metrics", headers={"X-Request-ID": f"scrape-{i}-{time.monotonic_ns()}"})
            assert r.status_code == 200
            wait_logged(server, {r.headers["x-request-id"]})
            pid = server.served_by(r.headers["x-request-id"])
            seen.setdefault(pid, samples(r.text))
            if len(seen) == 2:
                return seen
    raise AssertionError(f"only worker(s) {sorted(seen)} answered /metrics")


def test_the_refusals_were_refused(traffic) -> None:
    assert traffic["invalid"].status_code == 422 and traffic["invalid"].headers["x-request-id"] == "invalid-1"
    assert traffic["too_many"].status_code == 413 and traffic["too_many"].headers["x-request-id"] == "too-many-frames"
    assert traffic["too_big"][0] == 413 and traffic["too_big"][1]["x-request-id"] == "too-big-body"
    assert traffic["upload"].status_code == 200 and traffic["upload"].json()["ok"] == 2


def test_both_workers_served_requests(server, traffic) -> None:
    pids = {server.served_by(rid) for rid in traffic["good"]}
    assert None not in pids and len(pids) == 2 and pids <= server.ready_pids()


def test_counts_add_up_across_workers_whichever_answers_the_scrape(server, traffic) -> None:
    n = len(traffic["good"])
    for pid, scrape in scrapes_from_both_workers(server).items():
        got = {
            "200": value(scrape, "hns_http_requests_total", method="POST", route=DYN, status="200"),
            "422": value(scrape, "hns_http_requests_total", method="POST", route=DYN, status="422"),
            # one 413 from the route (frames), one from the body limit before routing: same route label
            "413": value(scrape, "hns_http_requests_total", method="POST", route=DYN, status="413"),
            "latency count": value(scrape, "hns_http_request_duration_seconds_count", method="POST", route=DYN),
            "frames": value(scrape, "hns_frames_processed_total", route=DYN),
            "upload frames": value(scrape, "hns_frames_processed_total", route=FILES),
            "upload files": value(scrape, "hns_files_processed_total", route=FILES),
            "refused 413": value(scrape, "hns_refusals_total", status="413", kind="body-too-large"),
            "refused 422": value(scrape, "hns_refusals_total", status="422", kind="invalid-request"),
            "in flight": value(scrape, "hns_http_requests_in_flight"),
        }
        assert got == {"200": n, "422": 1, "413": 2, "latency count": n + 3, "frames": n * FRAMES,
                       "upload frames": 150 + 90, "upload files": 2, "refused 413": 2, "refused 422": 1,
                       "in flight": 1}, pid  # in flight: the scrape itself
        # The histogram's buckets are cumulative and end with every request.
        buckets = sorted((float(dict(k[1])["le"]), v) for k, v in scrape.items()
                         if k[0] == "hns_http_request_duration_seconds_bucket" and dict(k[1])["route"] == DYN)
        assert [v for _, v in buckets] == sorted(v for _, v in buckets) and buckets[-1] == (float("inf"), n + 3)


def test_route_labels_are_templates_and_methods_a_fixed_set(server, traffic) -> None:
    with fresh(server) as c:
        for i in range(5):
            assert c.get(f"/probe-{i}/x?y={i}", headers={"X-Request-ID": f"probe-{i}"}).status_code == 404
    wait_logged(server, {f"probe-{i}" for i in range(5)})
    scrape = next(iter(scrapes_from_both_workers(server).values()))
    routes = {dict(k[1]).get("route") for k in scrape} - {None}
    assert routes <= {DYN, FILES, "/metrics", "/readyz", "/livez", "unmatched"}, routes
    assert value(scrape, "hns_http_requests_total", method="GET", route="unmatched", status="404") == 5


def test_every_request_has_one_json_access_line_with_its_id(server, traffic) -> None:
    records = server.records()  # every line of stderr, uvicorn's own included
    assert not [r["raw"] for r in records if "raw" in r], "lines of stderr that are not JSON"
    access = [r for r in records if r["logger"] == "hns.access"]
    by_id: dict[str, list[dict]] = {}
    for r in access:
        by_id.setdefault(r["request_id"], []).append(r)
    for rid in traffic["good"]:
        (line,) = by_id[rid]
        assert {k: line[k] for k in ("method", "route", "path", "status", "frames", "files")} == {
            "method": "POST", "route": DYN, "path": DYN, "status": 200, "frames": FRAMES, "files": 0}
        assert line["ms"] > 0 and line["level"] == "INFO" and line["pid"] in server.ready_pids()
    (upload,) = by_id["upload-1"]
    assert (upload["route"], upload["status"], upload["frames"], upload["files"]) == (FILES, 200, 240, 2)
    assert [(r["status"], r["frames"]) for r in by_id["invalid-1"]] == [(422, 0)]
    assert [r["status"] for r in by_id["too-many-frames"]] == [413]
    assert [(r["status"], r["route"]) for r in by_id["too-big-body"]] == [(413, DYN)]
    # uvicorn's own access log is off: no line of its format ('"POST /... HTTP/1.1" 200')
    assert not [r for r in records if "HTTP/1.1" in r["message"]]
    assert all(r["request_id"] is None for r in records if r["logger"].startswith("uvicorn")
               and "startup" in r["message"])


def test_a_killed_worker_keeps_its_counts_and_drops_its_requests_in_flight(server, traffic) -> None:
    before = next(iter(scrapes_from_both_workers(server).values()))
    victim = server.served_by(traffic["good"][0])
    assert victim is not None
    os.kill(victim, signal.SIGKILL)  # a worker of the server this test started
    deadline = time.monotonic() + 90
    while len(server.ready_pids() - {victim}) < 2:  # uvicorn's supervisor starts a replacement
        assert time.monotonic() < deadline, "no replacement worker"
        time.sleep(0.2)
    after = scrapes_from_both_workers(server)
    assert victim not in after
    for scrape in after.values():
        for name, labels in (("hns_http_requests_total", {"method": "POST", "route": DYN, "status": "200"}),
                             ("hns_frames_processed_total", {"route": DYN}),
                             ("hns_refusals_total", {"status": "413", "kind": "body-too-large"})):
            assert value(scrape, name, **labels) == value(before, name, **labels), name
        assert value(scrape, "hns_http_requests_in_flight") == 1
    files = {p.name for p in server.metrics_dir.iterdir()}
    # its counts live on in the archive the supervisor merged its files into (service/metric_files.py)
    assert "counter_archive.db" in files and not [f for f in files if str(victim) in f], files

"""Hostile clients and heavy answers against a real 2-worker server: nothing kills a worker.

Sizes are the ones CI can run; every wait here has a deadline, and the assertions are on what
arrives (status, bytes, log lines), never on how long it took, except the issue's own bounds
("closed within 60 s", "small requests within 2 s"), checked with wide margins.
"""

from __future__ import annotations

import concurrent.futures
import io
import socket
import time
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest

from tests.conftest import running_server

pytestmark = pytest.mark.server


def _socket(url: str) -> socket.socket:
    u = urlparse(url)
    s = socket.create_connection((u.hostname, u.port), timeout=30)
    return s


def _read_all(s: socket.socket, deadline: float) -> bytes:
    out = b""
    while time.monotonic() < deadline:
        try:
            chunk = s.recv(65536)
        except TimeoutError:
            break
        if not chunk:
            break
        out += chunk
    return out


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    """A server with a short body timeout and a small bytes-in-flight budget, logging at info."""
    log = tmp_path_factory.mktemp("guarded") / "server.log"
    with running_server(log, HNS_BODY_TIMEOUT_SECONDS="2", HNS_MAX_BODY_BYTES_IN_FLIGHT=str(8 * 1024 * 1024),
                        HNS_LOG_LEVEL="info", HNS_WORKERS="1") as (url, proc):
        yield url, log


def test_a_stalled_body_is_closed_with_408(guarded) -> None:
    url, _ = guarded
    s = _socket(url)
    head = (b"POST /v1/model HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000\r\n\r\n{\"subject\":")
    s.sendall(head)
    started = time.monotonic()
    reply = _read_all(s, started + 60)
    s.close()
    assert reply.startswith(b"HTTP/1.1 408"), reply[:200]
    assert b"application/problem+json" in reply and b"body-timeout" in reply
    assert time.monotonic() - started < 60


def test_bodies_in_flight_beyond_the_budget_get_503_not_memory(guarded) -> None:
    url, _ = guarded
    hog = _socket(url)
    hog.sendall(b"POST /v1/inverse-dynamics HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                b"Content-Length: 7000000\r\n\r\n{\"time\": [")
    time.sleep(0.3)
    r = httpx.post(url + "/v1/inverse-dynamics", content=b"{" + b" " * 3_000_000 + b"}",
                   headers={"content-type": "application/json"}, timeout=30)
    hog.close()
    assert r.status_code == 503 and r.headers["retry-after"] == "1"
    assert r.headers["content-type"] == "application/problem+json"
    assert httpx.get(url + "/livez", timeout=10).status_code == 200


def test_a_client_that_disconnects_mid_upload_is_one_info_line(guarded) -> None:
    url, log = guarded
    before = log.read_text(errors="replace")
    for _ in range(3):
        s = _socket(url)
        s.sendall(b"POST /v1/inverse-dynamics/files HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                  b"Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 100000\r\n\r\n"
                  b"--b\r\nContent-Disposition: form-data; name=\"files\"; filename=\"a.csv\"\r\n\r\n0,1,2,3\n")
        time.sleep(0.2)
        s.close()
    time.sleep(1.0)
    assert httpx.get(url + "/livez", timeout=10).status_code == 200
    new = log.read_text(errors="replace")[len(before):]
    assert "Traceback" not in new and "internal error" not in new, new
    assert new.count("disconnected") >= 1, new


def big_body(n: int) -> bytes:
    """A JSON request of n frames written compactly (short numbers), so that 2M frames fit the 64 MiB body."""
    t = np.arange(n) / 500.0
    th = np.round(10 * np.sin(2 * np.pi * 0.7 * t), 3)
    times = b"[" + ",".join(f"{v:.4f}".rstrip("0").rstrip(".") or "0" for v in t.tolist()).encode() + b"]"
    col = b"[" + ",".join(f"{v:g}" for v in th.tolist()).encode() + b"]"
    return (b'{"time":' + times + b',"theta1":' + col + b',"theta2":' + col + b',"theta3":' + col
            + b',"omit":["components"]}')


def test_a_2m_frame_csv_answer_arrives_whole_while_small_requests_are_served(server) -> None:
    """The largest legal request (HNS_MAX_FRAMES = 2,000,000 frames) answered as CSV through a real
    2-worker server: every row arrives (the answer is streamed), and meanwhile small requests on
    the same server keep being answered within 2 s."""
    n = 2_000_000
    body = big_body(n)
    assert len(body) < 64 * 1024 * 1024
    small = {"time": [i / 100 for i in range(200)], "theta1": [0.1] * 200, "theta2": [0.2] * 200,
             "theta3": [0.3] * 200}
    latencies: list[float] = []
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        big = ex.submit(httpx.post, server + "/v1/inverse-dynamics", content=body,
                        headers={"content-type": "application/json", "accept": "text/csv"}, timeout=600)
        time.sleep(2.0)
        while not big.done():
            t0 = time.monotonic()
            r = httpx.post(server + "/v1/inverse-dynamics", json=small, timeout=30)
            latencies.append(time.monotonic() - t0)
            assert r.status_code == 200
            time.sleep(0.2)
        answer = big.result()
    assert answer.status_code == 200, answer.text[:500]
    lines = answer.content.split(b"\r\n")
    assert lines[-1] == b""
    rows = [ln for ln in lines[1:-1] if not ln.startswith(b"#")]
    assert len(rows) == n
    last = np.genfromtxt(io.BytesIO(b"\n".join([lines[0], rows[-1]])), delimiter=",", names=True)
    assert last["time_s"] == pytest.approx((n - 1) / 500.0)
    assert latencies and max(latencies) < 2.0, latencies


def _rss_mib(pid: int) -> float:
    from pathlib import Path

    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for {pid}")


def _worker_pid(proc) -> int:
    """The process that serves requests: uvicorn's one worker (a child when it supervises), else itself."""
    import subprocess

    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    return int(children[0]) if children else proc.pid


def test_worker_memory_stays_flat_over_20_failing_ods_requests(tmp_path) -> None:
    """Issue 12 (5): a 442-byte ODS with repeat attributes left ~563 MB per failed request in the
    worker. Now: the refusals are 4xx problems and the worker's resident memory stays flat (measured
    after a warm-up, over 20 requests: the ODS bomb and an ODS that fails late, after 2,000 rows)."""
    from tests.readers.conftest import make_ods

    bomb = make_ods(['<table:table-row table:number-rows-repeated="1"><table:table-cell '
                     'table:number-columns-repeated="1000000" office:value-type="float" office:value="1"/>'
                     '</table:table-row>'])
    late = make_ods([["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"],
                     *([k / 30, float(k), 1.0] for k in range(2000)), [1e9, "oops", 1.0]])
    assert len(bomb) < 1000
    with running_server(tmp_path / "server.log", HNS_WORKERS="1") as (url, proc):
        pid = _worker_pid(proc)

        def send(data: bytes) -> httpx.Response:
            return httpx.post(url + "/v1/inverse-dynamics/files", files=[("files", ("trial.ods", data))],
                              data={"options": '{"columns": {"theta1": "a", "theta2": "b", "theta3": "c"}}'},
                              timeout=60)

        for _ in range(3):  # warm-up: imports, caches, the allocator's first arenas
            send(bomb), send(late)
        before = _rss_mib(pid)
        for i in range(20):
            r = send(bomb if i % 2 else late)
            assert r.status_code == 422, r.text[:300]  # the only file failed: its own problem
            assert r.json()["file"] == "trial.ods", r.text[:300]
        after = _rss_mib(pid)
    print(f"worker RSS {before:.0f} -> {after:.0f} MiB over 20 failing ODS requests")
    assert after - before < 40, (before, after)  # was ~563 MB per bomb request


def _children(proc) -> list[int]:
    import subprocess

    return [int(p) for p in subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                           text=True).stdout.split()]


def _settled(proc, quiet_s: float = 1.0, timeout_s: float = 90.0) -> list[int]:
    """The server's processes once each is idle: /readyz is answered by the first worker whose warm-up is done,
    while another may still be loading its kernels (tens of MB; on a loaded machine seconds after), which a
    measurement of the workers' memory must not count as its own. Idle: under 5 % of a core over quiet_s (a warm-up
    takes a whole one; an idle worker its health checks, ~1 %)."""
    import os
    from pathlib import Path

    def cpu(pid: int) -> float:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except FileNotFoundError:
            return 0.0
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    deadline = time.monotonic() + timeout_s
    while True:
        pids = _children(proc)
        before = {p: cpu(p) for p in pids}
        time.sleep(quiet_s)
        if all(cpu(p) - before[p] < 0.05 * quiet_s for p in pids) and pids == _children(proc):
            return pids
        assert time.monotonic() < deadline, "the server's processes did not settle"


def _status_kib(pid: int, field: str) -> int:
    from pathlib import Path

    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(field)


def test_row_2_four_64_mb_c3d_files_at_once_are_refused_from_their_headers(tmp_path) -> None:
    """Issue 19, row 2, at the table's size: four 64 MB C3D files of 3.99 M frames (one point) posted
    at once took 10.5 s and 2.3 GB each inside ezc3d, before any budget; a worker was killed. Now each
    is refused from its header (more frames than HNS_MAX_FRAMES): the workers' peaks stay near the
    bodies' size, every answer comes back, and /livez keeps answering within 2 s."""
    from tests.readers.c3d_builder import build_c3d

    data = build_c3d(np.random.default_rng(2).normal(size=(1, 3_990_000, 3)))
    assert 60 * 2**20 < len(data) < 64 * 2**20
    with running_server(tmp_path / "server.log") as (url, proc):
        workers = _settled(proc)
        before = {pid: _status_kib(pid, "VmRSS") for pid in workers}
        for pid in workers:
            with open(f"/proc/{pid}/clear_refs", "w") as f:
                f.write("5")
        probes: list[float] = []

        def post(i: int) -> httpx.Response:
            return httpx.post(url + "/v1/inverse-dynamics/files", files=[("files", (f"long{i}.c3d", data))],
                              timeout=120)

        with concurrent.futures.ThreadPoolExecutor(4) as ex:
            answers = [ex.submit(post, i) for i in range(4)]
            while not all(a.done() for a in answers):
                t0 = time.monotonic()
                assert httpx.get(url + "/livez", timeout=30).status_code == 200
                probes.append(time.monotonic() - t0)
                time.sleep(0.2)
            results = [a.result() for a in answers]
        growth = max(_status_kib(pid, "VmHWM") - before[pid] for pid in workers) / 1024
        assert all(pid in _children(proc) for pid in workers)  # no worker lost
    for r in results:  # the one file failed: its problem is the answer
        assert r.status_code == 413, r.text[:300]
        assert "3990000 frames; the limit is 2000000" in r.json()["detail"], r.text[:300]
    print(f"worker peak growth {growth:.0f} MiB, /livez max {max(probes, default=0):.2f} s")
    assert growth < 600, growth  # the bodies (64 MB each) and their copies; was 5.7 GB
    # (the 2 s for every other client is measured at full size, on a quiet machine, by
    # bench/bench_faults.py; here, on a shared CI machine, the uploads' own 256 MB compete for the CPU)
    assert max(probes, default=0) < 5.0, probes

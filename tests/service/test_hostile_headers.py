"""Issue 19, rows 3 and 4: the request head is bounded (service/protocol.py), on a real server.

Row 3: 600 connections that sent part of a header and went silent made every request a 503 for the
whole attack, ``/livez`` and ``/readyz`` included, and each stayed open over 70 s. Row 4: request
headers of 60 MB were accepted (two of 200 MB: +324 MB in a worker, not freed). Now a head must
arrive within ``HNS_HEADER_TIMEOUT_SECONDS`` and fit ``HNS_MAX_HEADER_BYTES`` and
``HNS_MAX_HEADERS`` (408 and 431 otherwise), and a client holds at most
``HNS_MAX_PENDING_PER_CLIENT`` connections waiting for a head per worker: one more closes its
oldest, so other clients and the health probes are answered.
"""

from __future__ import annotations

import socket
import time
from urllib.parse import urlparse

import httpx
import pytest

from tests.conftest import running_server

from .test_hostile_input import body
from .test_hostile_server import _settled, _status_kib

pytestmark = pytest.mark.server

MAX_HEAD = 65536


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A 2-worker server whose head timeout is short enough to watch (3 s)."""
    log = tmp_path_factory.mktemp("heads") / "server.log"
    with running_server(log, HNS_HEADER_TIMEOUT_SECONDS="3") as (url, proc):
        yield url, proc


def connect(url: str, source: str = "127.0.0.1") -> socket.socket:
    u = urlparse(url)
    s = socket.socket()
    s.bind((source, 0))
    s.settimeout(20)
    s.connect((u.hostname, u.port))
    return s


def head_of(total: int) -> bytes:
    """A GET /livez whose request line and headers are exactly ``total`` bytes (the blank line included)."""
    start = b"GET /livez HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Pad: "
    return start + b"a" * (total - len(start) - 4) + b"\r\n\r\n"


def answer(s: socket.socket) -> bytes:
    out = b""
    while b"\r\n\r\n" not in out or (b"content-length" in out.lower() and not _complete(out)):
        chunk = s.recv(65536)
        if not chunk:
            break
        out += chunk
    return out


def _complete(raw: bytes) -> bool:
    head, _, body = raw.partition(b"\r\n\r\n")
    length = next(int(line.split(b":")[1]) for line in head.split(b"\r\n")
                  if line.lower().startswith(b"content-length"))
    return len(body) >= length


def closed(s: socket.socket) -> bool:
    try:
        return s.recv(1) == b""
    except (ConnectionResetError, TimeoutError):
        return True


def test_a_head_of_the_cap_is_answered_and_one_byte_more_is_431(server) -> None:
    url, _ = server
    with connect(url) as s:
        s.sendall(head_of(MAX_HEAD))
        assert answer(s).startswith(b"HTTP/1.1 200")
    with connect(url) as s:
        s.sendall(head_of(MAX_HEAD + 1))
        reply = answer(s)
        assert reply.startswith(b"HTTP/1.1 431 Request Header Fields Too Large"), reply[:200]
        assert b"application/problem+json" in reply and b"urn:hns:problem:headers-too-large" in reply
        assert b"HNS_MAX_HEADER_BYTES" in reply and closed(s)


def test_the_cap_is_each_heads_own_after_requests_with_bodies_on_a_kept_alive_connection(server) -> None:
    """A request's body is not the next request's head: after a small POST (its head and body in one
    piece) and after a 200 KB one (its body's end in pieces of any size), a head of exactly the cap on
    the same connection is answered, and one byte more is still 431. (The body's last piece used to be
    counted as the next head: a browser's upload after a file inspected on that connection was 431.)"""
    url, _ = server

    def post(size: int) -> bytes:
        return b"POST /livez HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: %d\r\n\r\n" % size + b"x" * size

    for size in (2_000, 200_000):
        with connect(url) as s:
            s.sendall(post(size))
            assert answer(s).startswith(b"HTTP/1.1 405"), size
            s.sendall(head_of(MAX_HEAD))
            assert answer(s).startswith(b"HTTP/1.1 200"), size
            s.sendall(post(size))
            assert answer(s).startswith(b"HTTP/1.1 405"), size
            s.sendall(head_of(MAX_HEAD + 1))
            assert answer(s).startswith(b"HTTP/1.1 431"), size
    # pipelined: a head that begins in the piece where a body ends is counted (conservatively, the whole
    # piece): an over-cap one is not answered, and the connection is closed
    with connect(url) as s:
        s.sendall(post(100) + head_of(MAX_HEAD + 1))
        assert b"HTTP/1.1 200" not in answer(s) and closed(s)


def test_more_header_fields_than_the_cap_are_431(server) -> None:
    url, _ = server
    for fields, status in ((100, b"200"), (101, b"431")):
        with connect(url) as s:
            s.sendall(b"GET /livez HTTP/1.1\r\n" + b"".join(b"X-%d: 1\r\n" % i for i in range(fields - 1))
                      + b"Host: 127.0.0.1\r\n\r\n")
            assert answer(s).startswith(b"HTTP/1.1 " + status), fields


def test_row_4_a_60_mb_header_is_cut_off_at_the_cap_and_the_worker_keeps_its_memory(server) -> None:
    url, proc = server
    workers = _settled(proc)  # every worker's warm-up done: it is not the headers' cost
    before = {pid: _status_kib(pid, "VmRSS") for pid in workers}
    for pid in workers:
        with open(f"/proc/{pid}/clear_refs", "w") as f:
            f.write("5")
    for size in (60_000_000, 200_000_000, 200_000_000):
        with connect(url) as s:
            started = time.monotonic()
            try:
                s.sendall(b"GET /livez HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * size)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the server answered and closed after its cap: the rest was never read
            reply = answer(s)
            assert reply.startswith(b"HTTP/1.1 431"), reply[:100]
            assert time.monotonic() - started < 30
    growth = max(_status_kib(pid, "VmHWM") - before[pid] for pid in workers) / 1024
    print(f"worker peak growth over a 60 MB and two 200 MB headers: {growth:.1f} MiB")
    # Was +324 MB, kept. Alone this measures +0.1 MiB; in the whole suite on a loaded machine up to 17 MiB, and
    # once 42.8 MiB before the workers were let settle (a worker's warm-up, seconds after /readyz, landed in the
    # window), so the bound is 32 MiB: a tenth of the old cost.
    assert growth < 32, growth


def test_a_stalled_head_is_408_and_a_silent_connection_is_closed(server) -> None:
    url, _ = server
    with connect(url) as s:
        s.sendall(b"POST /v1/inverse-dynamics HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Le")
        started = time.monotonic()
        reply = answer(s)
        assert reply.startswith(b"HTTP/1.1 408"), reply[:200]
        assert b"urn:hns:problem:header-timeout" in reply and closed(s)
        assert 2.5 < time.monotonic() - started < 15
    with connect(url) as s:  # connects and never sends a byte
        started = time.monotonic()
        assert closed(s) and 2.5 < time.monotonic() - started < 15
    with connect(url) as s:  # a kept-alive connection: the next request's head has its clock too
        s.sendall(head_of(200))
        assert answer(s).startswith(b"HTTP/1.1 200")
        s.sendall(b"GET /livez HTTP/1.1\r\nHo")
        assert answer(s).startswith(b"HTTP/1.1 408")


@pytest.mark.parametrize("attacker", ["127.0.0.2", "127.0.0.1"], ids=["another-peer", "the-probes-own-address"])
def test_row_3_600_half_open_connections_leave_the_probes_and_other_clients_answered(server, attacker) -> None:
    """600 connections from one address send part of a header and go silent; meanwhile /livez, /readyz
    and a computation from another client (or from the same address) are answered within 2 s, and the
    attacker keeps at most HNS_MAX_PENDING_PER_CLIENT (16) such connections per worker."""
    url, _ = server
    socks = []
    try:
        for _ in range(600):
            s = connect(url, attacker)
            s.sendall(b"GET /version HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
            socks.append(s)
        latencies = []
        for _ in range(3):
            for path in ("/livez", "/readyz", "/version", "/v1/inverse-dynamics"):
                t0 = time.monotonic()
                r = (httpx.post(url + path, json=body(), timeout=30) if path.startswith("/v1") else
                     httpx.get(url + path, timeout=30))
                latencies.append(time.monotonic() - t0)
                assert r.status_code == 200, (path, r.status_code, r.text[:200])
        time.sleep(0.5)
        open_ = 0
        for s in socks:
            s.setblocking(False)
            try:
                open_ += s.recv(1) != b""
            except BlockingIOError:
                open_ += 1
            except OSError:
                pass
        metrics = httpx.get(url + "/metrics", timeout=30).text
    finally:
        for s in socks:
            s.close()
    print(f"probe latencies max {max(latencies):.2f} s; attacker connections still open: {open_}")
    assert max(latencies) < 2.0, latencies
    assert open_ <= 2 * 16
    evicted = sum(float(line.rsplit(" ", 1)[1]) for line in metrics.splitlines()
                  if line.startswith('hns_connections_closed_total{reason="pending_per_client"}'))
    assert evicted >= 600 - 2 * 16


def test_requests_beyond_the_budget_are_503_but_the_probes_are_answered(tmp_path) -> None:
    """HNS_MAX_CONNECTIONS bounds the requests in progress: with two bodies stalled mid-upload on a
    1-worker server allowing 2, a third request is a 503 problem with Retry-After, and /livez and
    /readyz are still answered."""
    with running_server(tmp_path / "server.log", HNS_WORKERS="1", HNS_MAX_CONNECTIONS="2") as (url, _):
        stalled = []
        for _ in range(2):
            s = connect(url)
            s.sendall(b"POST /v1/inverse-dynamics HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 1000\r\n\r\n{\"time\": [")
            stalled.append(s)
        time.sleep(0.5)
        try:
            busy = httpx.post(url + "/v1/inverse-dynamics", json=body(), timeout=30)
            probes = [httpx.get(url + p, timeout=30).status_code for p in ("/livez", "/readyz")]
        finally:
            for s in stalled:
                s.close()
        assert busy.status_code == 503 and busy.headers["retry-after"] == "1", busy.text
        assert busy.headers["content-type"] == "application/problem+json"
        assert busy.json()["type"] == "urn:hns:problem:busy" and "HNS_MAX_CONNECTIONS" in busy.json()["detail"]
        assert probes == [200, 200]
        time.sleep(0.5)
        assert httpx.post(url + "/v1/inverse-dynamics", json=body(), timeout=30).status_code == 200

"""The latency section of bench/bench_stream.py: N concurrent live streams against a real server.

A real ``python -m service`` (one worker, on loopback) and, in this process, N WebSocket clients
sending one frame per message at R Hz each, staggered evenly over a frame period (as independent
capture systems would be). Each frame's send time is kept; when the answer for frame j arrives
(it is due once frame j + lag has arrived), its latency is the time from frame j + lag's send to
that answer's arrival. Reported: p50 / p99 / max over the steady state (after the first
``skip_s`` of answers, when the streams' early relearning steps are done) and over the whole run,
answers that never came, the worker's CPU per frame (from the first frame sent to the last answer,
and between relearnings, :data:`QUIET_S`, when it kept up) and the load generator's CPU (first frame
to last sent), for each of the server's two paths for data messages
(``HNS_STREAM_PATH``: ``direct`` from uvicorn's protocol to the stream, ``asgi`` through the ASGI
queue), run one after the other in the same invocation.

The load generator shares the machine's 2 cores with the server, so it costs as little as honest
measurement allows: a minimal WebSocket client on asyncio (the handshake, frames built by hand with
a zero masking key, which RFC 6455 permits as one of the possible keys), every frame pre-built, one
timer tick every ``tick_s`` (1 ms: uvloop's timer resolution) sending every frame that has come due
since the last (the streams' sends, taken in order of their due times, form one sequence), each
frame's send time taken as it is written, and each answer only timed and kept when it arrives (its
frame times read after the run). The latency stays the same measure: from the send of frame k + lag
to the arrival of the answer for frame k. Sending on a 1 ms tick groups the frames due within a
millisecond (about 13 at 12,800 frames/s) instead of spreading them 78 µs apart; the worker then
reads them in fewer wake-ups than perfectly spread senders would cause.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import struct
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import running_server  # noqa: E402

#: BLAS and OpenMP at one thread per worker, as deployed (deploy/kubernetes/deployment.yaml, docs/deploy.md):
#: OpenBLAS's own threads otherwise spin beside the worker on the machine's 2 cores (a perf profile of the
#: worker without it: 16 % of its samples in blas_thread_server and inner_thread).
BLAS_AS_DEPLOYED = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _frame(opcode: int, payload: bytes) -> bytes:
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack("!H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack("!Q", n)
    return head + b"\x00\x00\x00\x00" + payload  # a zero masking key: the payload goes as it is


def _split(buf: bytearray) -> list[tuple[int, bytes]]:
    """The whole frames at the start of ``buf`` (removed from it): (opcode, payload)."""
    out = []
    while len(buf) >= 2:
        op, n = buf[0] & 0x0F, buf[1] & 0x7F
        at = 2
        if n == 126:
            if len(buf) < 4:
                break
            n, at = struct.unpack_from("!H", buf, 2)[0], 4
        elif n == 127:
            if len(buf) < 10:
                break
            n, at = struct.unpack_from("!Q", buf, 2)[0], 10
        if len(buf) < at + n:
            break
        out.append((op, bytes(buf[at:at + n])))
        del buf[:at + n]
    return out


class Client(asyncio.Protocol):
    """One stream: its frames' send times, its answers as they arrived (read after the run)."""

    def __init__(self, n_frames: int) -> None:
        loop = asyncio.get_running_loop()
        self.buf = bytearray()
        self.handshaken = loop.create_future()
        self.started = loop.create_future()
        self.done = loop.create_future()
        self.sent = np.full(n_frames, np.nan)
        self.answers: list[tuple[float, int, bytes]] = []  # (arrival, opcode, payload)
        self.live = False  # during the frames: keep, do not parse
        self.record = 0
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        now = time.perf_counter()
        if self.live and not self.buf and len(data) >= 2 and data[1] < 126 and len(data) == 2 + data[1]:
            op = data[0] & 0x0F  # the usual case: one whole small frame, an answer
            if op == 0x2 or (op == 0x1 and data.startswith(b'{"type":"forces"', 2)):
                self.answers.append((now, op, data[2:]))
                return
        self.buf += data
        if not self.handshaken.done():
            end = self.buf.find(b"\r\n\r\n")
            if end < 0:
                return
            status = bytes(self.buf[:end]).split(b"\r\n", 1)[0]
            del self.buf[:end + 4]
            if b" 101 " not in status:
                self.handshaken.set_exception(RuntimeError(status.decode()))
                return
            self.handshaken.set_result(None)
        for op, payload in _split(self.buf):
            self._message(op, payload, now)

    def _message(self, op: int, payload: bytes, now: float) -> None:
        if op == 0x9 and self.transport is not None:  # ping: pong
            self.transport.write(_frame(0xA, payload))
            return
        if op == 0x8:
            if not self.done.done():
                self.done.set_result(None)
            return
        if op == 0x1 and not payload.startswith(b'{"type":"forces"'):
            msg = json.loads(payload)
            kind = msg["type"]
            if kind == "started":
                self.record = len(msg["record"])
                self.started.set_result(msg)
                return
            if kind == "summary" and not self.done.done():
                self.done.set_result(msg)
            elif kind == "error":
                print("error:", msg, file=sys.stderr)
        self.answers.append((now, op, payload))

    def latencies(self, fs: float, lag: int) -> np.ndarray:
        """Per frame: from the send of frame j + lag to the arrival of frame j's answer (NaN: none)."""
        lat = np.full(self.sent.shape[0], np.nan)
        for now, op, payload in self.answers:
            if op == 0x2:
                times = np.frombuffer(payload, dtype="<f8").reshape(-1, self.record)[:, 0]
            elif op == 0x1 and payload.startswith(b'{"type":"forces"'):
                times = np.asarray(json.loads(payload)["t"])
            else:
                continue
            j = np.rint(times * fs).astype(int)
            trigger = j + lag
            ok = trigger < self.sent.shape[0]
            lat[j[ok]] = now - self.sent[trigger[ok]]
        return lat

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.done.done():
            self.done.set_result(None)


async def _run(url: str, n: int, fs: float, seconds: float, lag_s: float, binary: bool, server_pid: int,
               tick_s: float = 0.001) -> tuple[list[Client], dict[str, float]]:
    loop = asyncio.get_running_loop()
    host, port = url.split("//")[1].split(":")
    frames = int(seconds * fs)
    t = np.arange(frames) / fs
    y = np.column_stack([0.15 * np.sin(2 * np.pi * 0.4 * t) + 0.05 * np.sin(2 * np.pi * 1.2 * t),
                         0.3 * np.sin(2 * np.pi * 0.7 * t), 0.4 * np.sin(2 * np.pi * 0.9 * t + 1.0)])
    y = y + np.random.default_rng(0).normal(0, 0.005, y.shape)
    if binary:
        msgs = [_frame(0x2, np.array([t[k], *y[k]], dtype="<f8").tobytes()) for k in range(frames)]
    else:
        msgs = [_frame(0x1, json.dumps({"type": "frames", "t": [t[k]], "theta": [y[k].tolist()]}).encode())
                for k in range(frames)]
    clients = []
    for _ in range(n):
        c = Client(frames)
        await loop.create_connection(lambda c=c: c, host, int(port))
        key = base64.b64encode(os.urandom(16)).decode()
        c.transport.write((f"GET /v1/stream HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        await c.handshaken
        c.transport.write(_frame(0x1, json.dumps({"type": "start", "sample_rate_hz": fs, "lag_s": lag_s,
                                                  "angle_unit": "rad"}).encode()))
        await c.started
        c.live = True
        clients.append(c)
    # the m-th send of the run is stream m % n's frame m // n, due at start + m·period/n: each stream
    # sends at its own phase, i·period/n, staggered evenly over the frame period
    step = 1.0 / fs / n
    total = n * frames
    writes = [c.transport.write for c in clients]
    sent = [c.sent for c in clients]
    clock = time.perf_counter
    start = clock() + 0.2
    cpu0, mine0, wall0 = _cpu_s(server_pid), time.process_time(), clock()
    samples = []  # (s of recording, the worker's CPU s, this process's CPU s): the costs between relearnings
    every = int(0.25 / step)
    m = 0
    while m < total:
        now = clock()
        while m < total and start + m * step <= now:
            i, k = m % n, m // n
            sent[i][k] = clock()
            writes[i](msgs[k])
            m += 1
            if not m % every:
                samples.append((m * step, _cpu_s(server_pid), time.process_time()))
        await asyncio.sleep(tick_s)
    mine1, wall1 = time.process_time(), clock()
    for c in clients:
        c.live = False
        c.transport.write(_frame(0x1, b'{"type": "stop"}'))
    await asyncio.wait_for(asyncio.gather(*(c.done for c in clients)), 120)
    cpu1 = _cpu_s(server_pid)  # every frame answered: the worker's whole cost, however far behind it fell
    for c in clients:
        c.transport.close()
    return clients, {"server_cpu_s": cpu1 - cpu0, "client_cpu_s": mine1 - mine0, "wall_s": wall1 - wall0,
                     "server_wall_s": clock() - wall0,
                     "samples": np.array(samples)}


#: A stretch of each stream with no relearning step (they come at 3, 4.5, 6.75, 10.1 and 15.2 s of a
#: stream, each taking 15-25 ms at 200 Hz on a thread): the WebSocket path and the per-frame processing alone.
QUIET_S = (11.0, 15.0)


def quiet_cost(samples: np.ndarray, rate: float, lo: float, hi: float) -> tuple[float, float]:
    """The worker's and the load generator's CPU per frame (µs) between ``lo`` and ``hi`` s of the
    recording (``rate`` frames/s over all streams): a stretch with no relearning step."""
    a = np.searchsorted(samples[:, 0], lo)
    b = np.searchsorted(samples[:, 0], hi) - 1
    if b <= a:
        return np.nan, np.nan
    frames = (samples[b, 0] - samples[a, 0]) * rate
    return ((samples[b, 1] - samples[a, 1]) / frames * 1e6, (samples[b, 2] - samples[a, 2]) / frames * 1e6)


def measure(n: int, fs: float, seconds: float, lag_s: float, binary: bool, path: str = "direct",
            skip_s: float = 8.0, tick_s: float = 0.001) -> dict:
    log = Path("/tmp") / f"bench_stream_server_{os.getpid()}.log"
    with running_server(log, HNS_WORKERS="1", HNS_MAX_STREAMS=str(max(64, n)), HNS_LOG_LEVEL="warning",
                        HNS_STREAM_PATH=path, **BLAS_AS_DEPLOYED) as (url, p):
        try:
            import uvloop

            runner = uvloop.run
        except ImportError:  # pragma: no cover
            runner = asyncio.run
        clients, cpu = runner(_run(url, n, fs, seconds, lag_s, binary, p.pid, tick_s))
    lag = int(round(lag_s * fs))
    frames = int(seconds * fs)
    lats = [c.latencies(fs, lag) for c in clients]
    lat = np.concatenate([x[:frames - lag] for x in lats])
    steady = np.concatenate([x[int(skip_s * fs):frames - lag] for x in lats])
    missing = int(np.isnan(lat).sum())
    lat, steady = lat[~np.isnan(lat)], steady[~np.isnan(steady)]
    warm = np.concatenate([x[int(2.2 * fs):int(skip_s * fs)] for x in lats])
    warm = warm[~np.isnan(warm)]
    total = n * frames
    quiet = quiet_cost(cpu["samples"], n * fs, *QUIET_S) if seconds >= QUIET_S[1] + 1 else (np.nan, np.nan)
    window = np.concatenate([x[int(QUIET_S[0] * fs):int(QUIET_S[1] * fs)] for x in lats])
    window = window[~np.isnan(window)]
    quiet_ms = np.percentile(window, [50, 99, 100]) * 1e3 if window.size else [np.nan] * 3
    if not window.size or np.median(window) > 0.05:  # the worker was behind: its CPU then is not this window's
        quiet = (np.nan, quiet[1])
    return {"quiet_ms": quiet_ms, "quiet_server_us": quiet[0], "quiet_client_us": quiet[1], "streams": n,
            "rate": fs, "seconds": seconds,
            "lag_s": lag_s, "form": "binary" if binary else "JSON",
            "path": path, "steady_ms": np.percentile(steady, [50, 99, 100]) * 1e3 if steady.size else [np.nan] * 3,
            "warm_ms": np.percentile(warm, [50, 99, 100]) * 1e3 if warm.size else [np.nan] * 3,
            "all_ms": np.percentile(lat, [50, 99, 100]) * 1e3, "missing": missing, "frames": total,
            "over_5ms": float((steady > 0.005).mean() * 100) if steady.size else np.nan,
            "server_us_per_frame": cpu["server_cpu_s"] / total * 1e6,
            "server_core": cpu["server_cpu_s"] / cpu["server_wall_s"],
            "client_core": cpu["client_cpu_s"] / cpu["wall_s"],
            "client_us_per_frame": cpu["client_cpu_s"] / total * 1e6, "skip_s": skip_s}


def section_latency(n: int, fs: float, seconds: float, lag_s: float, paths: tuple[str, ...] = ("asgi", "direct"),
                    forms: tuple[bool, ...] = (True, False)) -> list[dict]:
    print(f"\n## Latency: {n} concurrent streams at {fs:g} Hz ({n * fs:,.0f} frames/s) on one worker, lag {lag_s:g} s, "
          f"{seconds:g} s each, one frame per message\n")
    load0 = os.getloadavg()[0]
    print("| form | server path | steady state after the first relearning steps: p50 / p99 / max (ms) | while they "
          "run (2.2 s to the steady state): p50 / p99 / max (ms) | between relearnings (11-15 s): p50 / p99 / max "
          "(ms) | steady answers over 5 ms | answers missing | "
          "worker CPU per frame, all (µs) | worker CPU per frame between relearnings (µs) | worker CPU (share of a "
          "core) | load generator CPU per frame (µs) | load generator CPU (share of a core) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    for binary in forms:
        for path in paths:  # the two paths one after the other, for each form
            r = measure(n, fs, seconds, lag_s, binary, path)
            rows.append(r)
            s, w, q = r["steady_ms"], r["warm_ms"], r["quiet_ms"]
            print(f"| {r['form']} | {path} | {s[0]:.2f} / {s[1]:.2f} / {s[2]:.1f} | {w[0]:.2f} / {w[1]:.2f} / "
                  f"{w[2]:.1f} | {q[0]:.2f} / {q[1]:.2f} / {q[2]:.1f} | {r['over_5ms']:.2f} % | "
                  f"{r['missing']} of {r['frames']:,} | "
                  f"{r['server_us_per_frame']:.1f} | {r['quiet_server_us']:.1f} | {r['server_core']:.2f} | "
                  f"{r['client_us_per_frame']:.1f} | {r['client_core']:.2f} |", flush=True)
    for binary in forms:
        by = {r["path"]: r for r in rows if (r["form"] == "binary") == binary}
        if "asgi" in by and "direct" in by:
            print(f"\n{'binary' if binary else 'JSON'}: worker CPU per frame direct / asgi = "
                  f"{by['direct']['server_us_per_frame'] / by['asgi']['server_us_per_frame']:.2f} (all), "
                  f"{by['direct']['quiet_server_us'] / by['asgi']['quiet_server_us']:.2f} (between relearnings; nan: "
                  f"a path fell behind there)",
                  end="")
    print(f"\n\nLatency: from the send of frame k + lag to the arrival of the answer for frame k, measured in the "
          f"load generator; steady state from {rows[-1]['skip_s']:g} s of each stream. Worker CPU: from the first "
          f"frame sent to the last answer (relearning included), and between relearnings from {QUIET_S[0]:g} to "
          f"{QUIET_S[1]:g} s of the streams. "
          f"The load generator runs in this process, on the same 2 cores as the server (and "
          f"whatever else the machine runs: load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at "
          f"the end).")
    return rows

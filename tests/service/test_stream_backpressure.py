"""/v1/stream's backpressure: a client whose answers pile up unread (over HNS_STREAM_MAX_UNSENT_BYTES) has its
next message left unread until they drain under a quarter of that (TCP then slows it); it is closed 1013 only
when they do not drain within HNS_STREAM_STALL_SECONDS. Through a real server, on both of the stream's paths."""

from __future__ import annotations

import asyncio
import json
import socket
import time
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from tests.conftest import running_server, stream_messages

pytestmark = pytest.mark.server

HIGH = 300_000
STALL = 4.0
IDLE = 2  # shorter than the pause below: the idle timer must not fire on a client paused by the server
N = 2000  # frames per message: 64 kB in, 896 kB of answers out
MESSAGES = 30


@pytest.fixture(scope="module", params=["direct", "asgi"])
def server(request, tmp_path_factory: pytest.TempPathFactory):
    with running_server(tmp_path_factory.mktemp("backpressure") / "server.log", HNS_WORKERS="1",
                        HNS_STREAM_PATH=request.param, HNS_STREAM_MAX_UNSENT_BYTES=str(HIGH),
                        HNS_STREAM_STALL_SECONDS=str(int(STALL)), HNS_STREAM_IDLE_SECONDS=str(IDLE)) as (url, _):
        yield url


def _frames(n: int) -> np.ndarray:
    t = np.arange(n) / 200.0
    return np.column_stack([t, 0.1 * np.sin(t), 0.2 * np.sin(2 * t), 0.3 * np.sin(3 * t)])


async def _open(url: str):
    ws = await connect(url.replace("http://", "ws://") + "/v1/stream", max_size=None, max_queue=1)
    ws.transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
    await ws.send(json.dumps({"type": "start", "sample_rate_hz": 200, "angle_unit": "rad"}))
    started = json.loads(await ws.recv())
    return ws, started


async def _until_learnt(ws, first: np.ndarray, got: list[Any] | None = None) -> None:
    """Send the first frames and read until the smoothing is learnt (its message included), into ``got``."""
    await ws.send(first.astype("<f8").tobytes())
    while True:
        m = await ws.recv()
        if got is not None:
            got.append(m if isinstance(m, bytes) else json.loads(m))
        if isinstance(m, str) and json.loads(m)["type"] == "smoothing":
            return


def _answered_times(msgs: list[Any], started: dict) -> np.ndarray:
    """The times of the binary records answered, in order."""
    records = b"".join(m for m in msgs if isinstance(m, bytes))
    return np.frombuffer(records, dtype="<f8").reshape(-1, started["record_bytes"] // 8)[:, 0]


def _closes_1013(url: str) -> float:
    for line in httpx.get(url + "/metrics").text.splitlines():
        if line.startswith('hns_stream_closes_total{code="1013"}'):
            return float(line.split()[1])
    return 0.0


def test_a_client_that_reads_late_is_paused_not_closed_and_gets_every_answer(server):
    y = _frames(N * (MESSAGES + 1))

    async def go():
        ws, started = await _open(server)
        got: list[Any] = []
        await _until_learnt(ws, y[:N], got)

        async def send_all():
            for i in range(N, y.shape[0], N):
                await ws.send(y[i:i + N].astype("<f8").tobytes())
            await ws.send(json.dumps({"type": "stop"}))

        sender = asyncio.create_task(send_all())
        await asyncio.sleep(IDLE + 0.5)  # nothing read: 27 MB of answers wait, far over HIGH
        await stream_messages(ws, got)
        await sender
        return started, got, ws.close_code, ws.close_reason

    started, msgs, code, reason = asyncio.run(asyncio.wait_for(go(), 120))
    assert code == 1000, reason
    # every frame answered, once, in order
    np.testing.assert_allclose(_answered_times(msgs, started), y[:, 0], rtol=0, atol=1e-9)
    summary = msgs[-1]
    assert summary["type"] == "summary" and summary["frames_out"] == y.shape[0]
    unsent = summary["unsent"]
    assert unsent["pauses"] >= 1 and unsent["paused_s"] > 0.5  # it was paused, and not closed for it
    # bounded: the high-water mark plus the answers of the one message read before the pause (and a notice)
    assert HIGH < unsent["max_bytes"] <= HIGH + N * started["record_bytes"] + 65536


def test_a_client_that_never_reads_is_closed_with_1013_within_the_stall_time(server):
    y = _frames(N * 200)

    async def go():
        ws, started = await _open(server)
        await _until_learnt(ws, y[:N])
        before = await asyncio.to_thread(_closes_1013, server)
        stopped_reading = time.monotonic()

        async def send_all():
            try:
                for i in range(N, y.shape[0], N):
                    await ws.send(y[i:i + N].astype("<f8").tobytes())
            except ConnectionClosed:
                pass

        sender = asyncio.create_task(send_all())
        closed_after = None
        while time.monotonic() - stopped_reading < STALL + 10:
            await asyncio.sleep(0.25)
            if await asyncio.to_thread(_closes_1013, server) > before:
                closed_after = time.monotonic() - stopped_reading
                break
        got: list[Any] = []
        await stream_messages(ws, got)  # what was written before the close, then the close frame
        sender.cancel()
        return closed_after, ws.close_code, ws.close_reason

    closed_after, code, reason = asyncio.run(asyncio.wait_for(go(), 120))
    assert code == 1013 and "not reading" in reason and f"for {STALL:g} s" in reason
    # the pause starts once HIGH is passed (at once: the first messages' answers), the close STALL s later
    assert closed_after is not None and STALL - 0.5 < closed_after < STALL + 4, closed_after


def test_a_pause_after_a_fragmented_message_holds_the_next_messages_too(server):
    # A fragmented message takes uvicorn's path and is answered by the receive loop; its pause must also stop the
    # direct path, or the next (unfragmented) message is read and answered during it: two messages' answers
    # over the high-water mark, not one.
    n = 8 * N  # 7 MB of answers a message: far more than the kernel's socket buffers take
    y = _frames(n * 7)

    async def go():
        ws, started = await _open(server)
        got: list[Any] = []
        await _until_learnt(ws, y[:n], got)

        async def send_all():
            for k, i in enumerate(range(n, y.shape[0], n)):
                payload = y[i:i + n].astype("<f8").tobytes()
                if k % 2:
                    await ws.send(payload)
                else:  # in two fragments
                    await ws.send([payload[:len(payload) // 2], payload[len(payload) // 2:]])
            await ws.send(json.dumps({"type": "stop"}))

        sender = asyncio.create_task(send_all())
        await asyncio.sleep(IDLE + 0.5)
        await stream_messages(ws, got)
        await sender
        return started, got, ws.close_code, ws.close_reason

    started, msgs, code, reason = asyncio.run(asyncio.wait_for(go(), 120))
    assert code == 1000, reason
    np.testing.assert_allclose(_answered_times(msgs, started), y[:, 0], rtol=0, atol=1e-9)
    unsent = msgs[-1]["unsent"]
    assert unsent["pauses"] >= 1
    assert HIGH < unsent["max_bytes"] <= HIGH + n * started["record_bytes"] + 65536, unsent

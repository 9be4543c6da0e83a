"""/v1/stream's two paths give the same bytes: data messages handed straight from uvicorn's protocol to
the stream (service/ws.py, the default) and through ASGI's queue (HNS_STREAM_PATH=asgi).

Two real servers, one per path, and the same scripted streams sent to both by a real WebSocket client:
every message they answer must be identical, byte for byte (the summary's server timing aside), and so
must the close. The streams are made deterministic: their warm-up (10 s) is longer than any segment,
so no smoothing is learnt on a thread while frames arrive; each segment's model is learnt when the
segment ends (a restart, or stop), and the second segment is answered frame by frame with the first
one's model. They have a filled gap, a refused frame (NaN), a dropped repeat, a restart, refused JSON
messages (an unknown field, a value that is not a number), several frames per message, and a protocol
violation's close."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from tests.conftest import running_server

pytestmark = pytest.mark.server

FS = 100.0
START = {"type": "start", "sample_rate_hz": FS, "lag_s": 0.1, "warmup_s": 10.0, "angle_unit": "rad"}


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory):
    base = tmp_path_factory.mktemp("paths")
    with running_server(base / "direct.log", HNS_WORKERS="1", HNS_STREAM_PATH="direct") as (direct, _), \
            running_server(base / "asgi.log", HNS_WORKERS="1", HNS_STREAM_PATH="asgi") as (asgi, _):
        yield {"direct": direct, "asgi": asgi}


def _frames() -> tuple[np.ndarray, np.ndarray]:
    """Segment 1: 3 s with a 4-frame gap (filled), a NaN frame (refused, then filled) and a repeated frame
    (dropped);
    then time jumps 7 s (a restart); segment 2: 5 s, answered frame by frame once its window is full."""
    k1 = np.r_[np.arange(0, 100), np.arange(104, 300)]
    k2 = np.arange(1000, 1500)
    k = np.r_[k1, k2]
    t = k / FS
    y = np.column_stack([0.2 * np.sin(2 * np.pi * 0.5 * t), 0.3 * np.sin(2 * np.pi * 0.8 * t + 0.3),
                         0.25 * np.sin(2 * np.pi * 1.1 * t + 1.0)])
    y += np.random.default_rng(7).normal(0, 0.003, y.shape)
    y[150, 1] = np.nan
    t = np.insert(t, 201, t[200])  # an exact repeat of frame 200
    y = np.insert(y, 201, y[200], axis=0)
    return t, y


def _binary_script() -> list[str | bytes]:
    t, y = _frames()
    out: list[str | bytes] = [json.dumps(START)]
    out += [np.array([[t[i], *y[i]]], dtype="<f8").tobytes() for i in range(t.shape[0])]
    return out + [json.dumps({"type": "stop"})]


def _json_script() -> list[str | bytes]:
    t, y = _frames()
    out: list[str | bytes] = [json.dumps({**START, "angle_unit": "deg"})]
    d = np.degrees(y)
    i = 0
    while i < t.shape[0]:
        n = 1 if i > 250 else 5  # several frames per message in segment 1, one at a time after
        theta = [[None if np.isnan(v) else float(v) for v in row] for row in d[i:i + n]]
        out.append(json.dumps({"type": "frames", "t": t[i:i + n].tolist(), "theta": theta}))
        i += n
        if i == 50:
            out.append(json.dumps({"type": "frames", "t": [9.0], "theta": [[1, 2, 3]], "colour": "red"}))
        if i == 60:
            out.append(json.dumps({"type": "frames", "t": [9.0], "theta": [[1, "two", 3]]}))
    return out + [json.dumps({"type": "stop"})]


def _violation_script() -> list[str | bytes]:
    return [json.dumps(START)] + [np.array([[k / FS, 0.1, 0.2, 0.3]], dtype="<f8").tobytes() for k in range(30)] + [
        b"\x00" * 12]  # not a whole record: 1007


async def _stream(url: str, script: list[str | bytes]) -> tuple[list[str | bytes], int | None, str | None]:
    async with connect(url.replace("http://", "ws://") + "/v1/stream", max_size=None) as ws:
        async def read() -> list[str | bytes]:
            got: list[str | bytes] = []
            try:
                async for m in ws:
                    got.append(m)
            except ConnectionClosed:
                pass
            return got

        reader = asyncio.create_task(read())
        for m in script:
            try:
                await ws.send(m)
            except ConnectionClosed:
                break
        got = await reader
        return got, ws.close_code, ws.close_reason


def _comparable(messages: list[str | bytes]) -> list[Any]:
    """The messages as sent, except the summary's own timing of the server and its measure of the unsent answers
    (the socket's, not answers)."""
    out: list[Any] = []
    for m in messages:
        if isinstance(m, str) and json.loads(m)["type"] == "summary":
            s = json.loads(m)
            assert s.pop("server_time_per_message_ms")["messages"] > 0
            assert s.pop("unsent")["pauses"] == 0
            out.append(("summary", s))
        else:
            out.append(m)
    return out


@pytest.mark.parametrize("script", [_binary_script, _json_script, _violation_script],
                         ids=["binary", "json", "violation"])
def test_the_direct_path_answers_byte_for_byte_as_the_asgi_path(servers, script):
    msgs = script()
    got = {path: asyncio.run(asyncio.wait_for(_stream(url, msgs), 120)) for path, url in servers.items()}
    (a, code_a, reason_a), (b, code_b, reason_b) = got["direct"], got["asgi"]
    assert (code_a, reason_a) == (code_b, reason_b)
    assert _comparable(a) == _comparable(b)
    kinds = [json.loads(m)["type"] if isinstance(m, str) else "binary" for m in a]
    if script is _violation_script:
        # the error, then the 30 frames before it answered and the summary (tests/service/test_stream_closes.py)
        assert code_a == 1007 and kinds[-1] == "summary" and "error" in kinds
        summary = json.loads(a[-1])
        assert summary["close"] == 1007 and summary["frames_out"] == 30
        return
    assert code_a == 1000 and kinds[-1] == "summary"
    summary = json.loads(a[-1])
    assert summary["restarts"] == 1 and summary["duplicates_dropped"] == 1 and summary["refused"] == 1
    assert summary["gaps"] == 2 and summary["interpolated_frames"] == 5  # the gap's 4 and the refused frame
    assert summary["frames_out"] == summary["frames_in"] - 1 - 1 + 5
    assert sum(k == "error" for k in kinds) == (1 if script is _binary_script else 3)
    forces = [m for m, k in zip(a, kinds) if k in ("binary", "forces")]
    assert len(forces) > 100  # segment 2 answered one frame per message


def test_each_server_took_the_path_it_was_set_to(servers):
    asyncio.run(asyncio.wait_for(_stream(servers["direct"], _violation_script()), 60))
    asyncio.run(asyncio.wait_for(_stream(servers["asgi"], _violation_script()), 60))

    def direct(url: str) -> float:
        lines = [ln for ln in httpx.get(url + "/metrics").text.splitlines()
                 if ln.startswith("hns_stream_messages_direct_total")]
        return float(lines[0].split()[1]) if lines else 0.0

    assert direct(servers["direct"]) >= 30 and direct(servers["asgi"]) == 0


async def _dripped(url: str, script: list[str | bytes], piece: int) -> list[str | bytes]:
    """The script over a raw socket, each message's frame written ``piece`` bytes at a time (TCP_NODELAY, a pause
    between pieces, so that they arrive as separate reads); the server's messages until it closes."""
    import base64
    import os
    import socket
    import struct

    host, port = url.removeprefix("http://").split(":")
    reader, writer = await asyncio.open_connection(host, int(port))
    writer.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    key = base64.b64encode(os.urandom(16)).decode()
    writer.write((f"GET /v1/stream HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    assert (await reader.readuntil(b"\r\n\r\n")).startswith(b"HTTP/1.1 101")

    def frame(m: str | bytes) -> bytes:
        payload, op = (m.encode(), 0x81) if isinstance(m, str) else (m, 0x82)
        n = len(payload)
        head = bytes([op, 0x80 | n]) if n < 126 else (struct.pack("!BBH", op, 0x80 | 126, n) if n < 65536
                                                     else struct.pack("!BBQ", op, 0x80 | 127, n))
        mask = os.urandom(4)
        return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))

    for m in script:
        data = frame(m)
        for at in range(0, len(data), piece):
            writer.write(data[at:at + piece])
            await writer.drain()
            await asyncio.sleep(0.0005)
    got: list[str | bytes] = []
    while True:
        b0, b1 = await reader.readexactly(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack("!H", await reader.readexactly(2))[0]
        elif n == 127:
            n = struct.unpack("!Q", await reader.readexactly(8))[0]
        payload = await reader.readexactly(n)
        if b0 & 0x0F == 0x8:
            writer.close()
            return got
        got.append(payload.decode() if b0 & 0x0F == 0x1 else payload)


@pytest.mark.parametrize("piece", [1, 7, 1000])
def test_a_message_dripped_in_small_pieces_is_answered_as_one_sent_whole(servers, piece):
    """The direct path's frame splitter holds an incomplete frame until it is whole (appending, not re-copying it
    per piece) and answers exactly as for the message sent in one write."""
    t, y = _frames()
    records = np.column_stack([t, y])[:300].astype("<f8")
    script: list[str | bytes] = [json.dumps(START), records[:40].tobytes(), records[40:].tobytes(),
                                 json.dumps({"type": "stop"})]
    whole, code, _ = asyncio.run(asyncio.wait_for(_stream(servers["direct"], script), 120))
    assert code == 1000
    dripped = asyncio.run(asyncio.wait_for(_dripped(servers["direct"], script, piece), 120))
    assert _comparable(dripped) == _comparable(whole)

"""/v1/stream's protocol closes (1007, 1008, 1009) after good frames: the frames accepted before the bad message
are answered and summarised (the summary's reason names the error, its close the code that follows), after the
error that says what was wrong, and the close code is the one it always was. Through a real server, on both
of the stream's paths (the direct one and ASGI's)."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from tests.conftest import running_server, stream_messages

pytestmark = pytest.mark.server

MAX_MESSAGE = 65536
N = 300  # frames sent before the bad message: 3 s at 100 Hz, far more than the lag (10 frames)


@pytest.fixture(scope="module", params=["direct", "asgi"])
def server(request, tmp_path_factory: pytest.TempPathFactory):
    with running_server(tmp_path_factory.mktemp("closes") / "server.log", HNS_WORKERS="1",
                        HNS_STREAM_PATH=request.param, HNS_STREAM_MAX_MESSAGE_BYTES=str(MAX_MESSAGE)) as (url, _):
        yield url


def _frames() -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(N) / 100.0
    return t, np.column_stack([0.1 * np.sin(t), 0.2 * np.sin(1.3 * t), 0.3 * np.sin(0.7 * t)])


async def _session(url: str, binary: bool, bad: Any, text: bool | None = None) -> tuple[list[Any], int, str]:
    t, th = _frames()
    async with connect(url.replace("http://", "ws://") + "/v1/stream") as ws:
        await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "angle_unit": "rad", "warmup_s": 1.0}))
        for i in range(0, N, 50):  # several messages, each answered (once the model is learnt) as it comes
            if binary:
                await ws.send(np.column_stack([t[i:i + 50], th[i:i + 50]]).astype("<f8").tobytes())
            else:
                await ws.send(json.dumps({"type": "frames", "t": t[i:i + 50].tolist(),
                                          "theta": th[i:i + 50].tolist()}))
        await ws.send(bad, text=text)
        return await stream_messages(ws), ws.close_code, ws.close_reason


def _answered_times(msgs: list[Any], record_bytes: int) -> np.ndarray:
    records = b"".join(m for m in msgs if isinstance(m, bytes))
    binary = np.frombuffer(records, dtype="<f8").reshape(-1, record_bytes // 8)[:, 0] if records else np.zeros(0)
    js = [x for m in msgs if isinstance(m, dict) and m["type"] == "forces" for x in m["t"]]
    return np.concatenate([binary, np.array(js, dtype=float)])


@pytest.mark.parametrize("binary, bad, text, code, error, reason", [
    (False, json.dumps({"type": "hello"}), None, 1008, "unknown message type", "protocol error"),
    (True, json.dumps({"type": "frames", "t": [9.0], "theta": [[0, 0, 0]]}), None, 1008,
     "JSON frames after binary frames", "protocol error"),
    (False, "not json at all", None, 1007, "not JSON", "invalid data"),
    (True, np.zeros(5).tobytes(), None, 1007, "records are 32 bytes", "invalid data"),
    (False, b'{"type": "frames", "t": [9.0], "theta": [[0, 0, \xff]]}', True, 1007, "not UTF-8", "invalid data"),
    (True, np.zeros(MAX_MESSAGE // 8 + 4).tobytes(), None, 1009, "at most 65536", "too big"),
    (False, json.dumps({"type": "frames", "t": [0.0] * 20000, "theta": [[0, 0, 0]] * 20000}), None, 1009,
     "at most 65536", "too big"),
], ids=["unknown-type", "json-after-binary", "not-json", "not-whole-records", "not-utf8", "too-big-binary",
        "too-big-text"])
def test_a_protocol_close_answers_every_frame_accepted_and_summarises_first(server, binary, bad, text, code, error,
                                                                            reason):
    msgs, got, close_reason = asyncio.run(asyncio.wait_for(_session(server, binary, bad, text), 120))
    assert got == code, (got, close_reason)
    assert error in close_reason
    dicts = [m for m in msgs if isinstance(m, dict)]
    started = dicts[0]
    assert started["type"] == "started"
    errors = [i for i, m in enumerate(msgs) if isinstance(m, dict) and m["type"] == "error"]
    assert errors and error in msgs[errors[0]]["detail"] and msgs[errors[0]]["close"] == code
    # every frame sent before the bad message is answered, once, in order
    times = _answered_times(msgs, started["record_bytes"])
    np.testing.assert_allclose(times, _frames()[0], rtol=0, atol=1e-9)
    summary = msgs[-1]
    assert isinstance(summary, dict) and summary["type"] == "summary", summary
    assert summary["reason"].startswith(reason) and error in summary["reason"]
    assert summary["close"] == code
    assert summary["frames_in"] == summary["frames_out"] == N
    # the error comes first (it says what was wrong), then the owed answers, then the summary
    assert errors[0] < len(msgs) - 1


def test_a_protocol_close_before_start_has_no_summary(server):
    async def go():
        async with connect(server.replace("http://", "ws://") + "/v1/stream") as ws:
            await ws.send(b"\xff\xfe", text=True)
            out = []
            try:
                async for m in ws:
                    out.append(json.loads(m))
            except ConnectionClosed:
                pass
            return out, ws.close_code

    msgs, code = asyncio.run(asyncio.wait_for(go(), 60))
    assert code == 1007
    assert [m["type"] for m in msgs] == ["error"] and "not UTF-8" in msgs[0]["detail"]


def test_a_first_fragment_over_the_limit_is_closed_1009_by_uvicorn(server):
    # a non-final frame over the limit is a fragmented message: uvicorn's 1009 (docs/streaming.md), not hns's
    # TOO_BIG, which dropped it and left its continuation unexpected (1002)
    async def go():
        async with connect(server.replace("http://", "ws://") + "/v1/stream") as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "angle_unit": "rad"}))
            await ws.send([bytes(MAX_MESSAGE + 64), bytes(32)])
            try:
                async for _ in ws:
                    pass
            except ConnectionClosed:
                pass
            return ws.close_code

    assert asyncio.run(asyncio.wait_for(go(), 60)) == 1009

"""/v1/stream through a real server (python -m service, one worker) and a real WebSocket client."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from hns_core.dynamics import Chain
from hns_core.kinematics import process
from hns_core.subject import Subject
from tests.conftest import running_server, stream_messages

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import mocap_signals as ms

pytestmark = pytest.mark.server

LIMITS = {"HNS_WORKERS": "1", "HNS_MAX_STREAMS": "3", "HNS_STREAM_IDLE_SECONDS": "2",
          "HNS_STREAM_MAX_UNSENT_BYTES": "2000000", "HNS_ALLOWED_ORIGINS": "http://allowed.example"}


@pytest.fixture(scope="module")
def ws_server(tmp_path_factory: pytest.TempPathFactory):
    with running_server(tmp_path_factory.mktemp("stream") / "server.log", **LIMITS) as (url, _):
        yield url


def _ws(url: str) -> str:
    return url.replace("http://", "ws://") + "/v1/stream"


async def _collect(ws) -> tuple[list[Any], Any]:
    """Every message until the server closes: (messages, the close frame)."""
    return await stream_messages(ws), ws.close_code, ws.close_reason


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


MEASURED = {key: Subject.default().as_dict()[key] for key in ("height", "mass", "trunk", "neck", "head")}


def _recording(fs=200.0, seconds=6.0):
    mv, t, y = ms.recording("brisk", "white", fs, 1)
    n = int(seconds * fs) + 1
    return mv, t[:n], y[:n]


def test_binary_stream_answers_every_frame_once_with_forces_of_its_kinematics(ws_server):
    """Binary records in, binary records out (layout in "started"); every frame answered once, in order;
    F is the RNEA of the answered kinematics; the estimate is near the truth after the warm-up."""
    mv, t, y = _recording()

    async def go():
        async with connect(_ws(ws_server)) as ws:
            # the subject given whole (every value measured, sd 0): the band is the noise and the lag's parts, which
            # the truth below (the same subject) can check
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 200, "lag_s": 0.1, "angle_unit": "rad",
                                      "subject": MEASURED}))
            started = json.loads(await ws.recv())
            reader = asyncio.create_task(_collect(ws))
            for i in range(t.shape[0]):
                await ws.send(np.array([[t[i], *y[i]]], dtype="<f8").tobytes())
            await ws.send(json.dumps({"type": "stop"}))
            return started, await reader

    started, (msgs, code, _) = _run(go())
    assert started["type"] == "started" and started["lag_frames"] == 20 and code == 1000
    names = started["record"]
    rec = np.concatenate([np.frombuffer(m, dtype="<f8").reshape(-1, len(names)) for m in msgs if isinstance(m, bytes)])
    col = {n: i for i, n in enumerate(names)}
    np.testing.assert_allclose(rec[:, col["time_s"]], t, atol=1e-9)
    th, thd, thdd = (rec[:, [col[f"theta{j}{s}"] for j in (1, 2, 3)]] for s in ("_rad", "_dot_rad_per_s",
                                                                                  "_ddot_rad_per_s2"))
    F = rec[:, [col[f"F{j}_Nm"] for j in (1, 2, 3)]]
    np.testing.assert_allclose(F, Chain(Subject.default()).inverse_dynamics(th, thd, thdd).F, rtol=1e-9, atol=1e-7)
    summary = [m for m in msgs if isinstance(m, dict) and m["type"] == "summary"][0]
    assert summary["frames_in"] == summary["frames_out"] == t.shape[0] and summary["refused"] == 0
    assert [m for m in msgs if isinstance(m, dict) and m["type"] == "smoothing"]
    k = process(t, y)
    m = (t >= 2.0) & (t <= t[-1] - 1.0)
    true = ms.forces(*mv(t[m]))

    def err(Fx):
        return float(np.max(np.sqrt(((Fx - true) ** 2).mean(0)) / np.abs(true).max(0)) * 100)

    offline = err(ms.forces(k.theta[m], k.theta_dot[m], k.theta_ddot[m]))
    assert err(F[m]) <= 3 * offline + 0.5  # the target at 0.1 s
    # the band: F_sd and the moments' sd as columns of the record, right after F and the moments (the CSV's order),
    # covering the truth about as often as a 95 % band should on this white-noise case
    assert names[names.index("F3_Nm") + 1:names.index("F3_Nm") + 4] == ["F1_sd_Nm", "F2_sd_Nm", "F3_sd_Nm"]
    sd = rec[:, [col[f"F{j}_sd_Nm"] for j in (1, 2, 3)]]
    assert 0.85 <= float((np.abs(F[m] - true) <= 1.96 * sd[m]).mean()) <= 0.995
    np.testing.assert_allclose(rec[:, col["moment_craniocervical_sd_Nm"]], sd[:, 2])
    for echo in (started["processing"]["uncertainty"], summary["processing"]["uncertainty"]):
        assert echo["parts"] == ["noise", "lag"] and any("lag" in w for w in echo["includes"])
        assert any("subject" in w for w in echo["excludes"]) and echo["subject"] is None
    assert started["processing"]["uncertainty"]["current"] is None  # nothing learnt yet
    current = summary["processing"]["uncertainty"]["current"]
    assert [c["channel"] for c in current["noise"]["channels"]] == ["θ1 (trunk)", "θ2 (neck)", "θ3 (head)"]
    assert all(c["model"] == "white" for c in current["noise"]["channels"])
    smoothing = [m for m in msgs if isinstance(m, dict) and m["type"] == "smoothing"]
    assert "uncertainty" in smoothing[0]  # each learning step says how its band was obtained
    metrics = httpx.get(ws_server + "/metrics").text
    counted = {line.split()[0]: float(line.split()[1]) for line in metrics.splitlines()
               if line.startswith("hns_stream_frames_")}
    assert counted["hns_stream_frames_in_total"] >= t.shape[0] and counted["hns_stream_frames_out_total"] >= t.shape[0]


def test_json_stream_with_omit_and_several_frames_per_message(ws_server):
    mv, t, y = _recording(fs=100.0, seconds=4.0)
    deg = np.degrees(y)

    async def go():
        async with connect(_ws(ws_server)) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "lag_s": 0.05, "omit": ["components"],
                                      "include_mass_matrix": False}))
            started = json.loads(await ws.recv())
            reader = asyncio.create_task(_collect(ws))
            for i in range(0, t.shape[0], 7):
                await ws.send(json.dumps({"type": "frames", "t": t[i:i + 7].tolist(), "theta": deg[i:i + 7].tolist()}))
            await ws.send(json.dumps({"type": "stop"}))
            return started, await reader

    started, (msgs, code, _) = _run(go())
    assert code == 1000 and "F1_inertial_Nm" not in started["record"] and "M11_kg_m2" not in started["record"]
    forces = [m for m in msgs if m["type"] == "forces"]
    assert all("components" not in f and "M" not in f for f in forces)
    times = np.concatenate([f["t"] for f in forces])
    np.testing.assert_allclose(times, t, atol=1e-9)
    f0 = forces[-1]
    assert set(f0["joint_moments"]) == {"lumbosacral", "cervicothoracic", "craniocervical"}
    assert len(f0["F"][0]) == 3 and len(f0["base_force"][0]) == 2 and isinstance(f0["edge"][0], bool)
    th = np.concatenate([f["kinematics"]["theta"] for f in forces])
    np.testing.assert_allclose(th[:, 0], y[:, 0], atol=0.02)  # radians out, degrees in
    F_sd = np.concatenate([f["F_sd"] for f in forces])
    assert F_sd.shape == (t.shape[0], 3) and (F_sd > 0).all()
    # the default subject: its values' between-person spread is a part of the band, said in the echo
    echo = started["processing"]["uncertainty"]
    assert echo["parts"] == ["noise", "lag", "subject"] and echo["subject"]["parameters"]
    assert set(f0["joint_moments_sd"]) == set(f0["joint_moments"])
    np.testing.assert_allclose(np.concatenate([f["joint_moments_sd"]["craniocervical"] for f in forces]), F_sd[:, 2])


def test_omit_uncertainty_leaves_the_band_out_of_json_and_binary_answers(ws_server):
    _, t, y = _recording(fs=100.0, seconds=3.0)

    async def go(binary):
        async with connect(_ws(ws_server)) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "angle_unit": "rad",
                                      "omit": ["uncertainty"]}))
            started = json.loads(await ws.recv())
            reader = asyncio.create_task(_collect(ws))
            if binary:
                await ws.send(np.column_stack([t, y]).astype("<f8").tobytes())
            else:
                await ws.send(json.dumps({"type": "frames", "t": t.tolist(), "theta": y.tolist()}))
            await ws.send(json.dumps({"type": "stop"}))
            return started, await reader

    for binary in (False, True):
        started, (msgs, code, _) = _run(go(binary))
        assert code == 1000 and not any("_sd_" in n for n in started["record"])
        assert started["processing"]["uncertainty"] is None
        if binary:
            rec = [m for m in msgs if isinstance(m, bytes)]
            assert sum(len(m) for m in rec) == t.shape[0] * started["record_bytes"]
        else:
            forces = [m for m in msgs if m["type"] == "forces"]
            assert forces and all("F_sd" not in f and "joint_moments_sd" not in f for f in forces)


async def _expect_close(url: str, messages: list[Any]) -> tuple[list[Any], int, str]:
    async with connect(_ws(url)) as ws:
        for m in messages:
            await ws.send(m)
        return await _collect(ws)


@pytest.mark.parametrize("messages, code, words", [
    ([json.dumps({"type": "frames", "t": [0.0], "theta": [[0, 0, 0]]})], 1008, "frames before start"),
    (["not json at all"], 1007, "not JSON"),
    ([np.zeros(4).tobytes()], 1008, "before start"),
    ([json.dumps({"type": "start", "sample_rate_hz": 100}), np.zeros(5).tobytes()], 1007, "records are 32 bytes"),
    ([json.dumps({"type": "start", "sample_rate_hz": 100}), json.dumps({"type": "start", "sample_rate_hz": 100})],
     1008, "second start"),
    ([json.dumps({"type": "hello"})], 1008, "unknown message type"),
])
def test_protocol_violations_close_with_a_reason(ws_server, messages, code, words):
    msgs, got, reason = _run(_expect_close(ws_server, messages))
    assert got == code and words in reason
    assert any(isinstance(m, dict) and m["type"] == "error" and words in m["detail"] for m in msgs)


@pytest.mark.parametrize("start, field", [
    ({"sample_rate_hz": 100, "processing": {"filter": "butterworth"}}, "/processing/filter"),
    ({"sample_rate_hz": 100, "processing": {"resample": "always"}}, "/processing/resample"),
    ({"sample_rate_hz": 100, "subject": {"trunk": {"mass": -3}}}, "/subject/trunk/mass"),
    ({"sample_rate_hz": 100, "lag_s": 0.001}, "/lag_s"),
    ({"lag_s": 0.1}, "/sample_rate_hz"),
    ({"sample_rate_hz": 100, "bogus": 1}, "/bogus"),
    ({"sample_rate_hz": 100, "normalise": "mass"}, "/normalise"),  # records stay in N·m and N, said so
])
def test_a_start_the_stream_cannot_honour_is_refused_with_its_field(ws_server, start, field):
    msgs, code, _ = _run(_expect_close(ws_server, [json.dumps({"type": "start", **start})]))
    assert code == 1008
    assert any(m["type"] == "error" and m.get("field") == field for m in msgs), msgs


def test_bad_frames_are_refused_with_field_and_frame_and_the_stream_goes_on(ws_server):
    t = np.arange(600) / 100.0
    th = np.column_stack([5 * np.sin(t), 10 * np.sin(1.3 * t), 15 * np.sin(0.7 * t)])

    async def go():
        async with connect(_ws(ws_server)) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100}))
            await ws.recv()
            reader = asyncio.create_task(_collect(ws))
            for i in range(0, 600, 10):
                rows = th[i:i + 10].tolist()
                if i == 300:
                    rows[4][1] = None  # a missing value: that frame refused
                await ws.send(json.dumps({"type": "frames", "t": t[i:i + 10].tolist(), "theta": rows}))
            await ws.send(json.dumps({"type": "frames", "t": [6.0, 6.01], "theta": [[1, 2, 3]]}))  # lengths differ
            await ws.send(json.dumps({"type": "frames", "t": [6.0], "theta": [[1, "x", 3]]}))
            await ws.send(json.dumps({"type": "stop"}))
            return await reader

    msgs, code, _ = _run(go())
    errors = [m for m in msgs if m["type"] == "error"]
    assert code == 1000 and len(errors) == 3
    assert errors[0]["frame"] == 304 and errors[0]["field"] == "/theta/4/1"
    assert errors[1]["field"] == "/theta" and errors[2]["field"] == "/theta/0/1"
    assert "θ2 (neck) is nan at frame 304" in errors[0]["detail"] and "np." not in errors[0]["detail"]
    assert errors[2]["detail"].startswith("theta[0][1]: 'x' is not a number")
    gap = [m for m in msgs if m["type"] == "notice" and m["kind"] == "gap"]
    assert len(gap) == 1 and gap[0]["frames"] == 1
    summary = msgs[-1]
    assert summary["type"] == "summary" and summary["refused"] == 1 and summary["frames_out"] == 600


@pytest.mark.parametrize("message, field, words", [
    ('{"type": "frames", "t": ["3.0"], "theta": [[0.1, 0.2, 0.3]]}', "/t/0", "'3.0' is not a number"),
    ('{"type": "frames", "t": [3.0], "theta": [["0.1", 0.2, 0.3]]}', "/theta/0/0", "'0.1' is not a number"),
    ('{"type": "frames", "t": [3.0], "theta": [[true, 0.2, 0.3]]}', "/theta/0/0", "True is not a number"),
    ('{"type": "frames", "t": [3.0, 3.01], "theta": [[0.1, 0.2, 0.3], [0.1, false, 0.3]]}', "/theta/1/1",
     "False is not a number"),
    ('{"type": "frames", "t": [3.0], "theta": [[9, 9, 9]], "theta": [[0.1, 0.2, 0.3]]}', "/theta", "more than once"),
    # the last "type" won: a stop, and the message's frame was dropped without a word
    ('{"type": "frames", "t": [3.0], "theta": [[0.1, 0.2, 0.3]], "type": "stop"}', "/type", "more than once"),
])
def test_a_frames_message_with_strings_booleans_or_a_repeated_key_is_refused_whole(ws_server, message, field, words):
    """numpy took "3.0" and true as numbers (3.0, 1.0) and orjson keeps a repeated key's last value: such a
    message was used as if it were right. It is refused whole, with its field, and the stream goes on."""
    t = np.arange(300) / 100.0
    th = np.column_stack([0.1 * np.sin(t), 0.2 * np.sin(1.3 * t), 0.3 * np.sin(0.7 * t)])

    async def go():
        async with connect(_ws(ws_server)) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "angle_unit": "rad"}))
            await ws.recv()
            reader = asyncio.create_task(_collect(ws))
            await ws.send(json.dumps({"type": "frames", "t": t.tolist(), "theta": th.tolist()}))
            await ws.send(message)
            await ws.send(json.dumps({"type": "stop"}))
            return await reader

    msgs, code, _ = _run(go())
    errors = [m for m in msgs if m["type"] == "error"]
    assert code == 1000 and len(errors) == 1, errors
    row = int(field.split("/")[2]) if field.count("/") > 1 else 0  # the frame is the faulty row's
    assert errors[0]["field"] == field and errors[0]["frame"] == 300 + row and words in errors[0]["detail"]
    summary = msgs[-1]
    assert summary["type"] == "summary" and summary["frames_in"] == summary["frames_out"] == 300


@pytest.mark.parametrize("start, field", [
    ('{"type": "start", "sample_rate_hz": 100, "angle_unit": "deg", "angle_unit": "rad"}', "/angle_unit"),
    ('{"type": "start", "sample_rate_hz": 100, "subject": {"mass": 70, "mass": 700}}', "/subject/mass"),
])
def test_a_start_with_a_repeated_key_is_refused_with_its_field(ws_server, start, field):
    """As the HTTP bodies and the options form field: which value was meant cannot be told (the last one was
    applied without a word)."""
    msgs, code, _ = _run(_expect_close(ws_server, [start]))
    assert code == 1008 and msgs[0]["type"] == "error", msgs
    assert msgs[0]["field"] == field and "appears twice" in msgs[0]["detail"]


def test_a_message_of_many_gaps_is_cut_at_its_event_budget_not_closed_as_an_unread_client(ws_server):
    """32,000 binary frames with every other frame missing (legal: each gap is interpolated) made 16,000 gap
    notices in one go, 5 s of the worker's event loop, and the stream was closed 1013 "the client is not reading"
    though it read. The message's frames from its 257th event on are refused in one error; the stream goes on."""
    n = 32000
    k = np.arange(n, dtype=float)
    frames = np.column_stack([2 * k / 100, 0.1 * np.sin(k / 10), 0.2 * np.sin(k / 7), 0.3 * np.sin(k / 5)])

    async def go():
        async with connect(_ws(ws_server), max_size=None) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100, "angle_unit": "rad",
                                      "omit": ["components", "kinematics"]}))
            await ws.recv()
            reader = asyncio.create_task(_collect(ws))
            await ws.send(frames.astype("<f8").tobytes())
            await ws.send(json.dumps({"type": "stop"}))
            return await reader

    msgs, code, reason = _run(go())
    assert code == 1000, reason
    errors = [m for m in msgs if isinstance(m, dict) and m["type"] == "error"]
    gaps = [m for m in msgs if isinstance(m, dict) and m["type"] == "notice" and m["kind"] == "gap"]
    assert len(errors) == 1 and len(gaps) == 256
    row = int(errors[0]["field"].split("/")[2])
    assert errors[0]["field"] == f"/t/{row}" and errors[0]["frame"] == row == 257
    assert f"frames 257 to {n - 1} " in errors[0]["detail"]
    summary = msgs[-1]
    assert summary["refused"] == n - 257 and summary["frames_out"] == 2 * 257 - 1  # the taken ones and their gaps


def test_streams_over_the_budget_get_503_and_retry_after_and_metrics_count_them(ws_server):
    async def go():
        opened = []
        for _ in range(3):
            ws = await connect(_ws(ws_server))
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 100}))
            await ws.recv()
            opened.append(ws)
        metrics = httpx.get(ws_server + "/metrics").text
        try:
            with pytest.raises(InvalidStatus) as e:
                await connect(_ws(ws_server))
        finally:
            for ws in opened:
                await ws.close()
        return e.value.response, metrics

    response, metrics = _run(go())
    assert response.status_code == 503 and response.headers["Retry-After"] == "1"
    body = json.loads(response.body)
    assert body["type"] == "urn:hns:problem:busy" and "HNS_MAX_STREAMS" in body["detail"]
    assert "hns_streams_open 3.0" in metrics
    assert "hns_stream_frames_in_total" in metrics and "hns_stream_lag_seconds_count" in metrics


def test_the_origin_check_applies_to_the_handshake(ws_server):
    async def go(origin):
        try:
            async with connect(_ws(ws_server), origin=origin) as ws:
                await ws.send(json.dumps({"type": "stop"}))
                return "open"
        except InvalidStatus as e:
            return e.response.status_code

    assert _run(go("http://evil.example")) == 403
    assert _run(go("http://allowed.example")) == "open"
    assert _run(go(ws_server)) == "open"  # the service's own page


def test_an_idle_stream_is_answered_to_its_end_and_closed(ws_server):
    async def go():
        async with connect(_ws(ws_server)) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 50, "warmup_s": 1.0}))
            await ws.recv()
            t = np.arange(100) / 50.0
            await ws.send(json.dumps({"type": "frames", "t": t.tolist(), "theta": np.column_stack(
                [np.sin(t), np.cos(t), np.sin(2 * t)]).tolist()}))
            return await _collect(ws)

    msgs, code, reason = _run(go())
    assert code == 1001 and "idle" in reason
    assert msgs[-1]["type"] == "summary" and msgs[-1]["frames_out"] == 100


def test_a_reading_client_is_not_closed_for_the_answers_of_one_large_message(ws_server):
    """One 1 MiB binary message (32,000 frames) is answered with 14 MB of records (448 bytes a frame), written
    before the client can read any of them: counted against HNS_STREAM_MAX_UNSENT_BYTES (2 MB here) with them,
    a client reading as fast as it could was closed 1013 "not reading its answers". The bound is on what the
    client had not read when the message came (so the client reads one message's answers before its next one);
    every frame is answered."""
    n = 32000
    k = np.arange(2 * n, dtype=float)
    frames = np.column_stack([k / 200, 0.1 * np.sin(k / 50), 0.2 * np.sin(k / 37), 0.3 * np.sin(k / 25)])

    async def go():
        async with connect(_ws(ws_server), max_size=None) as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate_hz": 200, "angle_unit": "rad"}))
            started = json.loads(await ws.recv())
            got: list[Any] = []

            async def read():
                try:
                    async for m in ws:
                        got.append(m if isinstance(m, bytes) else json.loads(m))
                except ConnectionClosed:
                    pass

            reader = asyncio.create_task(read())
            for i in (0, n):
                await ws.send(frames[i:i + n].astype("<f8").tobytes())
                while (sum(len(m) for m in got if isinstance(m, bytes)) < (i + n - 20) * started["record_bytes"]
                       and not reader.done()):  # its answers but the last lag's (20 frames)
                    await asyncio.sleep(0.01)
            await ws.send(json.dumps({"type": "stop"}))
            await reader
            return started, (got, ws.close_code, ws.close_reason)

    started, (msgs, code, reason) = _run(go())
    assert code == 1000, reason
    records = b"".join(m for m in msgs if isinstance(m, bytes))
    assert len(records) == 2 * n * started["record_bytes"] > 5 * 2_000_000
    t = np.frombuffer(records, dtype="<f8").reshape(2 * n, -1)[:, 0]
    np.testing.assert_allclose(t, frames[:, 0], rtol=0, atol=1e-9)

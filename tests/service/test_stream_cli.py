"""hns stream: a file replayed at real speed, and a real LSL outlet/inlet pair, through a real server."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hns_core.dynamics import Chain
from hns_core.subject import Subject
from tests.conftest import ROOT, running_server

LSL_CONFIG = ROOT / "tests" / "lsl_api.cfg"
os.environ["LSLAPICFG"] = str(LSL_CONFIG)  # before pylsl is first used: streams on this machine only
import pylsl  # noqa: E402

pytestmark = pytest.mark.server
HNS = [sys.executable, "-m", "service.cli"]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):
    with running_server(tmp_path_factory.mktemp("cli") / "server.log", HNS_WORKERS="1") as (url, _):
        yield url


def _motion(t):
    th = np.column_stack([0.12 * np.sin(2 * np.pi * 0.4 * t), 0.3 * np.sin(2 * np.pi * 0.7 * t + 0.5),
                          0.45 * np.sin(2 * np.pi * 0.9 * t + 1.0)])
    return th


def _hns(*args, timeout=120):
    env = {**os.environ, "LSLAPICFG": str(LSL_CONFIG)}
    return subprocess.run([*HNS, "stream", *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


def _read_csv(path: Path):
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(v) if v else np.nan for v in line.split(",")] for line in lines[1:]])
    return names, rows


def _check_forces(names, rows):
    col = {n: i for i, n in enumerate(names)}
    th, thd, thdd = (rows[:, [col[f"theta{j}{s}"] for j in (1, 2, 3)]] for s in ("_rad", "_dot_rad_per_s",
                                                                                  "_ddot_rad_per_s2"))
    F = rows[:, [col[f"F{j}_Nm"] for j in (1, 2, 3)]]
    np.testing.assert_allclose(F, Chain(Subject.default()).inverse_dynamics(th, thd, thdd).F, rtol=1e-9, atol=1e-7)
    return col, th


@pytest.mark.parametrize("where", ["in-process", "server"])
def test_replay_sends_a_recording_at_real_speed(tmp_path, server, where):
    fs = 100.0
    t = np.arange(500) / fs
    deg = np.degrees(_motion(t)) + np.random.default_rng(3).normal(0, 0.2, (500, 3))
    src = tmp_path / "angles.csv"
    src.write_text("time,trunk,neck,head\n" + "".join(f"{a:.3f},{b:.5f},{c:.5f},{d:.5f}\n"
                                                       for a, b, c, d in zip(t, *deg.T)))
    out = tmp_path / "answers.csv"
    extra = ["--server", server] if where == "server" else []
    started = time.monotonic()
    r = _hns("--replay", str(src), "--options", '{"angle_unit": "deg", "omit": ["components"]}', "--out", str(out),
             *extra)
    took = time.monotonic() - started
    assert r.returncode == 0, r.stderr
    assert took >= 5.0 * 0.95  # 5 s of frames at real speed
    names, rows = _read_csv(out)
    assert "F1_inertial_Nm" not in names and rows.shape[0] == 500
    col, th = _check_forces(names, rows)
    np.testing.assert_allclose(rows[:, col["time_s"]], t, atol=1e-9)
    interior = slice(200, 480)
    assert np.abs(th[interior] - _motion(t)[interior]).max() < np.radians(0.5)
    assert '"frames_out": 500' in r.stderr and "smoothing learnt" in r.stderr
    # the band's columns, after F (the CSV's order), positive
    assert names[names.index("F3_Nm") + 1:names.index("F3_Nm") + 4] == ["F1_sd_Nm", "F2_sd_Nm", "F3_sd_Nm"]
    assert (rows[:, [col[f"F{j}_sd_Nm"] for j in (1, 2, 3)]] > 0).all()


def _outlet(name: str, labels, units, fs: float):
    info = pylsl.StreamInfo(name, "Mocap", len(labels), fs, pylsl.cf_double64, f"{name}-src")
    chans = info.desc().append_child("channels")
    for label, unit in zip(labels, units):
        c = chans.append_child("channel")
        c.append_child_value("label", label)
        c.append_child_value("unit", unit)
    return pylsl.StreamOutlet(info)


def _pump(outlet, samples, fs, stop, clock):
    """Push the samples at fs in real time (in chunks of 5, stamped on a regular clock from ``clock["t0"]``)."""
    t0 = clock["t0"] = pylsl.local_clock() + 0.5
    for k in range(0, samples.shape[0], 5):
        while pylsl.local_clock() < t0 + k / fs:
            time.sleep(0.001)
        if stop.is_set():
            return
        outlet.push_chunk(samples[k:k + 5].tolist(), [t0 + (k + i) / fs for i in range(min(5, samples.shape[0] - k))])


def _collect(name: str, done: threading.Event, out: list):
    """The samples of an LSL stream until ``done`` and a second of silence after it."""
    found = pylsl.resolve_byprop("name", name, timeout=60)
    if not found:
        return
    inlet = pylsl.StreamInlet(found[0], max_buflen=60)
    info = inlet.info()
    ch = info.desc().child("channels").child("channel")
    labels, units = [], []
    for _ in range(info.channel_count()):
        labels.append(ch.child_value("label"))
        units.append(ch.child_value("unit"))
        ch = ch.next_sibling()
    out.append((labels, units))
    quiet = 0.0
    while not done.is_set() or quiet < 1.0:
        chunk, stamps = inlet.pull_chunk(timeout=0.25)
        if stamps:
            out.append((np.asarray(chunk), np.asarray(stamps)))
            quiet = 0.0
        elif done.is_set():
            quiet += 0.25


def _marker_samples(t: np.ndarray, th: np.ndarray, auto: bool) -> tuple[np.ndarray, list[str], str]:
    """3-D markers (mm) of the chain at angles ``th``, their LSL labels, and the options that map them; with
    ``auto`` a pelvis too (both ASIS and a sacrum marker, swaying a little as one), the whole scene turned 35° about
    the vertical, and forward and up left to "auto" (estimated from the first seconds, once, and kept)."""
    n = t.shape[0]
    L = np.array([0.5, 0.09, 0.22])  # trunk, neck, head lengths (m); x forward, z up, y lateral (in mm)
    pts = [np.zeros((n, 3))]
    for j in range(3):
        d = np.column_stack([np.sin(th[:, j]), np.full(n, 0.01), np.cos(th[:, j])]) * L[j]
        pts.append(pts[-1] + d)
    names = ["Hip", "C7", "Tragus", "Vertex"]
    landmarks = '{"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}'
    options = f'{{"landmarks": {landmarks}, "forward": "+x", "up": "+z", "base_motion": "fixed"}}'
    if auto:
        sway = 0.004 * np.sin(2 * np.pi * 1.3 * t)[:, None]
        pts += [np.array([0.08, -0.12, 0.0]) + sway, np.array([0.08, 0.12, 0.0]) + sway,
                np.array([-0.08, 0.0, 0.02]) + sway]
        names += ["LASI", "RASI", "SACR"]
        yaw = np.radians(35.0)
        turn = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        pts = [q @ turn.T for q in pts]
        options = f'{{"landmarks": {landmarks}, "up": "auto", "base_motion": "fixed"}}'
    return np.concatenate(pts, axis=1) * 1000.0, [f"{m}_{a}" for m in names for a in "XYZ"], options


@pytest.mark.parametrize("kind", ["angles", "markers", "markers-auto"])
def test_lsl_in_through_the_server_and_lsl_out(server, kind):
    """A real LSL outlet of angles (or of 3-D markers in mm) here; hns stream subscribes, sends the frames
    to the server, and publishes the answers on LSL; an inlet here reads them: labels and units in the
    metadata, every frame's sample stamped with its input's LSL time, F the RNEA of the kinematics."""
    fs, seconds = 100.0, 7.0
    n = int(seconds * fs)
    t = np.arange(n) / fs
    th = _motion(t)
    tag = f"{kind}-{os.getpid()}-{time.monotonic_ns()}"
    if kind == "angles":
        outlet = _outlet(f"hns-in-{tag}", ["trunk", "neck", "head"], ["degrees"] * 3, fs)
        samples = np.degrees(th)
        options = "{}"
    else:
        samples, labels, options = _marker_samples(t, th, auto=kind == "markers-auto")
        outlet = _outlet(f"hns-in-{tag}", labels, ["millimeters"] * len(labels), fs)
    got: list = []
    finished = threading.Event()
    reader = threading.Thread(target=_collect, args=(f"hns-out-{tag}", finished, got))
    reader.start()
    stop = threading.Event()
    clock: dict = {}
    pump = threading.Thread(target=_pump, args=(outlet, samples, fs, stop, clock))
    proc = subprocess.Popen([*HNS, "stream", "--lsl-in", f"hns-in-{tag}", "--server", server, "--lsl-out",
                             f"hns-out-{tag}", "--seconds", str(seconds), "--lsl-timeout", "5", "--options", options],
                            cwd=ROOT, env={**os.environ, "LSLAPICFG": str(LSL_CONFIG)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert outlet.wait_for_consumers(60)  # hns stream has resolved the input and subscribed
    pump.start()
    pump.join()
    _, err = proc.communicate(timeout=60)
    stop.set()
    finished.set()
    reader.join()
    assert proc.returncode == 0, err
    assert got, f"the answers' LSL stream was not found: {err}"
    (labels, units), *chunks = got
    assert labels[0] == "time_s" and units[labels.index("F1_Nm")] == "N·m"
    assert units[labels.index("F1_sd_Nm")] == "N·m" and units[labels.index("moment_lumbosacral_sd_Nm")] == "N·m"
    rows = np.concatenate([c for c, _ in chunks])
    stamps = np.concatenate([s for _, s in chunks])
    col, ang = _check_forces(labels, rows)
    assert f'"frames_in": {n}, "frames_out": {n}, "refused": 0' in err  # every frame sent was answered
    np.testing.assert_allclose(stamps, rows[:, col["time_s"]], atol=1e-6)  # stamped with the input's time
    # ... and reached this inlet, in order, to the last (the first answers may precede its subscription):
    # each answer is matched to the input sample it belongs to by its stamp (the pump's clock), not by
    # counting back from the last one, so a lost or extra answer shows here as what it is
    k = np.rint((rows[:, col["time_s"]] - clock["t0"]) * fs).astype(int)
    # (how many answers precede the inlet's subscription depends on the machine's load: the answers' outlet exists
    # only once the first frames are in, and this inlet must then find it)
    assert np.array_equal(k, np.arange(k[0], n)) and k[0] <= 450, (k[:3], k[-3:], k.shape[0])
    interior = (k >= 250) & (k < n - 100)  # after the 2 s warm-up and its settling, before the end's flush
    off = np.abs(ang[interior] - th[k][interior])
    assert off.max() < np.radians(0.5), (kind, off.max(axis=0), np.median(ang[interior] - th[k][interior], axis=0))
    if kind == "markers-auto":  # said once, with the directions found: 35° from +x about +z, and +z
        said = [line for line in err.splitlines() if "estimated from the first" in line]
        assert len(said) == 1 and "kept for the whole stream" in said[0], err
        forward = [float(v) for v in said[0].split("forward [", 1)[1].split("]", 1)[0].split(",")]
        assert forward == pytest.approx([np.cos(np.radians(35.0)), np.sin(np.radians(35.0)), 0.0], abs=1e-3)


def test_lsl_markers_that_end_within_the_first_seconds_are_all_answered(server, tmp_path):
    """forward/up "auto" hold the input's first PIN_S s to estimate them on; an input that goes quiet before then
    (1.2 s here, no --seconds) is still estimated on, sent and answered, every frame."""
    fs, seconds = 100.0, 1.2
    n = int(seconds * fs)
    t = np.arange(n) / fs
    th = _motion(t)
    tag = f"short-{os.getpid()}-{time.monotonic_ns()}"
    samples, labels, options = _marker_samples(t, th, auto=True)
    outlet = _outlet(f"hns-in-{tag}", labels, ["millimeters"] * len(labels), fs)
    proc = subprocess.Popen([*HNS, "stream", "--lsl-in", f"hns-in-{tag}", "--server", server,
                             "--out", str(tmp_path / "a.csv"), "--lsl-timeout", "1", "--options", options],
                            cwd=ROOT, env={**os.environ, "LSLAPICFG": str(LSL_CONFIG)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert outlet.wait_for_consumers(60)
    _pump(outlet, samples, fs, threading.Event(), {})
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    out = (tmp_path / "a.csv").read_text(encoding="utf-8")
    assert f'"frames_in": {n}, "frames_out": {n}, "refused": 0' in err, err
    assert sum(1 for line in err.splitlines() if "estimated from the first" in line) == 1, err
    rows = [line for line in out.splitlines() if line and not line.startswith("#")]
    assert len(rows) == n + 1, (len(rows), rows[:2])  # the header and every frame


def _summary(err: str) -> dict:
    line = next(line for line in err.splitlines() if line.startswith("hns stream: summary "))
    return json.loads(line.split("summary ", 1)[1])


def test_ctrl_c_on_a_live_lsl_input_answers_every_frame_read(tmp_path):
    """Ctrl-C while a live LSL input flows ends the input there: every frame read is still answered (the fixed
    lag's last ones too), the CSV closed with all of them, the summary printed, exit 130. (The interrupt used to
    land wherever the command was: the last frames unanswered, no summary, exit 1.)"""
    fs = 100.0
    n = int(20 * fs)  # more than is sent before the interrupt
    t = np.arange(n) / fs
    tag = f"ctrlc-{os.getpid()}-{time.monotonic_ns()}"
    outlet = _outlet(f"hns-in-{tag}", ["trunk", "neck", "head"], ["degrees"] * 3, fs)
    out = tmp_path / "a.csv"
    proc = subprocess.Popen([*HNS, "stream", "--lsl-in", f"hns-in-{tag}", "--out", str(out), "--lsl-timeout", "5"],
                            cwd=ROOT, env={**os.environ, "LSLAPICFG": str(LSL_CONFIG)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert outlet.wait_for_consumers(60)
    stop = threading.Event()
    pump = threading.Thread(target=_pump, args=(outlet, np.degrees(_motion(t)), fs, stop, {}))
    pump.start()
    time.sleep(4.0)  # past the 2 s warm-up: answers flow
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop.set()
        pump.join()
    assert proc.returncode == 130, err
    assert "Ctrl-C: the input ends here" in err, err
    s = _summary(err)
    assert 200 < s["frames_in"] < n and s["frames_out"] == s["frames_in"] and s["refused"] == 0, s
    names, rows = _read_csv(out)
    assert rows.shape[0] == s["frames_out"]
    _check_forces(names, rows)
    times = rows[:, names.index("time_s")]
    assert np.all(np.diff(times) > 0) and np.allclose(np.diff(times), 1 / fs, atol=2e-3)


@pytest.mark.parametrize("where", ["in-process", "server"])
def test_sigterm_on_a_replay_answers_every_frame_sent_and_exits_143(tmp_path, server, where):
    """SIGTERM (kill, a job's time limit) stops hns stream as Ctrl-C does, with 143 (it used to die at once: -15)."""
    fs = 100.0
    t = np.arange(3000) / fs  # 30 s: far longer than the test waits
    src = tmp_path / "angles.csv"
    src.write_text("time,trunk,neck,head\n" + "".join(f"{a:.3f},{b:.5f},{c:.5f},{d:.5f}\n"
                                                       for a, b, c, d in zip(t, *np.degrees(_motion(t)).T)))
    out = tmp_path / "answers.csv"
    extra = ["--server", server] if where == "server" else []
    proc = subprocess.Popen([*HNS, "stream", "--replay", str(src), "--options", '{"angle_unit": "deg"}', "--out",
                             str(out), *extra], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        with proc.stderr:
            for line in proc.stderr:
                lines.append(line)

    reader = threading.Thread(target=read)
    reader.start()
    deadline = time.monotonic() + 60
    while not any(" -> " in line for line in lines) and time.monotonic() < deadline:  # the frames begin
        time.sleep(0.05)
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    reader.join()
    err = "".join(lines)
    assert proc.returncode == 143, err
    s = _summary(err)
    assert 100 < s["frames_in"] < t.size and s["frames_out"] == s["frames_in"], s
    names, rows = _read_csv(out)
    assert rows.shape[0] == s["frames_out"]
    np.testing.assert_allclose(rows[:, names.index("time_s")], t[:rows.shape[0]], atol=1e-9)  # the first frames, all
    _check_forces(names, rows)


def test_ctrl_c_before_any_frame_came_is_still_an_interrupt():
    """Ctrl-C while a found LSL input has sent nothing yet: no frames to answer, said so, and exit 130 (not 2, a
    usage error)."""
    tag = f"silent-{os.getpid()}-{time.monotonic_ns()}"
    outlet = _outlet(f"hns-in-{tag}", ["trunk", "neck", "head"], ["degrees"] * 3, 100.0)
    proc = subprocess.Popen([*HNS, "stream", "--lsl-in", f"hns-in-{tag}", "--lsl-timeout", "30"], cwd=ROOT,
                            env={**os.environ, "LSLAPICFG": str(LSL_CONFIG)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    assert outlet.wait_for_consumers(60)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Ctrl-C: the input ends here" in err and "no frames arrived" in err, err

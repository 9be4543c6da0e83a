"""The live stream's fixed-lag processing (hns_core/streaming.py): its closed-form dynamics against the
RNEA, its taps against the offline smoother they stand in for, and its time base frame by frame."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from hns_core.analysis import AnalysisOptions
from hns_core.dynamics import Chain
from hns_core.errors import ProcessingError
from hns_core.kinematics import ProcessingSpec, process
from hns_core.kinematics.whittaker import lambda_for
from hns_core.streaming import (
    DYNAMICS_COLUMNS,
    MAX_EVENTS_PER_MESSAGE,
    MAX_RESTARTS_PER_MESSAGE,
    FrameDynamics,
    Frames,
    Notice,
    Refusal,
    StreamConfig,
    StreamProcessor,
    backcast,
    burg,
    fixed_lag_gains,
    forecast,
    output_filters,
    smoother_impulse,
)
from hns_core.subject import Subject

RNG = np.random.default_rng(7)


def _dyn_from_chain(chain: Chain, th, thd, thdd, acc, model):
    d = chain.inverse_dynamics(th, thd, thdd, base_acceleration=acc, model=model)
    M = d.M if d.M is not None else np.broadcast_to(d.M0, (th.shape[0], 3, 3))
    return np.concatenate([d.F, d.joint_moments, d.inertial, d.coriolis, d.gravity, d.spring, d.base, d.cg_force,
                           M.reshape(-1, 9), d.base_force], axis=1)


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
@pytest.mark.parametrize("moving", [False, True])
def test_frame_dynamics_equal_the_rnea(model, moving):
    """One frame in plain floats, and many in numpy, give Chain.inverse_dynamics' (Pinocchio RNEA)
    F, joint moments, parts, CG forces (NaN where singular), M and base force."""
    subject = Subject.create(height=1.8, mass=80, stiffness=[300.0, 120.0, 40.0])
    opts = AnalysisOptions(subject=subject, model=model)
    fd = FrameDynamics(opts)
    n = 40
    th = RNG.normal(0, 0.6, (n, 3))
    th[5, 1] = math.pi / 2 - 0.01  # a neck within the CG margin of horizontal
    thd, thdd = RNG.normal(0, 2, (n, 3)), RNG.normal(0, 20, (n, 3))
    acc = RNG.normal(0, 3, (n, 2)) if moving else None
    want = _dyn_from_chain(Chain(subject), th, thd, thdd, acc, model)
    assert len(DYNAMICS_COLUMNS) == want.shape[1]
    got = fd.many(th, thd, thdd, acc)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9)
    for i in range(n):
        ax, ay = (acc[i] if moving else (0.0, 0.0))
        one = np.array(fd.one(th[i], thd[i], thdd[i], ax, ay))
        np.testing.assert_allclose(one, want[i], rtol=1e-11, atol=1e-9)
    if model == "nonlinear":  # the linear model has no singular frames (its Jx is Jx(0))
        assert np.isnan(got[5, 21]) and np.isnan(got[5, 22]) and not np.isnan(got[5, 23])


def test_frame_dynamics_flag_a_float64_horizontal_segment_with_a_zero_margin():
    """cg_margin_deg 0 and a head at 90° (cos θ = 6.1e-17, not 0): the stream's CG forces are null there, as
    the offline answer's are (both were about 1e18 N), and equal the RNEA's elsewhere."""
    subject = Subject.create(height=1.8, mass=80)
    opts = AnalysisOptions(subject=subject, cg_margin_deg=0.0)
    fd = FrameDynamics(opts)
    th = RNG.normal(0, 0.6, (6, 3))
    th[0, 2] = math.radians(90.0)
    thd, thdd = RNG.normal(0, 2, (6, 3)), RNG.normal(0, 20, (6, 3))
    d = Chain(subject).inverse_dynamics(th, thd, thdd, cg_margin_deg=0.0)
    assert np.isnan(d.cg_force[0]).all() and np.isfinite(d.cg_force[1:]).all()
    got = fd.many(th, thd, thdd, None)
    one = np.array(fd.one(th[0], thd[0], thdd[0]))
    assert np.isnan(got[0, 21:24]).all() and np.isnan(one[21:24]).all()
    np.testing.assert_allclose(got[1:, 21:24], d.cg_force[1:], rtol=1e-11)


def _taps(fs=100.0, fc=4.0, m=4):
    lam = float(lambda_for(fc, fs, m))
    return lam, output_filters(smoother_impulse(lam, m), fs)


def test_impulse_is_the_smoothers_interior_response():
    """h is the Whittaker smoother's response to a unit impulse far from the ends (exact solver)."""
    from hns_core.kinematics.whittaker import Whittaker

    lam, _ = _taps()
    h = smoother_impulse(lam, 4)
    R = (h.shape[0] - 1) // 2
    n = 4 * R + 1
    y = np.zeros((n, 1))
    y[2 * R, 0] = 1.0
    z = Whittaker(y, 4).smooth(lam)[:, 0]
    np.testing.assert_allclose(z[R:3 * R + 1], h, atol=1e-12)
    assert abs(h.sum() - 1.0) < 1e-9


def test_taps_without_a_future_are_the_offline_filter():
    """A lag beyond the filter's reach needs no forecast: the taps are the output filters themselves."""
    _, o = _taps()
    R = (o.shape[1] - 1) // 2
    G = fixed_lag_gains(o, R + 3, np.array([0.5, 0.2]))
    np.testing.assert_array_equal(G[:, -(2 * R + 1) - 3:-3], o)
    assert not G[:, -3:].any()


def test_taps_are_the_filter_applied_to_the_forecast():
    """G · y equals the output filters applied to the past samples and the model's forecast after
    them (the adjoint in fixed_lag_gains against the forecast itself), and keeps constants exact."""
    _, o = _taps()
    R = (o.shape[1] - 1) // 2
    x = np.cumsum(RNG.normal(size=3000))
    ar = burg(np.diff(x), 12)[0]
    for lag in (2, 7, 30):
        G = fixed_lag_gains(o, lag, ar)
        W = G.shape[1]
        y = np.cumsum(RNG.normal(size=W))
        ext = np.concatenate([y, forecast(y, ar, R)])
        t = W - 1 - lag
        want = ext[t - R:t + R + 1] @ o.T
        np.testing.assert_allclose(G @ y, want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(G @ np.full(W, 0.37), [0.37, 0.0, 0.0], atol=1e-9)


def test_burg_recovers_an_ar2_and_backcast_mirrors_forecast():
    a_true = np.array([1.6, -0.8])
    e = np.random.default_rng(1).normal(size=20000)
    x = np.zeros_like(e)
    for k in range(2, e.shape[0]):
        x[k] = a_true @ x[k - 2:k][::-1] + e[k]
    a, var = burg(x, 2)
    np.testing.assert_allclose(a, a_true, atol=0.02)
    assert 0.95 < var < 1.05
    y = np.cumsum(RNG.normal(size=50))
    np.testing.assert_allclose(backcast(y, a, 7), forecast(y[::-1], a, 7)[::-1])


def _signal(n, fs, seed=0, noise=0.004):
    t = np.arange(n) / fs
    r = np.random.default_rng(seed)
    f = np.array([[0.4, 1.3], [0.7, 1.9], [0.9, 2.4]])
    ph = r.uniform(0, 2 * np.pi, (3, 2))
    amp = np.array([[0.15, 0.05], [0.3, 0.1], [0.4, 0.15]])
    th = (amp * np.sin(2 * np.pi * f * t[:, None, None] + ph)).sum(-1)
    return t, th + r.normal(0, noise, th.shape)


def _run(proc, t, y, per=1):
    out = []
    for i in range(0, t.shape[0], per):
        out += proc.push(t[i:i + per], y[i:i + per])
    return out + proc.stop()


def _frames(events):
    return [e for e in events if isinstance(e, Frames)]


def _cat(frames, what):
    return np.concatenate([getattr(f, what) if what in ("time", "F") else f.kinematics(what) for f in frames])


def test_long_lag_stream_is_the_offline_default_in_the_interior():
    """With λ given and a lag beyond the smoother's reach, the fixed-lag estimate is the offline
    smoother's own interior: θ, θ̇, θ̈ and F equal process() + the RNEA there."""
    fs = 100.0
    lam = float(lambda_for(5.0, fs, 4))
    t, y = _signal(2400, fs)
    spec = ProcessingSpec(whittaker_lambda=lam)
    opts = AnalysisOptions(processing=spec, angle_unit="rad")
    R = (smoother_impulse(lam, 4).shape[0] - 1) // 2
    cfg = StreamConfig.create(sample_rate_hz=fs, lag_s=(R + 3) / fs, options=opts)
    frames = _frames(_run(StreamProcessor(cfg), t, y, per=5))
    k = process(t, y, spec)
    assert np.allclose(_cat(frames, "time"), k.time)
    inner = slice(2 * R + 10, t.shape[0] - 2 * R - 10)
    for name, want in (("theta", k.theta), ("theta_dot", k.theta_dot), ("theta_ddot", k.theta_ddot)):
        got = _cat(frames, name)
        np.testing.assert_allclose(got[inner], want[inner], atol=1e-7 * np.abs(want).max())
    F = Chain(Subject.default()).inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot).F
    np.testing.assert_allclose(_cat(frames, "F")[inner], F[inner], atol=1e-6 * np.abs(F).max())


def test_one_frame_and_many_frames_give_the_same_answers():
    """The one-frame path (plain floats) and the vectorised one agree, frame for frame."""
    fs = 200.0
    t, y = _signal(1200, fs)
    cfg = StreamConfig.create(sample_rate_hz=fs, lag_s=0.05, options=AnalysisOptions(angle_unit="rad"))
    a = StreamProcessor(cfg)
    a.push(t[:700], y[:700])
    b = copy.deepcopy(a)
    a.next_learn = b.next_learn = 10 ** 9
    one = _frames([e for i in range(700, 1000) for e in a.push(t[i:i + 1], y[i:i + 1])])
    many = _frames(b.push(t[700:1000], y[700:1000]))
    assert len(one) == 300 and sum(f.n for f in many) == 300
    np.testing.assert_allclose(np.concatenate([f.record for f in one]), np.concatenate([f.record for f in many]),
                               rtol=1e-10, atol=1e-10)


def test_frames_take_the_one_frame_path_while_a_learning_step_outlasts_the_next_ones_due_time(monkeypatch):
    """A service runs learning steps on threads (learn_inline=False); when one is still pending at the next
    step's due time (a loaded worker), the frames after it are still answered one at a time in plain floats
    (the vectorised path costs several times more per frame, which made a loaded worker fall further
    behind), with the same answers as the vectorised path."""
    fs = 200.0
    t, y = _signal(2400, fs)
    cfg = StreamConfig.create(sample_rate_hz=fs, lag_s=0.1, options=AnalysisOptions(angle_unit="rad"))
    a = StreamProcessor(cfg, learn_inline=False)
    for i in range(1200):  # the first model, and the step due at 3 s left pending
        a.push(t[i:i + 1], y[i:i + 1])
        if a.pending is not None and a.model is None:
            job = a.pending
            a.adopt(job, job.run())
    assert a.model is not None and a.pending is not None
    b = copy.deepcopy(a)
    calls = []
    real = StreamProcessor._emit_fir
    monkeypatch.setattr(StreamProcessor, "_emit_fir", lambda self, n, ev: (calls.append(n), real(self, n, ev)))
    one = _frames([e for i in range(1200, 2000) for e in a.push(t[i:i + 1], y[i:i + 1])])  # past 4.5 s and 6.75 s
    assert a.pending is not None and a.seg_frames > a.next_learn and calls == []
    many = _frames(b.push(t[1200:2000], y[1200:2000]))
    assert len(one) == 800 and sum(f.n for f in many) == 800 and calls
    np.testing.assert_allclose(np.concatenate([f.record for f in one]), np.concatenate([f.record for f in many]),
                               rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("pieces", [[6000], [300, 4096, 4096], [1] * 250 + [5750]],
                         ids=["one message of 60 s", "messages of 41 s", "one frame at a time, then 57 s"])
def test_a_message_longer_than_the_ring_is_answered_to_its_last_frame(pieces):
    """A stream keeps a ring of 20 s (at 100 Hz 2000 frames; its learning window); frames sent in one message
    longer than that, before or after the first model, are taken in pieces the ring holds until they are
    answered: every frame answered once, on its grid time, none said unanswered. (They were dropped without a
    word: 6000 frames in one message gave 3904 answers.)"""
    fs = 100.0
    n = sum(pieces)
    t, y = _signal(n, fs)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    assert proc.ring.cap < max(pieces)
    events, at = [], 0
    for k in pieces:
        events += proc.push(t[at:at + k], y[at:at + k])
        at += k
    events += proc.stop()
    frames = _frames(events)
    np.testing.assert_allclose(_cat(frames, "time"), t, rtol=0, atol=1e-12)
    assert not [e for e in events if isinstance(e, Notice) and e.kind == "unanswered"]
    s = proc.summary()
    assert s["frames_out"] == n and s["unanswered"] == 0


def test_frames_faster_than_a_learning_step_on_a_thread_are_not_lost():
    """In a service the first learning step runs on a thread (learn_inline=False) while frames go on arriving;
    a client sending much faster than real time fills the ring before it is done. Then the step is run where
    the frames arrive, so nothing is overwritten unanswered, and the thread's late result is not adopted a
    second time (one smoothing notice)."""
    fs = 100.0
    t, y = _signal(6000, fs)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")),
                           learn_inline=False)
    events, first = [], None
    for i in range(0, 6000, 50):
        events += proc.push(t[i:i + 50], y[i:i + 50])
        if first is None and proc.pending is not None:
            first = proc.pending  # the thread: still running while 60 s of frames arrive
    assert first is not None and proc.model is not None
    assert sum(isinstance(e, Notice) and e.kind == "smoothing" for e in events) == 1
    assert proc.adopt(first, first.run()) == []
    events += proc.stop()
    np.testing.assert_allclose(_cat(_frames(events), "time"), t, rtol=0, atol=1e-12)
    assert proc.summary()["unanswered"] == 0


def test_a_refused_value_is_named_in_plain_words():
    """A NaN value or time is refused with 'nan' in its text, not numpy's repr ('np.float64(nan)')."""
    fs = 100.0
    t, y = _signal(400, fs)
    y[50, 2] = np.nan
    t[60] = np.inf
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    refusals = [e for e in proc.push(t, y) if isinstance(e, Refusal)]
    assert [r.frame for r in refusals] == [50, 60]
    assert "θ3 (head) is nan at frame 50" in refusals[0].detail and "t is inf at frame 60" in refusals[1].detail
    assert "np." not in refusals[0].detail + refusals[1].detail


@pytest.mark.parametrize("per", [1, 7])
def test_a_time_too_far_to_resolve_a_frame_is_refused_not_a_crash(per):
    """A finite but absurd time (1e307 s: the grid index (t − t₀)·rate overflowed to inf, and the stream ended
    with an OverflowError) is refused with its field like a NaN time; the stream goes on and every other frame
    is answered. Wall-clock times (a Unix epoch) still stream."""
    fs = 200.0
    t, y = _signal(800, fs)
    bad = t.copy()
    bad[300], bad[301], bad[302] = 1e307, -1e300, 5e10  # 5e10 s · 200 Hz > 2^43 frames
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    events = _run(proc, bad, y, per=per)
    refusals = [e for e in events if isinstance(e, Refusal)]
    assert [(r.frame, r.path[0]) for r in refusals] == [(300, "t"), (301, "t"), (302, "t")]
    assert "1e+307 s at frame 300" in refusals[0].detail and "are the times in s?" in refusals[0].detail
    s = proc.summary()
    assert s["refused"] == 3 and s["restarts"] == 0 and s["frames_out"] == 800  # the 3 frames interpolated
    epoch = 1.7e9 + t
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    frames = _frames(_run(proc, epoch, y, per=per))
    assert proc.summary()["refused"] == 0 and proc.summary()["restarts"] == 0
    np.testing.assert_allclose(_cat(frames, "time"), epoch, rtol=0, atol=1e-6)


@pytest.mark.parametrize("inline", [True, False])
def test_a_refusal_in_a_long_message_points_at_its_own_row(inline):
    """A message is taken in pieces (up to the warm-up's learning step, then _CHUNK frames): a refused frame's path
    was its row in the piece, so the error's field named another frame of the message (/theta/0/1 for row 300)."""
    fs = 100.0
    t, y = _signal(9000, fs)
    rows = [(300, 1), (5000, 0), (8999, 2)]
    for i, j in rows:
        y[i, j] = np.nan
    t[6000] = 1e300  # a finite time too far from 0 to resolve a frame
    t[7000] = np.inf
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")),
                           learn_inline=inline)
    refusals = [e for e in proc.push(t, y) if isinstance(e, Refusal)]
    assert [(r.frame, r.path) for r in refusals] == [(300, ("theta", 300, 1)), (5000, ("theta", 5000, 0)),
                                                     (6000, ("t", 6000)), (7000, ("t", 7000)),
                                                     (8999, ("theta", 8999, 2))]


@pytest.mark.parametrize("flood", ["restarts", "gaps", "refusals", "repeats"])
def test_a_message_makes_a_bounded_number_of_events_and_the_rest_is_refused_in_one_error(flood):
    """Each gap, repeat, refused frame and above all restart costs far more than a frame on the grid, and each is a
    message to send: a 1 MiB message whose times jumped every 10 frames (3,199 restarts) held the worker's event
    loop 4.5 s; one with every other frame missing 5 s, and its 16,000 notices closed the stream 1013. A message
    makes at most MAX_EVENTS_PER_MESSAGE of them (MAX_RESTARTS_PER_MESSAGE restarts); its frames from the next
    one on are refused in one error naming them, counted, and the next message is taken as usual."""
    fs, n = 100.0, 32000
    t, y = _signal(n + 400, fs)
    t = t.copy()
    if flood == "restarts":
        t[:n] += (np.arange(n) // 10) * 10.0  # a jump of 10 s every 10 frames
    elif flood == "gaps":
        t[:n] = 2 * np.arange(n) / fs  # every other frame missing
    elif flood == "refusals":
        y[1:n:2, 0] = np.nan
    else:
        t[:n], y[:n] = np.repeat(t[:n // 2], 2), np.repeat(y[:n // 2], 2, axis=0)
    t[n:] = t[n - 1] + 60.0 + np.arange(400) / fs  # the next message: a new segment, 4 s on the grid
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")),
                           learn_inline=False)
    events = proc.push(t[:n], y[:n])
    cut = [e for e in events if isinstance(e, Refusal) and "were not used" in e.detail]
    assert len(cut) == 1, [e for e in events if isinstance(e, Refusal)][-2:]
    counted = [e for e in events if isinstance(e, Notice) and e.kind in ("gap", "duplicate", "restart")]
    counted += [e for e in events if isinstance(e, Refusal) and e is not cut[0]]
    assert len(counted) <= MAX_EVENTS_PER_MESSAGE
    restarts = proc.summary()["restarts"]
    assert restarts <= MAX_RESTARTS_PER_MESSAGE and (flood != "restarts" or restarts == MAX_RESTARTS_PER_MESSAGE)
    first, row = cut[0].frame, cut[0].path[1]
    assert cut[0].path[0] == "t" and first == row and f"frames {first} to {n - 1} " in cut[0].detail
    events += proc.push(t[n:], y[n:]) + proc.stop()
    s = proc.summary()
    assert s["frames_in"] == n + 400
    assert s["frames_out"] + s["refused"] + s["duplicates_dropped"] + s["unanswered"] - s["interpolated_frames"] \
        == s["frames_in"]
    times = np.round(_cat(_frames(events), "time") * fs).astype(int)
    assert set(np.round(t[n:] * fs).astype(int)) <= set(times)  # the next message answered whole
    refused = set(np.round(t[row:n] * fs).astype(int)) - set(np.round(t[:row] * fs).astype(int))
    assert refused and not refused & set(times)  # nothing from the cut on was answered


@pytest.mark.parametrize("warmup_s, lag_s, amf", [(20.0, 0.1, 2000), (2.0, 5.0, 2000)])
def test_a_warm_up_longer_than_the_ring_loses_no_frame(warmup_s, lag_s, amf):
    """The warm-up's frames wait in the ring until the first model answers them. A warm-up of more frames than the
    ring holds before a model (learn_cap, or the lag's frames) lost its first frames: 20 s at 200 Hz with
    auto_max_frames 2000 (as 20 s at 1 kHz with the default 20,000), or 4 lags of 5 s, left 2000 of 9000 frames
    unanswered. The warm-up is now what the ring holds, echoed beside the one given."""
    fs = 200.0
    t, y = _signal(9000, fs)
    options = AnalysisOptions.create(angle_unit="rad", processing={"auto_max_frames": amf})
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, warmup_s=warmup_s, lag_s=lag_s, options=options),
                           learn_inline=False)
    events = []
    for i in range(0, 9000, 50):
        events += proc.push(t[i:i + 50], y[i:i + 50])
        if proc.pending is not None:  # a learning step on a thread, done by the next message
            job = proc.pending
            events += proc.adopt(job, job.run())
    events += proc.stop()
    s = proc.summary()
    assert s["unanswered"] == 0 and s["frames_out"] == 9000
    np.testing.assert_allclose(_cat(_frames(events), "time"), t, rtol=0, atol=1e-9)
    applied = proc.applied()
    assert applied["warmup_s_given"] == warmup_s and applied["warmup_frames"] <= proc.ring.cap
    assert applied["warmup_s"] == applied["warmup_frames"] / fs < max(warmup_s, 4 * lag_s)


def test_every_frame_is_answered_once_in_order_with_units_and_conventions():
    fs = 120.0
    t, y = _signal(1500, fs)
    rad = _frames(_run(StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(
        angle_unit="rad"))), t, y, per=3))
    phi = np.degrees(np.column_stack([y[:, 0], y[:, 1] - y[:, 0], y[:, 2] - y[:, 1]]))
    deg = _frames(_run(StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(
        angle_unit="deg", convention="relative"))), t, phi, per=3))
    np.testing.assert_allclose(_cat(rad, "time"), t, rtol=0, atol=1e-12)
    # the same numbers (the end's finite smoother at large λ is good to about 1e-7 of its values)
    np.testing.assert_allclose(np.concatenate([f.record for f in deg]), np.concatenate([f.record for f in rad]),
                               rtol=1e-6, atol=1e-6)
    edge = np.concatenate([f.get("kinematics", "edge") for f in rad])
    assert edge[0] == 1 and edge[-1] == 1 and not edge[300:-300].any()


def test_gaps_restarts_duplicates_and_bad_frames_are_all_said():
    fs = 100.0
    t, y = _signal(900, fs)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    keep = np.ones(900, dtype=bool)
    keep[400:403] = False  # a 30 ms gap: interpolated
    keep[600:640] = False  # 0.4 s: longer than max_gap_s, a restart
    tt, yy = t[keep], y[keep].copy()
    yy[100, 1] = np.nan  # a bad value: refused (then a 1-frame gap)
    events = []
    for i in range(tt.shape[0]):
        events += proc.push(tt[i:i + 1], yy[i:i + 1])
        if i == 200:
            events += proc.push(tt[i:i + 1], yy[i:i + 1])  # an exact repeat: dropped
        if i == 700:
            # time going back: a restart, and the next frame, 50 frames on, a restart again (a gap of 0.5 s);
            # the one frame between them is too few to smooth, and is said to be unanswered
            events += proc.push(tt[i - 50:i - 49], yy[i - 50:i - 49])
    events += proc.stop()
    kinds = [e.kind for e in events if isinstance(e, Notice)]
    refusals = [e for e in events if isinstance(e, Refusal)]
    assert kinds.count("gap") == 2 and kinds.count("restart") == 3 and kinds.count("duplicate") == 1
    assert kinds.count("unanswered") == 1
    assert len(refusals) == 1 and refusals[0].frame == 100 and refusals[0].path == ("theta", 0, 1)
    frames = _frames(events)
    times = _cat(frames, "time")
    interp = np.concatenate([f.get("kinematics", "interpolated") for f in frames])
    assert set(np.round(times[interp == 1] * fs).astype(int)) == {100, 400, 401, 402}
    s = proc.summary()
    assert s["frames_out"] + s["unanswered"] == s["frames_in"] - s["refused"] - s["duplicates_dropped"] + 4
    assert s["frames_out"] == sum(f.n for f in frames) and s["restarts"] == 3 and s["unanswered"] == 1
    # the restart after the long gap ends the first segment with end-of-record processing (edge)
    edge = np.concatenate([f.get("kinematics", "edge") for f in frames])
    before = np.flatnonzero(np.isclose(times, t[599]))
    assert before.size and edge[before[0]] == 1


def test_memory_per_stream_does_not_grow_with_the_recording(monkeypatch):
    """The window ring keeps its size, and what the summary remembers is capped (here at 3)."""
    import hns_core.streaming as streaming

    monkeypatch.setattr(streaming, "MAX_RECORDED_EVENTS", 3)
    fs = 200.0
    t, y = _signal(200 * 60, fs)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")))
    sizes = []
    for start in range(0, t.shape[0], 2000):
        keep = np.ones(2000, dtype=bool)
        keep[1000:1002] = False  # a gap in every piece: the list of gaps is capped too
        proc.push(t[start:start + 2000][keep], y[start:start + 2000][keep])
        sizes.append(proc.ring.buf.nbytes)
    assert len(set(sizes[2:])) == 1 and proc.ring.cap <= proc.learn_cap + 4 * proc.model.window
    assert len(proc.history) == 3 and len(proc.gaps) == 3 and proc.summary()["gaps"] == 6


@pytest.mark.parametrize("kw, path", [
    ({"lag_s": 0.001}, ("lag_s",)), ({"sample_rate_hz": -3}, ("sample_rate_hz",)),
    ({"base_motion": "wobbly"}, ("base_motion",)), ({"warmup_s": 1e6}, ("warmup_s",)),
])
def test_config_refusals_name_their_field(kw, path):
    args = {"sample_rate_hz": 100.0, "options": AnalysisOptions(), **kw}
    with pytest.raises(ProcessingError) as e:
        StreamConfig.create(**args)
    assert e.value.faults[0].path == path


@pytest.mark.parametrize("field, value", [("filter", "butterworth"), ("resample", "always"),
                                          ("derivative", "spline"), ("sample_rate_hz", 100.0)])
def test_processing_a_stream_cannot_honour_is_refused(field, value):
    with pytest.raises(ProcessingError) as e:
        StreamConfig.create(sample_rate_hz=100.0, options=AnalysisOptions(processing=ProcessingSpec(**{field: value})))
    assert e.value.faults[0].path == ("processing", field)


# --- the band: F_sd ---------------------------------------------------------------------------

def _learnt(fs, lag, seed=0, n=1200, lam=None):
    from hns_core.streaming import learn

    t, y = _signal(n, fs, seed)
    spec = ProcessingSpec() if lam is None else ProcessingSpec(whittaker_lambda=lam)
    return learn(y, fs, spec, lag, ("θ1", "θ2", "θ3"), n - 1), y


def _ar1(n, phi, sd, rng, size):
    """(size, n) AR(1) series of marginal sd ``sd``, started stationary."""
    e = rng.normal(0, sd * math.sqrt(1 - phi * phi), (size, n))
    e[:, 0] = rng.normal(0, sd, size)
    from scipy import signal as sg

    zi = (phi * e[:, :1])
    out, _ = sg.lfilter([1.0], [1.0, -phi], e[:, 1:], axis=1, zi=zi)
    return np.concatenate([e[:, :1], out], axis=1)


@pytest.mark.parametrize("colour", ["white", "ar1"])
def test_band_noise_part_is_the_taps_quadratic_form(colour, monkeypatch):
    """The noise part's covariance of θ, θ̇, θ̈ (a quadratic form of the fixed-lag taps, forecast folded in) is
    the spread of the taps applied to noise drawn from the fitted spectrum: Monte Carlo, 4000 windows,
    ratio of the sds 0.85–1.15 for every output of every channel."""
    from hns_core.streaming import band_model
    from hns_core.uncertainty.spectra import NoiseSpectrum

    fs, lag = 100.0, 5
    model, y = _learnt(fs, lag)
    rng = np.random.default_rng(3)
    if colour == "white":
        spectra = [NoiseSpectrum(fs, 0.004 ** 2) for _ in range(3)]
    else:  # an AR(1) of 15 Hz corner, above the smoothing's cutoff as the estimator's model asks
        spectra = [NoiseSpectrum(fs, 0.001 ** 2, "ar1", 0.003 ** 2, 15.0) for _ in range(3)]
    # the band for these spectra: the estimator's fit replaced by them
    import hns_core.uncertainty.noise as noise_mod
    from hns_core.kinematics.whittaker import whittaker_stage

    real = noise_mod._estimate

    def fixed(raw, smoothed, ops, fs_, amf, names):
        est, _, _ = real(raw, smoothed, ops, fs_, amf, names)
        for e, sp in zip(est, spectra):
            e.spectrum = sp
        return est, np.eye(len(ops)), {}

    monkeypatch.setattr(noise_mod, "_estimate", fixed)
    smoothed = whittaker_stage(y, fs, ProcessingSpec(), [], "test", ("θ1", "θ2", "θ3"))[0]
    o = [output_filters(smoother_impulse(c.lam, c.order), fs) for c in model.channels]
    band = band_model(model, y, smoothed, fs, ProcessingSpec(), lag, o, [1.0, 1.0, 1.0])
    G = model.stacked
    W = G.shape[2]
    draws = 4000
    for j in range(3):
        e = (rng.normal(0, 0.004, (draws, W)) if colour == "white"
             else rng.normal(0, 0.001, (draws, W)) + _ar1(W, math.exp(-2 * math.pi * 15.0 / fs), 0.003, rng, draws))
        z = e @ G[j].T  # (draws, 3)
        for d, i in ((0, j), (1, 3 + j), (2, 6 + j)):
            ratio = math.sqrt(band.noise[i, i]) / z[:, d].std()
            assert 0.85 <= ratio <= 1.15, (colour, j, d, ratio)
    # and the cross covariance of θ and θ̈ of one channel (a quadratic form too)
    z = rng.normal(0, 0.004, (draws, W)) @ G[0].T if colour == "white" else None
    if z is not None:
        want = np.cov(z.T)[0, 2]
        assert abs(band.noise[0, 6] - want) <= 0.15 * math.sqrt(band.noise[0, 0] * band.noise[6, 6])


def test_band_lag_part_is_zero_once_the_lag_covers_the_reach_and_grows_as_it_shrinks():
    """On a motion the forecast cannot know ahead (low-passed random, 2.5 Hz), the lag part is zero once the lag
    covers the smoother's reach and grows as the lag shrinks, for every angle."""
    from scipy import signal as sg

    from hns_core.streaming import learn

    fs = 100.0
    lam = float(lambda_for(5.0, fs, 4))
    R = (smoother_impulse(lam, 4).shape[0] - 1) // 2
    rng = np.random.default_rng(11)
    motion = sg.sosfiltfilt(sg.butter(4, 2.5, fs=fs, output="sos"), rng.normal(size=(1500, 3)), axis=0)
    y = 0.3 * motion / motion.std(axis=0) + rng.normal(0, 0.004, motion.shape)
    sds, totals = [], []
    for lag in (R + 3, 20, 10, 5):
        model = learn(y, fs, ProcessingSpec(whittaker_lambda=lam), lag, ("θ1", "θ2", "θ3"), 1499)
        band = model.band
        assert band is not None
        sds.append([math.sqrt(band.lag[6 + j, 6 + j]) for j in range(3)])
        totals.append([math.sqrt(band.lag[6 + j, 6 + j] + band.noise[6 + j, 6 + j]) for j in range(3)])
        if lag > R:
            assert not band.lag.any()
            assert all(c["future_frames"] == 0 for c in band.echo["lag"]["channels"])
    sds = np.array(sds)
    # a shorter lag, a wider band (θ̈); the lag part itself is the difference of the forecast's whole error and the
    # noise's share of it, so at the shortest lags (where both are large) it need not grow at every step
    assert (sds[1:] > 0).all() and (np.diff(np.array(totals), axis=0) > 0).all(), (sds, totals)


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("springs", [False, True])
def test_band_rows_in_floats_are_the_offline_linearisation(model, moving, springs):
    """FrameDynamics.rows_one and regressor_one (plain floats, per frame) are the offline band's C(t)
    (equations.linearisation_from and the mass matrix) and joint-torque regressor, springs and a moving base
    included; the rows are F's derivatives (central differences of FrameDynamics.one); the per-frame variances
    (sd_one, two products) are sd_many's and the quadratic forms written out."""
    from hns_core import equations as eq
    from hns_core.uncertainty import _coefficients

    subject = Subject.create(height=1.8, mass=80, **({"stiffness": [300.0, 120.0, 40.0]} if springs else {}))
    fd = FrameDynamics(AnalysisOptions(subject=subject, model=model))
    assert fd.subject_slow == springs  # springs: their term's columns are added in numpy (the vectorised path)
    n = 12
    th, thd, thdd = RNG.normal(0, 0.6, (n, 3)), RNG.normal(0, 2, (n, 3)), RNG.normal(0, 20, (n, 3))
    acc = RNG.normal(0, 3, (n, 2)) if moving else None
    D = 11 if moving else 9
    s, c = np.sin(th), np.cos(th)
    want = _coefficients(subject, th, thd, thdd, acc, model == "linear", fd.M0, s, c, np.zeros((n, 3, D)),
                         eq.pair_trig(s, c))
    Y = (eq.linear_regressor_from(th, thdd, subject.gravity, acc) if model == "linear" else
         eq.regressor_from(s, c, thd, thdd, subject.gravity, acc))
    factor = RNG.normal(size=(D, D - 2))
    many = fd.sd_many(th, thd, thdd, acc, factor)
    fmap = fd.frame_map(factor)
    T = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [0, 1, 1], [0, 0, 1.0]])
    sub = fd.subject_variances(th, thd, thdd, acc)
    for i in range(n):
        ax, ay = (0.0, 0.0) if acc is None else acc[i]
        rows = np.array(fd.rows_one(th[i], thd[i], thdd[i], ax, ay, moving)).reshape(3, D)
        np.testing.assert_allclose(rows, want[i], rtol=1e-12, atol=1e-9)
        reg = fd.regressor_one(th[i], thd[i], thdd[i], ax, ay, moving)
        np.testing.assert_allclose(np.array(reg).reshape(3, 9), Y[i], rtol=1e-12, atol=1e-12)
        noise = np.diag(T @ rows @ factor @ factor.T @ rows.T @ T.T)
        np.testing.assert_allclose(many[i] ** 2, noise + sub[i], rtol=1e-10)
        if not springs:
            Ds = Y[i] @ fd.subject_factor
            np.testing.assert_allclose(sub[i], np.diag(T @ Ds @ Ds.T @ T.T), rtol=1e-10)
            np.testing.assert_allclose(fd.sd_one(rows.ravel().tolist() + reg, fmap), many[i], rtol=1e-12)
    # the rows against central differences of F itself
    i, h = 3, 1e-6
    x = np.concatenate([th[i], thd[i], thdd[i]] + ([] if acc is None else [acc[i]]))

    def F(x):
        return np.array(fd.one(x[0:3], x[3:6], x[6:9], *(x[9:11] if moving else (0.0, 0.0)))[:3])

    num = np.stack([(F(x + h * e) - F(x - h * e)) / (2 * h) for e in np.eye(D)], axis=1)
    np.testing.assert_allclose(np.array(fd.rows_one(th[i], thd[i], thdd[i], *(acc[i] if moving else (0.0, 0.0)),
                                                    moving)).reshape(3, D), num, rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("springs", [False, True])
def test_streamed_subject_part_is_the_offline_one(springs):
    """The stream's subject part per frame is the offline band's (hns_core.uncertainty.estimate's subject part)
    on the same kinematics, for F and the joint moments; a subject given whole (sd 0) has none."""
    from hns_core import uncertainty

    subject = Subject.create(height=1.8, mass=80, **({"stiffness": [300.0, 120.0, 40.0]} if springs else {}))
    t, y = _signal(600, 100.0)
    k = process(t, y)
    u = uncertainty.estimate(k, subject)
    fd = FrameDynamics(AnalysisOptions(subject=subject))
    got = np.sqrt(fd.subject_variances(np.asarray(k.theta), np.asarray(k.theta_dot), np.asarray(k.theta_ddot), None))
    np.testing.assert_allclose(got[:, :3], u.parts["subject"]["F"], rtol=1e-9)
    np.testing.assert_allclose(got[:, 3:], u.parts["subject"]["joint_moments"], rtol=1e-9)
    assert (got > 0).all()
    whole = Subject.create(**{key: subject.as_dict()[key] for key in ("height", "mass", "trunk", "neck", "head")})
    assert FrameDynamics(AnalysisOptions(subject=whole)).subject_variances(k.theta, k.theta_dot, k.theta_ddot,
                                                                          None) is None


def test_streamed_noise_part_against_a_monte_carlo_of_the_stream():
    """The whole stream, 40 realisations of white noise on one motion (λ given, lag beyond the reach, so the
    estimator is the same linear map each time): the spread of F across realisations against the streamed
    F_sd (the noise part; no lag part there), median ratio over interior frames and forces 0.85–1.15."""
    fs = 100.0
    lam = float(lambda_for(5.0, fs, 4))
    R = (smoother_impulse(lam, 4).shape[0] - 1) // 2
    measured = Subject.create(**{key: Subject.default().as_dict()[key] for key in ("height", "mass", "trunk", "neck",
                                                                                 "head")})  # no subject part
    opts = AnalysisOptions(processing=ProcessingSpec(whittaker_lambda=lam), angle_unit="rad", subject=measured)
    cfg = StreamConfig.create(sample_rate_hz=fs, lag_s=(R + 3) / fs, options=opts)
    t, clean = _signal(1000, fs, noise=0.0)
    Fs, sds = [], []
    for r in range(40):
        y = clean + np.random.default_rng(100 + r).normal(0, 0.004, clean.shape)
        frames = _frames(_run(StreamProcessor(cfg), t, y, per=50))
        Fs.append(_cat(frames, "F"))
        sds.append(np.concatenate([f.block(("F1_sd",), ("F2_sd",), ("F3_sd",)) for f in frames]))
    inner = slice(2 * R + 10, t.shape[0] - 2 * R - 10)
    spread = np.array(Fs)[:, inner].std(axis=0, ddof=1)
    band = np.sqrt((np.array(sds)[:, inner] ** 2).mean(axis=0))
    ratio = float(np.median(band / spread))
    assert 0.85 <= ratio <= 1.15, ratio


def test_the_band_is_in_the_record_and_omit_leaves_it_out():
    fs = 100.0
    t, y = _signal(800, fs)
    cfg = StreamConfig.create(sample_rate_hz=fs, lag_s=0.1, options=AnalysisOptions(angle_unit="rad"))
    proc = StreamProcessor(cfg)
    frames = _frames(_run(proc, t, y))
    names = [c.name for c in frames[0].columns]
    for name in ("F1_sd_Nm", "F2_sd_Nm", "F3_sd_Nm", "moment_lumbosacral_sd_Nm", "moment_cervicothoracic_sd_Nm",
                 "moment_craniocervical_sd_Nm"):
        assert name in names
    assert names.index("F1_sd_Nm") == names.index("F3_Nm") + 1  # the tables' order, as the CSV's
    sd = np.concatenate([f.block(("F1_sd",), ("F2_sd",), ("F3_sd",), ("joint_moments_sd", "lumbosacral"),
                                 ("joint_moments_sd", "cervicothoracic"), ("joint_moments_sd", "craniocervical"))
                         for f in frames])
    assert np.isfinite(sd).all() and (sd > 0).all()
    np.testing.assert_allclose(sd[:, 5], sd[:, 2])  # the craniocervical moment is F3
    echo = proc.applied()["uncertainty"]
    assert echo["parts"] == ["noise", "lag", "subject"] and echo["includes"] and echo["excludes"]
    assert echo["subject"]["parameters"]  # the spreads used, with their sources (the offline echo's)
    assert echo["current"]["noise"]["channels"][0]["model"] in ("white", "ar1", "ar2")
    omitted = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, lag_s=0.1, options=AnalysisOptions(
        angle_unit="rad", omit=("uncertainty",))))
    frames = _frames(_run(omitted, t, y))
    assert not any("_sd_" in c.name for c in frames[0].columns)
    assert omitted.model.band is None and omitted.applied()["uncertainty"] is None


def test_a_subject_with_springs_streams_its_band_by_the_vectorised_path():
    """Springs make the subject part's extra columns the offline code's (numpy): frames then go the vectorised
    way, and F_sd² is the subject part's variance (on the answered kinematics) plus the noise and lag parts'."""
    subject = Subject.create(height=1.8, mass=80, stiffness=[300.0, 120.0, 40.0])
    fs = 100.0
    t, y = _signal(700, fs)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, lag_s=0.1, options=AnalysisOptions(
        angle_unit="rad", subject=subject)))
    assert not proc.one_path
    frames = _frames(_run(proc, t, y))
    f = frames[-2]  # frames of the last model (answered before the stop's end-of-record frames)
    th, thd, thdd = (f.kinematics(k) for k in ("theta", "theta_dot", "theta_ddot"))
    sd = f.block(("F1_sd",), ("F2_sd",), ("F3_sd",))
    sub = proc.dynamics.subject_variances(th, thd, thdd, None)[:, :3]
    noise = proc.dynamics.sd_many(th, thd, thdd, None, proc.model.band.factor) ** 2 - \
        proc.dynamics.subject_variances(th, thd, thdd, None)
    np.testing.assert_allclose(sd ** 2, sub + noise[:, :3], rtol=1e-9)
    assert (sub > 0).all() and (noise > 0).all()


@pytest.mark.parametrize("fs, warmup_s", [(100_000.0, 60.0), (20_000.0, 2.0)])
def test_a_streams_memory_is_bounded_whatever_its_rate_and_warm_up(fs, warmup_s):
    """The ring holds two learning windows of every channel: 100 kHz with warmup_s 60 and auto_max_frames 10M (all
    legal) kept 6M frames, 384 MB a stream (times HNS_MAX_STREAMS). The learning window is at most
    MAX_LEARN_FRAMES, and the warm-up at most that (the ring's own bound), echoed."""
    from hns_core.streaming import MAX_LEARN_FRAMES

    options = AnalysisOptions.create(angle_unit="rad", processing={"auto_max_frames": 10_000_000})
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, warmup_s=warmup_s, options=options))
    assert proc.learn_cap == MAX_LEARN_FRAMES < 20.0 * fs
    assert proc.ring.buf.nbytes <= 2 * (MAX_LEARN_FRAMES + 1000) * 4 * 8 <= 13 * 2 ** 20
    applied = proc.applied()
    assert applied["warmup_frames"] <= MAX_LEARN_FRAMES and applied["warmup_s_given"] == warmup_s
    # a stream below the cap keeps its 20 s
    low = StreamProcessor(StreamConfig.create(sample_rate_hz=1000.0, options=options))
    assert low.learn_cap == 20_000

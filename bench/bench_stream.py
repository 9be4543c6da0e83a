"""Live streams: fixed-lag accuracy against the offline default, and the server's latency under load.

Sections (``--sections a,b``; default all):

* ``matrix``: the issue-10 matrix at 100 and 200 Hz (bench/mocap_signals.py: brisk and fast motion;
  white, wobble and marker noise), each recording pushed frame by frame through
  :class:`hns_core.streaming.StreamProcessor` at lags 0.2, 0.1 and 0.05 s, scored as the offline
  default on the same samples: interior RMS error of the worst force, % of its peak, over
  [2 s warm-up, end − 1 s], mean over seeds. Beside it the plain alternative: a sliding-window
  Whittaker smoother (2 s window, natural ends) at the offline default's λ, read ``lag`` before its
  newest sample. Targets: within 1.5×, 3× and 5× of the offline default (+0.5 point).
* ``sweep``: the ratio to the offline default against the lag (mean and worst over the matrix), for
  the table and the plot of docs/streaming.md (``--plot FILE.svg`` writes the plot).
* ``other``: signals outside the matrix: a broadband motion (40 random sines up to 3 Hz, falling
  spectrum), minimum-jerk movements between random postures with rests, and the video benchmark's
  Kinovea movements at 30 and 60 fps (0.3° noise, times rounded to 1 ms).
* ``calibration``: the band, F ± 1.96·F_sd, against the truth on the same matrix at lags 0.2, 0.1 and
  0.05 s: coverage and sharpness (RMS F_sd over RMS error), frames [2 s, end − 1 s], all forces pooled,
  beside the offline band's (noise and smoothing parts) on the same samples and frames. Targets, the
  offline band's (issue 17): coverage 0.90–0.98 with white noise, 0.85–0.98 otherwise; sharpness ≤ 1.5.
* ``cost``: the processor's cost per frame in-process (one frame per push, the live path), with the band
  and without it (omit "uncertainty") interleaved, a relearning step, and the memory per stream.
* ``latency``: a real server and N concurrent WebSocket streams at R Hz (default 64 × 200 Hz, one frame
  per message, binary, then JSON, each on the server's ASGI path and then its direct path): p50/p99/max
  from a frame's arrival to its answer (the steady state, and between relearnings), the worker's CPU per
  frame, the load generator's CPU (bench/stream_load.py says how it runs). Not in the default set.

Run from the project root::

    .venv/bin/python bench/bench_stream.py                   # matrix, sweep, other, calibration, cost (4 seeds)
    .venv/bin/python bench/bench_stream.py --sections calibration
    .venv/bin/python bench/bench_stream.py --quick           # 2 seeds
    .venv/bin/python bench/bench_stream.py --sections latency --streams 64 --rate 200 --seconds 20
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_differentiation as video
import mocap_signals as ms

from hns_core.analysis import AnalysisOptions
from hns_core.kinematics import process
from hns_core.streaming import Frames, StreamConfig, StreamProcessor

DEG = np.pi / 180.0
WARMUP_S = 2.0
LAGS = (0.2, 0.1, 0.05)
FACTORS = {0.2: 1.5, 0.1: 3.0, 0.05: 5.0}
PLAIN_WINDOW_S = 2.0
SWEEP_LAGS = (0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5)


def score(truth, t, th, thd, thdd) -> float:
    """Interior RMS error of the worst force, % of its peak, over [warm-up, end − 1 s]."""
    m = (t >= WARMUP_S - 1e-9) & (t <= t[-1] - ms.INTERIOR_MARGIN_S + 1e-9)
    F_true = ms.forces(*truth(t[m]))
    F = ms.forces(th[m], thd[m], thdd[m])
    return float(np.max(100 * np.sqrt(((F - F_true) ** 2).mean(0)) / np.abs(F_true).max(0)))


def stream(t: np.ndarray, y: np.ndarray, fs: float, lag_s: float, per: int = 1):
    """Every frame through a StreamProcessor (``per`` frames per push): time, θ, θ̇, θ̈."""
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, lag_s=lag_s,
                                               options=AnalysisOptions(angle_unit="rad")))
    out = []
    for i in range(0, t.shape[0], per):
        out += [e for e in proc.push(t[i:i + per], y[i:i + per]) if isinstance(e, Frames)]
    out += [e for e in proc.stop() if isinstance(e, Frames)]
    cat = {k: np.concatenate([f.kinematics(k) for f in out]) for k in ("theta", "theta_dot", "theta_ddot")}
    return np.concatenate([f.time for f in out]), cat["theta"], cat["theta_dot"], cat["theta_ddot"], proc


def plain(y: np.ndarray, fs: float, lag_s: float, lam, order) -> tuple[np.ndarray, ...]:
    """The sliding-window Whittaker smoother (natural ends) at the given λ, read ``lag`` before the
    window's newest sample: one FIR per angle (the rows of the window's smoother matrix)."""
    W = int(round(PLAIN_WINDOW_S * fs))
    L = int(round(lag_s * fs))
    n = y.shape[0]
    out = np.full((3, n, 3), np.nan)
    for j in range(3):
        D = np.diff(np.eye(W), n=int(order[j]), axis=0)
        S = np.linalg.solve(np.eye(W) + float(lam[j]) * D.T @ D, np.eye(W))
        c = W - 1 - L
        rows = S[c - 2:c + 3]
        d1, d2 = (np.array([1, -8, 0, 8, -1]) / 12.0, np.array([-1, 16, -30, 16, -1]) / 12.0)
        G = np.stack([rows[2], d1 @ rows * fs, d2 @ rows * fs * fs])
        for d in range(3):
            e = signal.lfilter(G[d][::-1], [1.0], y[:, j])
            out[d, :n - L, j] = e[L:]
    return out[0], out[1], out[2]


def matrix_rows(seeds, lags=LAGS, with_plain=True):
    rows = []
    for motion, noise, fs in ms.MATRIX:
        if fs not in (100.0, 200.0):
            continue
        r = {"off": [], **{("s", L): [] for L in lags}, **{("p", L): [] for L in lags}}
        for seed in seeds:
            mv, t, y = ms.recording(motion, noise, fs, seed)
            k = process(t, y)
            r["off"].append(score(mv, k.time, k.theta, k.theta_dot, k.theta_ddot))
            lam, order = k.applied["filter"]["lambda"], k.applied["filter"]["order"]
            for L in lags:
                tt, th, thd, thdd, _ = stream(t, y, fs, L)
                r[("s", L)].append(score(mv, tt, th, thd, thdd))
                if with_plain:
                    r[("p", L)].append(score(mv, t, *plain(y, fs, L, lam, order)))
        rows.append((motion, noise, fs, {key: float(np.mean(v)) if v else np.nan for key, v in r.items()}))
    return rows


def section_matrix(seeds) -> None:
    print(f"\n## The issue-10 matrix at 100 and 200 Hz ({len(seeds)} seeds; interior RMS error of the worst force, "
          f"% of its peak, after a {WARMUP_S:g} s warm-up; ratio to the offline default in brackets)\n")
    head = " | ".join(f"stream {L:g} s | plain {L:g} s | target {L:g} s" for L in LAGS)
    print(f"| motion | noise | Hz | offline % | {head} | pass |")
    print("|---|---|---:|---:|" + "---:|" * (3 * len(LAGS)) + "---|")
    passed = 0
    rows = matrix_rows(seeds)
    for motion, noise, fs, r in rows:
        cells, ok_all = [], True
        for L in LAGS:
            s_, p_ = r[("s", L)], r[("p", L)]
            target = FACTORS[L] * r["off"] + 0.5
            ok = s_ <= target
            ok_all &= ok
            cells += [f"{s_:.3g} ({s_ / r['off']:.2f}){'' if ok else ' ✗'}", f"{p_:.3g} ({p_ / r['off']:.2f})",
                      f"{target:.3g}"]
        passed += ok_all
        print(f"| {motion} | {noise} | {fs:g} | {r['off']:.3g} | " + " | ".join(cells) +
              f" | {'pass' if ok_all else 'FAIL'} |")
    for L in LAGS:
        rs = [r[("s", L)] / r["off"] for *_, r in rows]
        rp = [r[("p", L)] / r["off"] for *_, r in rows]
        print(f"\nlag {L:g} s: stream {min(rs):.2f}–{max(rs):.2f}× the offline default, plain sliding window "
              f"{min(rp):.2f}–{max(rp):.2f}×", end="")
    print(f"\n\n{passed} of {len(rows)} cases within every target (1.5×, 3×, 5× the offline default + 0.5 point).")


def section_sweep(seeds, plot: str | None) -> None:
    print(f"\n## Accuracy against the lag ({len(seeds)} seeds; ratio of the worst-force RMS error to the offline "
          "default's, over the 12 cases)\n")
    rows = matrix_rows(seeds, SWEEP_LAGS)
    print("| lag (s) | stream: mean ratio | stream: worst | plain: mean ratio | plain: worst | worst excess over "
          "the offline default (points) |")
    print("|---:|---:|---:|---:|---:|---:|")
    curves = {"s_mean": [], "s_max": [], "p_mean": [], "p_max": []}
    for L in SWEEP_LAGS:
        rs = np.array([r[("s", L)] / r["off"] for *_, r in rows])
        rp = np.array([r[("p", L)] / r["off"] for *_, r in rows])
        excess = max(r[("s", L)] - r["off"] for *_, r in rows)
        for key, v in (("s_mean", rs.mean()), ("s_max", rs.max()), ("p_mean", rp.mean()), ("p_max", rp.max())):
            curves[key].append(float(v))
        print(f"| {L:g} | {rs.mean():.2f} | {rs.max():.2f} | {rp.mean():.2f} | {rp.max():.2f} | {excess:.2f} |")
    if plot:
        Path(plot).write_text(_svg(SWEEP_LAGS, curves), encoding="utf-8")
        print(f"\n(plot written to {plot})")


def _svg(lags, curves) -> str:
    """A small log-log line plot of the ratio against the lag, drawn by hand (no plotting library)."""
    W, H, ml, mr, mt, mb = 640, 400, 70, 20, 30, 55
    x0, x1 = np.log10(0.025), np.log10(0.6)
    y0, y1 = 0.0, np.log10(max(max(curves["p_max"]), 20.0))

    def X(v):
        return ml + (np.log10(v) - x0) / (x1 - x0) * (W - ml - mr)

    def Y(v):
        return H - mb - (np.log10(v) - y0) / (y1 - y0) * (H - mt - mb)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" '
           'font-family="sans-serif" font-size="12">', f'<rect width="{W}" height="{H}" fill="white"/>']
    for v in (1, 2, 5, 10, 20, 50):
        if v <= 10 ** y1:
            out.append(f'<line x1="{ml}" x2="{W - mr}" y1="{Y(v):.1f}" y2="{Y(v):.1f}" stroke="#ddd"/>'
                       f'<text x="{ml - 8}" y="{Y(v) + 4:.1f}" text-anchor="end">{v}×</text>')
    for v in lags:
        out.append(f'<line x1="{X(v):.1f}" x2="{X(v):.1f}" y1="{mt}" y2="{H - mb}" stroke="#eee"/>'
                   f'<text x="{X(v):.1f}" y="{H - mb + 16}" text-anchor="middle">{v:g}</text>')
    out.append(f'<text x="{(ml + W - mr) / 2}" y="{H - 12}" text-anchor="middle">lag (s)</text>')
    out.append(f'<text x="16" y="{(mt + H - mb) / 2}" transform="rotate(-90 16 {(mt + H - mb) / 2})" '
               'text-anchor="middle">error / offline default\'s</text>')
    targets = [(0.05, 5.0), (0.1, 3.0), (0.2, 1.5)]
    for lag, f in targets:
        out.append(f'<circle cx="{X(lag):.1f}" cy="{Y(f):.1f}" r="5" fill="none" stroke="#c00"/>')
    style = {"s_mean": ("#1f5fbf", ""), "s_max": ("#1f5fbf", ' stroke-dasharray="5 4"'),
             "p_mean": ("#888", ""), "p_max": ("#888", ' stroke-dasharray="5 4"')}
    for key, (color, dash) in style.items():
        pts = " ".join(f"{X(L):.1f},{Y(v):.1f}" for L, v in zip(lags, curves[key]))
        out.append(f'<polyline points="{pts}" fill="none" stroke="{color}" stroke-width="2"{dash}/>')
    legend = [("fixed-lag estimator, mean", "#1f5fbf", ""), ("fixed-lag estimator, worst case", "#1f5fbf", "5 4"),
              ("plain sliding window, mean", "#888", ""), ("plain sliding window, worst case", "#888", "5 4"),
              ("target (lag 0.05, 0.1, 0.2 s)", "#c00", None)]
    for i, (label, color, dash) in enumerate(legend):
        y = mt + 8 + 16 * i
        if dash is None:
            out.append(f'<circle cx="{W - 250}" cy="{y}" r="5" fill="none" stroke="{color}"/>')
        else:
            out.append(f'<line x1="{W - 262}" x2="{W - 238}" y1="{y}" y2="{y}" stroke="{color}" stroke-width="2"'
                       + (f' stroke-dasharray="{dash}"' if dash else "") + "/>")
        out.append(f'<text x="{W - 230}" y="{y + 4}">{label}</text>')
    out.append("</svg>\n")
    return "\n".join(out)


# --- signals outside the matrix -------------------------------------------------------------------

def multisine(seed: int, fmax: float = 3.0, n: int = 40):
    """A broadband motion: n sines per angle, frequencies uniform in 0.05–fmax Hz, Rayleigh amplitudes
    falling as 1/(1 + f²), scaled to 10°, 20°, 30° RMS·√2."""
    r = np.random.default_rng(seed)
    f = r.uniform(0.05, fmax, (3, n))
    ph = r.uniform(0, 2 * np.pi, (3, n))
    amp = r.rayleigh(1.0, (3, n)) / (1 + f ** 2)
    amp *= (np.array([10, 20, 30])[:, None] * DEG) / np.sqrt((amp ** 2).sum(1) / 2)[:, None]

    def mv(t):
        w = 2 * np.pi * f[None]
        arg = w * np.asarray(t)[:, None, None] + ph[None]
        a = amp[None]
        return (a * np.sin(arg)).sum(-1), (a * w * np.cos(arg)).sum(-1), -(a * w * w * np.sin(arg)).sum(-1)
    return mv


def minimum_jerk(seed: int, duration: float = 12.0):
    """Movements between random postures (quintic minimum-jerk, 0.4–1.5 s each), with rests of 0–1 s."""
    r = np.random.default_rng(seed)
    segs, t0, x = [], 0.0, np.zeros(3)
    while t0 < duration:
        d, rest = r.uniform(0.4, 1.5), r.uniform(0.0, 1.0)
        x1 = r.uniform(-1, 1, 3) * np.array([15, 30, 40]) * DEG
        segs.append((t0, d, x.copy(), x1))
        x, t0 = x1, t0 + d + rest

    def mv(t):
        t = np.asarray(t)
        th, thd, thdd = (np.zeros((t.shape[0], 3)) for _ in range(3))
        for a, d, x0, x1 in segs:
            s = np.clip((t - a) / d, 0, 1)[:, None]
            on = ((t >= a) & (t <= a + d))[:, None]
            th = np.where(t[:, None] >= a, x0 + (x1 - x0) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5), th)
            thd = np.where(on, (x1 - x0) * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / d, thd)
            thdd = np.where(on, (x1 - x0) * (60 * s - 180 * s ** 2 + 120 * s ** 3) / d ** 2, thdd)
        return th, thd, thdd
    return mv


def section_other(seeds) -> None:
    print(f"\n## Outside the matrix ({len(seeds)} seeds; 0.3° white noise; ratio to the offline default in "
          "brackets)\n")
    print("| signal | Hz | offline % | " + " | ".join(f"stream {L:g} s | plain {L:g} s" for L in LAGS) + " |")
    print("|---|---:|---:|" + "---:|" * (2 * len(LAGS)) + "")
    cases = [(name, fs) for name in ("broadband", "minimum jerk") for fs in (30.0, 100.0, 200.0)]
    cases += [("video movement (Kinovea export)", 30.0), ("video movement (Kinovea export)", 60.0)]
    for name, fs in cases:
        r: dict = {}
        for seed in seeds:
            if name.startswith("video"):
                mv = video.reference_movement(seed)
                t, tw, y = video.kinovea_export(mv, fs, 0.3, seed)
                truth = mv
            else:
                truth = multisine(seed) if name == "broadband" else minimum_jerk(seed)
                t = np.arange(int(12 * fs) + 1) / fs
                tw = t
                y = truth(t)[0] + np.random.default_rng(50 + seed).normal(0, 0.3 * DEG, (t.shape[0], 3))
            k = process(tw, y)
            r.setdefault("off", []).append(score(truth, k.time, k.theta, k.theta_dot, k.theta_ddot))
            lam, order = k.applied["filter"]["lambda"], k.applied["filter"]["order"]
            for L in LAGS:
                tt, th, thd, thdd, _ = stream(tw, y, fs, L)
                r.setdefault(("s", L), []).append(score(truth, tt, th, thd, thdd))
                r.setdefault(("p", L), []).append(score(truth, k.time, *plain(y, fs, L, lam, order)))
        off = np.mean(r["off"])
        cells = []
        for L in LAGS:
            s_, p_ = np.mean(r[("s", L)]), np.mean(r[("p", L)])
            mark = "" if s_ <= FACTORS[L] * off + 0.5 else " ✗"
            cells += [f"{s_:.3g} ({s_ / off:.2f}){mark}", f"{p_:.3g} ({p_ / off:.2f})"]
        print(f"| {name} | {fs:g} | {off:.3g} | " + " | ".join(cells) + " |")
    print("\n✗: outside the matrix's target for that lag. Video rows: times rounded to 1 ms as Kinovea writes "
          "them (the stream snaps them to its grid, as the offline default does).")


# --- cost ------------------------------------------------------------------------------------------

def _state_bytes(proc: StreamProcessor) -> int:
    """The arrays a stream holds: its ring (window and learning data) and its model's taps."""
    model = proc.model
    taps = 0 if model is None else sum(c.gains.nbytes + c.ar.nbytes for c in model.channels) + model.stacked.nbytes
    return proc.ring.buf.nbytes + taps


def section_cost() -> None:
    print("\n## Cost in-process (one frame per push: the live path), with the band (F_sd) and without it "
          "(omit: [\"uncertainty\"]), interleaved frame by frame in the same run\n")
    print("| rate | lag (s) | channels | per frame with F_sd: median / p99 (µs) | without: median / p99 (µs) | "
          "difference of medians (µs) | per frame with relearning, mean (µs) | a relearning step with / without "
          "(ms, median) | window (frames) | state per stream (kB) | growth 15 → 30 s (kB) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for fs, lag, base in ((200.0, 0.1, False), (200.0, 0.05, False), (100.0, 0.1, False), (200.0, 0.1, True),
                          (1000.0, 0.1, False)):
        mv, _, _ = ms.recording("brisk", "white", 100.0, 0)
        t = np.arange(int(30 * fs)) / fs
        y = mv(t)[0] + np.random.default_rng(0).normal(0, 0.3 * DEG, (t.shape[0], 3))
        if base:
            y = np.column_stack([y, 0.02 * np.sin(2 * np.pi * 1.8 * t), 0.01 * np.sin(2 * np.pi * 1.8 * t)])
        cfgs = {key: StreamConfig.create(sample_rate_hz=fs, lag_s=lag, options=AnalysisOptions(
            angle_unit="rad", omit=omit), base_motion="channels" if base else "fixed")
            for key, omit in (("with", ()), ("without", ("uncertainty",)))}
        procs = {key: StreamProcessor(cfg) for key, cfg in cfgs.items()}
        per: dict[str, list[float]] = {"with": [], "without": []}
        learn_ms: dict[str, list[float]] = {"with": [], "without": []}
        total = 0.0
        for i in range(t.shape[0]):
            for key in (("with", "without") if i % 2 else ("without", "with")):
                proc = procs[key]
                due = proc.seg_frames + 1 >= proc.next_learn
                t0 = time.perf_counter()
                proc.push(t[i:i + 1], y[i:i + 1])
                dt = time.perf_counter() - t0
                if key == "with":
                    total += dt
                (learn_ms[key].append(dt * 1e3) if due else per[key].append(dt * 1e6))
        proc = procs["with"]
        # memory: the same stream again under tracemalloc, what it allocated between 15 s and 30 s
        again = StreamProcessor(cfgs["with"])
        half = t.shape[0] // 2
        again.push(t[:half], y[:half])
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        for i in range(half, t.shape[0], 50):
            again.push(t[i:i + 50], y[i:i + 50])
        growth = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        p, q = (np.array(per[k][int(10 * fs):]) for k in ("with", "without"))
        print(f"| {fs:g} Hz | {lag:g} | {proc.C} | {np.median(p):.1f} / {np.percentile(p, 99):.1f} | "
              f"{np.median(q):.1f} / {np.percentile(q, 99):.1f} | {np.median(p) - np.median(q):+.1f} | "
              f"{total / t.shape[0] * 1e6:.1f} | {np.median(learn_ms['with']):.1f} / "
              f"{np.median(learn_ms['without']):.1f} | {proc.model.window} | "
              f"{_state_bytes(proc) / 1024:.0f} | {growth / 1024:.1f} |")
    print("\nState per stream: its ring (the window and the learning window, at most 20 s) and its model's taps. "
          "Growth: what tracemalloc saw allocated and still held after the second 15 s of a 30 s stream (the "
          "model's latest taps replace the old ones). The relearning step runs on a thread in the service; inline "
          "here, it is in the mean.")


# --- calibration of the band (F_sd) -----------------------------------------------------------------

CAL_TARGETS = {"white": (0.90, 0.98)}
CAL_TARGET_OTHER = (0.85, 0.98)
CAL_SHARPNESS = 1.5


def _band_scores(err: np.ndarray, sd: np.ndarray) -> tuple[float, float]:
    """Coverage of the truth by ± 1.96 sd, and sharpness (RMS sd over RMS error), pooled."""
    return (float((np.abs(err) <= 1.96 * sd).mean()),
            float(np.sqrt((sd ** 2).mean()) / np.sqrt((err ** 2).mean())))


def _measured_subject():
    """The default subject given whole (every value measured, sd 0): the truth is computed for it, so the band
    scored is the noise and lag parts, as the offline band is scored by its noise and smoothing parts
    (bench_uncertainty.py)."""
    from hns_core.subject import Subject

    d = Subject.default().as_dict()
    return Subject.create(**{key: d[key] for key in ("height", "mass", "trunk", "neck", "head")})


def _calibrate(truth, t, y, fs, lags, pooled, measured, chain) -> None:
    """One recording: the offline band's (noise and smoothing parts) and each lag's streamed band's errors and
    sds over [warm-up, end − 1 s], appended to ``pooled``."""
    from hns_core import uncertainty

    m = (t >= WARMUP_S - 1e-9) & (t <= t[-1] - ms.INTERIOR_MARGIN_S + 1e-9)
    F_true = ms.forces(*truth(t))[m]
    k = process(t, y)
    u = uncertainty.estimate(k, chain.subject)
    F_off = chain.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F
    band = np.sqrt(u.parts["noise"]["F"] ** 2 + u.parts["smoothing"]["F"] ** 2)
    pooled.setdefault("off", []).append((F_off[m] - F_true, band[m]))
    for L in lags:
        proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, lag_s=L, options=AnalysisOptions(
            angle_unit="rad", subject=measured)))
        frames = []
        for i in range(t.shape[0]):
            frames += [e for e in proc.push(t[i:i + 1], y[i:i + 1]) if isinstance(e, Frames)]
        frames += [e for e in proc.stop() if isinstance(e, Frames)]
        F = np.concatenate([f.F for f in frames])
        sd = np.concatenate([f.block(("F1_sd",), ("F2_sd",), ("F3_sd",)) for f in frames])
        assert F.shape[0] == t.shape[0]
        pooled.setdefault(L, []).append((F[m] - F_true, sd[m]))


def _pooled_scores(pooled: dict) -> dict:
    r = {}
    for key, pairs in pooled.items():
        err = np.concatenate([p[0] for p in pairs])
        sd = np.concatenate([p[1] for p in pairs])
        cov, sharp = _band_scores(err, sd)
        r[key] = {"coverage": cov, "sharpness": sharp, "sd_rms": float(np.sqrt((sd ** 2).mean())),
                  "err_rms": float(np.sqrt((err ** 2).mean()))}
    return r


def calibration_rows(seeds, lags=LAGS):
    """Per matrix case at 100 and 200 Hz: the streamed band's coverage and sharpness at each lag and the offline
    band's (noise and smoothing parts, as bench_uncertainty scores it) on the same samples and frames."""
    from hns_core.dynamics import Chain
    from hns_core.subject import Subject

    chain = Chain(Subject.default())
    measured = _measured_subject()
    rows = []
    for motion, noise, fs in ms.MATRIX:
        if fs not in (100.0, 200.0):
            continue
        pooled: dict = {}
        for seed in seeds:
            mv, t, y = ms.recording(motion, noise, fs, seed)
            _calibrate(mv, t, y, fs, lags, pooled, measured, chain)
        rows.append((motion, noise, fs, _pooled_scores(pooled)))
    return rows


def calibration_other_rows(seeds, lags=LAGS):
    """The same outside the matrix: the broadband and minimum-jerk motions of ``other`` with 0.3° white noise."""
    from hns_core.dynamics import Chain
    from hns_core.subject import Subject

    chain = Chain(Subject.default())
    measured = _measured_subject()
    rows = []
    for name in ("broadband", "minimum jerk"):
        for fs in (100.0, 200.0):
            pooled: dict = {}
            for seed in seeds:
                truth = multisine(seed) if name == "broadband" else minimum_jerk(seed)
                t = np.arange(int(12 * fs) + 1) / fs
                y = truth(t)[0] + np.random.default_rng(50 + seed).normal(0, 0.3 * DEG, (t.shape[0], 3))
                _calibrate(truth, t, y, fs, lags, pooled, measured, chain)
            rows.append((name, "white", fs, _pooled_scores(pooled)))
    return rows


def section_calibration(seeds) -> None:
    print(f"\n## Calibration of the streamed band ({len(seeds)} seeds; coverage of the true F by F ± 1.96·F_sd and "
          f"sharpness, RMS F_sd / RMS error; frames [{WARMUP_S:g} s, end − 1 s], all forces pooled; beside it the "
          "offline band, noise and smoothing parts, on the same samples and frames)\n")
    head = " | ".join(f"stream {L:g} s" for L in LAGS)
    print(f"| motion | noise | Hz | target | offline | {head} | RMS error / RMS F_sd at {LAGS[-1]:g} s (N·m) | pass |")
    print("|---|---|---:|---|---:|" + "---:|" * len(LAGS) + "---:|---|")
    rows = calibration_rows(seeds)
    passed = 0
    for motion, noise, fs, r in rows:
        lo, hi = CAL_TARGETS.get(noise, CAL_TARGET_OTHER)
        cells, ok_all = [], True
        for L in LAGS:
            c, sh = r[L]["coverage"], r[L]["sharpness"]
            ok = lo <= c <= hi and sh <= CAL_SHARPNESS
            ok_all &= ok
            cells.append(f"{c:.3f} / {sh:.2f}{'' if ok else ' ✗'}")
        passed += ok_all
        off = r["off"]
        last = r[LAGS[-1]]
        print(f"| {motion} | {noise} | {fs:g} | {lo:.2f}–{hi:.2f}, ≤ {CAL_SHARPNESS:g} | {off['coverage']:.3f} / "
              f"{off['sharpness']:.2f} | " + " | ".join(cells) + f" | {last['err_rms']:.3g} / {last['sd_rms']:.3g} | "
              f"{'pass' if ok_all else 'FAIL'} |")
    for L in LAGS:
        cs = [r[L]["coverage"] for *_, r in rows]
        ss = [r[L]["sharpness"] for *_, r in rows]
        print(f"\nlag {L:g} s: coverage {min(cs):.3f}–{max(cs):.3f}, sharpness {min(ss):.2f}–{max(ss):.2f}", end="")
    cs = [r["off"]["coverage"] for *_, r in rows]
    ss = [r["off"]["sharpness"] for *_, r in rows]
    print(f"\noffline band on the same frames: coverage {min(cs):.3f}–{max(cs):.3f}, sharpness "
          f"{min(ss):.2f}–{max(ss):.2f}")
    print("\nThe band follows the lag's cost (mean over the cases of the RMS error and of the RMS F_sd, each over the "
          "offline default's on the same frames):\n")
    print("| lag (s) | RMS error / offline's | RMS F_sd / offline band's |")
    print("|---:|---:|---:|")
    for L in LAGS:
        e = np.mean([r[L]["err_rms"] / r["off"]["err_rms"] for *_, r in rows])
        b = np.mean([r[L]["sd_rms"] / r["off"]["sd_rms"] for *_, r in rows])
        print(f"| {L:g} | {e:.2f} | {b:.2f} |")
    print(f"\n{passed} of {len(rows)} cases within the offline band's targets at every lag (coverage 0.90–0.98 "
          "white, 0.85–0.98 otherwise; sharpness ≤ 1.5). Cells: coverage / sharpness.")
    print(f"\n### Outside the matrix ({len(seeds)} seeds; 0.3° white noise; the same scores)\n")
    print(f"| signal | Hz | offline | {head} |")
    print("|---|---:|---:|" + "---:|" * len(LAGS))
    for name, _, fs, r in calibration_other_rows(seeds):
        off = r["off"]
        print(f"| {name} | {fs:g} | {off['coverage']:.3f} / {off['sharpness']:.2f} | " +
              " | ".join(f"{r[L]['coverage']:.3f} / {r[L]['sharpness']:.2f}" for L in LAGS) + " |")


SECTIONS = ("matrix", "sweep", "other", "calibration", "cost", "latency")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--sections", default=None, help=f"comma-separated subset of {', '.join(SECTIONS)}")
    ap.add_argument("--plot", default=None, help="write the sweep's plot to this SVG file")
    ap.add_argument("--streams", type=int, default=64, help="latency: concurrent streams")
    ap.add_argument("--rate", type=float, default=200.0, help="latency: frames per second of each stream")
    ap.add_argument("--seconds", type=float, default=20.0, help="latency: length of each stream")
    ap.add_argument("--lag", type=float, default=0.1, help="latency: lag_s of each stream")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds or (2 if args.quick else 4)))
    wanted = (args.sections or "matrix,sweep,other,calibration,cost").split(",")
    print("# bench_stream")
    if "matrix" in wanted:
        section_matrix(seeds)
    if "sweep" in wanted:
        section_sweep(seeds[:2], args.plot)
    if "other" in wanted:
        section_other(seeds)
    if "calibration" in wanted:
        section_calibration(seeds)
    if "cost" in wanted:
        section_cost()
    if "latency" in wanted:
        import stream_load

        stream_load.section_latency(args.streams, args.rate, args.seconds, args.lag)


if __name__ == "__main__":
    main()

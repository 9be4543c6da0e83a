"""The default smoothing at motion-capture rates, against fixed Butterworth cutoffs chosen in hindsight.

For every case of the issue's matrix (bench/mocap_signals.py: brisk and fast motion; white noise,
soft-tissue wobble and coloured marker noise; 100–500 Hz) it prints the interior RMS error of the
worst force (% of its peak, mean over seeds) for the default processing, for GCV alone (the
previous default, ``whittaker_lambda = "gcv"``), for a fixed 6 Hz Butterworth, and for the best
fixed Butterworth cutoff of 2–12 Hz picked knowing the truth in the same run, with the ratio
default / best and the target (within 1.5× + 0.5 percentage point of the best).

Run from the project root::

    .venv/bin/python bench/bench_mocap.py                       # matrix, extra noises, alternatives, cost
    .venv/bin/python bench/bench_mocap.py --quick               # 2 seeds, matrix and cost only
    .venv/bin/python bench/bench_mocap.py --sections matrix     # one section

Sections: ``matrix`` (the issue's matrix), ``extra`` (noise models outside it, and 1000 Hz),
``alternatives`` (the selection rules that were considered, on the matrix and at video rates),
``cost`` (process() on 1000 and 1,000,000 frames, default against GCV alone in the same run).
docs/processing.md quotes the output.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_differentiation as video
import mocap_signals as ms

from hns_core.kinematics import (
    ProcessingSpec,
    bandwidth,
    process,
)
from hns_core.kinematics.auto import CONDITION_MAX, lambda_grid
from hns_core.kinematics.derivatives import central
from hns_core.kinematics.whittaker import Whittaker, lambda_for

DEFAULT = ProcessingSpec()
GCV_ALONE = ProcessingSpec(whittaker_lambda="gcv")


def cutoffs(k) -> list[float]:
    return [f if f is not None else float("nan") for f in k.applied["filter"]["equivalent_cutoff_hz"]]


def case_row(motion: str, noise: str, fs: float, seeds) -> dict:
    """Every figure of one case, each the mean over seeds."""
    d = [ms.run(DEFAULT, motion, noise, fs, s) for s in seeds]
    g = [ms.run(GCV_ALONE, motion, noise, fs, s) for s in seeds]
    best_c, best, every = ms.best_fixed(motion, noise, fs, seeds)
    default = float(np.mean([x[0] for x in d]))
    decided = [x[1].applied["filter"]["block_cv"]["decided_by"] for x in d]
    correlated = sum(any("is correlated over more than one frame" in n for n in x[1].notes) for x in d)
    not_separated = sum(any("do not let the smoothing tell" in n for n in x[1].notes) for x in d)
    return {"default": default, "fc": np.mean([cutoffs(x[1]) for x in d], axis=0),
            "block_share": float(np.mean([[v == "block_cv" for v in row] for row in decided])),
            "gcv": float(np.mean([x[0] for x in g])), "gcv_fc": np.mean([cutoffs(x[1]) for x in g], axis=0),
            "b6": every[6.0], "best_c": best_c, "best": best, "ratio": default / best,
            "target": 1.5 * best + 0.5, "pass": ms.within_target(default, best),
            "notes": f"{correlated}/{len(d)} correlated, {not_separated}/{len(d)} cannot tell",
            "not_separated": not_separated > 0, "correlated": correlated > 0}


def print_table(rows: list[tuple[str, str, float, dict]]) -> None:
    print("| motion | noise | Hz | default % | its cutoffs θ1/θ2/θ3 (Hz) | GCV alone % (cutoffs) | "
          "Butterworth 6 Hz % | best fixed cutoff | its % | ratio default / best | target % | pass | notes (seeds) |")
    print("|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---|---|")
    for motion, noise, fs, r in rows:
        fc = "/".join(f"{f:.2g}" for f in r["fc"])
        gfc = "/".join(f"{f:.2g}" for f in r["gcv_fc"])
        print(f"| {motion} | {noise} | {fs:g} | {r['default']:.3g} | {fc} | {r['gcv']:.3g} ({gfc}) | {r['b6']:.3g} | "
              f"{r['best_c']:g} Hz | {r['best']:.3g} | {r['ratio']:.2f} | {r['target']:.3g} | "
              f"{'pass' if r['pass'] else 'FAIL'} | {r['notes']} |")


def section_matrix(seeds) -> None:
    print(f"\n## The issue's matrix ({len(seeds)} seeds; interior RMS error of the worst force, % of its peak, "
          "mean over seeds)\n")
    rows = []
    for motion, noise, fs in ms.MATRIX:
        rows.append((motion, noise, fs, case_row(motion, noise, fs, seeds)))
    print_table(rows)
    n_pass = sum(r["pass"] for *_, r in rows)
    print(f"\n{n_pass} of {len(rows)} cases within the target (default ≤ 1.5 × best fixed + 0.5). "
          "Notes on correlated noise in "
          f"{sum(r['correlated'] for *_, r in rows)} cases; 'cannot tell' notes in "
          f"{sum(r['not_separated'] for *_, r in rows)}.")


def section_extra(seeds) -> None:
    print("\n## Outside the matrix: other noise models at 200 Hz, and 1000 Hz\n")
    rows = []
    for motion in ms.MOTIONS:
        for noise in ms.EXTRA_NOISES:
            rows.append((motion, noise, 200.0, case_row(motion, noise, 200.0, seeds)))
        for noise in ("white", "wobble"):
            rows.append((motion, noise, 1000.0, case_row(motion, noise, 1000.0, seeds)))
    print_table(rows)


# --- alternatives ---------------------------------------------------------------------------------

def _grid(fs: float, m: int = 4) -> np.ndarray:
    return lambda_grid(lambda f: lambda_for(f, fs, m), fs, CONDITION_MAX / 4.0 ** m)


# The alternatives are selection rules for λ at order 4, each applied by _smoothed at order 4; the
# default and GCV rows here take λ from process() with the order held at 4 (whittaker_order "auto"
# steps down to 3 where order 4's search floors out, which the matrix section above includes).
DEFAULT_4 = ProcessingSpec(whittaker_order=4)
GCV_ALONE_4 = ProcessingSpec(whittaker_lambda="gcv", whittaker_order=4)


def _gcv(t, th):
    return np.array(process(t, th, GCV_ALONE_4).applied["filter"]["lambda"])


def _block_alone(h_s: float | None):
    """Block CV on its own (no GCV beside it), half-block h_s seconds (None: one frame)."""
    def choose(t, th):
        fs = 1.0 / (t[1] - t[0])
        h = 1 if h_s is None else bandwidth.block_frames(h_s, fs, th.shape[0])[0]
        sp = bandwidth._Spectrum(*bandwidth.difference_spectrum(th, 4, [slice(0, th.shape[0])]), 4, h)
        return bandwidth.minimise_curve(lambda v: sp.curves(v, (h,))[0], _grid(fs), 3)[0]
    return choose


def _capped(f_cap: float):
    """GCV, with at least the smoothing of an equivalent cutoff f_cap (a fixed band prior)."""
    def choose(t, th):
        fs = 1.0 / (t[1] - t[0])
        return np.maximum(_gcv(t, th), lambda_for(f_cap, fs, 4))
    return choose


def _whiteness(t, th):
    """Residual whiteness (Challis 1999, J Appl Biomech 15:303): the λ whose residual is closest to
    white, min Σ ρ_l² over lags 1..L, L = max(10, 50 ms)."""
    fs = 1.0 / (t[1] - t[0])
    grid = _grid(fs)[::2]
    L = max(10, math.ceil(0.05 * fs))
    w = Whittaker(th, 4)
    score = []
    for lam in grid:
        r = th - w.smooth(lam)
        r = r - r.mean(0)
        ac = np.array([(r[k:] * r[:-k]).sum(0) for k in range(1, L + 1)]) / (r * r).sum(0)
        score.append((ac ** 2).sum(0))
    return grid[np.argmin(np.array(score), axis=0)]


def _spectral_gap(t, th):
    """Spectral-gap detection: the angle's spectrum (tapered 4th differences over their gain) in
    1/6-octave bands from 0.2 Hz; the noise floor is the median band of the upper half of the
    bands (in log frequency); the motion ends at the last band 10× above the floor, and the
    smoother's −3 dB point is put at the lowest point of the θ̈ spectrum (ω⁴ × the angle's) between
    there and twice that frequency: the gap between falling motion and rising noise."""
    fs = 1.0 / (t[1] - t[0])
    omega, P = bandwidth.difference_spectrum(th, 4, [slice(0, th.shape[0])])
    f = omega * fs / (2 * np.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        Py = P / ((2 * np.sin(omega / 2)) ** 8)[:, None]
    edges = 0.2 * 2.0 ** (np.arange(0, 80) / 6.0)
    edges = edges[edges < 0.45 * fs]
    centre = np.sqrt(edges[:-1] * edges[1:])
    keep = [i for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])) if np.any((f >= a) & (f < b))]
    centre = centre[keep]
    lam = np.empty(3)
    for j in range(3):
        band = np.array([Py[(f >= edges[i]) & (f < edges[i + 1]), j].mean() for i in keep])
        floor = np.median(band[band.size // 2:])
        above = np.flatnonzero(band > 10 * floor)
        edge = int(above[-1]) if above.size else 0
        accel = band * centre ** 4
        window = np.flatnonzero((centre >= centre[edge]) & (centre <= 2 * centre[edge]))
        gap = int(window[np.argmin(accel[window])])
        lam[j] = lambda_for(centre[gap], fs, 4)
    return lam


ALTERNATIVES = {
    "default: max(GCV, block CV ±50 ms)": lambda t, th: np.array(process(t, th, DEFAULT_4).applied["filter"]["lambda"]),
    "GCV alone (previous default)": _gcv,
    "GCV, cutoff at most 6 Hz (band prior)": _capped(6.0),
    "GCV, cutoff at most 10 Hz (band prior)": _capped(10.0),
    "residual whiteness": _whiteness,
    "spectral gap (θ̈ minimum above the last band 10× over the noise floor)": _spectral_gap,
    "block CV alone, ±1 frame": _block_alone(None),
    "block CV alone, ±50 ms": _block_alone(0.05),
    "block CV alone, ±150 ms": _block_alone(0.15),
}


def _smoothed(th: np.ndarray, fs: float, lam: np.ndarray):
    z = Whittaker(th, 4).smooth(lam)
    d1, d2 = central(z, 1.0 / fs, 4)
    return z, d1, d2


def section_alternatives(seeds) -> None:
    """Each selection rule on the matrix (score against its target) and at video rates (Kinovea
    export of bench_differentiation's reference movement, 0.3° noise, F RMS against 6 % / 5 %)."""
    print(f"\n## Alternatives considered ({len(seeds)} seeds): worst-force RMS %, and whether within the target\n")
    targets = {(mo, no, fs): ms.best_fixed(mo, no, fs, seeds)[1] for mo, no, fs in ms.MATRIX}
    head = [f"{mo[0]}/{no}/{fs:g}" for mo, no, fs in ms.MATRIX]
    print("| rule | " + " | ".join(head) + " | matrix cases passed | 30 fps 0.3° (max seed) | 60 fps 0.3° (max seed) |")
    print("|---|" + "---:|" * (len(head) + 3))
    vseeds = range(8)
    for name, chooser in ALTERNATIVES.items():
        cells, passed = [], 0
        for mo, no, fs in ms.MATRIX:
            vals = []
            for s in seeds:
                mv, t, th = ms.recording(mo, no, fs, s)
                vals.append(ms.score(mv, t, *_smoothed(th, fs, chooser(t, th))))
            v = float(np.mean(vals))
            ok = ms.within_target(v, targets[(mo, no, fs)])
            passed += ok
            cells.append(f"{v:.3g}{'' if ok else ' ✗'}")
        vid = []
        for fps in (30, 60):
            errs = []
            for s in vseeds:
                mv = video.reference_movement(s)
                t, _, th = video.kinovea_export(mv, fps, 0.3, s)
                z, d1, d2 = _smoothed(th, fps, chooser(t, th))

                class K:  # what bench_differentiation.evaluate reads
                    time, theta, theta_dot, theta_ddot = t, z, d1, d2
                errs.append(video.evaluate(mv, K).f_rms.max())
            vid.append(f"{np.mean(errs):.3g} ({np.max(errs):.3g})")
        print(f"| {name} | " + " | ".join(cells) + f" | {passed} of {len(cells)} | " + " | ".join(vid) + " |")
    print("\n✗: outside the target (1.5 × best fixed + 0.5). Video columns: mean F RMS over 8 movements "
          "(worst in brackets); targets 6 % at 30 fps, 5 % at 60 fps. Video times are the exact frame times "
          "(what snapping recovers).")


# --- cost -------------------------------------------------------------------------------------------

def _service_body(n: int, fps: float, noise_deg: float = 0.0):
    """The angles of bench_service.py's 1000-frame request (8°, 25°, 35° at 0.4, 0.9, 1.3 Hz)."""
    t = np.arange(n) / fps
    th = np.array([8.0, 25.0, 35.0]) * ms.DEG * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None])
    if noise_deg:
        th = th + np.random.default_rng(0).normal(0, noise_deg * ms.DEG, th.shape)
    return t, th


def _interleaved(a, b, reps: int) -> tuple[np.ndarray, np.ndarray]:
    ta, tb = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        a()
        ta.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b()
        tb.append(time.perf_counter() - t0)
    return np.array(ta), np.array(tb)


def section_cost() -> None:
    print("\n## Cost: process(), the default against GCV alone (the previous default's code path), "
          "interleaved in the same run\n")
    print("| input | GCV alone: min / median (ms) | default: min / median (ms) | ratio of minima | "
          "ratio of medians |")
    print("|---|---:|---:|---:|---:|")
    for label, (t, th) in (("1000 frames, 100 Hz, noise-free (bench_service.py's request)", _service_body(1000, 100.0)),
                           ("1000 frames, 60 Hz, 0.3° noise", _service_body(1000, 60.0, 0.3)),
                           ("1000 frames, 200 Hz, 0.3° noise", _service_body(1000, 200.0, 0.3))):
        for _ in range(20):
            process(t, th, GCV_ALONE)
            process(t, th)
        a, b = _interleaved(lambda t=t, th=th: process(t, th, GCV_ALONE), lambda t=t, th=th: process(t, th), 1000)
        print(f"| {label} | {1e3 * a.min():.2f} / {1e3 * np.median(a):.2f} | {1e3 * b.min():.2f} / "
              f"{1e3 * np.median(b):.2f} | {b.min() / a.min():.2f} | {np.median(b) / np.median(a):.2f} |")
    n = 1_000_000
    rng = np.random.default_rng(0)
    t = np.arange(n) / 240.0
    th = (np.stack([0.1 * np.sin(t), 0.3 * np.sin(2.1 * t), 0.4 * np.sin(3.3 * t)], 1)
          + rng.normal(0, 0.3 * ms.DEG, (n, 3)))
    tw = np.rint(t * 1000) / 1000
    a, b = _interleaved(lambda: process(tw, th, GCV_ALONE), lambda: process(tw, th), 3)
    print(f"| 1,000,000 frames, 240 Hz, 1 ms-rounded times, 0.3° noise (s) | {a.min():.2f} / {np.median(a):.2f} | "
          f"{b.min():.2f} / {np.median(b):.2f} | {b.min() / a.min():.2f} | {np.median(b) / np.median(a):.2f} |")


SECTIONS = ("matrix", "extra", "alternatives", "cost")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds; matrix and cost only")
    ap.add_argument("--seeds", type=int, default=None, help="noise seeds per case (default 4, quick 2)")
    ap.add_argument("--sections", default=None, help=f"comma-separated subset of {', '.join(SECTIONS)}")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds or (2 if args.quick else 4)))
    wanted = set((args.sections or ("matrix,cost" if args.quick else ",".join(SECTIONS))).split(","))
    print("# bench_mocap")
    if "matrix" in wanted:
        section_matrix(seeds)
    if "extra" in wanted:
        section_extra(seeds)
    if "alternatives" in wanted:
        section_alternatives(seeds[:2])
    if "cost" in wanted:
        section_cost()


if __name__ == "__main__":
    main()

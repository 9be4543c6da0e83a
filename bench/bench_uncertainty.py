"""How well the per-frame uncertainty of F is calibrated, and what it costs.

Monte Carlo over noise realisations on the issue-10 matrix (bench/mocap_signals.py: brisk and fast
motion; white noise, soft-tissue wobble and coloured marker noise; the matrix's rates and 30 and
60 Hz for every noise), for each case:

* **coverage**: the share of (interior frame, force, realisation) where the true F lies within
  F ± 1.96·sqrt(noise² + smoothing²);
* **sharpness**: RMS of that band's sd over the RMS error of F (a band may not buy coverage with width);
* **ratio**: the median over interior frames and forces of the noise part (RMS over realisations)
  over the spread (sd) of F across realisations.

The motion is fixed per case (seed 0 of its phases); the noise is drawn anew for each realisation.
Interior: 1 s dropped at each end, as in bench_mocap.py. Targets (issue 17): coverage 0.90–0.98 with
white noise and 0.85–0.98 otherwise, sharpness ≤ 1.5, ratio 0.75–1.33, in every case.

Section ``cost``: the analysis (``hns_core.analysis.analyse``) with and without the uncertainty, on
1000 frames (the service benchmark's request) and on 1,000,000 frames, interleaved in the same run;
the whole 1000-frame request in process (parse, analysis, JSON answer) likewise; and the memory of
the uncertainty at 10k to 1M frames (linear in frames).

Section ``floor``: where the uncertainty's time goes at 1000 frames, against its budget at 1.3× (0.3 × the
analysis without it): ``uncertainty.estimate`` alone, the share of it spent inside the compiled kernels
(every ``hns_core.kernels.jit`` dispatcher, timed call by call) and inside the FFTs, and the rest (Python-level
calls and the other numpy operations). The kernels and FFTs are the method's arithmetic: what the estimate
would still cost if every other call vanished.

With ``--baseline COMMIT`` the section also times that commit's hns_core (a ``git archive`` run in a second
process, as bench_analysis.py does) on the same 1000-frame inputs, the two processes taking turns,
plus a noisy recording (bench_analysis.py's: slow sinusoids and 0.2° of tracking noise, whose heavy
smoothing spans the recording): before and after in one run.

Run from the project root::

    .venv/bin/python bench/bench_uncertainty.py              # every section (about 10 minutes)
    .venv/bin/python bench/bench_uncertainty.py --quick      # 12 realisations per case
    .venv/bin/python bench/bench_uncertainty.py --sections matrix extra
    .venv/bin/python bench/bench_uncertainty.py --sections cost --baseline c48ef2b
    .venv/bin/python bench/bench_uncertainty.py --sections floor
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as deployed (docs/deploy.md); before numpy loads

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mocap_signals as ms

from hns_core import uncertainty
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.dynamics import Chain
from hns_core.kinematics import process
from hns_core.subject import Subject

#: The issue's matrix, with 30 and 60 Hz added for every noise (white, wobble and marker at 30,
#: 60, 100, 200, 500 Hz).
RATES = (30.0, 60.0, 100.0, 200.0, 500.0)
CASES = tuple((motion, noise, fs) for motion in ms.MOTIONS for noise in ms.NOISES for fs in RATES)
EXTRA = tuple((motion, noise, 200.0) for motion in ms.MOTIONS for noise in ms.EXTRA_NOISES)
TARGET_COVERAGE = {"white": (0.90, 0.98)}
TARGET_COVERAGE_OTHER = (0.85, 0.98)
TARGET_SHARPNESS = 1.5
TARGET_RATIO = (0.75, 1.33)

_CHAIN = Chain(Subject.default())


def realisation(mv: ms.Motion, t: np.ndarray, noise: str, seed: int):
    """F estimated from one noisy recording, and its noise and smoothing parts (n, 3)."""
    theta = mv(t)[0] + ms.noise(noise, t, 10_000 + seed)
    k = process(t, theta)
    F = _CHAIN.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F
    u = uncertainty.estimate(k, _CHAIN.subject)
    return F, u.parts["noise"]["F"], u.parts["smoothing"]["F"], u


def run_case(motion: str, noise: str, fs: float, realisations: int) -> dict:
    mv = ms.motion(motion, 0)
    t = np.arange(round(ms.DURATION_S * fs) + 1) / fs
    inner = ms.interior(t)
    F_true = _CHAIN.inverse_dynamics(*mv(t), mass_matrix=False).F
    Fs, noise_sd, smooth_sd, models = [], [], [], []
    for r in range(realisations):
        F, sn, ss, u = realisation(mv, t, noise, r)
        Fs.append(F[inner])
        noise_sd.append(sn[inner])
        smooth_sd.append(ss[inner])
        models.append("/".join(a["model"] for a in u.applied["noise"]["angles"]))
    Fs, noise_sd, smooth_sd = np.array(Fs), np.array(noise_sd), np.array(smooth_sd)
    err = Fs - F_true[inner]
    band = np.sqrt(noise_sd ** 2 + smooth_sd ** 2)
    coverage = float((np.abs(err) <= 1.96 * band).mean())
    sharpness = float(np.sqrt((band ** 2).mean()) / np.sqrt((err ** 2).mean()))
    spread = Fs.std(axis=0, ddof=1)
    ratio = float(np.median(np.sqrt((noise_sd ** 2).mean(axis=0)) / spread))
    lo, hi = TARGET_COVERAGE.get(noise, TARGET_COVERAGE_OTHER)
    ok = lo <= coverage <= hi and sharpness <= TARGET_SHARPNESS and TARGET_RATIO[0] <= ratio <= TARGET_RATIO[1]
    common = max(set(models), key=models.count)
    return {"coverage": coverage, "sharpness": sharpness, "ratio": ratio, "pass": ok,
            "noise_rms": float(np.sqrt((noise_sd ** 2).mean())),
            "smoothing_rms": float(np.sqrt((smooth_sd ** 2).mean())),
            "error_rms": float(np.sqrt((err ** 2).mean())), "coverage_target": (lo, hi),
            "models": f"{common} ({models.count(common)}/{len(models)})"}


def print_table(rows) -> None:
    print("| motion | noise | Hz | coverage | target | sharpness | noise part / MC spread (median) | "
          "RMS error (N·m) | RMS noise part | RMS smoothing part | noise model θ1/θ2/θ3 (realisations) | pass |")
    print("|---|---|---:|---:|---|---:|---:|---:|---:|---:|---|---|")
    for motion, noise, fs, r in rows:
        lo, hi = r["coverage_target"]
        print(f"| {motion} | {noise} | {fs:g} | {r['coverage']:.3f} | {lo:.2f}–{hi:.2f} | {r['sharpness']:.2f} | "
              f"{r['ratio']:.2f} | {r['error_rms']:.3g} | {r['noise_rms']:.3g} | {r['smoothing_rms']:.3g} | "
              f"{r['models']} | {'pass' if r['pass'] else 'FAIL'} |")


def section_matrix(realisations: int, noises: list[str] | None = None) -> None:
    print(f"\n## The matrix ({realisations} noise realisations per case; interior frames, all forces pooled)\n")
    rows = [(m, nz, fs, run_case(m, nz, fs, realisations)) for m, nz, fs in CASES if not noises or nz in noises]
    print_table(rows)
    print(f"\n{sum(r['pass'] for *_, r in rows)} of {len(rows)} cases meet every target.")


def section_extra(realisations: int) -> None:
    print(f"\n## Outside the matrix: other noise models at 200 Hz ({realisations} realisations)\n")
    rows = [(m, nz, fs, run_case(m, nz, fs, realisations)) for m, nz, fs in EXTRA]
    print_table(rows)


# --- cost -------------------------------------------------------------------------------------

def _request(n: int, fs: float, seed: int = 0, noise: str = "white"):
    mv = ms.motion("brisk", seed)
    t = np.arange(n) / fs
    return t, mv(t)[0] + ms.noise(noise, t, seed)


def section_cost(rounds_small: int, rounds_large: int) -> None:
    print("\n## Cost: analyse() with and without the uncertainty, interleaved in the same run\n")
    chain = _CHAIN
    with_u = AnalysisOptions(angle_unit="rad")
    without = AnalysisOptions(angle_unit="rad", omit=("uncertainty",))
    print("| input | without: min / median | with: min / median | ratio of minima | ratio of medians | "
          "CPU time: ratio of medians |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, n, fs, noise, rounds, scale in (
            ("1000 frames, 100 Hz, white noise (ms)", 1000, 100.0, "white", rounds_small, 1e3),
            ("1000 frames, 100 Hz, marker noise (ms)", 1000, 100.0, "marker", rounds_small, 1e3),
            ("1,000,000 frames, 240 Hz, white noise (s)", 1_000_000, 240.0, "white", rounds_large, 1.0),
            ("1,000,000 frames, 240 Hz, marker noise (s)", 1_000_000, 240.0, "marker", rounds_large, 1.0)):
        t, th = _request(n, fs, noise=noise)
        for opts in (without, with_u):
            analyse(t, th, opts, chain=chain)  # warm
        wall: dict[str, list[float]] = {"without": [], "with": []}
        cpu: dict[str, list[float]] = {"without": [], "with": []}
        for _ in range(rounds):
            for key, opts in (("without", without), ("with", with_u)):
                s, c = time.perf_counter(), time.process_time()
                analyse(t, th, opts, chain=chain)
                wall[key].append(time.perf_counter() - s)
                cpu[key].append(time.process_time() - c)
        a, b = np.array(wall["without"]) * scale, np.array(wall["with"]) * scale
        print(f"| {label} | {a.min():.3g} / {np.median(a):.3g} | {b.min():.3g} / {np.median(b):.3g} | "
              f"{b.min() / a.min():.2f} | {np.median(b) / np.median(a):.2f} | "
              f"{np.median(cpu['with']) / np.median(cpu['without']):.2f} |")
    _service_cost(rounds_small)
    print("\nMemory of uncertainty.estimate (peak traced by tracemalloc, beyond its inputs):\n")
    print("| frames | peak MB | MB per 100k frames |")
    print("|---:|---:|---:|")
    for n in (10_000, 100_000, 300_000, 1_000_000):
        t, th = _request(n, 240.0)
        k = process(t, th)
        tracemalloc.start()
        uncertainty.estimate(k, chain.subject)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        print(f"| {n:,} | {peak:.0f} | {peak / (n / 1e5):.1f} |")


def _cases_1000() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The 1000-frame inputs of the cost sections: brisk motion with white and with marker noise (100 Hz),
    and bench_analysis.py's slow sinusoids with 0.2° of tracking noise."""
    t = np.arange(1000) / 100.0
    cases = {f"brisk motion, {noise} noise": _request(1000, 100.0, noise=noise) for noise in ("white", "marker")}
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    cases["slow sinusoids, 0.2° noise"] = (
        t, np.radians(A * np.sin(w * t[:, None]) + np.random.default_rng(1).normal(0, 0.2, (1000, 3))))
    return cases


def section_floor(rounds: int) -> None:
    import scipy.fft

    from hns_core import kernels
    print("\n## Floor: the uncertainty's time at 1000 frames, by what spends it (thread CPU, medians)\n")
    chain = _CHAIN
    without = AnalysisOptions(angle_unit="rad", omit=("uncertainty",))
    cases = _cases_1000()
    kins = {name: process(t, th) for name, (t, th) in cases.items()}

    def median_ms(f, *args, **kwargs) -> float:
        xs = []
        for _ in range(rounds):
            c = time.thread_time()
            f(*args, **kwargs)
            xs.append(time.thread_time() - c)
        return float(np.median(xs)) * 1e3

    for t, th in cases.values():  # warm: every kernel compiled before any is wrapped
        analyse(t, th, AnalysisOptions(angle_unit="rad"), chain=chain)
    base = {name: median_ms(analyse, t, th, without, chain=chain) for name, (t, th) in cases.items()}
    alone = {name: median_ms(uncertainty.estimate, k, chain.subject) for name, k in kins.items()}
    spent = {"kernels": 0.0, "FFTs": 0.0}
    calls = {"kernels": 0, "FFTs": 0}
    undo = []

    def timed(fn, bucket):
        def call(*a, **kw):
            c = time.thread_time()
            try:
                return fn(*a, **kw)
            finally:
                spent[bucket] += time.thread_time() - c
                calls[bucket] += 1
        return call

    compiled = {id(k) for k in kernels._KERNELS}
    for modname, mod in list(sys.modules.items()):
        if modname.startswith("hns_core") and mod is not None:
            for attr, v in list(vars(mod).items()):
                if id(v) in compiled:
                    undo.append((mod, attr, v))
                    setattr(mod, attr, timed(v, "kernels"))
    for mod in (scipy.fft, np.fft):
        for attr in ("rfft", "irfft", "fft", "ifft", "dst"):
            if hasattr(mod, attr):
                undo.append((mod, attr, getattr(mod, attr)))
                setattr(mod, attr, timed(getattr(mod, attr), "FFTs"))
    print("| input | analysis without (ms) | budget at 1.3× (ms) | estimate (ms) | in kernels (ms, calls) | "
          "in FFTs (ms, calls) | the rest (ms) | kernels + FFTs over the budget |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    try:
        for name, k in kins.items():
            uncertainty.estimate(k, chain.subject)
            for key in spent:
                spent[key], calls[key] = 0.0, 0
            for _ in range(rounds):
                uncertainty.estimate(k, chain.subject)
            kern, ffts = spent["kernels"] / rounds * 1e3, spent["FFTs"] / rounds * 1e3
            budget = 0.3 * base[name]
            print(f"| {name} | {base[name]:.3f} | {budget:.3f} | {alone[name]:.3f} | "
                  f"{kern:.3f} ({calls['kernels'] / rounds:.0f}) | {ffts:.3f} ({calls['FFTs'] / rounds:.0f}) | "
                  f"{max(alone[name] - kern - ffts, 0.0):.3f} | "
                  f"{(kern + ffts) / budget:.2f} |")
    finally:
        for mod, attr, v in undo:
            setattr(mod, attr, v)
    print("\nThe kernels' and FFTs' times are summed from timed calls (a few hundred ns each of timer and wrapper "
          "included); the rest is the estimate alone minus both.")


COST_WORKER = """
import json, sys, time
import numpy as np
import hns_core  # first: mocap_signals puts this checkout's root on sys.path
sys.path.append(sys.argv[1])
import mocap_signals as ms
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.dynamics import Chain
from hns_core.subject import Subject
chain = Chain(Subject.default())
METHODS = json.loads(sys.argv[2]) if len(sys.argv) > 2 else None  # {name: processing}: those instead
options = {}
cases = {}
t = np.arange(1000) / 100.0
if METHODS is None:
    options = {name: (AnalysisOptions(angle_unit="rad", omit=("uncertainty",)), AnalysisOptions(angle_unit="rad"))
               for name in ("white", "marker", "noisy")}
    for noise in ("white", "marker"):
        cases[noise] = (t, ms.motion("brisk", 0)(t)[0] + ms.noise(noise, t, 0))
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    cases["noisy"] = (t, np.radians(A * np.sin(w * t[:, None]) + np.random.default_rng(1).normal(0, 0.2, (1000, 3))))
else:
    for name, proc in METHODS.items():
        options[name] = (AnalysisOptions.create(angle_unit="rad", processing=proc, omit=["uncertainty"]),
                         AnalysisOptions.create(angle_unit="rad", processing=proc))
        cases[name] = (t, ms.motion("brisk", 0)(t)[0] + ms.noise("white", t, 0))
for name, (t, th) in cases.items():
    for o in options[name]:
        for _ in range(5 if METHODS is None else 1):
            analyse(t, th, o, chain=chain)
print(json.dumps({"ready": hns_core.__file__}), flush=True)
for line in sys.stdin:
    n = json.loads(line)["n"]
    out = {}
    for name, (t, th) in cases.items():
        for key, o in zip(("without", "with"), options[name]):
            ts = []
            for _ in range(n if name != "noisy" else max(1, n // 10)):
                c0 = time.thread_time()
                analyse(t, th, o, chain=chain)
                ts.append(time.thread_time() - c0)
            out[name + " " + key] = ts
    print(json.dumps(out), flush=True)
"""


#: The processing variants of the methods' cost (``--sections methods``): every method whose end rows are not
#: the default's closed form.
METHOD_CASES = {
    "Savitzky–Golay (after Whittaker)": {"derivative": "savgol"},
    "Savitzky–Golay, no filter": {"filter": "none", "derivative": "savgol"},
    "spline (after Whittaker)": {"derivative": "spline"},
    "spline, no filter": {"filter": "none", "derivative": "spline"},
    "Butterworth, central differences": {"filter": "butterworth"},
    "Butterworth, Savitzky–Golay": {"filter": "butterworth", "derivative": "savgol"},
}


def baseline_cost(commit: str, rounds: int, per_round: int, methods: bool = False) -> None:
    """This checkout and ``commit``'s hns_core, each in its own process taking turns: the analysis with and
    without the uncertainty on 1000 frames (CPU time of the analysing thread); with ``methods``, for the
    processing variants of :data:`METHOD_CASES` (brisk motion, white noise) instead."""
    import json
    import subprocess
    import tempfile

    from bench_analysis import unpack_baseline

    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = str(Path(tmp) / "baseline")
        Path(tmp).mkdir()
        full = unpack_baseline(commit, Path(tmp))
        procs = {}
        for label, path in (("this checkout", root), (f"baseline {full[:7]}", Path(tmp))):
            env = {**os.environ, "PYTHONPATH": str(path), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
            argv = [str(root / "bench")] + ([json.dumps(METHOD_CASES)] if methods else [])
            procs[label] = subprocess.Popen([sys.executable, "-c", COST_WORKER, *argv],
                                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                                            cwd=tempfile.gettempdir())  # not tmp: "" on sys.path is the cwd
            where = json.loads(procs[label].stdout.readline())["ready"]
            assert Path(where).resolve().is_relative_to(path.resolve()), (label, where)
        times: dict[str, dict[str, list[float]]] = {label: {} for label in procs}
        for _ in range(rounds):
            for label, p in procs.items():
                p.stdin.write(json.dumps({"n": per_round}) + "\n")
                p.stdin.flush()
                for k, v in json.loads(p.stdout.readline()).items():
                    times[label].setdefault(k, []).extend(v)
        for p in procs.values():
            p.stdin.close()
            p.wait(timeout=30)
    labels = list(procs)
    print(f"\n## Before and after: {labels[1]} against this checkout, 1000 frames at 100 Hz, {rounds} turns each "
          "(median CPU ms of the analysing thread)\n")
    print("| input | before: without / with | before: ratio | after: without / with | after: ratio | "
          "with: after / before |")
    print("|---|---:|---:|---:|---:|---:|")
    names = ([(k, k) for k in METHOD_CASES] if methods else
             [("white", "brisk motion, white noise"), ("marker", "brisk motion, marker noise"),
              ("noisy", "slow sinusoids, 0.2° noise (smoothing spans the recording)")])
    for name, label in names:
        med = {lab: {k: float(np.median(times[lab][f"{name} {k}"])) * 1e3 for k in ("without", "with")}
               for lab in labels}
        b, a = med[labels[1]], med[labels[0]]
        print(f"| {label} | {b['without']:.3g} / {b['with']:.3g} | {b['with'] / b['without']:.2f} | "
              f"{a['without']:.3g} / {a['with']:.3g} | {a['with'] / a['without']:.2f} | {a['with'] / b['with']:.2f} |")


def _service_cost(rounds: int) -> None:
    """The whole request in process (Starlette's TestClient on the app): parse, analysis, JSON encoding
    of the answer, whose uncertainty adds 24 series (the totals and three parts of F and the moments)."""
    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.settings import Settings

    t, th = _request(1000, 100.0)
    body = {"time": t.tolist(), "angle_unit": "rad", **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}}
    bodies = {"without": {**body, "omit": ["uncertainty"]}, "with": body}
    times: dict[str, list[float]] = {"without": [], "with": []}
    cpu: dict[str, list[float]] = {"without": [], "with": []}
    with TestClient(create_app(Settings())) as client:
        for b in bodies.values():
            assert client.post("/v1/inverse-dynamics", json=b).status_code == 200  # warm
        for _ in range(rounds):
            for key, b in bodies.items():
                s, c = time.perf_counter(), time.process_time()
                r = client.post("/v1/inverse-dynamics", json=b)
                times[key].append(time.perf_counter() - s)
                cpu[key].append(time.process_time() - c)
                assert r.status_code == 200
    a, b = np.array(times["without"]) * 1e3, np.array(times["with"]) * 1e3
    print(f"| 1000 frames, white noise: the whole POST /v1/inverse-dynamics in process, JSON answer (ms) | "
          f"{a.min():.3g} / {np.median(a):.3g} | {b.min():.3g} / {np.median(b):.3g} | {b.min() / a.min():.2f} | "
          f"{np.median(b) / np.median(a):.2f} | {np.median(cpu['with']) / np.median(cpu['without']):.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="12 realisations per case, fewer cost rounds")
    ap.add_argument("--sections", nargs="+", default=["matrix", "extra", "cost"],
                    choices=["matrix", "extra", "cost", "floor", "methods"])
    ap.add_argument("--realisations", type=int, default=None)
    ap.add_argument("--noises", nargs="+", default=None, help="only these noises of the matrix")
    ap.add_argument("--baseline", default=None, help="cost: also time this commit's hns_core, turn by turn")
    ap.add_argument("--baseline-only", action="store_true", help="cost: only the before/after table")
    args = ap.parse_args()
    R = args.realisations or (12 if args.quick else 40)
    if "matrix" in args.sections:
        section_matrix(R, args.noises)
    if "extra" in args.sections:
        section_extra(R)
    if "cost" in args.sections:
        if args.baseline:
            baseline_cost(args.baseline, 10 if args.quick else 30, 20)
        if not args.baseline_only:
            section_cost(200 if args.quick else 1000, 2 if args.quick else 5)
    if "methods" in args.sections:  # needs --baseline: the other methods' cost, before and after
        baseline_cost(args.baseline or "HEAD", 3 if args.quick else 6, 3, methods=True)
    if "floor" in args.sections:
        section_floor(100 if args.quick else 500)


if __name__ == "__main__":
    main()

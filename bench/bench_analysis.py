"""Per-request cost of the analysis in process, stage by stage, against the previous main in the same run.

Two worker processes, one importing this checkout's ``hns_core`` and one importing a pinned copy
of the baseline's (``git archive`` of ``--baseline``, default the main this work started from,
unpacked into a temporary directory: the old code path, callable as it was). They take turns in
short rounds (A B A B ...), each round timing every stage in the same loop, so a change in the
machine's load falls on both. For 1000 frames at 100 Hz, default options, M included, it prints
per stage the median and minimum (ms) of each side and the ratio of the medians, in wall time and
in the thread's CPU time (``time.thread_time``: what a busy machine disturbs least; the work is
single-threaded, BLAS at one thread):

* ``analyse``: :func:`hns_core.analyse` as a whole (the baseline builds its chain per call; this
  checkout takes the process's cached one);
* ``process`` with the default λ search, with a fixed λ, and with ``filter: none``;
* ``Chain(subject)``: building the two Pinocchio models (what the cache now saves);
* ``inverse_dynamics``: RNEA and everything around it;

then the Python-level calls per analysis (``sys.setprofile``), the 1,000,000-frame analysis
(a few runs each), and with ``--profile`` the top of each side's profile by own time.

``--sensitivity`` prints why the λ searches and the smoother had to keep numpy's arithmetic bit
for bit (issue 22 asks for the same numbers to 1e-12): how far λ and F move when the input angles
move by one unit in the last place (also with λ fixed, no search: the smoother's own rounding), and
how far the GCV criterion's own value at a λ moves when the numpy code evaluates it in a batch of
other λ.

Targets (issue 22): ``analyse`` median ≤ 1.2 ms; 1,000,000 frames ≤ 1.0 s.

    .venv/bin/python bench/bench_analysis.py [--rounds 40] [--per-round 10] [--baseline 9c64aaf] [--profile]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The main this work started from (issue 22): its hns_core is the baseline.
BASELINE = "9c64aaf"

WORKER = textwrap.dedent('''
    import cProfile, io, json, pstats, sys, time
    import numpy as np
    import hns_core
    from hns_core.analysis import AnalysisOptions, analyse
    from hns_core.dynamics import Chain
    from hns_core.kinematics import ProcessingSpec, process

    def trajectory(n, fps=100.0):
        t = np.arange(n) / fps
        A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
        rng = np.random.default_rng(1)
        return t, A * np.sin(w * t[:, None]) + rng.normal(0, 0.2, (n, 3))  # degrees, tracking noise

    t, th = trajectory(1000)
    rad = np.radians(th)
    opts = AnalysisOptions()
    subject = opts.subject
    fixed, none = ProcessingSpec(whittaker_lambda=1e5), ProcessingSpec(filter="none")
    chain = Chain(subject)
    kin = process(t, rad)
    stages = {
        "analyse": lambda: analyse(t, th, opts),
        "process": lambda: process(t, rad),
        "process, fixed λ": lambda: process(t, rad, fixed),
        "process, filter none": lambda: process(t, rad, none),
        "Chain(subject)": lambda: Chain(subject),
        "inverse_dynamics": lambda: chain.inverse_dynamics(kin.theta, kin.theta_dot, kin.theta_ddot),
    }
    for f in stages.values():
        for _ in range(20):
            f()
    print(json.dumps({"ready": hns_core.__file__}), flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["do"] == "round":
            out = {k: [] for k in stages}
            out.update({k + " (CPU)": [] for k in stages})
            for _ in range(cmd["n"]):
                for k, f in stages.items():
                    c0, t0 = time.thread_time(), time.perf_counter()
                    f()
                    out[k].append(time.perf_counter() - t0)
                    out[k + " (CPU)"].append(time.thread_time() - c0)
        elif cmd["do"] == "big":
            tb, thb = trajectory(cmd["frames"])
            c0, t0 = time.thread_time(), time.perf_counter()
            a = analyse(tb, thb, opts, max_frames=None)
            out = {"seconds": time.perf_counter() - t0, "cpu": time.thread_time() - c0,
                   "F_checksum": float(np.abs(a.dynamics.F).sum())}
            del a
        elif cmd["do"] == "calls":
            count = [0]
            def prof(frame, event, arg):
                if event in ("call", "c_call"):
                    count[0] += 1
            sys.setprofile(prof)
            analyse(t, th, opts)
            sys.setprofile(None)
            out = {"calls": count[0]}
        elif cmd["do"] == "profile":
            pr = cProfile.Profile(timer=time.thread_time)  # CPU time: what a busy machine disturbs least
            pr.enable()
            for _ in range(cmd["n"]):
                analyse(t, th, opts)
            pr.disable()
            s = io.StringIO()
            pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(cmd["top"])
            out = {"text": s.getvalue()}
        print(json.dumps(out), flush=True)
''')


class Worker:
    def __init__(self, path: Path, label: str) -> None:
        self.label = label
        env = {**os.environ, "PYTHONPATH": str(path), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=env, cwd=tempfile.gettempdir())
        self.where = self.ask(None)["ready"]

    def ask(self, cmd: dict | None) -> dict:
        if cmd is not None:
            self.proc.stdin.write(json.dumps(cmd) + "\n")
            self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the {self.label} worker died")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def unpack_baseline(commit: str, into: Path, parts: tuple[str, ...] = ("hns_core",)) -> str:
    """The baseline's packages (``parts``), from git, into ``into``; returns the full commit id."""
    full = subprocess.run(["git", "rev-parse", commit], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()
    archive = subprocess.run(["git", "archive", "--format=tar", full, *parts], cwd=ROOT, check=True,
                             capture_output=True).stdout
    tar = into / "baseline.tar"
    tar.write_bytes(archive)
    with tarfile.open(tar) as tf:
        tf.extractall(into, filter="data")
    return full


def sensitivity() -> None:
    """λ and F after a one-ulp change of the input; the GCV criterion evaluated in two batches."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from hns_core.analysis import AnalysisOptions, analyse
    from hns_core.kinematics import whittaker

    rng = np.random.default_rng(7)
    print("rounding sensitivity of the default processing (this checkout):")
    for fs, n, noise, rule in ((100.0, 1000, 0.2, "block_cv"), (100.0, 1000, 0.2, "gcv"), (30.0, 300, 0.5, "gcv"),
                               (240.0, 2400, 0.1, "block_cv")):
        t = np.arange(n) / fs
        th = np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None])
        th += rng.normal(0, noise, th.shape)
        opts = AnalysisOptions.create(processing={"whittaker_lambda": rule})
        a = analyse(t, th, opts)
        lam0 = np.array(a.kinematics.applied["filter"]["lambda"])
        worst_lam = worst_f = 0.0
        for _ in range(5):
            b = analyse(t, th * (1 + rng.choice([-1.0, 0.0, 1.0], th.shape) * 2.0 ** -52), opts)
            lam = np.array(b.kinematics.applied["filter"]["lambda"])
            worst_lam = max(worst_lam, float(np.max(np.abs(lam - lam0) / lam0)))
            worst_f = max(worst_f, float(np.max(np.abs(b.dynamics.F - a.dynamics.F)) / np.max(np.abs(a.dynamics.F))))
        print(f"  {n} frames at {fs:g} Hz, {rule}: one-ulp change of the angles moves λ by up to {worst_lam:.1e} "
              f"and F by up to {worst_f:.1e} (relative)")
        if rule == "block_cv" and n == 1000:
            # no search at all: λ fixed (the largest chosen, for every angle); what moves F is the smoother's own
            # rounding, so any other arithmetic moves it as far
            fixed = AnalysisOptions.create(processing={"whittaker_lambda": float(lam0.max())})
            a = analyse(t, th, fixed)
            scale = np.max(np.abs(a.dynamics.F))
            ends = mid = 0.0
            for _ in range(5):
                b = analyse(t, th * (1 + rng.choice([-1.0, 0.0, 1.0], th.shape) * 2.0 ** -52), fixed)
                d = np.abs(b.dynamics.F - a.dynamics.F) / scale
                ends, mid = max(ends, float(d.max())), max(mid, float(np.median(d)))
            print(f"    with λ fixed at {lam0.max():.3g} (no search): F moves by up to {ends:.1e} (the worst frame) "
                  f"and {mid:.1e} (the median frame)")
    t = np.arange(1000) / 100.0
    y = np.radians(np.sin(2 * np.pi * 0.9 * t))[:, None] * np.ones(3) + rng.normal(0, 0.003, (1000, 3))
    smoother = whittaker.Whittaker(y, 4)
    grid = whittaker._grid(100.0, 4)
    whole, part = smoother.gcv(grid), smoother.gcv(grid[10:19])
    print(f"  GCV's RSS at the same λ, evaluated with the whole grid or with 9 of its λ (numpy's own batching): "
          f"differs by up to {float(np.max(np.abs(whole[0][10:19] - part[0]) / part[0])):.1e} relative")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=40, help="turns each side takes")
    ap.add_argument("--per-round", type=int, default=10, help="loops of every stage per turn")
    ap.add_argument("--baseline", default=BASELINE, help="commit whose hns_core is the baseline")
    ap.add_argument("--big-frames", type=int, default=1_000_000)
    ap.add_argument("--big-runs", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="print the top of each side's profile (own time)")
    ap.add_argument("--sensitivity", action="store_true", help="only the rounding sensitivity of λ and F")
    args = ap.parse_args()
    if args.sensitivity:
        sensitivity()
        return

    with tempfile.TemporaryDirectory() as tmp:
        full = unpack_baseline(args.baseline, Path(tmp))
        sides = {"baseline": Worker(Path(tmp), "baseline"), "now": Worker(ROOT, "current")}
        try:
            head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                  text=True).stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "hns_core"], cwd=ROOT, capture_output=True,
                                   text=True).stdout.strip()
            print(f"baseline: hns_core of {full[:10]} ({sides['baseline'].where}); now: {head}"
                  f"{' + uncommitted changes' if dirty else ''}; {os.cpu_count()} CPU(s), load average "
                  f"{os.getloadavg()[0]:.2f}; {args.rounds} interleaved rounds × {args.per_round} loops")
            times: dict[str, dict[str, list[float]]] = {s: {} for s in sides}
            per_round: dict[str, dict[str, list[float]]] = {s: {} for s in sides}
            for r in range(args.rounds):
                order = list(sides) if r % 2 == 0 else list(sides)[::-1]
                for s in order:
                    got = sides[s].ask({"do": "round", "n": args.per_round})
                    for k, v in got.items():
                        times[s].setdefault(k, []).extend(v)
                        per_round[s].setdefault(k, []).append(statistics.median(v))
            print(f"\n1000 frames at 100 Hz, default options, M included (ms; median / min of "
                  f"{args.rounds * args.per_round}):")
            print(f"{'stage':24s} {'baseline':>16s} {'now':>16s} {'now/baseline':>13s} {'per-round ratio':>16s}")
            for k in times["now"]:
                b, n = times["baseline"][k], times["now"][k]
                ratios = [x / y for x, y in zip(per_round["now"][k], per_round["baseline"][k])]
                print(f"{k:24s} {1e3 * statistics.median(b):8.3f} / {1e3 * min(b):5.3f} "
                      f"{1e3 * statistics.median(n):8.3f} / {1e3 * min(n):5.3f} "
                      f"{statistics.median(n) / statistics.median(b):13.3f} "
                      f"{min(ratios):5.2f}–{statistics.median(ratios):.2f}–{max(ratios):.2f}")
            calls = {s: w.ask({"do": "calls"})["calls"] for s, w in sides.items()}
            print(f"Python-level calls per analysis (sys.setprofile call + c_call): baseline {calls['baseline']}, "
                  f"now {calls['now']}")
            big: dict[str, list[float]] = {s: [] for s in sides}
            big_cpu: dict[str, list[float]] = {s: [] for s in sides}
            check: dict[str, float] = {}
            for _ in range(args.big_runs):
                for s, w in sides.items():
                    got = w.ask({"do": "big", "frames": args.big_frames})
                    big[s].append(got["seconds"])
                    big_cpu[s].append(got["cpu"])
                    check[s] = got["F_checksum"]
            mb, mn = statistics.median(big["baseline"]), statistics.median(big["now"])
            cb, cn = statistics.median(big_cpu["baseline"]), statistics.median(big_cpu["now"])
            print(f"{args.big_frames} frames: baseline {mb:.3f} s (min {min(big['baseline']):.3f}; CPU {cb:.3f}), "
                  f"now {mn:.3f} s (min {min(big['now']):.3f}; CPU {cn:.3f}); ratio {mn / mb:.3f} (CPU "
                  f"{cn / cb:.3f}); Σ|F| relative difference "
                  f"{abs(check['now'] - check['baseline']) / check['baseline']:.1e}")
            print("targets (issue 22): analyse median ≤ 1.2 ms, 1,000,000 frames ≤ 1.0 s")
            print(f"load average at the end: {os.getloadavg()[0]:.2f}")
            if args.profile:
                for s, w in sides.items():
                    print(f"\n--- profile, {s}: 200 analyses, by own CPU time ---")
                    print(w.ask({"do": "profile", "n": 200, "top": 30})["text"])
        finally:
            for w in sides.values():
                w.close()


if __name__ == "__main__":
    main()

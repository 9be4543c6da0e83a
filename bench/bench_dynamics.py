"""Speed of the inverse-dynamics pipeline against bare Pinocchio, measured in one run.

Prints frames per second for N frames (default 100 000) of
  * the full pipeline: Chain.inverse_dynamics (F, joint moments, the four parts, M per frame,
    K, CG forces),
  * bare pin.rneaInParallel on the same frames (the baseline),
  * a plain Python loop of pin.rnea, and a Python loop of pin.crba (what M per frame would
    cost without the vectorised closed form),
for 1 and 2 threads, each the median of several repeats, and the ratio pipeline / baseline.
Target (issue 2): the full pipeline within 2x of bare rneaInParallel.

    .venv/bin/python bench/bench_dynamics.py [--frames 100000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from hns_core.chain import T
from hns_core.dynamics import Chain
from hns_core.subject import Subject


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--loop-frames", type=int, default=20_000, help="frames for the Python loops (scaled)")
    args = ap.parse_args()
    n = args.frames
    rng = np.random.default_rng(0)
    th = rng.uniform(-1, 1, (n, 3))
    thd = rng.normal(0, 2, (n, 3))
    thdd = rng.normal(0, 10, (n, 3))
    chain = Chain(Subject.create(stiffness=[1000, 1000, 1000]))
    model = chain.model
    q, v, a = (np.ascontiguousarray((x @ T.T).T) for x in (th, thd, thdd))

    print(f"frames: {n:,}   repeats: {args.repeats} (median)   pin {pin.__version__}")
    print(f"{'what':58s} {'threads':>7s} {'ms':>9s} {'frames/s':>13s} {'vs bare':>8s}")
    for threads in (1, 2):
        pool = pin.ModelPool(model, threads)
        bare = median_seconds(lambda threads=threads, pool=pool: pin.rneaInParallel(threads, pool, q, v, a),
                              args.repeats)
        full = median_seconds(lambda threads=threads: chain.inverse_dynamics(th, thd, thdd, threads=threads),
                              args.repeats)
        no_m = median_seconds(lambda threads=threads: chain.inverse_dynamics(th, thd, thdd, threads=threads,
                                                                             mass_matrix=False), args.repeats)
        for label, s in (("bare pin.rneaInParallel (baseline)", bare),
                         ("full pipeline (F, moments, parts, M per frame, K, CG)", full),
                         ("full pipeline without M per frame", no_m)):
            print(f"{label:58s} {threads:7d} {s * 1e3:9.2f} {n / s:13,.0f} {s / bare:8.2f}")

    m = args.loop_frames
    data = model.createData()
    qs, vs, as_ = q[:, :m].T.copy(), v[:, :m].T.copy(), a[:, :m].T.copy()

    def rnea_loop() -> None:
        for i in range(m):
            pin.rnea(model, data, qs[i], vs[i], as_[i])

    def crba_loop() -> None:
        for i in range(m):
            pin.crba(model, data, qs[i])

    pool1 = pin.ModelPool(model, 1)
    bare1 = median_seconds(lambda: pin.rneaInParallel(1, pool1, q, v, a), args.repeats) / n
    for label, fn in (("Python loop of pin.rnea", rnea_loop), ("Python loop of pin.crba (M per frame)", crba_loop)):
        per = median_seconds(fn, max(3, args.repeats // 2)) / m
        print(f"{label:58s} {1:7d} {per * n * 1e3:9.2f} {1 / per:13,.0f} {per / bare1:8.2f}")
    print("(Python loops timed on", f"{m:,}", "frames and scaled; 'vs bare' for them is against 1 thread)")


if __name__ == "__main__":
    main()

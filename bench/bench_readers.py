"""Speed and memory of ``read_file`` on a large Kinovea Trajectory CSV, against baselines in the same run.

Writes, in a temporary folder, a Kinovea 2024-style Trajectory CSV of N rows (default 1 000 000):
``"Time"`` plus 4 tracked points (9 columns), every cell quoted, CRLF, numbers with 7 significant
digits, times rounded to the millisecond at 30 fps. Two variants:

* **plain**: every point tracked on every row;
* **holes**: one point tracked only in the second half (empty cells in the first half), the usual
  shape of a real export.

For each, prints the best of ``--repeats`` runs of ``read_file`` in rows per second, the peak of
Python-visible allocations (tracemalloc) during one read relative to the file size, and the growth
of the peak RSS of a fresh process reading it; then the same file through ``numpy.loadtxt`` (plain only: it cannot
read empty cells) and through the ``csv`` module with ``float()``, and the ratios.
For the plain file it also times the whole way to θ, θ̇, θ̈: read, landmarks to angles, and
``kinematics.process`` with the default spec. Targets: >= 1 000 000 rows/s parsing, peak memory
< 10 x the file size.

    .venv/bin/python bench/bench_readers.py [--rows 1000000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import csv
import io
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hns_core.kinematics import process
from hns_core.mapping import select_angles
from hns_core.readers import read_file

HEADER = '"Time","C7/0/X","C7/0/Y","Tragus/0/X","Tragus/0/Y","Hip/0/X","Hip/0/Y","Vertex/0/X","Vertex/0/Y"'


def write_csv(path: Path, rows: int, *, holes: bool) -> None:
    """A Trajectory CSV as Kinovea 2024.1 writes it (CSVHelper: quoted cells, empty cells for holes)."""
    rng = np.random.default_rng(1)
    t = np.round(np.arange(rows) * 1000.0 / 30.0) / 1000.0
    coords = (rng.normal(0.0, 200.0, (8, rows)).cumsum(axis=1) / 50.0).astype(np.float32)
    cols = [[f'"{v:.7g}"' for v in t.tolist()]]
    cols += [[f'"{v:.7g}"' for v in c.tolist()] for c in coords]
    if holes:
        for k in (5, 6):  # "Hip" untracked in the first half
            cols[k][: rows // 2] = [""] * (rows // 2)
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(HEADER + "\r\n")
        f.writelines(",".join(r) + "\r\n" for r in zip(*cols, strict=True))


def best_seconds(fn: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def peak_bytes(fn: Callable[[], object]) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def csv_module(data: bytes) -> np.ndarray:
    rows = csv.reader(io.StringIO(data.decode("utf-8")))
    next(rows)
    return np.array([[float(c) if c else np.nan for c in r] for r in rows])


def loadtxt(data: bytes) -> np.ndarray:
    return np.loadtxt(io.BytesIO(data), delimiter=",", quotechar='"', skiprows=1, encoding="latin-1")


def rss_growth(path: Path) -> int:
    """Growth of the peak RSS (bytes) while a fresh interpreter reads the file already in memory."""
    out = subprocess.run([sys.executable, __file__, "--rss-of", str(path)], check=True, capture_output=True,
                         text=True)
    return int(out.stdout.strip())


def _status_kib(field: str) -> int:
    """A memory figure of this process from /proc/self/status (Linux), in KiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def _measure_rss(path: Path) -> None:
    data = path.read_bytes()
    before = _status_kib("VmRSS")
    read_file(data, path.name)
    print((_status_kib("VmHWM") - before) * 1024)


def run(path: Path, name: str, rows: int, repeats: int) -> None:
    data = path.read_bytes()
    size = len(data)
    rec = read_file(data, path.name)
    assert rec.n_samples == rows and len(rec.points) == 4
    secs = best_seconds(lambda: read_file(data, path.name), repeats)
    peak = peak_bytes(lambda: read_file(data, path.name))
    print(f"\n{name}: {rows:,} rows, {size / 1e6:.1f} MB")
    print(f"  read_file            {secs:7.3f} s  {rows / secs / 1e6:6.2f} M rows/s   "
          f"target >= 1 M rows/s: {'met' if rows / secs >= 1e6 else 'NOT met'}")
    print(f"  peak memory          tracemalloc {peak / 1e6:7.1f} MB = {peak / size:4.1f} x the file   "
          f"target < 10 x: {'met' if peak < 10 * size else 'NOT met'}")
    rss = rss_growth(path)
    print(f"  peak RSS growth      {rss / 1e6:7.1f} MB = {rss / size:4.1f} x the file "
          "(a fresh process, the file already in memory)")
    if name == "plain":  # (with holes, Hip is missing for half the file: the time base rightly refuses it)
        landmarks = {"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}

        def read_and_process() -> object:
            sel = select_angles(read_file(data, path.name), landmarks=landmarks, facing="right",
                                convention="absolute")
            return process(sel.time, sel.theta)

        whole = best_seconds(read_and_process, repeats)
        whole_peak = peak_bytes(read_and_process)
        print(f"  read + landmarks->angles + process (default spec)  {whole:7.3f} s  "
              f"{rows / whole / 1e6:6.2f} M rows/s, peak memory {whole_peak / size:4.1f} x the file")
    baselines: list[tuple[str, Callable[[bytes], np.ndarray]]] = [("csv module + float()", csv_module)]
    if name == "plain":
        baselines.insert(0, ("numpy.loadtxt", loadtxt))
    for label, fn in baselines:
        b = best_seconds(lambda fn=fn: fn(data), 1)
        print(f"  {label:<20} {b:7.3f} s  {rows / b / 1e6:6.2f} M rows/s   read_file is {b / secs:.2f} x as fast")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rss-of", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rss_of:
        _measure_rss(args.rss_of)
        return
    with tempfile.TemporaryDirectory() as tmp:
        for name, holes in (("plain", False), ("holes", True)):
            path = Path(tmp) / f"trajectory_{name}.csv"
            write_csv(path, args.rows, holes=holes)
            run(path, name, args.rows, args.repeats)


if __name__ == "__main__":
    main()

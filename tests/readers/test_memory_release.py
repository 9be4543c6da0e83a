"""A read, failed or not, keeps nothing once its result or error is dropped -- without the cyclic GC.

The service freezes its long-lived heap (``gc.freeze()``) and then rarely runs a full collection,
so anything a failed request left in a reference cycle stayed: a 442-byte ODS kept ~563 MB per
failed request, 17 requests left a worker at 7.8 GB. These tests run with the collector disabled.

Measured on the files below with 20,000 rows, before the fix: 20 failed reads kept 36 MiB (XLSX) to
140 MiB (TXT) -- each error's traceback held the frames of its read; after: nothing.
"""

from __future__ import annotations

import contextlib
import gc
import json
import tracemalloc
from collections.abc import Iterator

import pytest

from hns_core.errors import InputError
from hns_core.readers import read_file

from .conftest import make_ods, make_xlsx
from .hostile import MiB
from .test_properties import VALID


def _late_failures() -> list[tuple[str, bytes]]:
    """Files of every family that fail only after most of them has been read (so a failed read holds a lot)."""
    n = 8_000
    csv = "time,ángulo\n" + "".join(f"{k / 100},{k}\n" for k in range(n)) + "1e9,x\n"
    trajectory = ('"Time","P/0/X","P/0/Y"\r\n' + "".join(f'"{k / 30:.4f}","{k}",\r\n' for k in range(n))
                  + '"x","1","2"\r\n')
    ods = make_ods([["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"],
                    *([k / 30, float(k), 1.0] for k in range(n // 4)), [1e9, "oops", 1.0]])
    xlsx = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]),
                      *((4 + k, [k / 30, float(k), 1.0]) for k in range(n // 4)), (4 + n // 4, [1e9, "oops", 1.0])])
    doc = {"time": [k / 100 for k in range(n)] + ["x"], "theta1": list(range(n + 1))}
    kva = ('<?xml version="1.0"?><KinoveaVideoAnalysis><AverageTimeStampsPerFrame>1</AverageTimeStampsPerFrame>'
           "<CaptureFramerate>25</CaptureFramerate><Tracks><Track name='P'><TrackPointList>"
           + "".join(f"<TrackPoint>{k};{k};{k}</TrackPoint>" for k in range(n)) + "<TrackPoint>1;x;1</TrackPoint>"
           "</TrackPointList></Track></Tracks></KinoveaVideoAnalysis>")
    txt = ("#Kinovea Trajectory data export\n#T X Y\n\n# P\n" + "".join(f"{k / 30:.4f} {k} 1\n" for k in range(n))
           + "x 1 2\n")
    return [("late.csv", csv.encode()), ("late-trajectory.csv", trajectory.encode()), ("late.ods", ods),
            ("late.xlsx", xlsx), ("late.json", json.dumps(doc).encode()), ("late.kva", kva.encode()),
            ("late.txt", txt.encode())]


LATE = _late_failures()


@contextlib.contextmanager
def _no_cyclic_gc() -> Iterator[None]:
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()


@pytest.mark.parametrize(("name", "data"), LATE, ids=[n for n, _ in LATE])
def test_twenty_failed_reads_keep_no_memory(name: str, data: bytes) -> None:
    """The service's pattern: each error kept in a list of problems, in the frame its traceback reaches."""
    with pytest.raises(InputError):
        read_file(data, name)  # (warm: imports, caches)
    with _no_cyclic_gc():
        tracemalloc.start()
        try:
            problems: list[InputError] = []
            start = tracemalloc.get_traced_memory()[0]
            peak_read = 0
            for _ in range(20):
                tracemalloc.reset_peak()
                try:
                    read_file(data, name)
                except InputError as e:
                    problems.append(e)
                peak_read = max(peak_read, tracemalloc.get_traced_memory()[1] - start)
            kept = tracemalloc.get_traced_memory()[0] - start
        finally:
            tracemalloc.stop()
    assert len(problems) == 20 and all(p.fault.line or p.fault.path or p.fault.column for p in problems)
    assert peak_read > MiB // 2       # each read did build something sizeable...
    assert kept < MiB // 2, f"{name}: 20 failed reads kept {kept:,} bytes"  # ...and none of it stayed


@pytest.mark.parametrize(("name", "data"), [*VALID, *LATE], ids=[n for n, _ in [*VALID, *LATE]])
def test_a_read_leaves_no_cyclic_garbage(name: str, data: bytes) -> None:
    """Whatever a read built is freed by reference counting alone: a full collection afterwards finds nothing."""
    with contextlib.suppress(InputError):
        read_file(data, name)  # (warm: lazy imports create cycles once)
    with _no_cyclic_gc():
        try:
            read_file(data, name)
        except InputError as e:
            del e
        assert gc.collect() == 0, f"{name}: the read left objects in reference cycles"

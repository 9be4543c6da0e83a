"""Running a read on hostile input: the outcome, and the peak memory it took (tracemalloc)."""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass

from hns_core.errors import InputError
from hns_core.readers import read_file
from hns_core.recording import Recording

MiB = 1 << 20
BUDGET = 300 * MiB
"""The most a hostile case may allocate (the security test's bound)."""


@dataclass
class Outcome:
    recording: Recording | None
    error: InputError | None
    peak: int  # bytes, traced Python and numpy allocations at their highest during the read

    @property
    def message(self) -> str:
        return str(self.error) if self.error is not None else ""


def measured(fn: Callable[[], Recording]) -> Outcome:
    """Run ``fn`` under tracemalloc; any exception other than an InputError propagates (a bug)."""
    tracemalloc.start()
    try:
        try:
            rec, err = fn(), None
        except InputError as e:
            rec, err = None, e
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return Outcome(rec, err, peak)


def read_hostile(data: bytes, name: str, budget: int = BUDGET, **kw: str | None) -> Outcome:
    """``read_file`` on hostile bytes: the outcome, after checking it stayed within ``budget`` bytes."""
    out = measured(lambda: read_file(data, name, **kw))
    assert out.peak < budget, f"{name}: peak {out.peak / MiB:.1f} MiB, budget {budget / MiB:.0f} MiB"
    return out

"""Admission control: how much heavy work one worker takes on at once.

A request's memory grows with its frames (about 1.7 kB per frame while it is computed and
encoded, measured in docs/deploy.md), so each worker admits at most ``max_frames_in_flight``
frames of work at a time. A request that would go over waits for nothing: it is answered 503 with
``Retry-After`` at once, so a client backs off instead of a worker swapping or being killed. A
request larger than the whole budget (it is still within ``max_frames``) is admitted when the
worker is otherwise idle, so no legal request is refused forever.

The work runs on the thread pool, so the counter is guarded by a lock; a ticket is released
when its request's answer has been built.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from hns_core.kinematics import ProcessingSpec

from .problems import Problem

__all__ = ["Admission", "frames_estimate"]


def frames_estimate(time: np.ndarray, processing: ProcessingSpec, max_frames: int) -> int:
    """The frames a trajectory will be computed on: its samples, or its span at a given output rate
    (at most ``max_frames``: more is refused by the time base before any work)."""
    t = np.asarray(time, dtype=float)
    t = t[np.isfinite(t)]
    n = int(t.size)
    if processing.sample_rate_hz != "auto" and n > 1:
        n = max(n, int(min(max_frames, (float(t.max()) - float(t.min())) * float(processing.sample_rate_hz) + 1)))
    return min(n, max_frames)


class Admission:
    def __init__(self, max_frames_in_flight: int) -> None:
        self.budget = max_frames_in_flight
        self._lock = threading.Lock()
        self.in_flight = 0

    def acquire(self, frames: int) -> int:
        """Take ``frames`` of the budget, or raise the 503 problem; returns what was taken."""
        frames = max(int(frames), 1)
        with self._lock:
            if self.in_flight and self.in_flight + frames > self.budget:
                busy = self.in_flight
                raise Problem("busy", f"this worker is computing {busy} frames; {frames} more would exceed its budget "
                              f"of {self.budget} frames in flight: retry shortly", headers={"Retry-After": "1"},
                              errors=[{"detail": "the service is busy", "expected": "a retry after Retry-After"}])
            self.in_flight += frames
        return frames

    def release(self, frames: int) -> None:
        with self._lock:
            self.in_flight = max(0, self.in_flight - frames)

    @contextmanager
    def ticket(self, frames: int) -> Iterator[None]:
        taken = self.acquire(frames)
        try:
            yield
        finally:
            self.release(taken)

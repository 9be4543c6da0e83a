"""Admission control: how much heavy work one worker takes on at once.

A request's memory grows with its frames (about 1.7 kB per frame while it is computed and
encoded, measured in docs/deploy.md), so each worker admits at most ``max_frames_in_flight``
frames of work at a time. A request that would go over waits for nothing: it is answered 503 with
``Retry-After`` at once, so a client backs off instead of a worker swapping or being killed. A
request larger than the whole budget (it is still within ``max_frames``) is admitted when the
worker is otherwise idle, so no legal request is refused forever.

A batch of files is one request (:class:`BatchTicket`): every file's ticket is taken from its header,
and the sum admitted at once, before any file is read.

The work runs on the thread pool, so the counter is guarded by a lock; a ticket is released
when its request's answer has been built.

Short requests (at most ``SERIAL_FRAMES`` frames of work) run one at a time per worker, in
arrival order (:meth:`Admission.run`). A worker has one core: CPU-bound requests sharing it on
the thread pool all finish late (a burst of k requests of s seconds each all end near k·s), while
taken in turn they end at s, 2s, ... k·s, half the mean wait, with fewer interpreter-lock hand-offs
between threads (8 clients on 2 workers, 1000-frame requests, `bench/bench_service.py`'s servers
side by side: 0–11 % more requests per second and 0–17 % less worker CPU per request, within this
machine's noise). Longer requests keep the thread pool, so a short request never queues behind
a long one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import TypeVar

import anyio
import numpy as np
from fastapi.concurrency import run_in_threadpool

from hns_core.errors import LimitError
from hns_core.kinematics import ProcessingSpec
from hns_core.kinematics.timebase import frames_estimate as core_frames_estimate
from hns_core.readers import Preflight

from .problems import Problem

__all__ = ["BYTES_PER_FRAME", "SERIAL_FRAMES", "Admission", "BatchTicket", "file_ticket", "frames_estimate",
           "read_ticket", "work_frames"]

BYTES_PER_FRAME = 1_800
"""Memory per frame of work while a request is computed and encoded (docs/deploy.md): what the
frames budget stands for. A file's read counts against it at this rate, before the read."""

T = TypeVar("T")

SERIAL_FRAMES = 20_000
"""Requests of at most this many frames of work (about 0.1 s of CPU) run one at a time per worker."""


def frames_estimate(time: Sequence[float] | np.ndarray, processing: ProcessingSpec, max_frames: int) -> int:
    """The frames a trajectory will be computed on, as the core estimates them before any work
    (:func:`hns_core.kinematics.timebase.frames_estimate`), at most ``max_frames`` (more is refused
    by the time base before any work)."""
    return core_frames_estimate(time, processing, max_frames)


def work_frames(time: Sequence[float], processing: ProcessingSpec) -> int:
    """The frames of work of a request, for choosing its lane: the core's estimate, worked out no
    further than SERIAL_FRAMES + 1."""
    return core_frames_estimate(time, processing, SERIAL_FRAMES + 1)


def file_ticket(pre: Preflight, processing: ProcessingSpec, max_frames: int, filename: str) -> int:
    """The frames of budget a file takes before it is read: the frames it will be computed on (at
    most ``max_frames``) or its read's memory in frames of work (:data:`BYTES_PER_FRAME`), whichever
    is more.

    Raises
    ------
    LimitError
        When its header says exactly how many frames it holds (a C3D) and they, or the uniform grid at
        ``processing.sample_rate_hz`` over their span, are more than ``max_frames``: refused before the
        read, as the analysis would refuse it after.
    """
    frames = pre.frames or 0
    if pre.exact and frames:
        n = float(frames)
        if processing.sample_rate_hz != "auto" and pre.rate_hz and frames > 1:
            n = max(n, (frames - 1) / pre.rate_hz * float(processing.sample_rate_hz) + 1.0)
        if n > max_frames:
            what = (f"{frames} frames" if n == frames else
                    f"{frames} frames at {pre.rate_hz:g} Hz, {int(n)} at {processing.sample_rate_hz:g} Hz")
            raise LimitError(f"{what}; the limit is {max_frames} (from the file's header, before reading it)",
                             file=filename, path=("time",), limit=max_frames, requested=int(n))
        frames = int(n)
    return max(1, min(frames, max_frames), read_ticket(pre))


def read_ticket(pre: Preflight) -> int:
    """A read's memory in frames of work (:data:`BYTES_PER_FRAME`, rounded up)."""
    return max(1, -(-pre.read_bytes // BYTES_PER_FRAME))


class Admission:
    def __init__(self, max_frames_in_flight: int) -> None:
        self.budget = max_frames_in_flight
        self._lock = threading.Lock()
        self.in_flight = 0
        self._serial: anyio.CapacityLimiter | None = None  # made in the event loop, on first use

    async def run(self, frames: int, fn: Callable[..., T], *args: object) -> T:
        """``fn(*args)`` on the thread pool: one at a time per worker when ``frames`` (see
        :func:`work_frames`) is at most SERIAL_FRAMES, alongside the others otherwise."""
        if frames > SERIAL_FRAMES:
            return await run_in_threadpool(fn, *args)
        if self._serial is None:
            self._serial = anyio.CapacityLimiter(1)
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._serial)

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

    def resize(self, taken: int, frames: int) -> int:
        """A ticket of ``taken`` frames made ``frames`` (at least 1): a smaller one gives the rest back; a
        larger one takes the difference, or raises the 503 problem when other requests hold the budget
        (a request alone on its worker may go over it, as with :meth:`acquire`). Returns the new size."""
        frames = max(int(frames), 1)
        with self._lock:
            extra = frames - taken
            others = self.in_flight - taken
            if extra > 0 and others > 0 and self.in_flight + extra > self.budget:
                raise Problem("busy", f"this worker is computing {others} frames for other requests; {frames} "
                              f"would exceed its budget of {self.budget} frames in flight: retry shortly",
                              headers={"Retry-After": "1"},
                              errors=[{"detail": "the service is busy", "expected": "a retry after Retry-After"}])
            self.in_flight = max(0, self.in_flight + extra)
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


class BatchTicket:
    """The tickets of a batch's files, admitted as one: their sum is taken at once, before any file is
    read, so a busy worker refuses the batch before its work and a batch alone on its worker may go over
    the budget, as one request may. :meth:`resize` makes one file's share the frames it will be computed
    on, counting only other requests as others; :meth:`release` gives back what is held, once (a late
    resize after it, from a thread still running when the request was cancelled, changes nothing).

    Raises
    ------
    Problem
        The 503 ``busy`` problem, from the constructor (:meth:`Admission.acquire`) or a :meth:`resize`
        that grows the batch while other requests hold the budget.
    """

    def __init__(self, admission: Admission, shares: Mapping[int, int]) -> None:
        self._admission = admission
        self._lock = threading.Lock()
        self._released = False
        self.shares = {key: max(int(frames), 1) for key, frames in shares.items()}
        self.held = admission.acquire(sum(self.shares.values())) if self.shares else 0

    def resize(self, key: int, frames: int) -> None:
        """File ``key``'s share made ``frames`` (at least 1)."""
        frames = max(int(frames), 1)
        with self._lock:
            if self._released:
                return
            self.held = self._admission.resize(self.held, self.held - self.shares[key] + frames)
            self.shares[key] = frames

    def release(self) -> None:
        with self._lock:
            if not self._released:
                self._released = True
                self._admission.release(self.held)

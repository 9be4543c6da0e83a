"""Where a request's time went, for the ``Server-Timing`` response header (W3C Server Timing).

The computing operations answer with the wall time of each stage in milliseconds, e.g.
``Server-Timing: parse;dur=0.14, process;dur=1.70, dynamics;dur=0.80, encode;dur=0.95``:
``parse`` the JSON body (or ``read`` the files and map their angles), ``process`` the time
base, smoothing and derivatives, ``dynamics`` the inverse dynamics, ``encode`` the answer. For
a batch each stage is the sum over its files. Browsers show the header in their developer
tools; bench/bench_service.py prints its medians. It is not part of the answer's body, which
stays identical from run to run.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from time import perf_counter

from starlette.requests import Request

__all__ = ["Timings", "timings_of", "HEADER", "HEADER_DOC"]

HEADER = "Server-Timing"
HEADER_DOC = {HEADER: {"description": "Wall time of each stage in ms (W3C Server Timing): parse (or read), "
                                      "process, dynamics, encode; for a batch, summed over its files.",
                       "schema": {"type": "string"},
                       "example": "parse;dur=0.140, process;dur=1.702, dynamics;dur=0.801, encode;dur=0.951"}}


class Timings:
    """Stage durations (s) of one request, in the order the stages first ran."""

    def __init__(self) -> None:
        self.stages: dict[str, float] = {}

    def add(self, name: str, seconds: float) -> None:
        self.stages[name] = self.stages.get(name, 0.0) + seconds

    def merge(self, stages: dict[str, float]) -> None:
        """Add stages timed elsewhere (``Analysis.timings``)."""
        for name, seconds in stages.items():
            self.add(name, seconds)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        started = perf_counter()
        try:
            yield
        finally:
            self.add(name, perf_counter() - started)

    def header(self) -> str:
        return ", ".join(f"{name};dur={seconds * 1e3:.3f}" for name, seconds in self.stages.items())


def timings_of(request: Request) -> Timings:
    """This request's Timings (created on first use)."""
    timings = getattr(request.state, "timings", None)
    if timings is None:
        timings = request.state.timings = Timings()
    return timings

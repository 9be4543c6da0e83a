"""The exceptions raised by hns_core.

Every error a caller can cause is an :class:`InputError`; the service maps each
class below to one problem type and one HTTP status (``service/problems.py``).
Anything else escaping hns_core is a bug.

::

    HnsError                      base of everything hns_core raises on purpose
    └── InputError                the caller's input cannot be used (carries where and what was expected)
        ├── SubjectError          impossible anthropometry: non-positive length or mass, CG outside its segment, ...
        ├── TrajectoryError       unusable arrays: unequal lengths, non-finite values, time not increasing, ...
        ├── ProcessingError       an impossible processing choice: cutoff at or above Nyquist, gap too long, ...
        ├── MappingError          which columns are theta1..3 (or which points are the landmarks) is missing,
        │                         ambiguous or names something the file does not have; lists what was found
        └── ReaderError           a file cannot be parsed: file, line, column and what was expected
            └── UnsupportedFormatError
                                  a file recognised but not supported (e.g. a chronometer export);
                                  the message names the export to use instead

Locations are 1-based (line 1 is the first line of the file) and JSON pointers
are relative to the object the caller passed (``/subject/trunk/mass``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "HnsError",
    "InputError",
    "SubjectError",
    "TrajectoryError",
    "ProcessingError",
    "MappingError",
    "ReaderError",
    "UnsupportedFormatError",
    "Fault",
]


@dataclass(frozen=True)
class Fault:
    """One thing wrong with the input, and where.

    Attributes
    ----------
    detail:
        What is wrong, in plain words ("must be positive, got -1.2 kg").
    pointer:
        JSON pointer into the object the caller passed, e.g. ``/subject/trunk/mass``
        or ``/theta2/17``; None when not applicable.
    file, line, column:
        For file input: the file's name as given by the caller (never used as a path),
        the 1-based line (or row) and the 1-based column number or the column's name.
    expected:
        What would have been accepted ("a number", "strictly increasing time").
    """

    detail: str
    pointer: str | None = None
    file: str | None = None
    line: int | None = None
    column: int | str | None = None
    expected: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """The non-empty fields, for serialisation."""
        return {k: v for k, v in self.__dict__.items() if v is not None}


class HnsError(Exception):
    """Base class of every exception hns_core raises on purpose."""


class InputError(HnsError):
    """The caller's input cannot be used.

    ``str(err)`` is a one-line summary; ``err.faults`` lists every fault found
    (at least one), each with its location.
    """

    def __init__(
        self,
        detail: str,
        *,
        pointer: str | None = None,
        file: str | None = None,
        line: int | None = None,
        column: int | str | None = None,
        expected: str | None = None,
        faults: list[Fault] | None = None,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        if faults:
            self.faults: list[Fault] = list(faults)
        else:
            self.faults = [Fault(detail, pointer, file, line, column, expected)]

    @property
    def fault(self) -> Fault:
        """The first (often the only) fault."""
        return self.faults[0]

    def __str__(self) -> str:  # "file.csv, line 3, column 2: expected a number"
        f = self.fault
        where = []
        if f.file is not None:
            where.append(f.file)
        if f.line is not None:
            where.append(f"line {f.line}")
        if f.column is not None:
            where.append(f"column {f.column}")
        if f.pointer is not None and f.file is None:
            where.append(f.pointer)
        prefix = ", ".join(where)
        return f"{prefix}: {self.detail}" if prefix else self.detail


class SubjectError(InputError):
    """Impossible anthropometry or model parameters."""


class TrajectoryError(InputError):
    """Angle or time arrays that cannot be used as given."""


class ProcessingError(InputError):
    """A filtering, resampling or differentiation choice that cannot be applied."""


class MappingError(InputError):
    """A column or landmark mapping that is missing, ambiguous or names nothing in the file.

    ``available`` lists what the file does have, so the caller can choose.
    """

    def __init__(self, detail: str, *, available: list[str] | None = None, **kw: Any) -> None:
        super().__init__(detail, **kw)
        self.available: list[str] = list(available or [])


class ReaderError(InputError):
    """A file that cannot be parsed; the fault names file, line, column and what was expected."""


class UnsupportedFormatError(ReaderError):
    """A recognised file that hns does not read; the message names the export to use instead."""


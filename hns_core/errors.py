"""The exceptions raised by hns_core, and where a fault is.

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
        ├── LimitError            the input asks for more work than the caller's budget (frames after
        │                         resampling, cells, members ...): refused before the work is done
        └── ReaderError           a file cannot be parsed: file, line, column and what was expected
            └── UnsupportedFormatError
                                  a file recognised but not supported (e.g. a chronometer export);
                                  the message names the export to use instead

Where a fault is, neutrally (no JSON pointers, no HTTP): a :class:`Fault` carries

* ``path``: a path into what the caller passed, as a tuple of names and indices. Options are
  named as in :class:`hns_core.analysis.AnalysisOptions` (``("processing", "cutoff_hz")``,
  ``("subject", "trunk", "mass")``, ``("mapping", "landmarks", "c7")``); the arrays of a
  trajectory are ``("time", i)`` (sample i) and ``("theta", i, j)`` (sample i of angle j, 0 = θ1
  trunk), likewise ``theta_dot``, ``theta_ddot``, ``base``; a whole array is ``("theta",)`` and
  a whole angle ``("theta", None, j)``. Inside an uploaded JSON file, the path into the file.
* for files, ``file``, ``line`` (1-based line, or sheet row), ``column`` (1-based) and
  ``column_name``, as the reader found them.

The service turns a path into a JSON pointer (``/theta2/70``) or a form field once, in
``service/locations.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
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
    "LimitError",
    "Fault",
    "Path",
    "describe_path",
]

#: A location in the caller's input: names and indices (None for "every index").
Path = tuple[str | int | None, ...]


def describe_path(path: Path) -> str:
    """``("theta", 70, 2)`` -> ``"theta[70][2]"``; ``("subject", "trunk", "mass")`` -> ``"subject.trunk.mass"``."""
    out = ""
    for part in path:
        if isinstance(part, int) or part is None:
            out += f"[{'*' if part is None else part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


@dataclass(frozen=True)
class Fault:
    """One thing wrong with the input, and where.

    Attributes
    ----------
    detail:
        What is wrong, in plain words ("must be positive, got -1.2 kg").
    path:
        Where in what the caller passed (see the module docstring); ``()`` when not applicable.
    file, line, column, column_name:
        For file input: the file's name as given by the caller (never used as a path), the
        1-based line (or sheet row), the 1-based column number (or, where the format has no
        numbered columns, a name) and the column's header.
    expected:
        What would have been accepted ("a number", "strictly increasing time").
    line_kind:
        What ``line`` counts when it is not a text line: "row" (a spreadsheet's row) or "frame"
        (a C3D file's frame number); None for a line of text.
    """

    detail: str
    path: Path = ()
    file: str | None = None
    line: int | None = None
    column: int | str | None = None
    column_name: str | None = None
    expected: str | None = None
    line_kind: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """The non-empty fields, for serialisation (``path`` as a list)."""
        d = {k: v for k, v in self.__dict__.items() if v is not None and k != "path"}
        if self.path:
            d["path"] = list(self.path)
        return d

    def within(self, *prefix: str | int) -> Fault:
        """The same fault, its path under ``prefix`` (for a value validated on its own)."""
        return replace(self, path=tuple(prefix) + self.path)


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
        path: Path = (),
        file: str | None = None,
        line: int | None = None,
        column: int | str | None = None,
        column_name: str | None = None,
        expected: str | None = None,
        faults: list[Fault] | None = None,
        line_kind: str | None = None,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        if faults:
            self.faults: list[Fault] = list(faults)
        else:
            self.faults = [Fault(detail, tuple(path), file, line, column, column_name, expected, line_kind)]

    @property
    def fault(self) -> Fault:
        """The first (often the only) fault."""
        return self.faults[0]

    def within(self, *prefix: str | int) -> InputError:
        """The same error with every fault's path under ``prefix``."""
        return self.replaced([f.within(*prefix) for f in self.faults])

    def replaced(self, faults: list[Fault], detail: str | None = None) -> InputError:
        """The same error (class, detail, extra attributes) with other faults (and another detail)."""
        err = type(self).__new__(type(self))
        err.__dict__.update(self.__dict__)
        err.detail = self.detail if detail is None else detail
        Exception.__init__(err, err.detail)
        err.faults = list(faults)
        return err

    def __str__(self) -> str:  # "file.csv, line 3, column 2: expected a number"
        f = self.fault
        where = []
        if f.file is not None:
            where.append(f.file)
        if f.line is not None:
            where.append(f"{f.line_kind or 'line'} {f.line}")
        if f.column is not None:
            where.append(f"column {f.column}" + (f" ({f.column_name!r})" if f.column_name else ""))
        elif f.column_name is not None:
            where.append(f"column {f.column_name!r}")
        if f.path and f.file is None:
            where.append(describe_path(f.path))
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


class LimitError(InputError):
    """The input is legal but asks for more work than the budget the caller set (``limit`` and
    ``requested`` say how much); refused before that work is done."""

    def __init__(self, detail: str, *, limit: float | None = None, requested: float | None = None,
                 **kw: Any) -> None:
        super().__init__(detail, **kw)
        self.limit = limit
        self.requested = requested


class ReaderError(InputError):
    """A file that cannot be parsed; the fault names file, line, column and what was expected."""


class UnsupportedFormatError(ReaderError):
    """A recognised file that hns does not read; the message names the export to use instead."""

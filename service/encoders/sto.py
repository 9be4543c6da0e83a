"""OpenSim Storage (``.sto``) output: columns of numbers with a time column, as OpenSim reads them.

Layout::

    <name>
    version=1
    nRows=<rows>
    nColumns=<columns, time included>
    inDegrees=no
    # <free-text header line>          (optional, any number)
    endheader
    time<TAB>label<TAB>label...
    0<TAB>0.1<TAB>...

What OpenSim's readers require, and how this writer meets it (opensim-core 4.x,
``DelimFileAdapter``/``STOFileAdapter`` behind ``TimeSeriesTable`` and the legacy ``Storage``):

* A header line that looks like a data row (a digit, then only digits, dots, spaces, tabs and
  minus signs) aborts the read ("Missing end of header block"); a line containing ``=`` becomes
  metadata (``DataType=...`` would change how the file is read); a line containing ``endheader``
  ends the header for the adapter factory; the legacy reader takes a line's first word as a key
  (``nRows``, ``version``, ``inDegrees``...). So free-text lines are written as ``# <text>``
  comments -- ``#`` is a key the legacy reader ignores -- with line breaks turned to spaces,
  ``=`` to ``:`` and ``endheader`` to ``end header``; an empty one is left out (SIMM is said to
  trip over a lone ``#``).
* Column labels are split on tabs by the adapters and on any white space by the legacy reader:
  labels must have no white space.
* Numbers are parsed with C++ streams in the classic locale: shortest round-trip decimals
  (Python's ``repr``) come back as the same doubles. ``TimeSeriesTable`` requires strictly
  increasing time.
* ``NaN`` is read as NaN by ``TimeSeriesTable`` (any token a C++ stream cannot parse becomes NaN
  there, so ``inf`` would too: infinities are refused here). The legacy ``Storage`` reader, which
  OpenSim uses for ``version=1`` files, cannot read ``NaN`` at all: it stops at the first one.
  Files with NaN therefore load as tables but not as a ``Storage`` (checked with opensim 4.6,
  where ``version=3``, the version its own writer uses, lets ``Storage`` read them through the
  adapter).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence

import numpy as np

from hns_core.analysis import Analysis
from hns_core.normalisation import normalisation
from hns_core.results import table_columns

from .csv import echo_lines
from .rows import number_rows

__all__ = ["to_sto", "sto_chunks", "result_sto"]

_RESERVED_FIRST_WORDS = {"name", "nr", "nrows", "datarows", "nc", "ncolumns", "datacolumns", "units", "version",
                         "indegrees", "angles", "endheader", "#", "range", "wrap", "enforce_loops",
                         "enforce_constraints", "calc_derivatives", "keys"}
_DATA_LIKE = re.compile(r"[0-9][0-9. \t-]+")
_ENDHEADER = re.compile("endheader", re.IGNORECASE)


def to_sto(columns: Sequence[tuple[str, np.ndarray]], *, name: str, header_lines: Sequence[str] = ()) -> bytes:
    """:func:`sto_chunks`, whole."""
    return b"".join(sto_chunks(columns, name=name, header_lines=header_lines))


def sto_chunks(columns: Sequence[tuple[str, np.ndarray]], *, name: str, header_lines: Sequence[str] = ()
               ) -> Iterator[bytes]:
    """An OpenSim Storage file of the given columns.

    Parameters
    ----------
    columns:
        ``[("time", t), (label, values), ...]``: the first is the time in seconds, strictly
        increasing and finite; every array is 1-D of the same length (at least one row). Values
        may be NaN (written ``NaN``), not infinite. Labels are unique, non-empty and without
        white space.
    name:
        The first line (the table's name in OpenSim): one line, without ``=``, not a header key,
        not a line of numbers.
    header_lines:
        Free text for people, written as ``# ...`` comment lines that OpenSim ignores.

    Returns
    -------
    bytes
        UTF-8, LF line ends, tab-separated, ``inDegrees=no`` (hns writes SI units and radians).

    Raises
    ------
    ValueError
        For any argument that breaks the rules above: these are programming errors, not input.
    """
    if not columns or columns[0][0] != "time":
        raise ValueError("the first column must be ('time', seconds)")
    labels = [str(label) for label, _ in columns]
    for label in labels:
        if not label or any(ch.isspace() for ch in label):
            raise ValueError(f"column label {label!r} is empty or contains white space")
    if len(set(labels)) < len(labels):
        raise ValueError(f"column labels repeat: {labels}")
    arrays = [np.asarray(values, dtype=np.float64) for _, values in columns]  # flags as 0.0/1.0
    n = arrays[0].shape[0] if arrays[0].ndim == 1 else -1
    if n < 1 or any(a.shape != (n,) for a in arrays):
        raise ValueError("every column must be 1-D with the same number (at least one) of rows")
    time = arrays[0]
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise ValueError("time must be finite and strictly increasing")
    for label, a in zip(labels, arrays, strict=True):
        if np.isinf(a).any():
            raise ValueError(f"column {label!r} holds an infinity, which OpenSim would read as NaN")
    lines = [_name_line(name), "version=1", f"nRows={n}", f"nColumns={len(columns)}", "inDegrees=no"]
    lines += [f"# {text}" for text in (_comment(h) for h in header_lines) if text]
    lines += ["endheader", "\t".join(labels)]
    yield ("\n".join(lines) + "\n").encode("utf-8")
    yield from number_rows(arrays, sep=b"\t", null=b"NaN", newline=b"\n")


def _comment(text: str) -> str:
    s = " ".join(str(text).split())
    return _ENDHEADER.sub("end header", s.replace("=", ":"))


def _name_line(name: str) -> str:
    s = str(name)
    first = re.split(r"[ \t=]", s.strip(), maxsplit=1)[0].lower()
    if (not s.strip() or s != s.strip() or any(ch in s for ch in "\r\n=") or first in _RESERVED_FIRST_WORDS
            or "endheader" in s.lower() or _DATA_LIKE.fullmatch(s)):
        raise ValueError(f"name {name!r} cannot be the first line of a Storage file: one line, no '=', not a "
                         "header key, not a line of numbers")
    return s


def result_sto(analysis: Analysis, *, filename: str | None = None) -> Iterator[bytes]:
    """One analysis as an OpenSim Storage: ``time``, ``F1``, ``F2``, ``F3``, then the other result columns
    under their CSV names (the frame flags as 0/1), the echo in ``#`` comment lines."""
    cols = []
    for c, v in table_columns(analysis, analysis.options.omit):
        # time and F1-F3 under OpenSim's names (their unit, normalised or not, in the header's name line)
        label = {("time",): "time", ("F1",): "F1", ("F2",): "F2", ("F3",): "F3"}.get(c.key, c.name)
        cols.append((label, v))
    cols.sort(key=lambda cv: ["time", "F1", "F2", "F3"].index(cv[0]) if cv[0] in ("time", "F1", "F2", "F3") else 4)
    norm = normalisation(analysis.options.normalise, analysis.options.subject)
    name = ("hns inverse dynamics (N·m; N; SI units, radians)" if norm is None else
            f"hns inverse dynamics (moments in {norm.moment_unit}; forces in {norm.force_unit}; radians)")
    return sto_chunks(cols, name=name, header_lines=echo_lines(analysis, filename))

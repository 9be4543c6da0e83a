"""Results as CSV: one row per frame, a unit in every column name, the echo in ``#`` lines.

The layout: the row of column names first, then the ``#`` lines (what was computed and how), then
one row per frame. The ``#`` lines are written unquoted, so that both
``numpy.genfromtxt(path, delimiter=",", names=True, comments="#")`` (which takes its names from the
first line) and ``pandas.read_csv(path, comment="#")`` read the file as it is. They echo text the
caller chose (a file name,
mapping names in the notes), so no cell of them may start a spreadsheet formula: control
characters become spaces and every comma is followed by a space, so that each cell a spreadsheet
splits off starts with a space, which makes it text (OWASP, CSV injection). The JSON they echo is
still JSON. Text cells of the table itself (its header) are neutralised and quoted.
"""

from __future__ import annotations

import io
import re
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from hns_core.analysis import OMITTABLE, Analysis
from hns_core.results import table_columns

from .. import __version__
from .json import dumps
from .rows import number_rows

__all__ = ["to_csv", "csv_chunks", "csv_safe", "comment_line", "result_csv", "echo_lines"]

_FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "|", "%")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_COMMA = re.compile(r",(?! )")


def csv_safe(text: str) -> str:
    """Neutralise a text cell that a spreadsheet would evaluate (OWASP CSV injection):
    prefix it with an apostrophe, then quote it for CSV."""
    if text.startswith(_FORMULA_START):
        text = "'" + text
    return '"' + text.replace('"', '""') + '"'


def comment_line(text: str) -> str:
    """One ``#`` line: no control characters, a space after every comma."""
    return "# " + _COMMA.sub(", ", _CONTROL.sub(" ", text))


def echo_lines(analysis: Analysis, filename: str | None) -> list[str]:
    """What every table answer says about how it was made (without the leading "# ")."""
    d = analysis.dynamics
    omit = analysis.options.omit
    lines = [f"hns {__version__}: head-neck-spine inverse dynamics ({d.model} model)"]
    if filename is not None:
        lines.append(f"file: {filename}")
    lines += [
        "input: " + dumps(analysis.input.as_dict()).decode(),
        "subject: " + dumps(analysis.subject.as_dict()).decode(),
        "processing: " + dumps(analysis.kinematics.applied).decode(),
        "K_Nm_per_rad: " + dumps(d.K).decode(),
        "M0_kg_m2: " + dumps(d.M0).decode(),
    ]
    if omit:
        lines.append(f"omitted: {', '.join(name for name in OMITTABLE if name in omit)}")
    return lines + [f"note: {n}" for n in analysis.notes]


def to_csv(columns: Sequence[tuple[str, np.ndarray]], header_lines: Iterable[str] = ()) -> bytes:
    """CSV with one column per (name, array): the names, the ``#`` lines, the rows."""
    return b"".join(csv_chunks(columns, header_lines))


def csv_chunks(columns: Sequence[tuple[str, np.ndarray]], header_lines: Iterable[str] = ()) -> Iterator[bytes]:
    """:func:`to_csv` in pieces: the head, then the rows in chunks (see ``rows.py``)."""
    out = io.StringIO()
    out.write(",".join(csv_safe(name) if not name.isidentifier() else name for name, _ in columns))
    out.write("\r\n")
    for line in header_lines:
        out.write(comment_line(line))
        out.write("\r\n")
    yield out.getvalue().encode("utf-8")
    if columns:
        yield from number_rows([a for _, a in columns])


def result_csv(analysis: Analysis, *, filename: str | None = None) -> Iterator[bytes]:
    """One row per frame, the columns of the core's table (without the parts the options omit; the
    edge and interpolated flags stay, as they qualify every row); subject and processing in # lines.
    In pieces: ``b"".join(result_csv(...))`` is the file."""
    cols = [(c.name, v) for c, v in table_columns(analysis, analysis.options.omit)]
    return csv_chunks(cols, echo_lines(analysis, filename))

"""Bytes to text, text to cells, cells to numbers: the helpers every text-based reader shares.

Kinovea's text exports are not locale-neutral (FORMATS.md §2, §14.1-14.8): the encoding may be
UTF-8 with or without a byte-order mark, cp1252 after an Excel re-save or UTF-16 after an Excel
"Unicode text" re-save; the column separator is the Windows list separator; the decimal mark is
``.`` or ``,``. This module decides each of these once per file and says what it decided.

Numeric tables are parsed by :func:`parse_numeric_rows`: a vectorised path (``numpy.loadtxt`` on
the raw bytes) handles well-formed files at about a million rows per second, and an exact
line-by-line path takes over for anything else, either reading it or naming the first line and
column it cannot read.
"""

from __future__ import annotations

import io
import json
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from hns_core.errors import Path, ReaderError, UnsupportedFormatError
from hns_core.readers import limits

__all__ = [
    "SNIFF_LINES",
    "Dialect",
    "Header",
    "TextFile",
    "decode",
    "fail",
    "first_lines",
    "json_number",
    "json_pointer",
    "load_json",
    "parse_number",
    "parse_numeric_rows",
    "parse_whitespace_block",
    "read_header",
    "shown",
    "sniff_dialect",
    "split_cells",
    "split_lines",
]

SNIFF_LINES = 50
"""How many data lines the separator sniffer looks at."""

_BOMS: tuple[tuple[bytes, str, str, str], ...] = (
    # (mark, codec, encoding name, note)
    (b"\xef\xbb\xbf", "utf-8-sig", "UTF-8", "UTF-8 with a byte-order mark (removed)"),
    (b"\xff\xfe", "utf-16", "UTF-16 LE",
     "UTF-16 little-endian with a byte-order mark (an Excel 'Unicode text' re-save?)"),
    (b"\xfe\xff", "utf-16", "UTF-16 BE", "UTF-16 big-endian with a byte-order mark"),
)
_SEPARATOR_CANDIDATES = ("\t", ";", ",", "|")
_SEPARATOR_NAMES = {"\t": "tab", ";": "';'", ",": "','", "|": "'|'"}
_QUOTED_HEADER = re.compile(r'"(?:[^"]|"")*"(.+?)"')
_QUOTED_CELL = re.compile(r'"(?:[^"]|"")*"')
_NUMBER = re.compile(
    r"[+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE | re.ASCII
)
_COMMA_TO_POINT = bytes.maketrans(b",", b".")
_NON_SPACE = re.compile(rb"\S")
_LINE_END = re.compile(r"[\r\n]")
_EMPTY_CELL_PROBE = 65536


def shown(text: str, limit: int = 40) -> str:
    """``repr`` of what was found, shortened for a message (``'0:00.9999…'``)."""
    return repr(text if len(text) <= limit else text[: limit - 1] + "…")


def fail(
    file: str,
    detail: str,
    *,
    line: int | None = None,
    column: int | str | None = None,
    expected: str | None = None,
    path: Path = (),
    unsupported: bool = False,
    line_kind: str | None = None,
) -> ReaderError:
    """Build the error to raise for a file that cannot be read.

    Parameters
    ----------
    file:
        The file's name as the caller gave it.
    detail:
        What is wrong, in plain words ("expected a number, found 'abc'").
    line, column:
        1-based position, when known.
    expected:
        What would have been accepted.
    path:
        For JSON files, the path of the offending value in the file (``("data", "timeseries", 0, "time", 3)``);
        the service makes it a JSON pointer.
    unsupported:
        True for a recognised format that hns does not read (an :class:`UnsupportedFormatError`).
    line_kind:
        What ``line`` counts when it is not a line of text: "frame" (a C3D's), "row" (a spreadsheet's).
    """
    cls = UnsupportedFormatError if unsupported else ReaderError
    return cls(detail, file=file, line=line, column=column, expected=expected, path=path, line_kind=line_kind)


@dataclass(frozen=True)
class TextFile:
    """A decoded text file.

    Attributes
    ----------
    filename:
        The file's name as the caller gave it (echoed in messages, never opened).
    encoding:
        The encoding used, in words ("UTF-8", "Windows-1252 (cp1252)").
    raw, raw_start:
        ASCII-compatible bytes holding the same text from ``raw[raw_start:]`` (the file itself
        for UTF-8 and cp1252, a UTF-8 re-encoding for UTF-16). Numbers are ASCII in every
        encoding, so the vectorised number parser works on these bytes in place.
    notes:
        What was decided to decode the file.
    decoded:
        The characters, when decoding was needed to check the encoding; None for pure ASCII,
        which :attr:`text` decodes only when asked (large numeric files never need it).
    """

    filename: str
    encoding: str
    raw: bytes
    raw_start: int
    notes: tuple[str, ...]
    decoded: str | None = field(default=None, repr=False)

    @cached_property
    def text(self) -> str:
        """All the characters, line ends as in the file."""
        if self.decoded is not None:
            return self.decoded
        return str(memoryview(self.raw)[self.raw_start :], "ascii")

    def head(self, n: int = 1 << 20) -> str:
        """About the first ``n`` characters, without decoding the rest of a large ASCII file."""
        if self.decoded is not None or "text" in self.__dict__:
            return self.text[:n]
        return str(memoryview(self.raw)[self.raw_start : self.raw_start + n], "ascii")


def decode(data: bytes, filename: str) -> TextFile:
    """Decode a text export (FORMATS.md §14.1-14.2).

    A byte-order mark decides UTF-8 or UTF-16; otherwise strict UTF-8 is tried, then
    Windows-1252 (what Excel writes when it re-saves a CSV as "ANSI").

    Raises
    ------
    ReaderError
        For an empty file or bytes that are not text in any of these encodings.
    """
    if not data or data.isspace():  # (not data.strip(), which copies the whole file)
        raise fail(filename, "the file is empty", expected="a Kinovea export or a CSV/JSON file with data")
    for bom, codec, name, note in _BOMS:
        if data.startswith(bom):
            note = f"encoding: {note}"
            if codec == "utf-8-sig" and data[len(bom):].isascii():
                return _checked(TextFile(filename, name, data, len(bom), (note,)))
            text = _strict(data, codec, filename, name)
            raw, start = (data, len(bom)) if codec == "utf-8-sig" else (text.encode("utf-8"), 0)
            return _checked(TextFile(filename, name, raw, start, (note,), text))
    if b"\x00" in data:
        if _looks_utf16le(data):
            text = _strict(data, "utf-16-le", filename, "UTF-16 LE")
            note = "encoding: UTF-16 little-endian without a byte-order mark (guessed from its zero bytes)"
            return _checked(TextFile(filename, "UTF-16 LE", text.encode("utf-8"), 0, (note,), text))
        raise fail(filename, "this is a binary file, not a text export", expected="a text, spreadsheet or KVA file")
    if data.isascii():
        return _checked(TextFile(filename, "UTF-8", data, 0, ("encoding: UTF-8 (plain ASCII)",)))
    try:
        return _checked(TextFile(filename, "UTF-8", data, 0, ("encoding: UTF-8",), data.decode("utf-8")))
    except UnicodeDecodeError:
        pass
    try:
        text = data.decode("cp1252")
    except UnicodeDecodeError as err:
        raise fail(
            filename,
            f"byte {err.start + 1} (0x{data[err.start]:02x}) is neither UTF-8 nor Windows-1252 text",
            expected="UTF-8, UTF-16 or Windows-1252 text",
        ) from None
    note = "encoding: not valid UTF-8, read as Windows-1252 (typical of a file re-saved by Excel)"
    return _checked(TextFile(filename, "Windows-1252 (cp1252)", data, 0, (note,), text))


def _strict(data: bytes, codec: str, filename: str, name: str) -> str:
    try:
        return data.decode(codec)
    except UnicodeDecodeError as err:
        raise fail(filename, f"invalid {name} text at byte {err.start + 1}", expected=f"valid {name} text") from None


def _looks_utf16le(data: bytes) -> bool:
    head = data[:2000]
    odd, even = head[1::2], head[0::2]
    return len(head) >= 4 and odd.count(0) > 0.9 * len(odd) and even.count(0) < 0.1 * len(even)


def _checked(tf: TextFile) -> TextFile:
    if tf.decoded is None:
        return tf  # ASCII: checked for NUL bytes and emptiness on the bytes already
    if "\x00" in tf.decoded:
        raise fail(tf.filename, "this is a binary file, not a text export", expected="a text, spreadsheet or KVA file")
    if not tf.decoded.strip():
        raise fail(tf.filename, "the file is empty", expected="a Kinovea export or a CSV/JSON file with data")
    return tf


def split_lines(text: str) -> list[str]:
    """Split on CRLF, CR or LF (and nothing else: unlike ``str.splitlines``)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def first_lines(tf: TextFile, n: int) -> list[str]:
    """The first ``n`` lines (CRLF, CR or LF), without splitting (or decoding) the rest of a large file.

    Only the first :data:`~hns_core.readers.limits.TEXT_MAX_HEADER_LINE_CHARS` characters are
    split; a line cut there is left out.

    Raises
    ------
    ReaderError
        When no complete non-blank line fits in them (the header line is longer than the cap).
    """
    limit = limits.TEXT_MAX_HEADER_LINE_CHARS
    head = tf.head(limit + 1)
    lines = split_lines(head)
    if len(head) > limit:
        lines.pop()  # may be cut mid-line
        if not any(ln.strip() for ln in lines):
            number = len(lines) + 1
            start = max(head.rfind("\n"), head.rfind("\r")) + 1  # the lines before it are blank
            end = _LINE_END.search(tf.text, start)
            length = (end.start() if end else len(tf.text)) - start
            raise limits.exceeded(tf.filename, "TEXT_MAX_HEADER_LINE_CHARS", limit,
                                  f"the line is {length:,} characters long", line=number, unit=" characters")
    return lines[:n]


@dataclass(frozen=True)
class Dialect:
    """How a delimited file separates its cells.

    separator: the text between two cells (one character in practice, any string in principle).
    quoted:    True when the header cells are all quoted (Kinovea 2023.1+ ``CSVHelper``).
    how:       how the separator was found, for the notes.
    """

    separator: str
    quoted: bool
    how: str


def sniff_dialect(lines: Sequence[str], header_index: int, filename: str) -> Dialect:
    """Find the column separator (FORMATS.md §14.5).

    A quoted header gives it directly: the text between the first cell's closing quote and the
    second cell's opening quote. Otherwise the candidates ``tab ; , |`` are tried and the one that
    gives the header's number of cells (at least two) on at least 90 % of the next lines wins.

    Parameters
    ----------
    lines:
        The file's first lines (at least the header and up to :data:`SNIFF_LINES` data lines).
    header_index:
        0-based index of the header line in ``lines``.
    """
    header = lines[header_index]
    if header.startswith('"'):
        m = _QUOTED_HEADER.match(header)
        if m:
            return Dialect(m.group(1), True, f"column separator {_name(m.group(1))} (read from the quoted header)")
        if _QUOTED_CELL.fullmatch(header.strip()):
            raise fail(filename, "the header has a single cell", line=header_index + 1, expected="at least two columns")
    data = [ln for ln in lines[header_index + 1 : header_index + 1 + SNIFF_LINES] if ln.strip()]
    best: tuple[float, str] | None = None
    for sep in _SEPARATOR_CANDIDATES:
        n = header.count(sep) + 1
        if n < 2:
            continue
        agree = sum(ln.count(sep) + 1 == n for ln in data) / len(data) if data else 1.0
        if agree >= 0.9 and (best is None or agree > best[0]):
            best = (agree, sep)
    if best is None:
        hint = ""
        if "," in "".join(data) and ";" not in header and "\t" not in header:
            hint = " (the decimal mark may be ',' as well as the separator, which cannot be told apart)"
        raise fail(
            filename,
            "cannot tell the column separator: none of tab, ';', ',' or '|' gives the header's number of "
            f"cells on the data lines{hint}",
            line=header_index + 1,
            expected="a header and data lines with the same number of cells",
        )
    return Dialect(best[1], False, f"column separator {_name(best[1])} (the same number of cells on every line)")


@dataclass(frozen=True)
class Header:
    """The header of a delimited text file.

    index:   0-based line index of the header (the first non-blank line).
    dialect: how the cells are separated.
    cells:   the header's cells, unquoted and stripped.
    lines:   the file's first lines (the header and up to ``2 * SNIFF_LINES`` more), for sniffing.
    """

    index: int
    dialect: Dialect
    cells: list[str]
    lines: list[str]

    def first_row(self, filename: str) -> list[str]:
        """The cells of the first non-blank line after the header (``[]`` when there is none)."""
        fi = next((i for i in range(self.index + 1, len(self.lines)) if self.lines[i].strip()), None)
        return split_cells(self.lines[fi], self.dialect.separator, filename, fi + 1) if fi is not None else []


def read_header(tf: TextFile) -> Header:
    """Find the header line of a delimited text file, its separator and its cells.

    Raises
    ------
    ReaderError
        No non-blank line, a header line longer than the cap, a separator that cannot be told,
        or more cells than :data:`~hns_core.readers.limits.TEXT_MAX_COLUMNS`.
    """
    lines = first_lines(tf, 2 * SNIFF_LINES)
    hi = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if hi is None:
        raise fail(tf.filename, f"no header in the first {len(lines)} lines", expected="a header line")
    dialect = sniff_dialect(lines, hi, tf.filename)
    n = lines[hi].count(dialect.separator) + 1
    if n > limits.TEXT_MAX_COLUMNS:
        raise limits.exceeded(tf.filename, "TEXT_MAX_COLUMNS", limits.TEXT_MAX_COLUMNS,
                              f"the header has {n:,} cells", line=hi + 1, unit=" columns")
    cells = [c.strip() for c in split_cells(lines[hi], dialect.separator, tf.filename, hi + 1)]
    return Header(hi, dialect, cells, lines)


def _name(sep: str) -> str:
    return _SEPARATOR_NAMES.get(sep) or shown(sep)


def split_cells(line: str, sep: str, filename: str, line_no: int) -> list[str]:
    """Split one line into cells, unquoting quoted cells (``""`` inside quotes is one ``"``).

    Raises
    ------
    ReaderError
        For an unclosed quote or a quoted cell followed by something other than the separator.
    """
    if '"' not in line:
        return line.split(sep)
    cells: list[str] = []
    i, n = 0, len(line)
    while True:
        if line.startswith('"', i):
            m = _QUOTED_CELL.match(line, i)
            if m is None:
                raise fail(filename, "a quote is never closed", line=line_no, column=len(cells) + 1,
                           expected="a closing quote")
            cells.append(m.group()[1:-1].replace('""', '"'))
            i = m.end()
            if i == n:
                return cells
            if not line.startswith(sep, i):
                raise fail(filename, f"expected the separator {_name(sep)} after a quoted cell, found {line[i]!r}",
                           line=line_no, column=len(cells), expected=f"the separator {_name(sep)}")
            i += len(sep)
        else:
            j = line.find(sep, i)
            if j < 0:
                cells.append(line[i:])
                return cells
            cells.append(line[i:j])
            i = j + len(sep)


def parse_number(cell: str) -> float | None:
    """One cell as a number: ``.`` or ``,`` decimal mark, exponent, ``NaN``/``inf``; empty is NaN.

    Returns None when the cell is not a number (the caller reports where).
    """
    s = cell.strip()
    if not s:
        return float("nan")
    if _NUMBER.fullmatch(s):
        return float(s.replace(",", "."))
    return None


def parse_numeric_rows(
    tf: TextFile,
    header_index: int,
    dialect: Dialect,
    columns: Sequence[str],
) -> tuple[np.ndarray, str, np.ndarray]:
    """Parse every line after the header as numbers.

    Empty cells are NaN, blank lines are skipped. In a cell, ``.`` or ``,`` is the decimal mark
    (Kinovea never writes thousands separators, FORMATS.md §14.8).

    Parameters
    ----------
    tf:
        The decoded file.
    header_index:
        0-based line index of the header.
    dialect:
        The separator, from :func:`sniff_dialect`.
    columns:
        The header cells; each data line must have as many cells.

    Returns
    -------
    values:
        ``(n_rows, len(columns))`` float64.
    decimal:
        The decimal mark seen: ``","`` when any number uses a comma, else ``"."``.
    lines:
        ``(n_rows,)`` int64: the 1-based line each row was read from.

    Raises
    ------
    ReaderError
        Naming the first line and column that is not a number, or a line with the wrong number
        of cells.
    """
    fast = _fast_numeric(tf, header_index, dialect.separator, len(columns))
    return fast if fast is not None else _exact_numeric(tf, header_index, dialect, columns)


_LINE_BREAK = re.compile(rb"\r\n|\r|\n")


def _body_start(buf: bytes, start: int, lines: int) -> int | None:
    """Offset in ``buf`` after ``lines`` lines from ``start`` (as :func:`split_lines` counts them).

    None when one of those lines ends with a lone CR: the vectorised parser would count lines
    differently, so the exact parser must decide.
    """
    pos = start
    for _ in range(lines):
        m = _LINE_BREAK.search(buf, pos)
        if m is None:
            return len(buf)
        if m.group() == b"\r":
            return None
        pos = m.end()
    return pos


def _row_lines(buf: bytes, start: int, first_line: int, n_rows: int) -> np.ndarray | None:
    """The 1-based lines of the ``n_rows`` rows ``numpy.loadtxt`` read from ``buf[start:]``, or None if unsure.

    ``loadtxt`` skips empty lines (nothing, or a lone CR before the LF) and fails on anything else
    it cannot read, so the rows are the non-empty LF-separated lines. Without empty lines (the
    usual case, found by counting line feeds) they are consecutive.
    """
    breaks = buf.count(b"\n", start)
    segments = breaks + 1 - (buf.endswith(b"\n") or len(buf) == start)
    if segments == n_rows:
        return np.arange(first_line, first_line + n_rows, dtype=np.int64)
    body = np.frombuffer(buf, dtype=np.uint8, offset=start)
    nl = np.flatnonzero(body == 10)
    begins = np.concatenate(([0], nl + 1))
    ends = np.concatenate((nl, [body.size]))
    length = ends - begins
    lone_cr = (length == 1) & (body[np.minimum(begins, max(body.size - 1, 0))] == 13) if body.size else length < 0
    rows = np.flatnonzero((length > 0) & ~lone_cr)
    return rows.astype(np.int64) + first_line if rows.size == n_rows else None


def _fast_numeric(tf: TextFile, header_index: int, sep: str, ncols: int) -> tuple[np.ndarray, str, np.ndarray] | None:
    """``numpy.loadtxt`` on the raw bytes after the header; None whenever the exact parser must decide.

    Empty cells are first written as ``nan``: with the replacements the first 64 KiB need (for a
    Trajectory CSV, the X/Y pairs of an object not tracked at that time), then, if that is not
    enough, with all of them.
    """
    if len(sep) != 1 or not sep.isascii() or sep in "\"\r\n0123456789.+-eEnN":
        return None
    raw, skip = tf.raw, header_index + 1
    start = _body_start(raw, tf.raw_start, skip)
    if start is None:
        return None
    if _NON_SPACE.search(raw, start) is None:
        return np.empty((0, ncols)), ".", np.empty(0, dtype=np.int64)
    decimal = "."
    if sep != "," and raw.find(b",", start) >= 0:
        raw, decimal = raw.translate(_COMMA_TO_POINT), ","  # one byte for one: offsets are kept
    bsep = sep.encode("ascii")
    probe = raw[start : start + _EMPTY_CELL_PROBE]
    plan = _fill_plan(probe, bsep)
    values = None
    if not plan:
        values = _loadtxt(raw, start, sep, ncols)
    for replacements in (plan, _all_empty_cells(bsep)):
        if values is None and replacements:
            filled = _fill(raw, replacements, bsep)
            values = _loadtxt(filled, _body_start(filled, tf.raw_start, skip) or 0, sep, ncols)
    if values is None:
        return None
    lines = _row_lines(tf.raw, start, header_index + 2, values.shape[0])  # filling keeps the line structure
    return (values, decimal, lines) if lines is not None else None


_LOADTXT_PIECE = 1 << 20
"""Bytes of whole lines per ``numpy.loadtxt`` call: about 20 ms of parsing, for which it holds the
interpreter lock; a 60 MB file read in one call held it 0.3-1 s, and the event loop with it."""


def _loadtxt(data: bytes, start: int, sep: str, ncols: int) -> np.ndarray | None:
    """``numpy.loadtxt`` of ``data[start:]``, in pieces of whole lines (:data:`_LOADTXT_PIECE`); None
    when any piece cannot be read so (a split inside a quoted cell is one: the exact parser decides)."""
    blocks = []
    pos, n = start, len(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        while pos < n:
            end = data.find(b"\n", min(n, pos + _LOADTXT_PIECE))
            end = n if end < 0 else end + 1
            piece, pos = data[pos:end], end
            if _NON_SPACE.search(piece) is None:
                continue  # blank lines only: loadtxt skips them, but warns for a piece of nothing else
            try:
                values = np.loadtxt(io.BytesIO(piece), delimiter=sep, quotechar='"', comments=None, dtype=np.float64,
                                    ndmin=2, encoding="latin-1")
            except (ValueError, Warning):
                return None
            if values.shape[1] != ncols:
                return None
            blocks.append(values)
    if not blocks:
        return None
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks)


def _all_empty_cells(sep: bytes) -> list[tuple[bytes, bytes]]:
    """Replacements writing ``nan`` into every empty cell: ``a,,b``, ``a,`` at a line end, ``,b`` at a start.

    Longest first; ``sep sep`` twice, so that any run of empty cells is filled.
    """
    nan = b"nan"
    return [
        (sep * 3, sep + nan + sep + nan + sep),
        (sep * 2 + b"\r", sep + nan + sep + nan + b"\r"),
        (sep * 2 + b"\n", sep + nan + sep + nan + b"\n"),
        (sep * 2, sep + nan + sep),
        (sep * 2, sep + nan + sep),
        (sep + b"\r", sep + nan + b"\r"),
        (sep + b"\n", sep + nan + b"\n"),
        (b"\n" + sep, b"\n" + nan + sep),
    ]


def _fill_plan(probe: bytes, sep: bytes) -> list[tuple[bytes, bytes]]:
    """The replacements of :func:`_all_empty_cells` that the probe needs, tried on the probe itself."""
    plan = []
    for old, new in _all_empty_cells(sep):
        if old in probe:
            plan.append((old, new))
            probe = probe.replace(old, new)
    return plan


def _fill(buf: bytes, replacements: list[tuple[bytes, bytes]], sep: bytes) -> bytes:
    for old, new in replacements:
        buf = buf.replace(old, new)
    return buf + b"nan" if buf.endswith(sep) else buf


def _exact_numeric(
    tf: TextFile, header_index: int, dialect: Dialect, columns: Sequence[str]
) -> tuple[np.ndarray, str, np.ndarray]:
    lines = split_lines(tf.text)
    ncols, sep = len(columns), dialect.separator
    rows: list[list[float]] = []
    numbers: list[int] = []
    comma = False
    for i in range(header_index + 1, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        numbers.append(i + 1)
        cells = split_cells(line, sep, tf.filename, i + 1)
        if len(cells) != ncols:
            raise fail(tf.filename, f"expected {ncols} cells as in the header, found {len(cells)}",
                       line=i + 1, expected=f"{ncols} cells separated by {_name(sep)}")
        row = []
        for j, cell in enumerate(cells):
            v = parse_number(cell)
            if v is None:
                raise fail(tf.filename, f"expected a number, found {shown(cell)} (column '{columns[j]}')",
                           line=i + 1, column=j + 1, expected="a number")
            row.append(v)
        comma = comma or any("," in c for c in cells)
        rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, ncols), ("," if comma else "."), np.array(numbers, np.int64)


def parse_whitespace_block(lines: Sequence[str]) -> np.ndarray | None:
    """Whitespace-separated numeric lines (either decimal mark) as a 2-D array, vectorised.

    Returns None when any line is not plain numbers or the lines have different lengths, so that
    the caller can parse them one by one and report where.
    """
    if not lines:
        return None
    blob = "\n".join(lines).replace(",", ".").encode("ascii", errors="replace")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.loadtxt(io.BytesIO(blob), delimiter=None, comments=None, dtype=np.float64, ndmin=2,
                              encoding="latin-1")
        except (ValueError, Warning):
            return None


def load_json(tf: TextFile) -> tuple[Any, tuple[str, ...]]:
    """Parse JSON text; ``NaN`` literals are accepted; every number is read as a float (so an integer of
    any length is a number, not an error).

    A key repeated within one object is refused (which value was meant cannot be told), except in
    the objects of a Kinovea export's ``data.times``: Kinovea writes a multi-section stopwatch as
    repeated keys there (FORMATS.md §7), and hns does not read them; those keep the last value and
    are noted. Linear in the document (the objects with repeated keys are found in one walk).

    Raises
    ------
    ReaderError
        With the line and column of a syntax error, for nesting too deep to parse, or for a
        repeated key, naming it and the JSON pointer of its object.
    """
    repeated: dict[int, tuple[dict[str, Any], str]] = {}  # id(object) -> (object, its first repeated key)

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out = dict(items)
        if len(out) != len(items):
            seen: set[str] = set()
            key = next(k for k, _ in items if k in seen or seen.add(k))  # type: ignore[func-returns-value]
            repeated[id(out)] = (out, key)
        return out

    try:
        obj = json.loads(tf.text, object_pairs_hook=pairs, parse_int=float)
    except json.JSONDecodeError as err:
        raise fail(tf.filename, f"invalid JSON: {err.msg}", line=err.lineno, column=err.colno,
                   expected="valid JSON") from None
    except RecursionError:
        raise fail(tf.filename, "the JSON is nested too deeply to read", expected="a flat JSON structure") from None
    if not repeated:
        return obj, ()
    kinovea = isinstance(obj, dict) and isinstance(obj.get("metadata"), dict) and isinstance(obj.get("data"), dict)
    tolerated: list[str] = []
    for path, key in _paths_of(obj, repeated):
        if kinovea and len(path) == 3 and path[:2] == ("data", "times"):
            tolerated.append(key)
            continue
        where = json_pointer(*path)
        raise fail(tf.filename, f"{where or 'the top-level object'}: the key {shown(key)} appears more than once",
                   path=(*path, key), expected="each key once per object")
    keys = ", ".join(shown(k) for k in dict.fromkeys(tolerated[:5]))
    return obj, (f"the stopwatch entries of data.times repeat the key(s) {keys} (as Kinovea writes multi-section "
                 "stopwatches): not read",)


def _paths_of(obj: Any, wanted: dict[int, tuple[dict[str, Any], str]]) -> list[tuple[tuple[str | int, ...], str]]:
    """The JSON paths of the ``wanted`` objects (by id), in document order, found in one iterative walk."""
    found: list[tuple[tuple[str | int, ...], str]] = []
    parents: list[tuple[int, str | int]] = []  # per visited node: (index of its parent, its key there)
    stack: list[tuple[Any, int]] = [(obj, -1)]
    while stack and len(found) < len(wanted):
        node, me = stack.pop()
        if isinstance(node, dict):
            if id(node) in wanted and wanted[id(node)][0] is node:
                path: list[str | int] = []
                i = me
                while i >= 0:
                    i, k = parents[i]
                    path.append(k)
                found.append((tuple(reversed(path)), wanted[id(node)][1]))
            children: Any = node.items()
        elif isinstance(node, list):
            children = enumerate(node)
        else:
            continue
        for k, v in reversed(list(children)):
            if isinstance(v, (dict, list)):
                parents.append((me, k))
                stack.append((v, len(parents) - 1))
    return found


def json_pointer(*parts: str | int) -> str:
    """How a message names a place in a JSON file, as RFC 6901 writes it: ``json_pointer("a/b", 3)`` is ``/a~1b/3``.

    For the text of a message only: the fault's location is the path itself (``fail(path=...)``),
    made a JSON pointer by the service (``service/locations.py``)."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def json_number(value: Any, filename: str, path: tuple[str | int, ...]) -> float:
    """A JSON value as a number: numbers, ``null`` (NaN) and numeric strings such as ``"NaN"``.

    ``path`` locates the value in the file (named in the message only if the value is refused, so
    that reading a million numbers builds no text).

    Raises
    ------
    ReaderError
        For anything else (booleans, objects, other strings), naming the JSON pointer.
    """
    if type(value) is float:
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if value is None:
        return float("nan")
    if isinstance(value, str):
        v = parse_number(value)
        if v is not None and value.strip():
            return v
    found = shown(value) if isinstance(value, str) else {bool: "true/false", list: "a list", dict: "an object"}.get(
        type(value), type(value).__name__)
    raise fail(filename, f"{json_pointer(*path)}: expected a number, found {found}", path=path,
               expected='a number, null or "NaN"')

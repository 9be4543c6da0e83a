"""Kinovea's spreadsheet exports: XLSX and ODS (2023.1+), MS-XML SpreadsheetML 2003 and ODF (0.8.15-0.9.5).

Each sheet is streamed row by row (never held as a tree or a grid) into a scanner that finds the
track tables as their rows go by (FORMATS.md §8-§10, §14.14):

* **2023.1+ block layout** (XLSX, ODS): a title row (the object's name), a row of point names, a
  header row ``Time (s) | X (px) | Y (px) | ...`` (units in the headers; ODS 2025.1+ may end with
  ``Angle (°)``), then numeric rows until an empty row. The key-image tables above them
  (``Key images``, ``Positions``, ``Angles`` ...) hold single values and are not read.
* **0.8.15-0.9.5 XSLT layout** (MS-XML ``.xml``, ODF): per track ``Track`` / ``Label : <name>`` /
  ``Coords (x,y:cm; t:time)`` / ``x | y | t`` and rows whose ``t`` is a textual timecode; times may
  repeat (kept, and noted).

XLSX cells are SpreadsheetML ``<c>``/``<v>`` with shared strings; ODS cells are read from
``office:value`` (the display text is in the writer's culture); MS-XML cells from ``<Data>``.
Every sample keeps its sheet row (``line_kind="row"``). Zip members are size-bounded, XML is parsed
with DTDs refused (:mod:`.containers`), and rows, columns, cells and ODS repeat counts are capped
before they are expanded (:mod:`.limits`).
"""

from __future__ import annotations

import re
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hns_core.errors import ReaderError
from hns_core.readers import limits
from hns_core.readers.containers import StopParsing, parse_xml, stream_xml
from hns_core.readers.registry import FormatInfo, Probe, Reader
from hns_core.readers.series import (
    AngleTrack,
    PointTrack,
    angle_unit_in,
    assemble,
    drop_backing_tracks,
    parse_timecode,
    resolve_time,
)
from hns_core.readers.text import fail, shown
from hns_core.recording import Recording

__all__ = ["MSXML_READER", "ODS_READER", "XHTML_READER", "XLSX_READER", "is_ods", "read_msxml", "read_ods",
           "read_xlsx"]

XLSX = FormatInfo("kinovea-xlsx", "Kinovea XLSX export", ("2023.1+",), "positions", extensions=(".xlsx",),
                  media_types=("application/vnd.openxmlformats-officedocument.spreadsheetml.sheet",))
ODS = FormatInfo("kinovea-ods", "Kinovea ODS export", ("0.8.15-0.9.5 (ODF)", "2023.1+", "2025.1+ (Angle column)"),
                 "angles and positions", extensions=(".ods", ".odf", ".fods"),
                 media_types=("application/vnd.oasis.opendocument.spreadsheet",))
MSXML = FormatInfo("kinovea-msxml", "Kinovea Microsoft Excel (MS-XML, SpreadsheetML 2003)", ("0.8.15-0.9.5",),
                   "positions", extensions=(".xml",), media_types=("application/xml", "text/xml"))
XHTML = FormatInfo("kinovea-xhtml", "Kinovea Web (.html) export", ("0.8.15-0.9.5",), "nothing usable", False,
                   "the .kva project file, or the 'Gnuplot (.txt)' or 'Microsoft Excel (.xml)' export",
                   extensions=(".html", ".htm", ".xhtml"), media_types=("text/html", "application/xhtml+xml"))

Cell = float | str
Row = dict[int, Cell]

_ODS_MIME = "application/vnd.oasis.opendocument.spreadsheet"
_TIME_HEADER = re.compile(r"\s*Time \((?P<unit>[^)]*)\)\s*", re.IGNORECASE)  # fullmatch: linear ([^)] vs '\)')
_AXIS_HEADER = re.compile(r"\s*(?P<axis>[XY]) \((?P<unit>[^)]*)\)\s*")       # as above
_ANGLE_HEADER = re.compile(r"\s*Angle \((?P<unit>[^)]*)\)\s*", re.IGNORECASE)
_LEGACY_UNIT = re.compile(r"\(\s*x\s*,\s*y\s*:\s*(?P<unit>[^;)]+?)\s*;")  # backtracks: on bounded text only
_LEGACY_UNIT_CHARS = 256  # "Coordinates (x,y: px; t:time)" is 30 characters
_REF = re.compile(r"([A-Z]{1,3})([0-9]{1,9})")  # bounded
_COUNT = re.compile(r"[0-9]{1,9}")              # bounded
_KEY_IMAGE_TITLES = {"key images", "positions", "distances", "angles", "times", "points", "lines", "stopwatches"}
_Y_NOTE = ("coordinates taken as Kinovea's calibrated world coordinates, Y up (the default export mode); "
           "with the 'pixels' export mode Y points down")


# --------------------------------------------------------------------------------------------
# public readers


def read_xlsx(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea 2023.1+ XLSX export (also after a re-save by Excel)."""
    sheet = _first_sheet_path(probe)
    shared = _shared_strings(probe)
    scanner = _Scanner(probe.filename, sheet)
    _xlsx_rows(probe.zip_member(sheet, limits.ZIP_MEMBER_BYTES["worksheet"]), shared, scanner)
    return _recording(scanner, time_unit, fmt=XLSX, float32=True)


def read_ods(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea ODS export: the 2023.1+ block layout or the 0.8.15-0.9.5 ODF layout.

    The file is a zip archive, or a flat ODF document (``<office:document>``, ``.fods``).
    """
    if probe.is_zip:
        if "content.xml" not in probe.zip_names():
            raise fail(probe.filename, "the archive has no content.xml", expected="an ODS spreadsheet")
        scanner = _Scanner(probe.filename, "content.xml")
        _ods_rows(probe.zip_member("content.xml", limits.ZIP_MEMBER_BYTES["content.xml"]), scanner)
    else:
        scanner = _Scanner(probe.filename, None)
        _ods_rows(probe.data, scanner)
    return _recording(scanner, time_unit, fmt=ODS, float32=False)


def read_msxml(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea 0.8.15-0.9.5 "Microsoft Excel (MS-XML)" export (SpreadsheetML 2003)."""
    scanner = _Scanner(probe.filename, None)
    n_sheets = _msxml_rows(probe.data, scanner)
    notes = [f"the workbook has {n_sheets} worksheets: only the first was read"] if n_sheets > 1 else []
    return _recording(scanner, time_unit, fmt=MSXML, float32=False, notes=notes)


def is_ods(probe: Probe) -> bool:
    """True for an OpenDocument spreadsheet archive: its ``mimetype`` member says so (read only if tiny)."""
    cap = limits.ZIP_MEMBER_BYTES["mimetype"]
    if "mimetype" not in probe.zip_names() or probe.zip().getinfo("mimetype").file_size > cap:
        return False
    try:
        return probe.zip_member("mimetype", cap)[:100].decode("ascii", "replace").strip() == _ODS_MIME
    except ReaderError:
        return False


def _sniff_ods(probe: Probe) -> bool:
    if probe.is_zip:
        return is_ods(probe) or ("content.xml" in probe.zip_names() and probe.extension == ".ods")
    return "<office:document" in (probe.xml_head() or "")


def _sniff_xlsx(probe: Probe) -> bool:
    names = probe.zip_names()
    return "[Content_Types].xml" in names or any(n.startswith("xl/") for n in names)


def _sniff_msxml(probe: Probe) -> bool:
    head = probe.xml_head() or ""
    return 'progid="excel.sheet"' in head or "urn:schemas-microsoft-com:office:spreadsheet" in head


def _sniff_xhtml(probe: Probe) -> bool:
    head = probe.xml_head() or ""
    return "<html" in head or "<!doctype html" in head


def _refuse_xhtml(probe: Probe, *, time_unit: str | None = None) -> Recording:
    raise fail(probe.filename, "this is a Kinovea Web (.html) export, which hns does not read", unsupported=True,
               expected=XHTML.use_instead)


# --------------------------------------------------------------------------------------------
# track tables, found as the rows go by


@dataclass
class _Table:
    """One track table: its header, then its data rows as they arrive."""

    title: str
    header_row: int
    keys: list[str]
    time_unit: str | None             # from the header, None for legacy textual timecodes
    length_unit: str | None
    angle_unit: str | None            # ODS 2025.1+ 'Angle (°)' column, when present
    legacy: bool
    ncols: int                        # value columns after the time (2 per point, +1 for an angle)
    times: array = field(default_factory=lambda: array("d"))       # modern: the time cells
    texts: list[Cell] = field(default_factory=list)                # legacy: the raw timecode cells
    values: array = field(default_factory=lambda: array("d"))      # the value columns, row after row
    rows: array = field(default_factory=lambda: array("q"))        # the sheet row of each sample

    def columns(self) -> list[np.ndarray]:
        """The value columns, each ``(n_rows,)``."""
        table = np.frombuffer(self.values, dtype=np.float64).reshape(-1, self.ncols)
        return [np.ascontiguousarray(table[:, k]) for k in range(self.ncols)]


class _Scanner:
    """Receives a sheet's non-empty rows in order and collects its track tables (FORMATS.md §14.14).

    A table continues while the next row is the very next row number and starts with a number; any
    other row ends it and may itself be the header of the next. The three rows above a header (title,
    point names, legacy label and unit) are the only ones kept.
    """

    def __init__(self, filename: str, part: str | None) -> None:
        self.filename, self.part = filename, part
        self.tables: list[_Table] = []
        self.skipped: set[str] = set()
        self.recent: dict[int, Row] = {}
        self.current: _Table | None = None
        self.last_row = 0
        self.cells = 0          # non-empty cells seen (SHEET_MAX_CELLS)
        self.allocated = 0      # table cells filled in, NaN included (MERGE_MAX_AMPLIFICATION)
        self.present = 0        # table cells that the file has
        self.stray: list[int] = []  # rows that start with a number after a table ended: not read, but said

    def count(self, n: int, row: int) -> None:
        """Account for ``n`` more non-empty cells, refusing before the cap is passed."""
        if self.cells + n > limits.SHEET_MAX_CELLS:
            raise limits.exceeded(self.filename, "SHEET_MAX_CELLS", limits.SHEET_MAX_CELLS,
                                  f"{_in(self.part)}the sheet has more than {limits.SHEET_MAX_CELLS:,} non-empty cells",
                                  line=row, unit=" cells", line_kind="row")
        self.cells += n

    def row(self, r: int, cells: Row) -> None:
        """The non-empty cells of sheet row ``r`` (1-based columns)."""
        if r <= self.last_row:
            raise fail(self.filename, f"{_in(self.part)}row {r} comes after row {self.last_row}", line=r,
                       line_kind="row",
                       expected="rows in increasing order")
        t = self.current
        # A data row: a number first; in an x | y | t table also a row with only its timecode (a frame
        # whose point was not tracked, or was deleted by hand): NaN there, not the end of the table.
        untracked = t is not None and t.legacy and 1 not in cells and 2 not in cells and isinstance(cells.get(3), str)
        if t is not None and r == self.last_row + 1 and (isinstance(cells.get(1), float) or untracked):
            self._data(t, r, cells)
            self.last_row = r
            return
        self.current = None
        self.recent = {k: v for k, v in self.recent.items() if k >= r - 3}
        first = _text(cells.get(1))
        if first.lower() in _KEY_IMAGE_TITLES:
            self.skipped.add(first)
        if m := _TIME_HEADER.fullmatch(first):
            self.current = self._modern(r, cells, m.group("unit"))
        elif [_text(cells.get(c)).lower() for c in (1, 2, 3)] == ["x", "y", "t"] and 4 not in cells:
            self.current = self._legacy(r)
        if self.current is not None:
            self.tables.append(self.current)
        elif self.tables and isinstance(cells.get(1), float):
            self.stray.append(r)
        self.recent[r] = cells
        self.last_row = r

    def _modern(self, r: int, row: Row, time_unit: str) -> _Table | None:
        """A 2023.1+ block whose ``Time (<time_unit>)`` header is row ``r``, or None if the row is not one."""
        last = max(row)
        if len(row) != last:  # a gap among the headers: not a table (and no loop over empty columns)
            return None
        heads = [_text(row[c]) for c in range(2, last + 1)]
        angle_unit = None
        if heads and (m := _ANGLE_HEADER.fullmatch(heads[-1])):
            angle_unit, heads = m.group("unit"), heads[:-1]
        axes = [m for h in heads if (m := _AXIS_HEADER.fullmatch(h)) is not None]
        if not axes or len(axes) != len(heads) or [a.group("axis") for a in axes] != ["X", "Y"] * (len(axes) // 2):
            return None
        n_points = len(axes) // 2
        names_row = self.recent.get(r - 1, {})
        names = [_text(v) for c, v in sorted(names_row.items()) if c >= 2 and _text(v)]
        keys = names if len(names) == n_points else [str(i) for i in range(n_points)]
        title = _text(self.recent.get(r - 2, {}).get(1)) or f"Object at row {r - 2}"
        return _Table(title, r, keys, time_unit, axes[0].group("unit") or None, angle_unit, False,
                      len(heads) + (angle_unit is not None))

    def _legacy(self, r: int) -> _Table:
        """A 0.8.15-0.9.5 ``x | y | t`` track table whose header is row ``r``."""
        above = [self.recent.get(r - k, {}) for k in (1, 2, 3)]
        label = next((row for row in above if _text(row.get(1)).lower().startswith("label")), {})
        title = _text(label.get(2)) or f"Track at row {r}"
        unit = next((m.group("unit") for row in above if (m := _legacy_unit(_text(row.get(1))))), None)
        return _Table(title, r, ["0"], None, unit, None, True, 2)

    def _data(self, t: _Table, r: int, cells: Row) -> None:
        self.allocated += t.ncols + 1
        self.present += len(cells)
        if self.allocated > max(limits.MERGE_FLOOR_CELLS, limits.MERGE_MAX_AMPLIFICATION * self.present):
            raise limits.exceeded(self.filename, "MERGE_MAX_AMPLIFICATION", limits.MERGE_MAX_AMPLIFICATION,
                                  f"{_in(self.part)}the tables' rows have {self.allocated:,} cells but the file "
                                  f"holds {self.present:,} of them", line=r, unit=" cells per value read",
                                  line_kind="row")
        t.rows.append(r)
        if t.legacy:  # x | y | t
            t.values.append(_number(cells.get(1), r, 1, self.filename))
            t.values.append(_number(cells.get(2), r, 2, self.filename))
            t.texts.append(cells.get(3, ""))
            return
        t.times.append(cells[1])  # a float: checked by row()
        values = [_NAN] * t.ncols  # only the cells the row has are looked at: no Python loop over empty ones
        for c, v in cells.items():
            if 2 <= c <= t.ncols + 1:
                values[c - 2] = _number(v, r, c, self.filename)
        t.values.extend(values)


_NAN = float("nan")


def _text(v: Cell | None) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return str(int(v)) if v.is_integer() else repr(v)
    return v.strip()


def _legacy_unit(text: str) -> re.Match[str] | None:
    """The length unit of a 0.9.5 ``Coords (x,y:cm; t:time)`` row, searched in its first 256 characters only."""
    return _LEGACY_UNIT.search(text[:_LEGACY_UNIT_CHARS])


def _number(v: Cell | None, row: int, col: int, filename: str) -> float:
    if v is None:
        return float("nan")
    if isinstance(v, float):
        return v
    raise fail(filename, f"expected a number, found {shown(v)} (cell {_letters(col)}{row})", line=row, column=col,
               line_kind="row",
               expected="a number")


def _letters(col: int) -> str:
    s = ""
    while col:
        col, rem = divmod(col - 1, 26)
        s = chr(65 + rem) + s
    return s


def _in(part: str | None) -> str:
    return f"'{part}' in the archive: " if part else ""


def _place(scanner: _Scanner, row: int, col: int) -> None:
    """Refuse a non-empty cell beyond the sheet limits, before it is stored."""
    if row > limits.SHEET_MAX_ROWS:
        raise limits.exceeded(scanner.filename, "SHEET_MAX_ROWS", limits.SHEET_MAX_ROWS,
                              f"{_in(scanner.part)}a cell is on row {row:,}", line=row, unit=" rows",
                              line_kind="row")
    if col > limits.SHEET_MAX_COLUMNS:
        raise limits.exceeded(scanner.filename, "SHEET_MAX_COLUMNS", limits.SHEET_MAX_COLUMNS,
                              f"{_in(scanner.part)}a cell is in column {col:,}", line=row, column=col,
                              line_kind="row",
                              unit=" columns")


def _positive(raw: str | None, default: int) -> int:
    """A count or index from an attribute (at most nine digits), or ``default`` when there is none."""
    return int(raw) if raw is not None and _COUNT.fullmatch(raw) and int(raw) > 0 else default


# --------------------------------------------------------------------------------------------
# XLSX


def _first_sheet_path(probe: Probe) -> str:
    names, filename = probe.zip_names(), probe.filename
    if "xl/workbook.xml" in names and "xl/_rels/workbook.xml.rels" in names:
        book = parse_xml(probe.zip_member("xl/workbook.xml", limits.ZIP_MEMBER_BYTES["xl/workbook.xml"]), filename,
                         "xl/workbook.xml")
        rid = next((el.get("id") for el in book.iter("sheet") if el.get("id")), None)
        rels = parse_xml(probe.zip_member("xl/_rels/workbook.xml.rels",
                                          limits.ZIP_MEMBER_BYTES["xl/_rels/workbook.xml.rels"]),
                         filename, "xl/_rels/workbook.xml.rels")
        target = next((el.get("Target", "") for el in rels.iter() if el.get("Id") == rid), None)
        if target:
            path = target.lstrip("/") if target.startswith("/") else f"xl/{target}"
            if path in names:
                return path
    fallback = "xl/worksheets/sheet1.xml"
    if fallback in names:
        return fallback
    raise fail(filename, "the workbook has no worksheet", expected="an XLSX spreadsheet with a worksheet")


def _shared_strings(probe: Probe) -> list[str]:
    """``xl/sharedStrings.xml``, streamed: ``<si><t>`` plain text, ``<si><r><t>`` rich runs, phonetic guides skipped."""
    part = "xl/sharedStrings.xml"
    if part not in probe.zip_names():
        return []
    filename = probe.filename
    out: list[str] = []
    stack: list[str] = []
    pieces: list[str] | None = None   # the current <si>'s text
    keep = False                      # inside a <t> that belongs to the string

    def start(name: str, attrs: dict[str, str], line: int) -> None:
        nonlocal pieces, keep
        stack.append(name)
        if name == "si":
            if len(out) >= limits.SHEET_MAX_SHARED_STRINGS:
                raise limits.exceeded(filename, "SHEET_MAX_SHARED_STRINGS", limits.SHEET_MAX_SHARED_STRINGS,
                                      f"{_in(part)}more than {len(out):,} shared strings", line=line, unit=" strings")
            pieces = []
        elif name == "t" and pieces is not None:
            keep = stack[-2:-1] == ["si"] or stack[-3:-1] == ["si", "r"]

    def end(name: str) -> None:
        nonlocal pieces, keep
        stack.pop()
        if name == "si" and pieces is not None:
            out.append("".join(pieces))
            pieces = None
        keep = False

    def text(chars: str) -> None:
        if keep and pieces is not None:
            pieces.append(chars)

    stream_xml(probe.zip_member(part, limits.ZIP_MEMBER_BYTES[part]), filename, part, start, end, text)
    return out


_COLUMN_NUMBERS: dict[str, int] = {}


def _column_number(letters: str) -> int:
    n = _COLUMN_NUMBERS.get(letters)
    if n is None:
        n = 0
        for ch in letters:
            n = n * 26 + ord(ch) - 64
        if len(_COLUMN_NUMBERS) < 20_000:  # (at most 18,278 three-letter columns)
            _COLUMN_NUMBERS[letters] = n
    return n


def _xlsx_rows(xml: bytes, shared: list[str], scanner: _Scanner) -> None:
    """Stream ``<sheetData><row><c>`` into the scanner."""
    filename, part = scanner.filename, scanner.part
    max_rows, max_cols = limits.SHEET_MAX_ROWS, limits.SHEET_MAX_COLUMNS
    row_no = col_no = 0
    cells: Row = {}
    kind = ref = ""
    v: list[str] | None = None        # the <v> text of the current cell
    inline: list[str] | None = None   # the <t> texts of an inline string
    collect: list[str] | None = None  # where text goes now

    def start(name: str, attrs: dict[str, str], line: int) -> None:
        nonlocal row_no, col_no, cells, kind, ref, v, inline, collect
        if name == "c":
            ref = attrs.get("r", "")
            m = _REF.fullmatch(ref)
            if m:
                col_no = _column_number(m.group(1))
            else:
                col_no, ref = col_no + 1, f"R{row_no}C{col_no + 1}"
            kind, v, inline, collect = attrs.get("t", "n"), None, [], None
        elif name == "v":
            v = collect = []
        elif name == "row":
            row_no = _positive(attrs.get("r"), row_no + 1)
            col_no, cells = 0, {}
        elif name == "t" and inline is not None:
            collect = inline

    def end(name: str) -> None:
        nonlocal collect, inline
        collect = None
        if name == "c":
            value = _xlsx_value(kind, None if v is None else "".join(v), inline, shared, filename, ref, row_no, col_no)
            inline = None
            if value is not None:
                if col_no > max_cols or row_no > max_rows:
                    _place(scanner, row_no, col_no)
                cells[col_no] = value
        elif name == "row":
            if cells:
                scanner.count(len(cells), row_no)
                scanner.row(row_no, cells)
        elif name == "sheetData":
            raise StopParsing

    def text(chars: str) -> None:
        if collect is not None:
            collect.append(chars)

    stream_xml(xml, filename, part, start, end, text)


def _xlsx_value(kind: str, v: str | None, inline: list[str] | None, shared: list[str], filename: str, ref: str,
                row: int, col: int) -> Cell | None:
    if kind == "inlineStr":
        return "".join(inline or ())
    if v is None or kind == "e":
        return None
    if kind == "s":
        try:
            return shared[int(v)]
        except (ValueError, IndexError):
            raise fail(filename, f"cell {ref} refers to shared string {shown(v)}, which does not exist", line=row,
                       line_kind="row",
                       column=col, expected="a valid shared-string index") from None
    if kind in ("str", "d", "b"):
        return v
    try:
        return float(v)
    except ValueError:
        raise fail(filename, f"cell {ref}: expected a number, found {shown(v)}", line=row, column=col, line_kind="row",
                   expected="a number") from None


# --------------------------------------------------------------------------------------------
# ODS


def _repeat(attrs: dict[str, str], name: str) -> int:
    return _positive(attrs.get(name), 1)


def _ods_value(attrs: dict[str, str], text: str | None) -> Cell | None:
    kind = attrs.get("value-type")
    if kind in ("float", "percentage", "currency") and "value" in attrs:
        try:
            return float(attrs["value"])
        except ValueError:
            return text or None  # 0.9.5 ODF wrote some values in the user's culture ("45,5")
    if kind == "string" and "string-value" in attrs:
        return attrs["string-value"] or None
    return text or None


def _ods_rows(xml: bytes, scanner: _Scanner) -> None:
    """Stream the first table of an ODF spreadsheet into the scanner.

    ``number-columns-repeated`` / ``number-rows-repeated`` of empty cells and rows only move the
    position; on cells and rows that hold a value they are expanded, within
    :data:`~limits.ODS_MAX_VALUE_REPEAT` each and :data:`~limits.ODS_MAX_REPEATED_CELLS` in all,
    checked before expanding. A cell's text is that of its ``<text:p>`` children, one line each.
    """
    filename, part = scanner.filename, scanner.part
    depth = 0                           # nesting of <table:table>
    row_no = col_no = row_repeat = 0
    cells: Row = {}
    row_line = 0
    in_cell = False
    cell: dict[str, str] | None = None  # the attributes of the open <table:table-cell> (None: a covered cell)
    cell_repeat = 0
    inner = 0                           # depth inside the open cell
    paragraphs: list[list[str]] = []    # the text of each <text:p> child of the open cell
    in_p = False
    expanded = 0                        # cells created by repeats (ODS_MAX_REPEATED_CELLS)

    def expand(count: int, created: int, what: str) -> None:
        nonlocal expanded
        if count > limits.ODS_MAX_VALUE_REPEAT:
            raise limits.exceeded(filename, "ODS_MAX_VALUE_REPEAT", limits.ODS_MAX_VALUE_REPEAT,
                                  f"{_in(part)}{what} that holds a value is repeated {count:,} times", line=row_line,
                                  unit=" repeats")
        expanded += created
        if expanded > limits.ODS_MAX_REPEATED_CELLS:
            raise limits.exceeded(filename, "ODS_MAX_REPEATED_CELLS", limits.ODS_MAX_REPEATED_CELLS,
                                  f"{_in(part)}repeated cells and rows expand to more than {expanded:,} cells",
                                  line=row_line, unit=" cells")

    def start(name: str, attrs: dict[str, str], line: int) -> None:
        nonlocal depth, row_no, col_no, row_repeat, cells, row_line, in_cell, cell, cell_repeat, inner, paragraphs
        nonlocal in_p
        if in_cell:
            inner += 1
            if inner == 1 and name == "p":
                paragraphs.append([])
                in_p = True
            return
        if name == "table":
            depth += 1
            return
        if depth != 1:
            return
        if name == "table-row":
            row_repeat, col_no, cells, row_line = _repeat(attrs, "number-rows-repeated"), 0, {}, line
        elif name in ("table-cell", "covered-table-cell"):
            in_cell, cell = True, attrs if name == "table-cell" else None
            cell_repeat, inner, paragraphs, in_p = _repeat(attrs, "number-columns-repeated"), 0, [], False

    def end(name: str) -> None:
        nonlocal depth, row_no, col_no, in_cell, cell, inner, in_p
        if in_cell and inner > 0:
            if inner == 1 and in_p:
                in_p = False
            inner -= 1
            return
        if in_cell:  # the cell itself ends
            in_cell = False
            text = "\n".join("".join(p) for p in paragraphs) if paragraphs else None
            value = _ods_value(cell, text) if cell is not None else None
            if value is not None:
                expand(cell_repeat, cell_repeat - 1, "a cell")
                _place(scanner, row_no + 1, col_no + cell_repeat)
                scanner.count(cell_repeat, row_no + 1)
                for k in range(cell_repeat):
                    cells[col_no + k + 1] = value
            col_no += cell_repeat
            return
        if name == "table":
            depth -= 1
            if depth == 0:
                raise StopParsing  # the first table only
            return
        if depth != 1 or name != "table-row":
            return
        if not cells:
            row_no += row_repeat
            return
        expand(row_repeat, len(cells) * (row_repeat - 1), "a row")
        _place(scanner, row_no + row_repeat, max(cells))
        scanner.count(len(cells) * (row_repeat - 1), row_no + 1)
        for _ in range(row_repeat):
            row_no += 1
            scanner.row(row_no, cells)

    def text(chars: str) -> None:
        if in_p:
            paragraphs[-1].append(chars)

    stream_xml(xml, filename, part, start, end, text)


# --------------------------------------------------------------------------------------------
# MS-XML (SpreadsheetML 2003)


def _msxml_rows(xml: bytes, scanner: _Scanner) -> int:
    """Stream the first worksheet's first ``<Table>`` into the scanner; return how many worksheets there are."""
    filename = scanner.filename
    stack: list[str] = []
    sheets = 0
    in_table = table_seen = False
    row_no = col_no = merge = 0
    cells: Row = {}
    data: list[str] | None = None    # the text of the open <Data>, until its first child starts
    kind = "String"
    data_depth = 0

    def start(name: str, attrs: dict[str, str], line: int) -> None:
        nonlocal sheets, in_table, table_seen, row_no, col_no, merge, cells, data, kind, data_depth
        stack.append(name)
        n = len(stack)
        if n == 1:
            if name != "Workbook":
                raise fail(filename, f"the SpreadsheetML root is <{shown(name)}>, not <Workbook>", line=line,
                           expected="an MS-XML spreadsheet")
        elif n == 2 and name == "Worksheet":
            sheets += 1
        elif n == 3 and name == "Table" and sheets == 1 and stack[1] == "Worksheet" and not table_seen:
            in_table = table_seen = True
        elif in_table and n == 4 and name == "Row":
            row_no = _positive(attrs.get("Index"), row_no + 1)
            col_no, cells = 0, {}
        elif in_table and n == 5 and name == "Cell" and stack[3] == "Row":
            col_no = _positive(attrs.get("Index"), col_no + 1)
            merge = _positive(attrs.get("MergeAcross"), 1) - 1
        elif in_table and n == 6 and name == "Data" and stack[4] == "Cell":
            data, kind, data_depth = [], attrs.get("Type", "String"), n
        elif data_depth and n > data_depth:
            data_depth = -1  # the text of <Data> is what comes before its first child (as ElementTree's .text)

    def end(name: str) -> None:
        nonlocal in_table, col_no, data, data_depth
        n = len(stack)
        stack.pop()
        if in_table and n == 3 and name == "Table":
            in_table = False
        elif in_table and n == 4 and name == "Row":
            if cells:
                scanner.row(row_no, cells)
        elif in_table and n == 5 and name == "Cell":
            col_no += merge
        elif in_table and n == 6 and name == "Data" and data is not None:
            value = "".join(data)
            data, data_depth = None, 0
            if value.strip():
                cell: Cell = value
                if kind == "Number":
                    try:
                        cell = float(value)
                    except ValueError:
                        raise fail(filename, f"expected a number, found {shown(value)}", line=row_no, column=col_no,
                                   line_kind="row",
                                   expected="a number") from None
                _place(scanner, row_no, col_no)
                scanner.count(1, row_no)
                cells[col_no] = cell

    def text(chars: str) -> None:
        if data is not None and data_depth > 0:
            data.append(chars)

    stream_xml(xml, filename, None, start, end, text)
    if sheets == 0:
        raise fail(filename, "the SpreadsheetML workbook has no worksheet", expected="an MS-XML spreadsheet")
    return sheets


# --------------------------------------------------------------------------------------------
# from tables to a Recording


def _rows_said(rows: list[int]) -> str:
    """``"rows 52-60 and 75"``: sheet rows as runs, the first few only."""
    runs: list[list[int]] = []
    for r in rows:
        if runs and r == runs[-1][1] + 1:
            runs[-1][1] = r
        else:
            runs.append([r, r])
    said = [f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:5]]
    more = f" and {len(runs) - 5} more run(s)" if len(runs) > 5 else ""
    word = "row" if len(rows) == 1 else "rows"
    listed = ", ".join(said[:-1]) + " and " + said[-1] if len(said) > 1 and not more else ", ".join(said)
    return f"{word} {listed}{more}"


def _undo_float32(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """Round values written as single-precision widened to double (``0.0199999995529652``) back to ``0.02``."""
    f = a.astype(np.float32)
    close = np.abs(f.astype(np.float64) - a) <= 1e-13 * np.abs(a)
    if not close.any():
        return a, False
    out = a.copy()
    out[close] = f[close].astype(str).astype(np.float64)
    return out, bool(np.any(out[close] != a[close]))


def _recording(scanner: _Scanner, time_unit: str | None, *, fmt: FormatInfo, float32: bool,
               notes: Sequence[str] = ()) -> Recording:
    """The Recording of every track table the scanner found, as format ``fmt``; ``float32`` for XLSX."""
    filename = scanner.filename
    tables = [t for t in scanner.tables if t.rows]
    if not tables:
        raise fail(filename, "no track table found: neither a 'Time (s) | X | Y' block (Kinovea 2023.1+) nor an "
                   "'x | y | t' track table (Kinovea 0.9.5 and older) with data rows",
                   expected="a Kinovea spreadsheet export of tracked points")
    points: list[PointTrack] = []
    angles: list[AngleTrack] = []
    sources: list[str] = []
    rounded = False
    for i, t in enumerate(tables):
        rows = np.frombuffer(t.rows, dtype=np.int64)
        seconds, source = _table_time(t, rows, filename, time_unit)
        sources.append(source)
        cols = t.columns()
        if float32:
            seconds, r1 = _undo_float32(seconds)
            undone = [_undo_float32(c) for c in cols]
            cols, rounded = [c for c, _ in undone], rounded or r1 or any(r for _, r in undone)
        for k, key in enumerate(t.keys):
            points.append(PointTrack(t.title, key, i, len(points) + 1, seconds, cols[2 * k], cols[2 * k + 1],
                                     t.length_unit, True, rows))
        if t.angle_unit is not None:
            unit = angle_unit_in(f"({t.angle_unit})")
            angles.append(AngleTrack(t.title, len(angles) + 1, seconds, cols[-1], unit, rows))
    points, dropped = drop_backing_tracks(points)
    legacy = all(t.legacy for t in tables)  # 'x | y | t' tables, textual timecodes (Kinovea 0.9.5 and older)
    out = assemble(points=points, angles=angles, filename=filename, spread_repeats=legacy)
    notes = [*notes, *dropped, _Y_NOTE if not legacy else "coordinates are Kinovea's calibrated values (Y up)"]
    if scanner.skipped:
        notes.append(f"key-image tables ({', '.join(shown(s) for s in sorted(scanner.skipped))}) hold single "
                     "values, not time series: not read")
    if scanner.stray:
        many = len(scanner.stray) > 1
        notes.append(f"{_rows_said(scanner.stray)} {'start' if many else 'starts'} with a number but "
                     f"{'are' if many else 'is'} in no track table (a table ends at its first blank or non-numeric "
                     f"row, and {'these come' if many else 'this comes'} after one): not read; remove the blank "
                     "rows to keep them")
    if rounded:
        notes.append("numbers written as single-precision values widened to double (0.0199999995529652) were rounded "
                     "back to their single-precision decimal form (0.02)")
    if angles:
        notes.append("the 'Angle' column was computed by Kinovea from filtered coordinates, while the X/Y next to it "
                     "are raw")
    distinct = list(dict.fromkeys(sources))
    version = "Kinovea 0.8.15-0.9.5" if legacy else "Kinovea 2025.1+" if (angles or dropped) else "Kinovea 2023.1+"
    return Recording(
        filename=filename, format=fmt.id, format_name=fmt.name, version=version, time=out.time,
        time_source=distinct[0] if len(distinct) == 1 else "; ".join(distinct),
        angles=out.angles, points=out.points, notes=(*notes, *out.notes),
        extra={"tables": [t.title for t in tables]}, line_kind="row",
    )


def _table_time(t: _Table, rows: np.ndarray, filename: str, time_unit: str | None) -> tuple[np.ndarray, str]:
    """One table's time column in seconds, and how it was read."""
    what = f"the time of {shown(t.title)} (row {t.header_row})"
    if t.legacy:
        values = np.array([_legacy_time(v, int(r), filename) for v, r in zip(t.texts, rows, strict=True)])
        rt = resolve_time(values, what=what, filename=filename, stated="s",
                          stated_by="the textual timecodes", user=time_unit, lines=rows)
    else:
        rt = resolve_time(np.frombuffer(t.times, dtype=np.float64), what=what, filename=filename,
                          stated=t.time_unit, stated_by=f"the header {shown(f'Time ({t.time_unit})')}",
                          user=time_unit, lines=rows)
    return rt.seconds, f"the tables' time columns: {rt.how}"


def _legacy_time(v: Cell, row: int, filename: str) -> float:
    seconds = parse_timecode(v) if isinstance(v, str) else None
    if seconds is None:
        raise fail(filename, f"expected a timecode such as 0:00:01:33, found {shown(_text(v))} (cell C{row})",
                   line=row, column=3, expected="a Kinovea timecode", line_kind="row")
    return seconds


ODS_READER = Reader("kinovea_ods", (ODS,), _sniff_ods, read_ods)
"""A zip whose ``mimetype`` is an ODS spreadsheet's (or a ``.ods`` with a ``content.xml``), or a flat ODF document."""
XLSX_READER = Reader("kinovea_xlsx", (XLSX,), _sniff_xlsx, read_xlsx)
MSXML_READER = Reader("kinovea_msxml", (MSXML,), _sniff_msxml, read_msxml)
XHTML_READER = Reader("kinovea_xhtml", (XHTML,), _sniff_xhtml, _refuse_xhtml)

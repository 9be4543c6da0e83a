"""Kinovea's spreadsheet exports: XLSX and ODS (2023.1+), MS-XML SpreadsheetML 2003 and ODF (0.8.15-0.9.5).

Each file is first read into a sparse grid (row -> column -> number or text, 1-based), then the
grid is scanned for track tables (FORMATS.md §8-§10, §14.14):

* **2023.1+ block layout** (XLSX, ODS): a title row (the object's name), a row of point names, a
  header row ``Time (s) | X (px) | Y (px) | ...`` (units in the headers; ODS 2025.1+ may end with
  ``Angle (°)``), then numeric rows until an empty row. The key-image tables above them
  (``Key images``, ``Positions``, ``Angles`` ...) hold single values and are not read.
* **0.8.15-0.9.5 XSLT layout** (MS-XML ``.xml``, ODF): per track ``Track`` / ``Label : <name>`` /
  ``Coords (x,y:cm; t:time)`` / ``x | y | t`` and rows whose ``t`` is a textual timecode; times may
  repeat (kept, and noted).

XLSX cells are SpreadsheetML ``<c>``/``<v>`` with shared strings; ODS cells are read from
``office:value`` (the display text is in the writer's culture); MS-XML cells from ``<Data>``.
Zip members are size-bounded and XML is parsed with entity protection (:mod:`.containers`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from xml.etree.ElementTree import Element

import numpy as np

from hns_core.errors import ReaderError
from hns_core.readers import limits
from hns_core.readers.containers import iter_xml, local, parse_xml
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

__all__ = ["MAX_CELLS", "MSXML_READER", "ODS_READER", "XHTML_READER", "XLSX_READER", "read_msxml", "read_ods",
           "read_xlsx"]

XLSX = FormatInfo("kinovea-xlsx", "Kinovea XLSX export", ("2023.1+",), "positions")
ODS = FormatInfo("kinovea-ods", "Kinovea ODS export", ("0.8.15-0.9.5 (ODF)", "2023.1+", "2025.1+ (Angle column)"),
                 "angles and positions")
MSXML = FormatInfo("kinovea-msxml", "Kinovea Microsoft Excel (MS-XML, SpreadsheetML 2003)", ("0.8.15-0.9.5",),
                   "positions")
XHTML = FormatInfo("kinovea-xhtml", "Kinovea Web (.html) export", ("0.8.15-0.9.5",), "nothing usable", False,
                   "the .kva project file, or the 'Gnuplot (.txt)' or 'Microsoft Excel (.xml)' export")

MAX_CELLS = 20_000_000
"""Most non-empty cells a spreadsheet may hold (far above Excel's own row limit for 4 points)."""

Cell = float | str
Grid = dict[int, dict[int, Cell]]

_ODS_MIME = "application/vnd.oasis.opendocument.spreadsheet"
_TIME_HEADER = re.compile(r"\s*Time \((?P<unit>[^)]*)\)\s*", re.IGNORECASE)
_AXIS_HEADER = re.compile(r"\s*(?P<axis>[XY]) \((?P<unit>[^)]*)\)\s*")
_ANGLE_HEADER = re.compile(r"\s*Angle \((?P<unit>[^)]*)\)\s*", re.IGNORECASE)
_LEGACY_UNIT = re.compile(r"\(\s*x\s*,\s*y\s*:\s*(?P<unit>[^;)]+?)\s*;")  # backtracks: on bounded text only
_LEGACY_UNIT_CHARS = 256  # "Coordinates (x,y: px; t:time)" is 30 characters
_KEY_IMAGE_TITLES = {"key images", "positions", "distances", "angles", "times", "points", "lines", "stopwatches"}
_Y_NOTE = ("coordinates taken as Kinovea's calibrated world coordinates, Y up (the default export mode); "
           "with the 'pixels' export mode Y points down")


# --------------------------------------------------------------------------------------------
# public readers


def read_xlsx(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea 2023.1+ XLSX export (also after a re-save by Excel)."""
    filename = probe.filename
    sheet = _first_sheet_path(probe)
    shared = _shared_strings(probe)
    grid = _xlsx_grid(probe.zip_member(sheet, limits.ZIP_MEMBER_BYTES["worksheet"]), shared, filename, sheet)
    return _from_grid(grid, filename, time_unit, fmt=XLSX, float32=True)


def read_ods(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea ODS export: the 2023.1+ block layout or the 0.8.15-0.9.5 ODF layout.

    The file is a zip archive, or a flat ODF document (``<office:document>``, ``.fods``).
    """
    filename = probe.filename
    if probe.is_zip:
        if "content.xml" not in probe.zip_names():
            raise fail(filename, "the archive has no content.xml", expected="an ODS spreadsheet")
        grid = _ods_grid(probe.zip_member("content.xml", limits.ZIP_MEMBER_BYTES["content.xml"]), filename,
                         "content.xml")
    else:
        grid = _ods_grid(probe.data, filename, None)
    return _from_grid(grid, filename, time_unit, fmt=ODS, float32=False)


def read_msxml(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a Kinovea 0.8.15-0.9.5 "Microsoft Excel (MS-XML)" export (SpreadsheetML 2003)."""
    filename = probe.filename
    grid, n_sheets = _msxml_grid(parse_xml(probe.data, filename), filename)
    notes = [f"the workbook has {n_sheets} worksheets: only the first was read"] if n_sheets > 1 else []
    return _from_grid(grid, filename, time_unit, fmt=MSXML, float32=False, notes=notes)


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
# grids


class _Cells:
    """Builds a sparse grid, refusing more than :data:`MAX_CELLS` cells."""

    def __init__(self, filename: str) -> None:
        self.grid: Grid = {}
        self.count = 0
        self.filename = filename

    def reserve(self, n: int) -> None:
        """Refuse before ``n`` more cells would pass the limit."""
        if self.count + n > MAX_CELLS:
            raise fail(self.filename, f"the spreadsheet has more than {MAX_CELLS:,} cells",
                       expected=f"at most {MAX_CELLS:,} non-empty cells")

    def put(self, row: int, col: int, value: Cell) -> None:
        self.reserve(1)
        self.count += 1
        self.grid.setdefault(row, {})[col] = value


def _first_sheet_path(probe: Probe) -> str:
    names, filename = probe.zip_names(), probe.filename
    if "xl/workbook.xml" in names and "xl/_rels/workbook.xml.rels" in names:
        book = parse_xml(probe.zip_member("xl/workbook.xml", limits.ZIP_MEMBER_BYTES["xl/workbook.xml"]), filename,
                         "xl/workbook.xml")
        rid = next((v for el in book.iter() if local(el.tag) == "sheet"
                    for k, v in el.attrib.items() if local(k) == "id" and k.startswith("{")), None)
        rels = parse_xml(probe.zip_member("xl/_rels/workbook.xml.rels",
                                          limits.ZIP_MEMBER_BYTES["xl/_rels/workbook.xml.rels"]),
                         filename, "workbook.xml.rels")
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
    if "xl/sharedStrings.xml" not in probe.zip_names():
        return []
    root = parse_xml(probe.zip_member("xl/sharedStrings.xml", limits.ZIP_MEMBER_BYTES["xl/sharedStrings.xml"]),
                     probe.filename, "xl/sharedStrings.xml")
    out = []
    for si in root:
        parts = []
        for child in si:  # <t> plain, <r><t/></r> rich runs; <rPh> (phonetic guides) skipped
            if local(child.tag) == "t":
                parts.append(child.text or "")
            elif local(child.tag) == "r":
                parts += [t.text or "" for t in child if local(t.tag) == "t"]
        out.append("".join(parts))
    return out


_REF = re.compile(r"([A-Z]{1,3})([0-9]{1,9})")
_COUNT = re.compile(r"[0-9]{1,9}")


def _column_number(letters: str) -> int:
    n = 0
    for ch in letters:
        n = n * 26 + ord(ch) - 64
    return n


def _xlsx_grid(xml: bytes, shared: list[str], filename: str, part: str) -> Grid:
    cells = _Cells(filename)
    row_no, col_no = 0, 0
    for event, el in iter_xml(xml, filename, part):
        tag = local(el.tag)
        if event == "start":
            if tag == "row":
                row_no = _positive(el.get("r"), row_no + 1)
                col_no = 0
            continue
        if tag == "c":
            m = _REF.fullmatch(el.get("r", ""))
            col_no = _column_number(m.group(1)) if m else col_no + 1
            value = _xlsx_value(el, shared, filename, f"{m.group(0) if m else f'R{row_no}C{col_no}'}")
            if value is not None:
                cells.put(row_no, col_no, value)
            el.clear()
        elif tag == "row":
            el.clear()
    return cells.grid


def _xlsx_value(c: Element, shared: list[str], filename: str, ref: str) -> Cell | None:
    kind = c.get("t", "n")
    v = next((ch.text for ch in c if local(ch.tag) == "v"), None)
    if kind == "inlineStr":
        return "".join(t.text or "" for t in c.iter() if local(t.tag) == "t")
    if v is None or kind == "e":
        return None
    if kind == "s":
        try:
            return shared[int(v)]
        except (ValueError, IndexError):
            raise fail(filename, f"cell {ref} refers to shared string {v!r}, which does not exist",
                       expected="a valid shared-string index") from None
    if kind in ("str", "d", "b"):
        return v
    try:
        return float(v)
    except ValueError:
        raise fail(filename, f"cell {ref}: expected a number, found {shown(v)}", expected="a number") from None


def _ods_grid(xml: bytes, filename: str, part: str | None) -> Grid:
    """The first table of an ODF spreadsheet (``table:number-*-repeated`` expanded, bounded)."""
    cells = _Cells(filename)
    row_no, col_no, depth, row_repeat = 0, 0, 0, 1
    row_values: list[tuple[int, Cell]] = []
    for event, el in iter_xml(xml, filename, part):
        tag = local(el.tag)
        if tag == "table":
            depth += 1 if event == "start" else -1
            if event == "end" and depth == 0:
                break
            continue
        if depth != 1:
            continue
        if tag == "table-row":
            if event == "start":
                row_repeat, col_no, row_values = _repeat(el, "number-rows-repeated"), 0, []
            else:
                cells.reserve(row_repeat * len(row_values))
                for _ in range(row_repeat if row_values else 0):
                    row_no += 1
                    for c, v in row_values:
                        cells.put(row_no, c, v)
                row_no += 0 if row_values else row_repeat
                el.clear()
        elif tag in ("table-cell", "covered-table-cell") and event == "end":
            repeat = _repeat(el, "number-columns-repeated")
            value = _ods_value(el) if tag == "table-cell" else None
            if value is not None:
                cells.reserve(len(row_values) + repeat)
                row_values += [(col_no + k + 1, value) for k in range(repeat)]
            col_no += repeat
            el.clear()
    return cells.grid


def _positive(raw: str | None, default: int) -> int:
    """A count or index from an attribute (at most nine digits), or ``default`` when there is none."""
    return int(raw) if raw is not None and _COUNT.fullmatch(raw) and int(raw) > 0 else default


def _repeat(el: Element, name: str) -> int:
    return _positive(next((v for k, v in el.attrib.items() if local(k) == name), None), 1)


def _ods_value(cell: Element) -> Cell | None:
    attrs = {local(k): v for k, v in cell.attrib.items()}
    kind = attrs.get("value-type")
    text = "\n".join("".join(p.itertext()) for p in cell if local(p.tag) == "p")
    if kind in ("float", "percentage", "currency") and "value" in attrs:
        try:
            return float(attrs["value"])
        except ValueError:
            return text or None  # 0.9.5 ODF wrote some values in the user's culture ("45,5")
    if kind == "string" and "string-value" in attrs:
        return attrs["string-value"] or None
    return text or None


def _msxml_grid(root: Element, filename: str) -> tuple[Grid, int]:
    sheets = [el for el in root if local(el.tag) == "Worksheet"]
    if local(root.tag) != "Workbook" or not sheets:
        raise fail(filename, "the SpreadsheetML workbook has no worksheet", expected="an MS-XML spreadsheet")
    cells = _Cells(filename)
    table = next((el for el in sheets[0] if local(el.tag) == "Table"), None)
    row_no = 0
    for row in table if table is not None else ():
        if local(row.tag) != "Row":
            continue
        row_no = _ss_index(row, row_no + 1)
        col_no = 0
        for cell in row:
            if local(cell.tag) != "Cell":
                continue
            col_no = _ss_index(cell, col_no + 1)
            data = next((d for d in cell if local(d.tag) == "Data"), None)
            if data is not None and data.text is not None and data.text.strip():
                kind = next((v for k, v in data.attrib.items() if local(k) == "Type"), "String")
                value: Cell = data.text
                if kind == "Number":
                    try:
                        value = float(data.text)
                    except ValueError:
                        raise fail(filename, f"expected a number, found {shown(data.text)}", line=row_no,
                                   column=col_no, expected="a number") from None
                cells.put(row_no, col_no, value)
            col_no += _positive(next((v for k, v in cell.attrib.items() if local(k) == "MergeAcross"), None), 1) - 1
    return cells.grid, len(sheets)


def _ss_index(el: Element, default: int) -> int:
    return _positive(next((v for k, v in el.attrib.items() if local(k) == "Index"), None), default)


# --------------------------------------------------------------------------------------------
# track tables


@dataclass(frozen=True)
class _Table:
    """One track table found in a grid."""

    title: str
    header_row: int
    time_values: list[Cell]           # raw cells of the time column
    columns: list[list[float]]        # coordinate (and angle) columns, NaN for empty cells
    keys: list[str]
    time_unit: str | None             # from the header, None for legacy textual timecodes
    length_unit: str | None
    angle_unit: str | None            # ODS 2025.1+ 'Angle (°)' column, when present
    legacy: bool


def _text(v: Cell | None) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return str(int(v)) if v.is_integer() else repr(v)
    return v.strip()


def _scan(grid: Grid, filename: str) -> tuple[list[_Table], list[str]]:
    tables, skipped = [], set()
    for r in sorted(grid):
        row = grid[r]
        first = _text(row.get(1))
        if first.lower() in _KEY_IMAGE_TITLES:
            skipped.add(first)
        if m := _TIME_HEADER.fullmatch(first):
            table = _modern(grid, r, m.group("unit"), filename)
            if table is not None:
                tables.append(table)
        elif [_text(row.get(c)).lower() for c in (1, 2, 3)] == ["x", "y", "t"] and 4 not in row:
            tables.append(_legacy(grid, r, filename))
    return tables, sorted(skipped)


def _modern(grid: Grid, r: int, time_unit: str, filename: str) -> _Table | None:
    """A 2023.1+ block whose ``Time (<time_unit>)`` header is on row ``r``, or None if the row is not one."""
    row = grid[r]
    heads = [_text(row.get(c)) for c in range(2, max(row) + 1)]
    angle_unit = None
    if heads and (m := _ANGLE_HEADER.fullmatch(heads[-1])):
        angle_unit, heads = m.group("unit"), heads[:-1]
    axes = [m for h in heads if (m := _AXIS_HEADER.fullmatch(h)) is not None]
    if not axes or len(axes) != len(heads) or [a.group("axis") for a in axes] != ["X", "Y"] * (len(axes) // 2):
        return None
    n_points, ncols = len(axes) // 2, len(heads) + (angle_unit is not None)
    names = [_text(v) for c, v in sorted(grid.get(r - 1, {}).items()) if c >= 2 and _text(v)]
    keys = names if len(names) == n_points else [str(i) for i in range(n_points)]
    title = _text(grid.get(r - 2, {}).get(1)) or f"Object at row {r - 2}"
    times, columns = _rows(grid, r, ncols, filename)
    return _Table(title, r, times, columns, keys, time_unit, axes[0].group("unit") or None, angle_unit, False)


def _legacy(grid: Grid, r: int, filename: str) -> _Table:
    """A 0.8.15-0.9.5 ``x | y | t`` track table whose header is on row ``r``."""
    above = [grid.get(r - k, {}) for k in (1, 2, 3)]
    label = next((row for row in above if _text(row.get(1)).lower().startswith("label")), {})
    title = _text(label.get(2)) or f"Track at row {r}"
    unit = next((m.group("unit") for row in above if (m := _legacy_unit(_text(row.get(1))))), None)
    rows_x: list[float] = []
    rows_y: list[float] = []
    times: list[Cell] = []
    rr = r + 1
    while rr in grid and isinstance(grid[rr].get(1), float):
        cells = grid[rr]
        rows_x.append(_number(cells.get(1), rr, 1, filename))
        rows_y.append(_number(cells.get(2), rr, 2, filename))
        times.append(cells.get(3, ""))
        rr += 1
    return _Table(title, r, times, [rows_x, rows_y], ["0"], None, unit, None, True)


def _legacy_unit(text: str) -> re.Match[str] | None:
    """The length unit of a 0.9.5 ``Coords (x,y:cm; t:time)`` row, searched in its first 256 characters only."""
    return _LEGACY_UNIT.search(text[:_LEGACY_UNIT_CHARS])


def _rows(grid: Grid, r: int, ncols: int, filename: str) -> tuple[list[Cell], list[list[float]]]:
    """Data rows after header row ``r``: the time cells and ``ncols`` numeric columns, until an empty row."""
    times: list[Cell] = []
    columns: list[list[float]] = [[] for _ in range(ncols)]
    rr = r + 1
    while rr in grid and isinstance(grid[rr].get(1), float):
        cells = grid[rr]
        times.append(cells[1])
        for k in range(ncols):
            columns[k].append(_number(cells.get(k + 2), rr, k + 2, filename))
        rr += 1
    return times, columns


def _number(v: Cell | None, row: int, col: int, filename: str) -> float:
    if v is None:
        return float("nan")
    if isinstance(v, float):
        return v
    raise fail(filename, f"expected a number, found {shown(v)} (cell {_letters(col)}{row})", line=row, column=col,
               expected="a number")


def _letters(col: int) -> str:
    s = ""
    while col:
        col, rem = divmod(col - 1, 26)
        s = chr(65 + rem) + s
    return s


def _undo_float32(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """Round values written as single-precision widened to double (``0.0199999995529652``) back to ``0.02``."""
    f = a.astype(np.float32)
    close = np.abs(f.astype(np.float64) - a) <= 1e-13 * np.abs(a)
    if not close.any():
        return a, False
    out = a.copy()
    out[close] = f[close].astype(str).astype(np.float64)
    return out, bool(np.any(out[close] != a[close]))


def _from_grid(grid: Grid, filename: str, time_unit: str | None, *, fmt: FormatInfo, float32: bool,
               notes: Sequence[str] = ()) -> Recording:
    """The Recording of every track table in ``grid``, as format ``fmt``; ``float32`` for XLSX."""
    tables, skipped = _scan(grid, filename)
    tables = [t for t in tables if t.time_values]
    if not tables:
        raise fail(filename, "no track table found: neither a 'Time (s) | X | Y' block (Kinovea 2023.1+) nor an "
                   "'x | y | t' track table (Kinovea 0.9.5 and older) with data rows",
                   expected="a Kinovea spreadsheet export of tracked points")
    points: list[PointTrack] = []
    angles: list[AngleTrack] = []
    sources: list[str] = []
    rounded = False
    for i, t in enumerate(tables):
        seconds, source = _table_time(t, filename, time_unit)
        sources.append(source)
        cols = [np.array(c, dtype=np.float64) for c in t.columns]
        if float32:
            seconds, r1 = _undo_float32(seconds)
            undone = [_undo_float32(c) for c in cols]
            cols, rounded = [c for c, _ in undone], rounded or r1 or any(r for _, r in undone)
        for k, key in enumerate(t.keys):
            points.append(PointTrack(t.title, key, i, len(points) + 1, seconds, cols[2 * k], cols[2 * k + 1],
                                     t.length_unit, True))
        if t.angle_unit is not None:
            unit = angle_unit_in(f"({t.angle_unit})")
            angles.append(AngleTrack(t.title, len(angles) + 1, seconds, cols[-1], unit))
    points, dropped = drop_backing_tracks(points)
    out = assemble(points=points, angles=angles, filename=filename)
    legacy = all(t.legacy for t in tables)
    notes = [*notes, *dropped, _Y_NOTE if not legacy else "coordinates are Kinovea's calibrated values (Y up)"]
    if skipped:
        notes.append(f"key-image tables ({', '.join(skipped)}) hold single values, not time series: not read")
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
        extra={"tables": [t.title for t in tables]},
    )


def _table_time(t: _Table, filename: str, time_unit: str | None) -> tuple[np.ndarray, str]:
    """One table's time column in seconds, and how it was read."""
    what = f"the time of '{t.title}' (row {t.header_row})"
    if t.legacy:
        values = [_legacy_time(v, t, k, filename) for k, v in enumerate(t.time_values)]
        rt = resolve_time(np.array(values), what=what, filename=filename, stated="s",
                          stated_by="the textual timecodes", user=time_unit)
    else:
        rt = resolve_time(np.array(t.time_values, dtype=np.float64), what=what, filename=filename,
                          stated=t.time_unit, stated_by=f"the header 'Time ({t.time_unit})'", user=time_unit)
    return rt.seconds, f"the tables' time columns: {rt.how}"


def _legacy_time(v: Cell, t: _Table, k: int, filename: str) -> float:
    seconds = parse_timecode(v) if isinstance(v, str) else None
    if seconds is None:
        row = t.header_row + 1 + k
        raise fail(filename, f"expected a timecode such as 0:00:01:33, found {shown(_text(v))} (cell C{row})",
                   line=row, column=3, expected="a Kinovea timecode")
    return seconds



ODS_READER = Reader("kinovea_ods", (ODS,), _sniff_ods, read_ods)
"""A zip whose ``mimetype`` is an ODS spreadsheet's (or a ``.ods`` with a ``content.xml``), or a flat ODF document."""
XLSX_READER = Reader("kinovea_xlsx", (XLSX,), _sniff_xlsx, read_xlsx)
MSXML_READER = Reader("kinovea_msxml", (MSXML,), _sniff_msxml, read_msxml)
XHTML_READER = Reader("kinovea_xhtml", (XHTML,), _sniff_xhtml, _refuse_xhtml)

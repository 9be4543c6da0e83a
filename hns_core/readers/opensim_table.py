"""OpenSim tables (``.mot``, ``.sto``): a time column and named columns, such as the joint angles
of an inverse-kinematics run.

Two header styles, both ending with a line ``endheader``::

    Coordinates                       (a name)          |  name subject01_walk1_ik.mot
    version=1                                           |  datacolumns 24
    nRows=151                                           |  datarows 151
    nColumns=11                                         |  range 0.4 2.9
    inDegrees=yes                                       |  endheader
    endheader                                           |
    time  pelvis_tilt  lumbar_extension  ...            |  time  pelvis_tilt  ...

(left: OpenSim's Storage version 1 and its 4.x ``STOFileAdapter``; right: the older SIMM/OpenSim 3
``.mot`` header). Free text and ``# ...`` comments may stand among the header lines. The columns
are tab-separated (version 1) or padded with spaces (older files).

Every column but ``time`` becomes an angle channel, mapped to θ1-θ3 by the ``columns`` option as
for any angle file. ``inDegrees=yes|no`` states the angle unit (``Angles are in degrees.`` too);
it does not apply to translational coordinates, so columns named ``*_tx``, ``*_ty``, ``*_tz`` get
no unit. A file that states none (the older header) leaves the unit to the caller: OpenSim itself
assumes degrees for such ``.mot`` files, hns does not guess. Time is in seconds.
"""

from __future__ import annotations

import re

import numpy as np

from hns_core.readers import limits
from hns_core.readers.registry import FormatInfo, Probe
from hns_core.readers.series import AngleTrack, assemble
from hns_core.readers.text import decode, fail, shown, split_lines
from hns_core.readers.trc import grid_time, numeric_grid
from hns_core.recording import AngleUnit, Recording

__all__ = ["FORMATS", "read", "sniff"]

FORMATS: tuple[FormatInfo, ...] = (
    FormatInfo("opensim-storage", "OpenSim table (.mot, .sto)",
               ("Storage version 1 / STOFileAdapter (inDegrees=...)", "SIMM / OpenSim 3 .mot header (datacolumns ...)"),
               "angles", extensions=(".mot", ".sto")),
)

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_SNIFF_KEYS = (b"version=", b"nrows=", b"ncolumns=", b"indegrees=", b"datacolumns", b"datarows", b"endheader")
_TRANSLATION = re.compile(r"_t[xyz](?:/value)?$", re.IGNORECASE)


def sniff(probe: Probe) -> bool:
    """True when one of the first lines is an OpenSim header line (``version=``, ``nRows=``,
    ``nColumns=``, ``inDegrees=``, ``datacolumns``, ``datarows``) or ``endheader``."""
    head: bytes = probe.head.removeprefix(b"\xef\xbb\xbf")
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        head = head[2:].replace(b"\x00", b"")
    if b"\x00" in head[:4096]:
        return False
    for line in head[:8192].splitlines()[:40]:
        s = line.strip().lower()
        if s.startswith(_SNIFF_KEYS):
            return True
    return False


def read(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a ``.mot`` or ``.sto`` table.

    Parameters
    ----------
    probe:
        ``probe.data`` (the bytes) and ``probe.filename`` (echoed, never opened).
    time_unit:
        None or ``"s"``: OpenSim tables are in seconds.

    Returns
    -------
    Recording
        ``format="opensim-storage"``; one :class:`AngleChannel` per column after ``time`` (column
        numbers count ``time`` as 1), with the unit ``inDegrees`` states.

    Raises
    ------
    ReaderError
        No ``endheader``, no ``time`` column, a row with the wrong number of cells, a cell that
        is not a number (naming line and column).
    UnsupportedFormatError
        A table of vectors (``DataType=Vec3``, ``SpatialVec``...): markers belong in a TRC.
    """
    data, filename = bytes(probe.data), str(probe.filename)
    tf = decode(data, filename)
    lines = split_lines(tf.text)
    notes: list[str] = list(tf.notes)
    end, header = _header(lines, filename)
    name, style, unit, unit_how, declared = _interpret(header, filename)
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k >= len(lines):
        raise fail(filename, "the file ends after 'endheader' without the column names", line=end + 1,
                   expected="a line 'time<TAB>name...' after endheader")
    tabs = "\t" in lines[k]
    labels = [c for c in (_split(lines[k], tabs))]
    labels = [c for c in labels if c]
    if not labels or labels[0].lower() != "time":
        raise fail(filename, f"the first column is {shown(labels[0] if labels else '')}, not 'time'", line=k + 1,
                   column=1, expected="'time' as the first column name")
    body = [(i + 1, ln) for i, ln in enumerate(lines[k + 1:], start=k + 1) if ln.strip()]
    if not body:
        raise fail(filename, "the table has column names but no rows", line=k + 1, expected="data rows")
    m = len(labels)
    if len(body) * m > limits.TABLE_MAX_CELLS:
        raise limits.exceeded(filename, "TABLE_MAX_CELLS", limits.TABLE_MAX_CELLS,
                              f"{len(body)} rows × {m} columns = {len(body) * m:,} cells", line=k + 2)
    rows = []
    blanks = 0
    for line_no, line in body:
        cells = _split(line, tabs)
        while len(cells) > m and not cells[-1]:
            cells.pop()
        if len(cells) != m:
            raise fail(filename, f"this row has {len(cells)} cells; the header names {m} columns", line=line_no,
                       expected=f"{m} cells separated by {'tabs' if tabs else 'spaces'}")
        blanks += sum(1 for c in cells[1:] if not c)
        rows.append(cells)
    grid, empty = numeric_grid(rows, [ln for ln, _ in body], labels, filename)
    rt = grid_time(grid, empty, body, 0, "time", filename, "the OpenSim table format (time in seconds)", time_unit)
    translations = [j for j in range(1, m) if _TRANSLATION.search(labels[j])]
    row_lines = np.array([ln for ln, _ in body], dtype=np.int64)  # where each row was read (Recording.locate)
    tracks = [AngleTrack(labels[j], j + 1, rt.seconds, grid[:, j], None if j in translations else unit, row_lines)
              for j in range(1, m)]
    out = assemble(angles=tracks, filename=filename)
    notes.append(f"OpenSim table, {style}; columns separated by {'tabs' if tabs else 'spaces'}")
    notes.append(f"time: {rt.source}")
    notes.append(f"angle unit: {unit_how}")
    if translations and unit is not None:
        shown_t = ", ".join(repr(labels[j]) for j in translations[:4]) + ("..." if len(translations) > 4 else "")
        notes.append(f"{len(translations)} translational column(s) ({shown_t}) are lengths, not angles: no angle unit "
                     "was set on them")
    if blanks:
        notes.append(f"{blanks} empty cell(s) were read as missing samples (NaN)")
    if declared.get("rows") is not None and declared["rows"] != len(rows):
        notes.append(f"the header declares {declared['rows']} rows; the file has {len(rows)}: all rows were read")
    if declared.get("columns") is not None and declared["columns"] != m:
        notes.append(f"the header declares {declared['columns']} columns; the column names line has {m}")
    dup = sorted({lb for lb in labels if labels.count(lb) > 1})
    if dup:
        notes.append(f"column names repeat ({', '.join(repr(d) for d in dup[:4])}): map them by column number")
    notes += out.notes
    return Recording(
        filename=filename, format="opensim-storage", format_name=FORMATS[0].name, version=style,
        time=out.time, time_source=rt.source, angles=out.angles, encoding=tf.encoding,
        separator="\t" if tabs else " ", decimal=".", notes=tuple(notes),
        extra={"name": name, "in_degrees": None if unit is None else unit == "deg", "header_style": style,
               "time_unit": "s"},
    )


def _split(line: str, tabs: bool) -> list[str]:
    return [c.strip() for c in line.split("\t")] if tabs else line.split()


def _header(lines: list[str], filename: str) -> tuple[int, list[tuple[int, str]]]:
    """Index of the ``endheader`` line, and the (1-based line, text) of the lines before it."""
    header: list[tuple[int, str]] = []
    cap = limits.TABLE_MAX_HEADER_LINES
    for i, line in enumerate(lines[:cap]):
        s = line.strip()
        if s == "endheader":
            return i, header
        if s.split(None, 1)[:1] == ["time"] and _numeric_start(lines[i + 1: i + 3]):
            raise fail(filename, f"line {i + 1} holds the column names but no 'endheader' line came before it",
                       line=i + 1, expected="a line 'endheader' that closes the header")
        header.append((i + 1, s))
    n = len(lines) - (1 if lines and not lines[-1] else 0)
    if n > cap:
        raise limits.exceeded(filename, "TABLE_MAX_HEADER_LINES", cap,
                              f"no 'endheader' line in the first {cap:,} lines", line=cap)
    raise fail(filename, f"no 'endheader' line in the file's {n} line(s)", line=n,
               expected="a line 'endheader' that closes the header")


def _numeric_start(lines: list[str]) -> bool:
    """True when the first non-blank of ``lines`` starts like a data row (a number)."""
    for line in lines:
        s = line.strip()
        if s:
            return s[0].isdigit() or (s[0] in "-+." and s[1:2].isdigit())
    return False


def _interpret(header: list[tuple[int, str]], filename: str
               ) -> tuple[str | None, str, AngleUnit | None, str, dict[str, int | None]]:
    name: str | None = None
    version: int | None = None
    unit: AngleUnit | None = None
    unit_how = ""
    declared: dict[str, int | None] = {"rows": None, "columns": None}
    old_style = False
    for line_no, text in header:
        if not text or text.startswith("#"):
            continue
        key, sep, value = _key_value(text)
        k = key.lower()
        if k == "datatype":
            if value.lower() != "double":
                raise fail(filename, f"this OpenSim table holds {value} values, not numbers", line=line_no,
                           unsupported=True, expected="a table of numbers (DataType=double); marker positions "
                           "belong in a .trc file")
        elif k == "version":
            version = _int(value)
        elif k in ("nrows", "nr", "datarows"):
            declared["rows"] = _int(value)
            old_style = old_style or k == "datarows"
        elif k in ("ncolumns", "nc", "datacolumns"):
            declared["columns"] = _int(value)
            old_style = old_style or k == "datacolumns"
        elif k == "indegrees":
            v = value.strip().lower()
            if v in ("yes", "y", "true"):
                unit, unit_how = "deg", f"degrees, as stated by 'inDegrees={value}' (line {line_no})"
            elif v in ("no", "n", "false"):
                unit, unit_how = "rad", f"radians, as stated by 'inDegrees={value}' (line {line_no})"
            else:
                raise fail(filename, f"inDegrees is {shown(value)}", line=line_no, column="inDegrees",
                           expected="inDegrees=yes or inDegrees=no")
        elif text in ("Angles are in degrees.", "Angles are in radians.") and unit is None:
            unit = "deg" if "degrees" in text else "rad"
            unit_how = f"{'degrees' if unit == 'deg' else 'radians'}, as stated by {text!r} (line {line_no})"
        elif k == "name" and sep == " ":
            name = value
        elif name is None and line_no == header[0][0]:
            name = text
    if unit is None:
        unit_how = ("not stated by the file (no inDegrees line): state angle_unit; OpenSim itself assumes degrees for "
                    "an old-style .mot")
    if version is not None:
        style = f"Storage version {version}"
    elif old_style:
        style = "SIMM / OpenSim 3 .mot header"
    else:
        style = "OpenSim Storage header without a version"
    return name, style, unit, unit_how, declared


def _key_value(text: str) -> tuple[str, str, str]:
    """``key=value`` or ``key value`` (the older header); the separator is ``=`` or ``" "``."""
    if "=" in text:
        key, _, value = text.partition("=")
        return key.strip(), "=", value.strip()
    m = _KEY.match(text)
    if m is None:
        return "", "", text
    return m.group(), " ", text[m.end():].strip()


def _int(text: str) -> int | None:
    try:
        return int(text.split()[0]) if text.split() else None
    except ValueError:
        return None

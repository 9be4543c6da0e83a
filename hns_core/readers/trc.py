"""OpenSim marker files (``.trc``): 3-D marker trajectories as text.

Layout (what OpenSim's ``TRCFileAdapter`` writes, and Vicon, Cortex, Mokka and OpenCap export)::

    PathFileType  4  (X/Y/Z)  walk.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    100  100  500  8  mm  100  1  500
    Frame#  Time  LASI      RASI      ...
                  X1 Y1 Z1  X2 Y2 Z2  ...
    <blank line, often>
    1  0.000  101.2  983.1  -12.5  ...

Lines 1-5 are the header: a ``PathFileType`` line, a line of keys, a line of their values, the
marker names after ``Frame#`` and ``Time`` (one name per marker, padded by empty cells in most
files), and the ``X1 Y1 Z1 X2...`` component labels. Real files are tab-separated, with trailing
tabs and empty cells (``\\t\\t\\t``) for a marker not seen in that frame; some are separated by
spaces, which cannot express an empty cell. Both are read. A marker with any of its three cells
empty is missing in that frame (NaN), as in OpenSim.

``Time`` is in seconds (the format says so); ``Units`` is the length unit of the coordinates,
stated on every channel and never converted. The axes are the file's: OpenSim's convention is
Y up, so :attr:`Recording.up_axis` is ``"+y"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hns_core.readers import limits
from hns_core.readers.registry import FormatInfo, Probe
from hns_core.readers.series import ResolvedTime, resolve_time
from hns_core.readers.text import decode, fail, shown, split_lines
from hns_core.recording import PointChannel, Recording

__all__ = ["FORMATS", "numeric_grid", "read", "sniff"]

FORMATS: tuple[FormatInfo, ...] = (
    FormatInfo("opensim-trc", "OpenSim marker file (.trc)",
               ("PathFileType 4 (X/Y/Z), tab-separated", "space-separated"), "positions", extensions=(".trc",)),
)

_KNOWN_KEYS = ("DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
               "OrigDataStartFrame", "OrigNumFrames")


def sniff(probe: Probe) -> bool:
    """True when the first line starts with ``PathFileType`` (after an optional byte-order mark)."""
    head: bytes = probe.head
    for bom in (b"\xef\xbb\xbf",):
        head = head.removeprefix(bom)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        head = head[2:].replace(b"\x00", b"")
    return head.lstrip()[:12].lower() == b"pathfiletype"


def _cells(line: str, tabs: bool) -> list[str]:
    return [c.strip() for c in line.split("\t")] if tabs else line.split()


def _header_line(lines: list[str], k: int, filename: str, what: str) -> str:
    if k >= len(lines):
        raise fail(filename, f"the file ends before line {k + 1} ({what})", line=k + 1,
                   expected="the five header lines of a TRC file")
    return lines[k]


def read(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a TRC file.

    Parameters
    ----------
    probe:
        ``probe.data`` (the bytes) and ``probe.filename`` (echoed, never opened).
    time_unit:
        None or ``"s"``: the ``Time`` column of a TRC is in seconds.

    Returns
    -------
    Recording
        ``format="opensim-trc"``, one :class:`PointChannel` per marker (``x``, ``y``, ``z`` in the
        file's axes, ``length_unit`` from ``Units``), ``up_axis="+y"``, ``frame_rate_hz`` from
        ``DataRate``.

    Raises
    ------
    ReaderError
        A header that is not a TRC header, a marker count that disagrees with the names, the
        component labels or the data columns (naming the line), a cell that is not a number.
    """
    data, filename = bytes(probe.data), str(probe.filename)
    tf = decode(data, filename)
    lines = split_lines(tf.text)
    notes: list[str] = list(tf.notes)
    h = _header(lines, filename, notes)
    n = h.n
    body, tabs, rows = _data_rows(lines, n, filename, notes)
    grid, empty = numeric_grid(rows, [ln for ln, _ in body], ["Frame#", "Time", *_component_names(h.names)], filename)
    rt = grid_time(grid, empty, body, 1, "Time", filename, "the TRC format (its Time column is in seconds)",
                   time_unit)
    xyz = grid[:, 2:].reshape(len(rows), n, 3)
    gone = empty[:, 2:].reshape(len(rows), n, 3).any(axis=2) | ~np.isfinite(xyz).all(axis=2)
    partial = int((empty[:, 2:].reshape(len(rows), n, 3).any(axis=2)
                   & ~empty[:, 2:].reshape(len(rows), n, 3).all(axis=2)).sum())
    xyz = np.where(gone[:, :, None], np.nan, xyz)
    notes.append(f"columns separated by {'tabs' if tabs else 'spaces'}; {h.path_type or 'no PathFileType version'}")
    notes.append(f"time: {rt.source}")
    if gone.any():
        notes.append(f"{int(gone.sum())} marker sample(s) have empty or non-numeric cells and are missing (NaN)"
                     + (f"; {partial} of them had only some of their three cells empty" if partial else ""))
    notes += _header_notes(h, rt.seconds, len(rows))
    labels_out, label_notes = _unique(h.names)
    notes += label_notes
    row_lines = np.array([ln for ln, _ in body], dtype=np.int64)  # where each row was read (Recording.locate)
    row_lines.flags.writeable = False
    points = tuple(
        PointChannel(labels_out[k], h.names[k], "", 3 + 3 * k, _frozen(xyz[:, k, 0]), _frozen(xyz[:, k, 1]),
                     h.units or None, y_up=True, z=_frozen(xyz[:, k, 2]), lines=row_lines)
        for k in range(n)
    )
    extra: dict[str, Any] = {k: h.meta[k] for k in h.keys if k in _KNOWN_KEYS}
    extra.update({"path_file_type": h.path_type, "separator": "tab" if tabs else "space"})
    rate = h.rate
    return Recording(
        filename=filename, format="opensim-trc", format_name=FORMATS[0].name, version=f"PathFileType {h.path_type}",
        time=_frozen(rt.seconds), time_source=rt.source, points=points,
        frame_rate_hz=rate if rate is not None and rate > 0 else None, encoding=tf.encoding,
        separator="\t" if tabs else " ", decimal=".", notes=tuple(notes), extra=extra, up_axis="+y",
    )


@dataclass(frozen=True)
class _Header:
    """What lines 1-5 say: the PathFileType's version, the keys of line 2 with their values (line 3),
    NumMarkers, DataRate, NumFrames and Units among them, and the marker names (line 4)."""

    path_type: str
    keys: list[str]
    meta: dict[str, str]
    n: int
    rate: float | None
    n_frames: float | None
    units: str | None
    names: list[str]


def _header(lines: list[str], filename: str, notes: list[str]) -> _Header:
    """Lines 1-5, checked against each other (NumMarkers, the names, the component labels)."""
    first = _header_line(lines, 0, filename, "PathFileType").split()
    if not first or first[0].lower() != "pathfiletype":
        raise fail(filename, f"the first line does not start with PathFileType (found {shown(' '.join(first[:3]))})",
                   line=1, column=1, expected="'PathFileType 4 (X/Y/Z) <name>'")
    path_type = " ".join(first[1:3])
    keys = _header_line(lines, 1, filename, "the keys").split()
    values = _header_line(lines, 2, filename, "the values").split()
    if len(values) != len(keys):
        raise fail(filename, f"line 2 has {len(keys)} keys but line 3 has {len(values)} values", line=3,
                   expected=f"{len(keys)} values, one per key of line 2")
    meta = dict(zip(keys, values, strict=True))
    lower = {k.lower(): k for k in meta}
    unknown = [k for k in keys if k not in _KNOWN_KEYS]
    if unknown:
        notes.append(f"header keys not used: {', '.join(unknown[:8])}")
    n_markers = _number(meta, keys, "NumMarkers", filename, integer=True)
    if n_markers is None:
        raise fail(filename, "line 2 has no NumMarkers key", line=2, expected="the TRC keys, NumMarkers among them")
    n = int(n_markers)
    column = keys.index(lower["nummarkers"]) + 1
    if n <= 0:
        raise fail(filename, f"NumMarkers is {n}", line=3, column=column, expected="at least one marker")
    if n > limits.TRC_MAX_MARKERS:
        raise limits.exceeded(filename, "TRC_MAX_MARKERS", limits.TRC_MAX_MARKERS, f"NumMarkers is {n:,}",
                              line=3, column=column)
    rate = _number(meta, keys, "DataRate", filename)
    n_frames = _number(meta, keys, "NumFrames", filename, integer=True)
    units = meta.get(lower.get("units", ""), None)
    return _Header(path_type, keys, meta, n, rate, n_frames, units, _marker_names(lines, n, filename))


def _number(meta: dict[str, str], keys: list[str], key: str, filename: str, *, integer: bool = False) -> float | None:
    """The value of a key of line 2 (any case) as a number; None when the key is absent."""
    name = {k.lower(): k for k in meta}.get(key.lower())
    if name is None:
        return None
    text = meta[name]
    try:
        v = float(text)
    except ValueError:
        raise fail(filename, f"{name} is {shown(text)}", line=3, column=keys.index(name) + 1,
                   expected="a number") from None
    if not math.isfinite(v) or (integer and v != int(v)):
        raise fail(filename, f"{name} is {shown(text)}", line=3, column=keys.index(name) + 1,
                   expected="a whole number" if integer else "a finite number")
    return v


def _marker_names(lines: list[str], n: int, filename: str) -> list[str]:
    """The marker names of line 4 (after ``Frame#`` and ``Time``), ``n`` of them, each with its X, Y
    and Z labels on line 5."""
    names_line = _header_line(lines, 3, filename, "Frame#, Time and the marker names")
    tabs = "\t" in names_line
    labels = [c for c in _cells(names_line, tabs) if c]
    if len(labels) < 2 or labels[0].lower() != "frame#" or labels[1].lower() != "time":
        raise fail(filename, f"line 4 should start with 'Frame#' and 'Time', found {shown(' '.join(labels[:2]))}",
                   line=4, column=1, expected="'Frame#', 'Time', then the marker names")
    names = labels[2:]
    if len(names) != n:
        raise fail(filename, f"the marker count disagrees: NumMarkers is {n} but line 4 names {len(names)} "
                   f"marker(s)", line=4, expected=f"{n} marker names after 'Frame#' and 'Time'")
    comps = [c for c in _cells(_header_line(lines, 4, filename, "X1 Y1 Z1 ..."), tabs) if c]
    if len(comps) != 3 * n:
        raise fail(filename, f"the marker count disagrees: line 5 has {len(comps)} component labels for NumMarkers "
                   f"= {n}", line=5, expected=f"{3 * n} labels X1 Y1 Z1 ... X{n} Y{n} Z{n}")
    for k, c in enumerate(comps):
        if c[:1].upper() != "XYZ"[k % 3]:
            raise fail(filename, f"component label {shown(c)} where {'XYZ'[k % 3]}{k // 3 + 1} was expected",
                       line=5, column=k + 3, expected=f"{'XYZ'[k % 3]}{k // 3 + 1}")
    return names


def _data_rows(lines: list[str], n: int, filename: str,
               notes: list[str]) -> tuple[list[tuple[int, str]], bool, list[list[str]]]:
    """The data: every non-blank line after the header (its line number and text), whether they are
    tab-separated, and their cells (``2 + 3n`` each), within :data:`~limits.TRC_MAX_MARKER_SAMPLES`."""
    body = [(i + 1, ln) for i, ln in enumerate(lines[5:], start=5) if ln.strip()]
    if not body:
        raise fail(filename, "the file has a header but no data rows", line=6, expected="data rows")
    if len(body) * n > limits.TRC_MAX_MARKER_SAMPLES:
        raise limits.exceeded(filename, "TRC_MAX_MARKER_SAMPLES", limits.TRC_MAX_MARKER_SAMPLES,
                              f"{len(body)} frames × {n} markers = {len(body) * n:,} marker samples", line=6,
                              advice="a shorter trial, or fewer markers")
    tabs = "\t" in body[0][1]
    rows, short = _rows(body, tabs, 2 + 3 * n, n, filename)
    if short:
        notes.append(f"{short} row(s) end before their last marker: the missing cells were read as empty "
                     "(marker not seen)")
    return body, tabs, rows


def _header_notes(h: _Header, seconds: np.ndarray, n_rows: int) -> list[str]:
    """What the header states, and where the data disagree with it: the length unit, the axes,
    NumFrames, DataRate against the Time column."""
    notes = []
    if h.units:
        notes.append(f"length unit: '{h.units}' as stated by the header (coordinates are kept in it)")
    else:
        notes.append("length unit: the header states none (no Units key)")
    notes.append("axes: the file's; up is +y by default (OpenSim's convention), forward is not stated by the file")
    if h.n_frames is not None and int(h.n_frames) != n_rows:
        notes.append(f"NumFrames says {int(h.n_frames)} but the file has {n_rows} data rows: all rows were read")
    if h.rate is not None and h.rate > 0 and n_rows > 1:
        # the mean step: times are often rounded to the millisecond (0.017 s at 60 Hz)
        step = float(seconds[-1] - seconds[0]) / (n_rows - 1)
        if abs(step * h.rate - 1.0) > 0.01:
            notes.append(f"the Time column steps by {step:.6g} s on average but DataRate is {h.rate:g} Hz: the Time "
                         "column was used")
    return notes


def _component_names(names: Sequence[str]) -> list[str]:
    return [f"{name} {axis}" for name in names for axis in "XYZ"]


def _rows(body: list[tuple[int, str]], tabs: bool, width: int, n: int, filename: str) -> tuple[list[list[str]], int]:
    rows: list[list[str]] = []
    short = 0
    for line_no, line in body:
        cells = _cells(line, tabs)
        if len(cells) > width:
            extra = [c for c in cells[width:] if c]
            if extra:
                raise fail(filename, f"the marker count disagrees: this row has values in {width + len(extra)} or more "
                           f"columns, NumMarkers = {n} gives {width} (Frame#, Time and 3 per marker)",
                           line=line_no, column=width + 1, expected=f"{width} columns")
            cells = cells[:width]
        elif len(cells) < width:
            if not tabs or len(cells) < 2:
                raise fail(filename, f"this row has {len(cells)} cells; NumMarkers = {n} gives {width} (Frame#, Time "
                           "and 3 per marker)", line=line_no, expected=f"{width} cells")
            cells = cells + [""] * (width - len(cells))
            short += 1
        rows.append(cells)
    return rows, short


def grid_time(grid: np.ndarray, empty: np.ndarray, body: Sequence[tuple[int, Any]], col: int, name: str,
              filename: str, stated_by: str, user: str | None) -> ResolvedTime:
    """The time column ``col`` (0-based) of a :func:`numeric_grid`, named ``name``, in seconds as the format
    states (:func:`~hns_core.readers.series.resolve_time`); an empty time cell is refused at its line."""
    bad = np.flatnonzero(empty[:, col])
    if bad.size:
        raise fail(filename, f"the {name} cell is empty", line=body[int(bad[0])][0], column=col + 1,
                   expected="a time on every row")
    return resolve_time(grid[:, col], what=f"column {col + 1} {name!r}", filename=filename, stated="s",
                        stated_by=stated_by, user=user)


def numeric_grid(rows: list[list[str]], line_numbers: Sequence[int], columns: Sequence[str],
                 filename: str) -> tuple[np.ndarray, np.ndarray]:
    """Cells as numbers: ``(values, empty)``, both ``(len(rows), len(columns))``.

    Empty cells are NaN in ``values`` and True in ``empty``; ``NaN`` in any case (and the
    ``-nan(ind)``, ``1.#QNAN`` spellings of some C runtimes) is NaN. Every row must have
    ``len(columns)`` cells.

    Raises
    ------
    ReaderError
        Naming the line and column of the first cell that is not a number.
    """
    m = len(columns)
    flat = [c for row in rows for c in row]
    empty = np.fromiter((not c for c in flat), dtype=bool, count=len(flat))
    try:
        values = np.array([c or "nan" for c in flat], dtype=np.float64)
    except ValueError:
        values = np.empty(len(flat))
        for k, c in enumerate(flat):
            try:
                values[k] = float(c) if c else math.nan
            except ValueError:
                if "nan" in c.lower() and len(c) <= 12:
                    values[k] = math.nan
                    continue
                i, j = divmod(k, m)
                raise fail(filename, f"expected a number, found {shown(c)} (column '{columns[j]}')",
                           line=line_numbers[i], column=j + 1, expected="a number") from None
    return values.reshape(len(rows), m), empty.reshape(len(rows), m)


def _unique(names: Sequence[str]) -> tuple[list[str], list[str]]:
    out, seen, renamed = [], {}, []
    taken = set(names)
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        label = name
        if seen[name] > 1:
            k = seen[name]
            while f"{name} #{k}" in taken:
                k += 1
            label = f"{name} #{k}"
            taken.add(label)
            renamed.append(f"'{label}'")
        out.append(label)
    notes = [f"marker names repeat; later ones were labelled {', '.join(renamed)} in file order"] if renamed else []
    return out, notes


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a

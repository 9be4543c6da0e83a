"""Kinovea's CSV exports (FORMATS.md §2-§4, §6, §14.5-14.13).

Read:

* **kinematics-dialog CSV** (Tools > Angular kinematics / Linear kinematics > Export data > Save to
  file): time in integer milliseconds under a localized or user-edited title, one column per
  series, quoted since 2023.1 (``CSVHelper``), unquoted in 0.8.26-0.9.5; holes are empty cells.
* **Trajectory CSV** (2023.1+, File > Export spreadsheet > Trajectory CSV): ``"Time"`` (no unit)
  then ``"<name>/<point>/X"``, ``".../Y"`` pairs, one wide table with holes.
* **scatter-diagram CSV**: ``Time (<unit>)``, ``X (<unit>)``, ``Y (<unit>)`` for one point.

Recognised and refused, naming the export to use instead: the **chronometer CSV** and the
**angle-angle diagram CSV**. Any other delimited text goes to :mod:`hns_core.readers.generic`.
"""

from __future__ import annotations

import re

import numpy as np

from hns_core.readers import generic
from hns_core.readers.series import AngleTrack, PointTrack, angle_unit_in, assemble, drop_backing_tracks, resolve_time
from hns_core.readers.text import (
    SNIFF_LINES,
    Dialect,
    TextFile,
    data_line_number,
    fail,
    first_lines,
    parse_numeric_rows,
    shown,
    sniff_dialect,
    split_cells,
)
from hns_core.recording import Recording

__all__ = ["KINEMATICS_TIME_TITLES", "USE_INSTEAD", "read_csv"]

KINEMATICS_TIME_TITLES = frozenset({
    "Time (ms)", "Tiempo (ms)", "Zeit (ms)", "Temps (ms)", "Czas (ms)", "Tempo (ms)", "Tijd (ms)",
    "Время (мс)", "时间(毫秒)", "الزمن بالملي ثانية", "시간 (천분의일초)",
})
"""Some localized titles of the kinematics plots' time axis (``DataAnalysis_TimeAxisMilliseconds``).

Used only to recognise unquoted 0.8.26-0.9.5 files; quoted 2023.1+ files are recognised by their
quoting and a ``(ms)``-like ending whatever the language (FORMATS.md §14.6)."""

_MS_ENDINGS = ("(ms)", "(мс)", "(毫秒)", "(millisecond)", "(milliseconds)")
_TIME_WITH_UNIT = re.compile(r"(?:Time|t) \((?P<unit>[^)]+)\)")  # fullmatch: linear ([^)] cannot overlap '\)')
_AXIS = re.compile(r"(?P<axis>[XYxy]) \((?P<unit>[^)]*)\)")       # fullmatch: linear, as above
_CHRONO_ENDINGS = (" (Duration)", " (Cumulative)", " (Tag)")
_Y_NOTE = ("coordinates taken as Kinovea's calibrated world coordinates, Y up (the default export mode); "
           "with the 'pixels' export mode Y points down")
USE_INSTEAD = ("Tools > Angular kinematics > Export data > Save to file (angles), or File > Export spreadsheet > "
               "Trajectory CSV (positions)")
"""The exports that carry angles or positions, named in refusals."""


def read_csv(tf: TextFile, *, time_unit: str | None = None) -> Recording:
    """Read a delimited text file: a Kinovea CSV export, else a generic CSV.

    Parameters
    ----------
    tf:
        The decoded file.
    time_unit:
        The caller's unit for a unitless time column (Trajectory CSV, generic CSV).

    Raises
    ------
    UnsupportedFormatError
        For a chronometer or angle-angle export, or a kinematics export on normalized time.
    ReaderError
        For anything that cannot be read, with its line and column.
    """
    lines = first_lines(tf, 2 * SNIFF_LINES)
    hi = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if hi is None:
        raise fail(tf.filename, f"no header in the first {len(lines)} lines", expected="a header line")
    dialect = sniff_dialect(lines, hi, tf.filename)
    header = [c.strip() for c in split_cells(lines[hi], dialect.separator, tf.filename, hi + 1)]
    fi = next((i for i in range(hi + 1, len(lines)) if lines[i].strip()), None)
    first_row = split_cells(lines[fi], dialect.separator, tf.filename, fi + 1) if fi is not None else []
    if header[0] == "" and first_row and first_row[0].strip().endswith(_CHRONO_ENDINGS):
        raise fail(tf.filename, "this is a Kinovea chronometer export: stopwatch times, no angles or positions",
                   line=hi + 1, expected=USE_INSTEAD, unsupported=True)
    if header[0] == "Time" and any(c.endswith(("/X", "/Y")) for c in header[1:]):
        return _read_trajectory(tf, hi, dialect, header, time_unit)
    if len(header) == 3 and (t := _TIME_WITH_UNIT.fullmatch(header[0])) and (x := _AXIS.fullmatch(header[1])) \
            and _AXIS.fullmatch(header[2]):
        return _read_scatter(tf, hi, dialect, header, (t.group("unit"), x.group("unit") or None), time_unit)
    if len(header) == 2 and all(_with_unit(c) for c in header) and not generic.is_time_name(header[0]):
        raise fail(tf.filename, "this is a Kinovea angle-angle diagram export: two angles against each other, "
                   "without time", line=hi + 1, unsupported=True,
                   expected="Tools > Angular kinematics > Export data > Save to file, which keeps the time")
    kinematics = (header[0] == "Time" or _ms_title(header[0])) if dialect.quoted \
        else header[0] in KINEMATICS_TIME_TITLES
    if kinematics:
        return _read_kinematics(tf, hi, dialect, header, time_unit)
    return generic.read_table(tf, hi, dialect, header, time_unit=time_unit)


def _with_unit(cell: str) -> bool:
    """``<name> (<unit>)``: a name, `` (``, something, and ``)`` at the end (linear; no regex)."""
    i = cell.find(" (", 1)
    return cell.endswith(")") and 0 < i <= len(cell) - 4


def _ms_title(cell: str) -> bool:
    """A title ending in ``(ms)`` in any of the spellings Kinovea's translations use."""
    return cell.rstrip().lower().endswith(_MS_ENDINGS)


def _version(dialect: Dialect) -> str:
    return "Kinovea 2023.1+" if dialect.quoted else "Kinovea 0.8.26-0.9.5"


def _numbers(tf: TextFile, hi: int, dialect: Dialect, header: list[str]) -> tuple[np.ndarray, str, list[str]]:
    values, decimal = parse_numeric_rows(tf, hi, dialect, header)
    if values.shape[0] == 0:
        raise fail(tf.filename, "the file has a header but no data rows", line=hi + 1, expected="data rows")
    bad = np.flatnonzero(np.isnan(values[:, 0]))
    if bad.size:
        raise fail(tf.filename, f"the time cell is empty (column '{header[0]}')",
                   line=data_line_number(tf, hi, int(bad[0])), column=1, expected="a time value on every row")
    notes = [dialect.how, f"decimal mark '{decimal}'"]
    return values, decimal, notes


def _read_kinematics(tf: TextFile, hi: int, dialect: Dialect, header: list[str], time_unit: str | None) -> Recording:
    values, decimal, notes = _numbers(tf, hi, dialect, header)
    t = values[:, 0]
    if header[0] == "Time" and t.min() >= 0.0 and t.max() <= 1.0:
        raise fail(tf.filename, "the time column is normalized (0 to 1), not in milliseconds", line=hi + 1,
                   column=1, unsupported=True,
                   expected="an export with the kinematics dialog's time model set to Absolute or Relative")
    rt = resolve_time(t, what=f"column 1 '{header[0]}'", filename=tf.filename, stated="ms",
                      stated_by="the format (Kinovea's kinematics exports are in milliseconds)", user=time_unit)
    angles = [AngleTrack(name, j + 1, rt.seconds, values[:, j], angle_unit_in(name))
              for j, name in enumerate(header) if j > 0]
    notes.append("the file does not say which quantity its columns hold (angle, angular velocity, or a distance or "
                 "speed for Linear kinematics) nor their unit; Kinovea computed them from filtered coordinates")
    out = assemble(angles=angles)
    return Recording(
        filename=tf.filename, format="kinovea-kinematics-csv", format_name="Kinovea kinematics-dialog CSV",
        version=_version(dialect), time=out.time, time_source=rt.source, angles=out.angles,
        encoding=tf.encoding, separator=dialect.separator, decimal=decimal,
        notes=(*tf.notes, *notes, *out.notes), extra={"time_unit": rt.unit.name, "time_unit_from": rt.origin},
    )


def _trajectory_columns(tf: TextFile, hi: int, header: list[str]) -> list[tuple[str, str, int, int]]:
    """``(object, key, instance, x column index)`` per point, from ``"<name>/<key>/X"`` headers split from the right."""
    if len(header) % 2 == 0:
        raise fail(tf.filename, f"expected 'Time' then X/Y pairs, found {len(header) - 1} coordinate columns",
                   line=hi + 1, expected="an even number of '<name>/<point>/X|Y' columns")
    out: list[tuple[str, str, int, int]] = []
    instance, seen_keys, current = -1, set[str](), None
    for j in range(1, len(header), 2):
        parts_x, parts_y = header[j].rsplit("/", 2), header[j + 1].rsplit("/", 2)
        if len(parts_x) != 3 or parts_x[2] != "X":
            raise fail(tf.filename, f"expected '<name>/<point>/X', found {shown(header[j])}", line=hi + 1, column=j + 1,
                       expected="'<name>/<point>/X'")
        if len(parts_y) != 3 or parts_y[2] != "Y" or parts_y[:2] != parts_x[:2]:
            raise fail(tf.filename, f"expected '{parts_x[0]}/{parts_x[1]}/Y', found {shown(header[j + 1])}",
                       line=hi + 1, column=j + 2, expected=f"'{parts_x[0]}/{parts_x[1]}/Y'")
        obj, key = parts_x[0], parts_x[1]
        if obj != current or key in seen_keys:
            instance, seen_keys, current = instance + 1, set(), obj
        seen_keys.add(key)
        out.append((obj, key, instance, j))
    return out


def _read_trajectory(tf: TextFile, hi: int, dialect: Dialect, header: list[str], time_unit: str | None) -> Recording:
    columns = _trajectory_columns(tf, hi, header)
    values, decimal, notes = _numbers(tf, hi, dialect, header)
    rt = resolve_time(values[:, 0], what="column 1 'Time'", filename=tf.filename, user=time_unit)
    tracks = [PointTrack(obj, key, inst, j + 1, rt.seconds, values[:, j], values[:, j + 1], None, True)
              for obj, key, inst, j in columns]
    tracks, dropped = drop_backing_tracks(tracks)
    out = assemble(points=tracks)
    notes += [*dropped, _Y_NOTE, "the file states no length unit; coordinates are raw (unfiltered)"]
    return Recording(
        filename=tf.filename, format="kinovea-trajectory-csv", format_name="Kinovea Trajectory CSV",
        version="Kinovea 2025.1+" if dropped else "Kinovea 2023.1+", time=out.time, time_source=rt.source,
        points=out.points, encoding=tf.encoding, separator=dialect.separator, decimal=decimal,
        notes=(*tf.notes, *notes, *out.notes), extra={"time_unit": rt.unit.name, "time_unit_from": rt.origin},
    )


def _read_scatter(tf: TextFile, hi: int, dialect: Dialect, header: list[str], units: tuple[str, str | None],
                  time_unit: str | None) -> Recording:
    """One point's ``Time (u) | X (u) | Y (u)`` rows; ``units`` = (time unit, length unit) from the header."""
    values, decimal, notes = _numbers(tf, hi, dialect, header)
    t_unit, length_unit = units
    if np.any(np.diff(values[:, 0]) < 0):
        raise fail(tf.filename, "this scatter-diagram export mixes several points (its time goes back), and it does "
                   "not name them", line=hi + 1, unsupported=True,
                   expected="File > Export spreadsheet > Trajectory CSV")
    rt = resolve_time(values[:, 0], what=f"column 1 '{header[0]}'", filename=tf.filename, stated=t_unit,
                      stated_by=f"the header '{header[0]}'", user=time_unit)
    track = PointTrack("Scatter diagram", "0", 0, 2, rt.seconds, values[:, 1], values[:, 2], length_unit, True)
    out = assemble(points=[track])
    notes += ["a scatter-diagram export names no point: it was labelled 'Scatter diagram'", _Y_NOTE]
    return Recording(
        filename=tf.filename, format="kinovea-scatter-csv", format_name="Kinovea scatter-diagram CSV",
        version=_version(dialect), time=out.time, time_source=rt.source, points=out.points,
        encoding=tf.encoding, separator=dialect.separator, decimal=decimal,
        notes=(*tf.notes, *notes, *out.notes), extra={"time_unit": rt.unit.name, "time_unit_from": rt.origin},
    )

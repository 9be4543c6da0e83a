"""File readers: bytes of an uploaded file -> :class:`~hns_core.recording.Recording`.

:func:`read_file` recognises the format from the bytes (FORMATS.md §14.3-14.6), not from the
file's name, and dispatches to one module per family:

==========================  ==============================================================
module                      formats
==========================  ==============================================================
:mod:`.kinovea_csv`         kinematics-dialog CSV, Trajectory CSV, scatter CSV (chronometer
                            and angle-angle CSV are recognised and refused)
:mod:`.kinovea_txt`         trajectory text ("gnuplot"), 0.8.x, 0.9.x and 2025.1+
:mod:`.kinovea_json`        the JSON export
:mod:`.kinovea_sheets`      XLSX, ODS (and 0.9.5 ODF), MS-XML SpreadsheetML 2003
:mod:`.kva`                 KVA project files
:mod:`.generic`             any CSV or JSON with a time column and angle columns
==========================  ==============================================================

Shared helpers: :mod:`.text` (encodings, separators, decimal marks, numbers), :mod:`.series`
(time units, merging tracks onto one time axis) and :mod:`.containers` (bounded zip reading,
entity-safe XML). Every failure is an :class:`~hns_core.errors.InputError`: a
:class:`~hns_core.errors.ReaderError` naming file, line and column, or an
:class:`~hns_core.errors.UnsupportedFormatError` naming the export to use instead.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from types import SimpleNamespace
from typing import Any, Literal

from hns_core.readers.containers import open_zip
from hns_core.readers.text import decode, fail, load_json
from hns_core.recording import Recording

__all__ = ["SUPPORTED_FORMATS", "FormatInfo", "read_file"]


@dataclass(frozen=True)
class FormatInfo:
    """One file family, for the docs and the service's ``/v1/inspect``.

    id:          the :attr:`Recording.format` it produces (or would produce).
    name:        for people.
    versions:    the version families it covers.
    carries:     "angles", "positions" or "angles and positions".
    supported:   False for formats recognised and refused.
    use_instead: for refused formats, the export to use instead.
    """

    id: str
    name: str
    versions: tuple[str, ...]
    carries: Literal["angles", "positions", "angles and positions", "nothing usable"]
    supported: bool = True
    use_instead: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """A JSON-serialisable copy."""
        d = asdict(self)
        d["versions"] = list(self.versions)
        return d


from hns_core.readers import (  # noqa: E402  (the readers import FormatInfo from here)
    c3d,
    generic,
    kinovea_csv,
    kinovea_json,
    kinovea_sheets,
    kinovea_txt,
    kva,
    opensim_table,
    trc,
)

_XHTML_INSTEAD = "the .kva project file, or the 'Gnuplot (.txt)' or 'Microsoft Excel (.xml)' export"

SUPPORTED_FORMATS: tuple[FormatInfo, ...] = (
    FormatInfo("kinovea-kinematics-csv", "Kinovea kinematics-dialog CSV (Angular / Linear kinematics > Save to file)",
               ("0.8.26-0.9.5 (unquoted)", "2023.1+ (quoted)"), "angles"),
    FormatInfo("kinovea-trajectory-csv", "Kinovea Trajectory CSV", ("2023.1+", "2025.1+ (hidden duplicates dropped)"),
               "positions"),
    FormatInfo("kinovea-scatter-csv", "Kinovea scatter-diagram CSV (one point)", ("0.8.26-0.9.5", "2023.1+"),
               "positions"),
    FormatInfo("kinovea-trajectory-txt", "Kinovea trajectory text (gnuplot)",
               ("0.8.15-0.8.25", "0.8.26-0.9.5", "2025.1+"), "positions"),
    FormatInfo("kinovea-json", "Kinovea JSON export", ("2023.1+", "2025.2 (videoFramerate)"), "positions"),
    FormatInfo("kinovea-xlsx", "Kinovea XLSX export", ("2023.1+",), "positions"),
    FormatInfo("kinovea-ods", "Kinovea ODS export", ("0.8.15-0.9.5 (ODF)", "2023.1+", "2025.1+ (Angle column)"),
               "angles and positions"),
    FormatInfo("kinovea-msxml", "Kinovea Microsoft Excel (MS-XML, SpreadsheetML 2003)", ("0.8.15-0.9.5",),
               "positions"),
    FormatInfo("kinovea-kva", "Kinovea project file (KVA)",
               ("0.8.x (UserX values)", "0.9.x", "2023.1-2024.1 (trackable drawings)", "2025.1+ (Trackability tracks)"),
               "positions"),
    *c3d.FORMATS, *trc.FORMATS, *opensim_table.FORMATS,
    FormatInfo("generic-csv", "CSV with a time column and angle columns", ("any",), "angles"),
    FormatInfo("generic-json", "JSON with a time array and angle arrays", ("any",), "angles"),
    FormatInfo("kinovea-chronometer-csv", "Kinovea Chronometer CSV", ("2023.1+",), "nothing usable", False,
               kinovea_csv.USE_INSTEAD),
    FormatInfo("kinovea-angle-angle-csv", "Kinovea angle-angle diagram CSV", ("0.8.26+",), "nothing usable", False,
               "Tools > Angular kinematics > Export data > Save to file (keeps the time column)"),
    FormatInfo("kinovea-xhtml", "Kinovea Web (.html) export", ("0.8.15-0.9.5",), "nothing usable", False,
               _XHTML_INSTEAD),
)
"""Every format :func:`read_file` recognises, read or refused (``FormatInfo.as_dict()`` for JSON)."""


def read_file(data: bytes, filename: str, *, time_unit: str | None = None) -> Recording:
    """Read an uploaded file.

    Parameters
    ----------
    data:
        The file's bytes.
    filename:
        The file's name as the user gave it: echoed in messages and in the Recording, and used only
        to break ties between formats; never opened.
    time_unit:
        The unit of a unitless time column ("s", "ms", "us", "min/100", "hour/10000",
        "frames@<rate>"), when inferring it from the steps is not safe. If the file states its
        unit, this must agree with it. ``Recording.time_source`` says which was used.

    Returns
    -------
    Recording
        Time in seconds, the angle columns and tracked points as the file has them, and the
        notes of every decision taken to read them.

    Raises
    ------
    UnsupportedFormatError
        A recognised file that holds no angles or positions (chronometer, angle-angle diagram,
        XHTML, a plain zip archive); the message names the export to use instead.
    ReaderError
        Anything that cannot be read: file, line, column and what was expected.
    InputError
        ``time_unit`` names no unit of time.
    """
    data = bytes(data)
    if not data.strip():
        raise fail(filename, "the file is empty", expected="a Kinovea export or a CSV/JSON file with data")
    probe = SimpleNamespace(data=data, head=data[:65536], filename=filename)
    for reader in (c3d, trc, opensim_table):  # motion-capture and OpenSim files say what they are up front
        if reader.sniff(probe):
            return reader.read(probe, time_unit=time_unit)
    if data.startswith(b"PK"):
        return _read_zip(data, filename, time_unit)
    xml_root = _xml_root(data)
    if xml_root is not None:
        return _read_xml(data, filename, xml_root, time_unit)
    tf = decode(data, filename)
    start = tf.head(4096).lstrip()
    if start.startswith(("{", "[")):
        obj, notes = load_json(tf)
        if kinovea_json.is_kinovea_json(obj):
            return kinovea_json.read_json(obj, tf, notes, time_unit=time_unit)
        return generic.read_json(obj, tf, notes, time_unit=time_unit)
    if start[: len(kinovea_txt.MAGIC)].lower() == kinovea_txt.MAGIC.lower():
        return kinovea_txt.read_txt(tf, time_unit=time_unit)
    return kinovea_csv.read_csv(tf, time_unit=time_unit)


def _extension(filename: str) -> str:
    return os.path.splitext(filename)[1].lower()


def _read_zip(data: bytes, filename: str, time_unit: str | None) -> Recording:
    zf = open_zip(data, filename)
    names = set(zf.namelist())
    if kinovea_sheets.is_ods(zf) or ("content.xml" in names and _extension(filename) == ".ods"):
        return kinovea_sheets.read_ods(data, filename, time_unit=time_unit)
    if "[Content_Types].xml" in names or any(n.startswith("xl/") for n in names):
        return kinovea_sheets.read_xlsx(data, filename, time_unit=time_unit)
    raise fail(filename, "this zip archive is neither an XLSX nor an ODS spreadsheet", unsupported=True,
               expected="one export file at a time: unzip the archive and upload its files")


def _xml_root(data: bytes) -> str | None:
    """A lowercase view of the start of an XML document, or None when the data is not XML."""
    head = data[:4096].removeprefix(b"\xef\xbb\xbf")
    if not head.lstrip().startswith(b"<"):
        return None
    return head.decode("utf-8", errors="replace").lower()


def _read_xml(data: bytes, filename: str, head: str, time_unit: str | None) -> Recording:
    if "<kinoveavideoanalysis" in head:
        return kva.read_kva(data, filename, time_unit=time_unit)
    if 'progid="excel.sheet"' in head or "urn:schemas-microsoft-com:office:spreadsheet" in head:
        return kinovea_sheets.read_msxml(data, filename, time_unit=time_unit)
    if "<office:document" in head:
        return kinovea_sheets.read_ods(data, filename, time_unit=time_unit)
    if "<html" in head or "<!doctype html" in head:
        raise fail(filename, "this is a Kinovea Web (.html) export, which hns does not read", unsupported=True,
                   expected=_XHTML_INSTEAD)
    raise fail(filename, "an XML file that is neither a Kinovea project (.kva) nor a Kinovea spreadsheet export",
               unsupported=True, expected="a .kva file or a Kinovea export")

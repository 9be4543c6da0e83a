"""Every cap the readers enforce, in one table.

An upload is hostile until read: a few hundred bytes can ask for gigabytes (a zip bomb, an ODS
repeat count, a merge of thousands of one-sample tracks). Each cap below is sized from what the
format legitimately needs -- what Kinovea, Excel or LibreOffice write, with a wide margin -- and is
checked *before* the work it bounds. Exceeding one raises a :class:`~hns_core.errors.ReaderError`
that names the cap, its value and where in the file it was exceeded (:func:`exceeded`).

Callers wanting other values (a batch tool reading a 2 GB KVA) may rebind these names before
reading; the readers look them up at call time.

==================================  ============  ==========================================================
cap                                 value         why this value
==================================  ============  ==========================================================
Zip archives (XLSX, ODS)
``ZIP_MAX_ENTRIES``                 1,000         Kinovea writes 5 (ODS) to 10 (XLSX) members; Excel or
                                                  LibreOffice re-saves fewer than 50
``ZIP_MAX_DIRECTORY_BYTES``         1 MiB         the central directory of 1,000 members with long names
``ZIP_MAX_RATIO``                   100           uncompressed / compressed size of one member: the real
                                                  XLSX sample is at 10, dense ODS XML at 20; bombs at 1,000
``ZIP_RATIO_FLOOR_BYTES``           1 MiB         members this small may expand at any ratio: reading 1 MiB
                                                  of XML is cheap, and tiny parts compress unpredictably
``ZIP_MEMBER_BYTES``                (per member)  largest uncompressed size of each member read, below
XML (KVA, MS-XML, XLSX and ODS parts)
``XML_MAX_DEPTH``                   64            Kinovea's deepest nesting is 9 (KVA drawings)
``XML_MAX_ATTRIBUTES``              256           per element; an ODS cell has 6, LibreOffice's root element
                                                  declares about 40 namespaces
``XML_MAX_ATTRIBUTE_CHARS``         65,536        one attribute value (names, ``office:string-value``)
``XML_MAX_TEXT_CHARS``              1 MiB         the text of one element (a cell, a KVA value or comment)
``XML_MAX_NAMES``                   10,000        distinct element and attribute names: a KVA uses about 150
``XML_MAX_TREE_ELEMENTS``           100,000       elements of the small documents read as trees (XLSX workbook
                                                  and relationships, a KVA's <Calibration>): tens in practice
Spreadsheets (XLSX, ODS, MS-XML)
``SHEET_MAX_ROWS``                  1,048,576     Excel's and LibreOffice's own row limit
``SHEET_MAX_COLUMNS``               16,384        Excel's and LibreOffice's own column limit (XFD)
``SHEET_MAX_CELLS``                 16,000,000    non-empty cells: 1,048,576 rows of 15 values
``SHEET_MAX_SHARED_STRINGS``        100,000       XLSX shared strings: Kinovea writes one per header text
``ODS_MAX_VALUE_REPEAT``            1,000         ``number-*-repeated`` on a cell or row that holds a value:
                                                  Kinovea writes none, LibreOffice short runs of equal cells
``ODS_MAX_REPEATED_CELLS``          100,000       all the cells such repeats create in one document
Text (CSV, TXT)
``TEXT_MAX_HEADER_LINE_CHARS``      1 MiB         a Trajectory CSV header with 1,000 points is 40 KB
``TEXT_MAX_LINE_CHARS``             1 MiB         one line of a trajectory text export (read line by line)
``TEXT_MAX_COLUMNS``                10,000        cells in a CSV header: 5,000 tracked points
Motion capture (C3D, TRC, OpenSim tables)
``C3D_MAX_MARKER_SAMPLES``          4,000,000     points × frames: ezc3d holds about 200 bytes per marker sample
                                                  while it reads (ezc3d 1.7), so one file stays under ~800 MB;
                                                  60 markers for 11 minutes at 100 Hz
``C3D_MAX_ANALOG_SAMPLES``          16,000,000    analog channels × samples (~40 bytes each in ezc3d, which reads
                                                  them with the points although hns ignores them): 16 channels
                                                  for 17 minutes at 1 kHz. ezc3d makes ANALOG:RATE / POINT:RATE
                                                  sub-frames in every frame (~24 bytes each) whatever
                                                  ANALOG:USED says: a sub-frame without channels counts as one
``C3D_MAX_ROTATION_SAMPLES``        1,000,000     segments × frames of a ROTATION section (a 4×4 matrix each);
                                                  as for analogs, an empty rotation sub-frame counts as one
``C3D_MAX_READ_BYTES``              2 GiB         all of one read as ezc3d holds it, estimated from the header
                                                  (the points, frames, sub-frames, analog samples and rotations
                                                  at their measured cost): the caps above could add up to 2.5 GB;
                                                  a 10-minute trial of 60 markers at 100 Hz with 16 analog
                                                  channels at 1 kHz is 1.2 GB
``TRC_MAX_MARKERS``                 10,000        NumMarkers: more names than this is not a marker file
``TRC_MAX_MARKER_SAMPLES``          4,000,000     markers × frames, as for C3D; counted from the lines before
                                                  any number is parsed
``TABLE_MAX_CELLS``                 20,000,000    rows × columns of an OpenSim ``.mot``/``.sto`` table
``TABLE_MAX_HEADER_LINES``          1,000         lines before ``endheader``: OpenSim writes fewer than 20
Recordings (every format)
``MAX_CHANNELS``                    10,000        angle columns plus tracked points in one file
``MERGE_MAX_AMPLIFICATION``         8             cells of a merged time axis per sample read: tracks of one
                                                  video share most of their frames (ratio near 1); a merge
                                                  of disjoint one-sample tracks grows as their square
``MERGE_FLOOR_CELLS``               1,000,000     merges this small are allowed whatever their ratio
Time
``FRAME_RATE_MIN_HZ``               0.001         a time-lapse of one frame every 1,000 s
``FRAME_RATE_MAX_HZ``               10,000,000    ten times the fastest high-speed cameras (1 M fps)
==================================  ============  ==========================================================

Sizes a format *declares* (a count, a rate, a ratio) are never trusted to allocate: every reader
but C3D allocates from what it has parsed (lines, cells, elements), checked against these caps as it
goes; C3D hands its header to ezc3d, which allocates what the header says (frames, and sub-frames
from ANALOG:RATE / POINT:RATE and ROTATION:RATIO whatever USED says), so :mod:`.c3d` computes all of
it, and the memory of the whole read (``C3D_MAX_READ_BYTES``), before ezc3d is called (audited for
issue 19).

JSON needs no cap of its own: :func:`json.loads` is linear in the text and refuses nesting deeper
than the interpreter's recursion limit (a :class:`ReaderError`); the channels it yields fall under
``MAX_CHANNELS`` and ``MERGE_*``.
"""

from __future__ import annotations

from hns_core.errors import ReaderError

__all__ = [
    "C3D_MAX_ANALOG_SAMPLES",
    "C3D_MAX_MARKER_SAMPLES",
    "C3D_MAX_READ_BYTES",
    "C3D_MAX_ROTATION_SAMPLES",
    "CAPS",
    "FRAME_RATE_MAX_HZ",
    "FRAME_RATE_MIN_HZ",
    "MAX_CHANNELS",
    "MERGE_FLOOR_CELLS",
    "MERGE_MAX_AMPLIFICATION",
    "ODS_MAX_REPEATED_CELLS",
    "ODS_MAX_VALUE_REPEAT",
    "SHEET_MAX_CELLS",
    "SHEET_MAX_COLUMNS",
    "SHEET_MAX_ROWS",
    "SHEET_MAX_SHARED_STRINGS",
    "TABLE_MAX_CELLS",
    "TABLE_MAX_HEADER_LINES",
    "TEXT_MAX_COLUMNS",
    "TEXT_MAX_HEADER_LINE_CHARS",
    "TEXT_MAX_LINE_CHARS",
    "TRC_MAX_MARKERS",
    "TRC_MAX_MARKER_SAMPLES",
    "XML_MAX_ATTRIBUTES",
    "XML_MAX_ATTRIBUTE_CHARS",
    "XML_MAX_DEPTH",
    "XML_MAX_NAMES",
    "XML_MAX_TEXT_CHARS",
    "XML_MAX_TREE_ELEMENTS",
    "ZIP_MAX_DIRECTORY_BYTES",
    "ZIP_MAX_ENTRIES",
    "ZIP_MAX_RATIO",
    "ZIP_MEMBER_BYTES",
    "ZIP_RATIO_FLOOR_BYTES",
    "exceeded",
]

MiB = 1 << 20

# zip archives
ZIP_MAX_ENTRIES = 1_000
ZIP_MAX_DIRECTORY_BYTES = 1 * MiB
ZIP_MAX_RATIO = 100
ZIP_RATIO_FLOOR_BYTES = 1 * MiB
ZIP_MEMBER_BYTES: dict[str, int] = {
    "mimetype": 256,                      # ODS: the 46 bytes "application/vnd.oasis.opendocument.spreadsheet"
    "[Content_Types].xml": 1 * MiB,
    "xl/workbook.xml": 1 * MiB,
    "xl/_rels/workbook.xml.rels": 1 * MiB,
    "xl/sharedStrings.xml": 64 * MiB,
    "worksheet": 256 * MiB,               # XLSX xl/worksheets/*.xml; 1,048,576 rows of 15 cells
    "content.xml": 256 * MiB,             # ODS: the same table, in wordier XML
}
"""Largest uncompressed size of each archive member the readers open (by name, or by role)."""

# XML
XML_MAX_DEPTH = 64
XML_MAX_ATTRIBUTES = 256
XML_MAX_ATTRIBUTE_CHARS = 65_536
XML_MAX_TEXT_CHARS = 1 * MiB
XML_MAX_NAMES = 10_000
XML_MAX_TREE_ELEMENTS = 100_000

# spreadsheets
SHEET_MAX_ROWS = 1_048_576
SHEET_MAX_COLUMNS = 16_384
SHEET_MAX_CELLS = 16_000_000
SHEET_MAX_SHARED_STRINGS = 100_000
ODS_MAX_VALUE_REPEAT = 1_000
ODS_MAX_REPEATED_CELLS = 100_000

# text
TEXT_MAX_HEADER_LINE_CHARS = 1 * MiB
TEXT_MAX_LINE_CHARS = 1 * MiB
TEXT_MAX_COLUMNS = 10_000

# motion capture
C3D_MAX_MARKER_SAMPLES = 4_000_000
C3D_MAX_ANALOG_SAMPLES = 16_000_000
C3D_MAX_ROTATION_SAMPLES = 1_000_000
C3D_MAX_READ_BYTES = 2 << 30
TRC_MAX_MARKERS = 10_000
TRC_MAX_MARKER_SAMPLES = 4_000_000
TABLE_MAX_CELLS = 20_000_000
TABLE_MAX_HEADER_LINES = 1_000

# recordings
MAX_CHANNELS = 10_000
MERGE_MAX_AMPLIFICATION = 8
MERGE_FLOOR_CELLS = 1_000_000

# time
FRAME_RATE_MIN_HZ = 0.001
FRAME_RATE_MAX_HZ = 10_000_000.0

CAPS: tuple[str, ...] = tuple(n for n in __all__ if n.isupper() and n != "CAPS")
"""The names of every cap above (for docs and tests)."""


def exceeded(
    filename: str,
    cap: str,
    value: int | float,
    found: str,
    *,
    line: int | None = None,
    column: int | str | None = None,
    path: tuple[str | int, ...] = (),
    unit: str = "",
    advice: str | None = None,
    line_kind: str | None = None,
) -> Exception:
    """The :class:`ReaderError` for a cap exceeded: ``found`` says what was met, ``cap`` is its name here,
    ``advice`` how a user gets a file within it.

    ``"a cell repeated 5,000 times, which exceeds the cap ODS_MAX_VALUE_REPEAT = 1,000"``
    """
    shown = f"{value:,}" if isinstance(value, int) else f"{value:g}"
    within = f"within the cap {cap} = {shown}{unit} (hns_core.readers.limits)"
    return ReaderError(f"{found}, which exceeds the cap {cap} = {shown}{unit}", file=filename, line=line,
                       column=column, path=path, line_kind=line_kind,
                       expected=f"{advice}: {within}" if advice else f"a file {within}")

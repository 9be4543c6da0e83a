"""Hostile zips and spreadsheets, from the security test of the service (CI-sized versions).

Each case asserts what is answered and that the read stayed far inside the 300 MiB budget; none
asserts on time. Before the fix: a 1.7 KB upload took +4.1 GB (``is_ods`` read ``mimetype``
uncapped), a 442-byte ODS ~563 MB per request, a 604 KB XLSX 129 s and 4.6 GB.
"""

from __future__ import annotations

import functools
import io
import random
import zipfile

import pytest

from hns_core.errors import ReaderError, UnsupportedFormatError
from hns_core.readers import limits

from .conftest import make_ods, make_xlsx, ods_content
from .hostile import MiB, read_hostile

ODS_MIME = b"application/vnd.oasis.opendocument.spreadsheet"


def _zip(members: list[tuple[str, bytes]], method: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        for name, data in members:
            z.writestr(name, data)
    return buf.getvalue()


@functools.cache
def _bz2_member_zip(name: str, mib: int, others: tuple[tuple[str, bytes], ...] = ()) -> bytes:
    """A zip whose member ``name`` is ``mib`` MiB of zeros in a few hundred bzip2 bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_BZIP2) as z:
        for other, data in others:
            z.writestr(other, data, zipfile.ZIP_STORED)
        with z.open(name, "w") as f:
            for _ in range(mib):
                f.write(bytes(MiB))
    return buf.getvalue()


def test_a_bzip2_bomb_mimetype_is_never_read() -> None:
    """The 1.7 KB bomb: a 'mimetype' that expands to 32 MiB (4 GB in the report) from a few hundred bytes."""
    data = _bz2_member_zip("mimetype", 32, (("content.xml", ods_content([["P"]]).encode()),))
    assert len(data) < 2000
    out = read_hostile(data, "bomb.ods", budget=8 * MiB)
    # too big to be an ODS mimetype, so not read; a .ods with a content.xml is still tried as ODS
    assert isinstance(out.error, ReaderError) and "no track table" in out.message


def test_a_bzip2_bomb_worksheet_is_refused_by_its_ratio() -> None:
    data = _bz2_member_zip("xl/worksheets/sheet1.xml", 32, (("[Content_Types].xml", b"<Types/>"),))
    out = read_hostile(data, "bomb.xlsx", budget=8 * MiB)
    assert "ZIP_MAX_RATIO = 100" in out.message and "xl/worksheets/sheet1.xml" in out.message
    assert "33,554,432 bytes from" in out.message


def test_a_deflate_bomb_content_is_refused_before_it_is_read() -> None:
    body = b"<a>" + b" " * (32 * MiB) + b"</a>"
    data = _zip([("mimetype", ODS_MIME), ("content.xml", body)])
    out = read_hostile(data, "bomb.ods", budget=8 * MiB)
    assert "ZIP_MAX_RATIO" in out.message and "'content.xml' declares 33,554,439 bytes" in out.message


def test_an_understated_size_is_caught_while_streaming() -> None:
    """The directory says 100 bytes; the stream holds 5 MB: zipfile stops at 100 bytes and the CRC fails."""
    data = bytearray(_zip([("mimetype", ODS_MIME), ("content.xml", ods_content([["P" * 5_000_000]]).encode())]))
    entry = data.rfind(b"content.xml") - 46  # its central-directory record; the size is at offset 24
    data[entry + 24 : entry + 28] = (100).to_bytes(4, "little")
    out = read_hostile(bytes(data), "lie.ods", budget=16 * MiB)
    assert isinstance(out.error, ReaderError) and "cannot read 'content.xml'" in out.message


def test_too_many_zip_members_are_refused_before_the_directory_is_parsed() -> None:
    data = _zip([(f"m{i}", b"") for i in range(1500)], zipfile.ZIP_STORED)
    out = read_hostile(data, "many.xlsx", budget=4 * MiB)
    assert "declares 1,500 members" in out.message and "ZIP_MAX_ENTRIES = 1,000" in out.message


def test_a_huge_zip_directory_is_refused() -> None:
    data = _zip([(f"{i:04d}" + "n" * 1200, b"") for i in range(950)], zipfile.ZIP_STORED)
    out = read_hostile(data, "names.xlsx", budget=8 * MiB)
    assert "ZIP_MAX_DIRECTORY_BYTES" in out.message


ROW = '<table:table-row table:number-rows-repeated="{rows}">{cells}</table:table-row>'
CELL = '<table:table-cell table:number-columns-repeated="{cols}" office:value-type="float" office:value="1"/>'


@pytest.mark.parametrize(
    ("rows", "cols", "cap"),
    [(1, 1_000_000, "ODS_MAX_VALUE_REPEAT"), (1_000_000, 1, "ODS_MAX_VALUE_REPEAT"),
     (1000, 1000, "ODS_MAX_REPEATED_CELLS")],
    ids=["columns", "rows", "both"],
)
def test_ods_repeat_counts_are_capped_before_expansion(rows: int, cols: int, cap: str) -> None:
    """The 442-byte ODS: a value repeated a million times (it took ~563 MB per request)."""
    data = make_ods([ROW.format(rows=rows, cells=CELL.format(cols=cols))])
    assert len(data) < 1000
    out = read_hostile(data, "rep.ods", budget=8 * MiB)
    assert f"exceeds the cap {cap}" in out.message and out.error.fault.line == 1


def test_ods_empty_repeats_cost_nothing() -> None:
    """LibreOffice pads with a million empty rows and 16,384 empty columns: fine, and not expanded."""
    margin = ('<table:table-row table:number-rows-repeated="1048000"><table:table-cell '
              'table:number-columns-repeated="16384"/></table:table-row>')
    rows = [["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"], [0.0, 1.0, 2.0], [0.04, 3.0, 4.0], margin]
    out = read_hostile(make_ods(rows), "pad.ods", budget=8 * MiB)
    assert out.recording is not None and out.recording.points[0].x.tolist() == [1.0, 3.0]


def test_many_shared_strings_are_capped() -> None:
    """sharedStrings.xml was parsed as one tree; now it is streamed and counted."""
    rng = random.Random(5)
    sst = b"<sst>" + b"".join(b"<si><t>%08x</t></si>" % rng.getrandbits(32) for _ in range(150_000)) + b"</sst>"
    base = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]), (4, [0.0, 1.0, 2.0])])
    z = zipfile.ZipFile(io.BytesIO(base))
    members = [(n, sst if n == "xl/sharedStrings.xml" else z.read(n)) for n in z.namelist()]
    out = read_hostile(_zip(members), "strings.xlsx", budget=64 * MiB)
    assert "SHEET_MAX_SHARED_STRINGS = 100,000" in out.message


def test_a_sheet_of_empty_cells_is_refused_by_its_ratio() -> None:
    """A small XLSX whose sheet is 55 MB of empty '<c/>' cells (the 604 KB sheet that took 129 s)."""
    sheet = (b'<worksheet><sheetData><row r="1">' + b'<c r="A1"/>' * 5_000_000 + b"</row></sheetData></worksheet>")
    data = _zip([("[Content_Types].xml", b"<Types/>"), ("xl/worksheets/sheet1.xml", sheet)])
    assert len(data) < 1 * MiB
    out = read_hostile(data, "empty.xlsx", budget=8 * MiB)
    assert "ZIP_MAX_RATIO" in out.message


def test_a_sparse_wide_table_is_refused_by_its_amplification() -> None:
    """A header of 8,000 points, then rows holding only their time: each row would allocate 16,000 NaNs."""
    header = ["Time (s)"] + ["X (px)", "Y (px)"] * 8000
    rows = [(1, ["P"]), (2, [None]), (3, header)] + [(4 + i, [i / 30]) for i in range(200)]
    out = read_hostile(make_xlsx(rows), "sparse.xlsx", budget=64 * MiB)
    assert "MERGE_MAX_AMPLIFICATION" in out.message and out.error.fault.line is not None


def test_cells_beyond_the_sheet_limits_are_refused() -> None:
    data = make_xlsx([(1, ["P"]), (2_000_000, [1.0])])
    out = read_hostile(data, "far.xlsx", budget=8 * MiB)
    assert "SHEET_MAX_ROWS = 1,048,576" in out.message and out.error.fault.line == 2_000_000


def test_rows_out_of_order_are_refused() -> None:
    data = make_xlsx([(5, ["P"]), (3, ["Q"])])
    out = read_hostile(data, "order.xlsx", budget=8 * MiB)
    assert "row 3 comes after row 5" in out.message


@pytest.mark.parametrize(
    ("doc", "cap"),
    [(b"<a>" * 100 + b"</a>" * 100, "XML_MAX_DEPTH"),
     (b"<a " + b" ".join(b'a%d="1"' % i for i in range(300)) + b"/>", "XML_MAX_ATTRIBUTES"),
     (b'<a b="' + b"x" * 100_000 + b'"/>', "XML_MAX_ATTRIBUTE_CHARS"),
     (b"<a>" + b"x" * (2 * MiB) + b"</a>", "XML_MAX_TEXT_CHARS"),
     (b"<r>" + b"".join(b"<n%d/>" % i for i in range(20_000)) + b"</r>", "XML_MAX_NAMES")],
    ids=["depth", "attributes", "attribute-length", "text", "names"],
)
def test_xml_caps(doc: bytes, cap: str) -> None:
    data = b'<?xml version="1.0"?><?mso-application progid="Excel.Sheet"?><Workbook>' + doc + b"</Workbook>"
    out = read_hostile(data, "caps.xml", budget=32 * MiB)
    assert f"exceeds the cap {cap}" in out.message and out.error.fault.line is not None


def test_a_dtd_is_refused_as_a_dtd() -> None:
    """defusedxml's DTDForbidden is a ValueError: it was reported as 'an encoding that cannot be read'."""
    bomb = (b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>'
            b'<?mso-application progid="Excel.Sheet"?><Workbook>&lol2;</Workbook>')
    out = read_hostile(bomb, "bomb.xml", budget=4 * MiB)
    assert "declares a DTD" in out.message and "encoding" not in out.message
    kva = b'<?xml version="1.0"?>\n<!DOCTYPE k SYSTEM "http://example.com/x.dtd">\n<KinoveaVideoAnalysis/>'
    out = read_hostile(kva, "x.kva", budget=4 * MiB)
    assert "declares a DTD" in out.message and out.error.fault.line == 2


def test_a_plain_zip_is_still_refused_as_unsupported() -> None:
    out = read_hostile(_zip([("Subject1/Flexion_K.csv", b"x")]), "Subject1.zip", budget=4 * MiB)
    assert isinstance(out.error, UnsupportedFormatError)


def test_the_caps_table_is_complete() -> None:
    """Every cap is a module-level constant listed in the table of limits.py's docstring."""
    doc = limits.__doc__ or ""
    for name in limits.CAPS:
        assert f"``{name}``" in doc, name
        assert isinstance(getattr(limits, name), (int, float, dict))

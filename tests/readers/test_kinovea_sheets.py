"""Spreadsheet exports: XLSX, ODS (2023.1+ and 0.9.5 ODF), MS-XML SpreadsheetML 2003."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from hns_core.errors import ReaderError, UnsupportedFormatError
from hns_core.readers import limits, read_file

from .conftest import MARGIN, make_ods, make_xlsx, ods_content


def test_xlsx_2024_sample(sample) -> None:
    r = read_file(*sample("k2024_xlsx_01_01_G1_C.xlsx"))
    assert (r.format, r.version) == ("kinovea-xlsx", "Kinovea 2023.1+")
    assert [p.label for p in r.points] == ["C7", "AD", "AI", "ID", "II"]
    assert all(p.length_unit == "px" and p.y_up for p in r.points)
    c7, ad, ii = r.points[0], r.points[1], r.points[4]
    # row 45: 0 | 75 | -115; row 46: 0.0199999995529652 | 75.67822265625 | ...; row 1303: 25.16 | 70 | -122
    assert (r.time[0], c7.x[0], c7.y[0]) == (0.0, 75.0, -115.0)
    assert r.time[1] == 0.02 and c7.x[1] == 75.67822  # single-precision artefacts rounded back
    assert (r.time[-1], c7.x[-1], c7.y[-1]) == (25.16, 70.0, -122.0)
    assert (ad.x[0], ad.x[1]) == (183.0, 183.46143)
    assert (ii.x[-1], ii.y[-1]) == (50.0, -388.0)
    assert r.n_samples == 1259 and "Time (s)" in r.time_source
    assert any("Key images" in n for n in r.notes) and any("single-precision" in n for n in r.notes)


def _xlsx_angle_block() -> bytes:
    return make_xlsx([
        (2, ["Key images"]), (3, ["Name", "Time (s)"]), (4, ["0.00", 0.0]),
        (7, ["Angle 1"]), (8, [None, "o", None, "a", None, "b"]),
        (9, ["Time (ms)", "X (cm)", "Y (cm)", "X (cm)", "Y (cm)", "X (cm)", "Y (cm)"]),
        (10, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        (11, [33.0, 1.10000002384186, None, 3.0, 4.0, 5.0, 6.0]),
        (14, ["Tragus"]), (15, [None, "0"]), (16, ["Time (ms)", "X (cm)", "Y (cm)"]), (17, [33.0, 9.0, 8.0]),
    ], shared_strings=False)


def test_xlsx_multi_point_blocks_units_and_holes() -> None:
    r = read_file(_xlsx_angle_block(), "a.xlsx")
    assert [p.label for p in r.points] == ["Angle 1/o", "Angle 1/a", "Angle 1/b", "Tragus"]
    assert r.points[0].length_unit == "cm"
    np.testing.assert_allclose(r.time, [0.0, 0.033])
    assert r.points[0].x[1] == 1.1 and np.isnan(r.points[0].y[1])
    np.testing.assert_array_equal(r.points[3].x, [np.nan, 9.0])
    assert "milliseconds" in r.time_source


def test_xlsx_time_unit_contradiction() -> None:
    with pytest.raises(ReaderError, match="contradicts"):
        read_file(_xlsx_angle_block(), "a.xlsx", time_unit="s")


def test_xlsx_text_in_a_number_cell_is_located() -> None:
    data = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]), (4, [0.0, 1.0, "oops"])])
    with pytest.raises(ReaderError, match=r"found 'oops' \(cell C4\)") as e:
        read_file(data, "p.xlsx")
    assert (e.value.fault.line, e.value.fault.column) == (4, 3)


def test_ods_2025_with_angle_column_and_margins() -> None:
    rows = [["Key images"], ["Name", "Time (s)"], ["0.00", 0.0], MARGIN,
            ["Angle 1"], [None, "o", None, "a", None, "b", None, None],
            ["Time (s)", "X (px)", "Y (px)", "X (px)", "Y (px)", "X (px)", "Y (px)", "Angle (°)"],
            [0.0, -60.0, 140.0, 40.0, 140.0, 20.0, 210.0, 35.0],
            [0.033, -59.2, 139.7, 40.8, 139.7, 22.81134, 208.8, 36.2],
            MARGIN, ["C7.0"], [None, "0", None], ["Time (s)", "X (px)", "Y (px)"], [0.0, -60.0, 140.0], MARGIN]
    r = read_file(make_ods(rows), "a.ods")
    assert (r.format, r.version, r.kind) == ("kinovea-ods", "Kinovea 2025.1+", "mixed")
    assert [p.label for p in r.points] == ["Angle 1/o", "Angle 1/a", "Angle 1/b", "C7.0"]
    assert r.angles[0].name == "Angle 1" and r.angles[0].unit == "deg"
    np.testing.assert_allclose(r.angles[0].values, [35.0, 36.2])
    assert r.points[2].x[1] == 22.81134  # from office:value, not the "22,81134" display text


def test_ods_repeated_cells_and_rows() -> None:
    rows = ["<table:table-row><table:table-cell office:value-type=\"string\" office:string-value=\"P\"/>"
            "<table:table-cell table:number-columns-repeated=\"1020\"/></table:table-row>",
            [None, "0"], ["Time (s)", "X (m)", "Y (m)"],
            '<table:table-row table:number-rows-repeated="2"><table:table-cell office:value-type="float" '
            'office:value="0.5"/><table:table-cell table:number-columns-repeated="2" office:value-type="float" '
            'office:value="7"/></table:table-row>',
            '<table:table-row table:number-rows-repeated="1048000"><table:table-cell/></table:table-row>']
    r = read_file(make_ods(rows), "p.ods")
    np.testing.assert_array_equal(r.time, [0.5, 0.5])
    assert r.points[0].x.tolist() == [7.0, 7.0] and r.points[0].length_unit == "m"
    assert any("repeat" in n for n in r.notes)


def test_flat_odf_is_read() -> None:
    flat = ods_content([["P"], [None, "0"], ["Time (s)", "X (px)", "Y (px)"], [0.0, 1.0, 2.0]])
    flat = flat.replace("office:document-content", "office:document")
    assert read_file(flat.encode(), "p.fods").points[0].y[0] == 2.0


def test_legacy_odf_track_table() -> None:
    rows = [["Angles"], ["Name", "Value (°)", "Time"], ["a", "45,5", "0:00:00:02"], MARGIN,
            ["Track"], ["Label:", "Hip"], ["Coordinates (x,y: px; t:time)"], ["x", "y", "t"],
            [1.0, 2.0, "0:00:00:00"], [3.0, 4.0, "0:00:00:04"]]
    r = read_file(make_ods(rows), "old.ods")
    assert r.version == "Kinovea 0.8.15-0.9.5" and r.points[0].label == "Hip"
    np.testing.assert_allclose(r.time, [0, 0.04])
    assert r.points[0].length_unit == "px"


def test_msxml_sample_with_repeated_times(sample) -> None:
    r = read_file(*sample("k08x_msxml_box_jump_with_missing_frames.xml"))
    assert (r.format, r.version) == ("kinovea-msxml", "Kinovea 0.8.15-0.9.5")
    labels = [p.label for p in r.points]
    assert labels == ["Hanche", "Genou", "Malleole", "Pied", "Epaule", "Main", "Tete", "Coude"]
    assert all(p.length_unit == "cm" for p in r.points)
    hanche, genou = r.points[0], r.points[1]
    t = np.asarray(r.time)
    # Hanche: 205.71 | 51.51 | 0:00:00:08, then 0:00:00:12 twice (208.35 then 210.00)
    h = np.flatnonzero(np.isfinite(hanche.x))
    assert (t[h[0]], hanche.x[h[0]], hanche.y[h[0]]) == (0.08, 205.71, 51.51)
    assert t[h[1]] == t[h[2]] == 0.12 and (hanche.x[h[1]], hanche.x[h[2]]) == (208.35, 210.0)
    assert np.count_nonzero(np.isfinite(genou.x)) == 29  # every row kept, repeats included
    assert any("times repeat" in n for n in r.notes)
    coude = r.points[7]
    assert coude.x[np.flatnonzero(np.isfinite(coude.x))[-1]] == 233.77  # last row: 0:00:01:17


def test_msxml_number_errors_are_located() -> None:
    data = (b'<?xml version="1.0"?><?mso-application progid="Excel.Sheet"?><Workbook xmlns="urn:schemas-microsoft-'
            b'com:office:spreadsheet" xmlns:ss="urn:schemas-microsoft-com:office:spreadsheet"><Worksheet ss:Name="a">'
            b'<Table><Row ss:Index="3"><Cell ss:Index="2"><Data ss:Type="Number">1,5</Data></Cell></Row></Table>'
            b"</Worksheet></Workbook>")
    with pytest.raises(ReaderError, match="expected a number") as e:
        read_file(data, "a.xml")
    assert (e.value.fault.line, e.value.fault.column) == (3, 2)


def test_spreadsheet_without_track_tables() -> None:
    with pytest.raises(ReaderError, match="no track table"):
        read_file(make_xlsx([(1, ["Key images"]), (2, ["Name", "Time (s)"])]), "k.xlsx")


def test_zip_bomb_is_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(limits.ZIP_MEMBER_BYTES, "content.xml", 1000)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("mimetype", "application/vnd.oasis.opendocument.spreadsheet")
        z.writestr("content.xml", b"<a>" + b" " * 10_000 + b"</a>")
    with pytest.raises(ReaderError, match=r"'content\.xml' declares 10,007 bytes, which exceeds the cap ZIP_MEMBER_B"):
        read_file(buf.getvalue(), "bomb.ods")


def test_understated_member_size_is_still_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(limits.ZIP_MEMBER_BYTES, "content.xml", 1000)
    data = bytearray(make_ods([["P" * 5000]]))
    entry = data.rfind(b"content.xml") - 46  # its central-directory record; the size is at offset 24
    data[entry + 24 : entry + 28] = (10).to_bytes(4, "little")
    with pytest.raises(ReaderError):
        read_file(bytes(data), "lie.ods")


@pytest.mark.parametrize("cut", [10, 100, 400, -30])
def test_truncated_zip(cut: int) -> None:
    data = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]), (4, [0.0, 1.0, 2.0])])
    with pytest.raises(ReaderError):
        read_file(data[:cut], "cut.xlsx")


def test_plain_zip_is_refused() -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("Subject1/Flexion_K.csv", "x")
    with pytest.raises(UnsupportedFormatError, match="neither an XLSX nor an ODS"):
        read_file(buf.getvalue(), "Subject1.zip")


def test_entity_bomb_is_refused() -> None:
    bomb = (b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>'
            b'<?mso-application progid="Excel.Sheet"?><Workbook>&lol2;</Workbook>')
    with pytest.raises(ReaderError, match="DTD"):
        read_file(bomb, "bomb.xml")

"""Spreadsheet exports: XLSX, ODS (2023.1+ and 0.9.5 ODF), MS-XML SpreadsheetML 2003."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from hns_core.errors import ReaderError, UnsupportedFormatError
from hns_core.readers import limits, read_file
from hns_core.readers.series import PointTrack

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
    # a sheet's row, said as one (it said "line 4", the text readers' word)
    assert e.value.fault.line_kind == "row" and str(e.value).startswith("p.xlsx, row 4")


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
    # Hanche: 205.71 | 51.51 | 0:00:00:08, then 0:00:00:12 twice (208.35 then 210.00), then 0:00:00:21.
    # The second 0.12 s is a later frame (Kinovea 0.8 wrote the timecode before): it goes halfway to
    # its track's next stamp. Genou has 0.12 twice too, then 0.16: one sample more than 24 fps allows.
    h = np.flatnonzero(np.isfinite(hanche.x))
    assert (t[h[0]], hanche.x[h[0]], hanche.y[h[0]]) == (0.08, 205.71, 51.51)
    assert (t[h[1]], hanche.x[h[1]]) == (0.12, 208.35)
    # Halfway is 0.165 s, within a quarter of the smallest step (0.02 s) of the other tracks' 0.16 s:
    # one instant when the tracks are merged onto one axis.
    assert t[h[2]] == 0.16 and hanche.x[h[2]] == 210.0
    g = np.flatnonzero(np.isfinite(genou.x))
    assert g.size == 29  # every row kept
    assert (t[g[3]], t[g[5]]) == (0.12, 0.16) and t[g[4]] == pytest.approx(0.14) and genou.x[g[4]] == 211.65
    assert np.all(np.diff(t[g]) > 0)
    coude = r.points[7]
    c = np.flatnonzero(np.isfinite(coude.x))
    assert (t[c[0]], coude.x[c[1]]) == (0.0, 207.19) and t[c[1]] == pytest.approx(0.02)  # 0:00:00:00 twice
    assert any("spread evenly between its stamp and the track's next one" in n for n in r.notes), r.notes
    assert not any("every sample was kept on its own row" in n for n in r.notes)  # no repeat is left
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
    assert e.value.fault.line_kind == "row" and str(e.value).startswith("a.xml, row 3")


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


def _track(name: str, t: list[float], x: list[float]) -> PointTrack:
    t_, x_ = np.array(t), np.array(x)
    return PointTrack(name, "0", hash(name), 1, t_, x_, x_ * 0.5, "cm", True, None)


def test_repeated_timecodes_are_spread_only_when_they_hold_another_frame() -> None:
    """assemble(spread_repeats=True), as the Kinovea 0.8 sheet readers call it: a run of repeats with
    other values goes evenly towards the track's next stamp; a repeat with the same values, or with a
    value missing, is left for the time base; the last stamp of a track uses the track's median step."""
    from hns_core.readers.series import assemble

    run = _track("run", [0.0, 0.1, 0.1, 0.1, 0.4, 0.5], [1, 2, 3, 4, 5, 6])  # two repeats of 0.1 s
    same = _track("same", [0.0, 0.1, 0.1, 0.2], [1, 2, 2, 3])  # a true duplicate
    gap = _track("gap", [0.0, 0.1, 0.1, 0.2], [1, 2, np.nan, 3])  # a value missing: not another frame
    end = _track("end", [0.0, 0.1, 0.2, 0.2], [1, 2, 3, 4])  # a repeat of the last stamp
    out = assemble(points=[run, same, gap, end], filename="x.xml", spread_repeats=True)
    t = np.asarray(out.time)
    by = {p.label: p for p in out.points}
    at = {name: t[np.isfinite(by[name].x)] for name in by}
    np.testing.assert_allclose(at["run"], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])  # 1/3 and 2/3 of 0.1 → 0.4
    np.testing.assert_allclose(at["end"], [0.0, 0.1, 0.2, 0.25])  # half of the median step 0.1
    assert list(at["same"]) == [0.0, 0.1, 0.1, 0.2] and list(at["gap"]) == [0.0, 0.1, 0.2]  # left for the time base
    assert np.count_nonzero(t == 0.1) == 2  # 'same' keeps its repeated row (the time base merges or refuses it)
    assert any("'run', 'end'" in n and "spread evenly" in n for n in out.notes), out.notes
    plain = assemble(points=[run], filename="x.csv")  # any other reader: repeats kept as they are
    assert list(plain.time) == [0.0, 0.1, 0.1, 0.1, 0.4, 0.5]


def test_a_legacy_row_with_only_its_timecode_is_an_untracked_frame_not_the_end_of_the_table() -> None:
    rows = [["Track"], ["Label:", "Hip"], ["Coordinates (x,y: cm; t:time)"], ["x", "y", "t"],
            [1.0, 2.0, "0:00:00:00"], [None, None, "0:00:00:04"], [5.0, 6.0, "0:00:00:08"]]
    r = read_file(make_ods(rows), "old.ods")
    np.testing.assert_allclose(r.time, [0, 0.04, 0.08])
    np.testing.assert_array_equal(r.points[0].x, [1.0, np.nan, 5.0])  # the row after it is still read


def test_numbers_after_a_blank_row_are_said_not_silently_dropped() -> None:
    """A hand-edited sheet: a blank row ends the track table, and what follows it is not read as part
    of it (whether it continues the track is a guess); the note names those rows."""
    data = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]),
                      (4, [0.0, 1.0, 2.0]), (5, [0.04, 1.0, 2.0]), (7, [0.08, 1.0, 2.0]), (8, [0.12, 1.0, 2.0]),
                      (10, [0.2, 1.0, 2.0])])
    r = read_file(data, "edited.xlsx")
    np.testing.assert_allclose(r.time, [0.0, 0.04])
    said = [n for n in r.notes if "in no track table" in n]
    assert said and said[0].startswith("rows 7-8 and 10 start with a number"), r.notes
    clean = make_xlsx([(1, ["P"]), (2, [None, "0"]), (3, ["Time (s)", "X (px)", "Y (px)"]), (4, [0.0, 1.0, 2.0])])
    assert not any("in no track table" in n for n in read_file(clean, "clean.xlsx").notes)

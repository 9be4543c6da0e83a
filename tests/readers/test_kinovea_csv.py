"""Kinovea CSV exports: kinematics dialogs, Trajectory CSV, scatter; chronometer and angle-angle refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hns_core.errors import InputError, ReaderError, UnsupportedFormatError
from hns_core.readers import read_file

# --- real files -------------------------------------------------------------------------------


def test_angular_kinematics_es_flexion(sample) -> None:
    r = read_file(*sample("k2024_angular_kinematics_es_Flexion_K.csv"))
    assert (r.format, r.version, r.separator, r.decimal) == ("kinovea-kinematics-csv", "Kinovea 2023.1+", ";", ",")
    assert [a.name for a in r.angles] == ["Ángulo 2"] and r.angles[0].column == 2 and r.angles[0].unit is None
    # first rows "0";"-176,5862" / "267";"-166,9165", then the gap to "17067";"-9,957057"
    np.testing.assert_allclose(r.time[:4], [0.0, 0.267, 17.067, 17.1])
    np.testing.assert_allclose(r.angles[0].values[:3], [-176.5862, -166.9165, -9.957057])
    # last row "34700";"6,746344"
    assert r.time[-1] == pytest.approx(34.7) and r.angles[0].values[-1] == pytest.approx(6.746344)
    assert r.n_samples == 532
    assert "milliseconds" in r.time_source and any("which quantity" in n for n in r.notes)


def test_angular_kinematics_es_extension(sample) -> None:
    r = read_file(*sample("k2024_angular_kinematics_es_Extension_K.csv"))
    assert r.angles[0].name == "Ángulo 1"
    assert r.angles[0].values[0] == pytest.approx(1.696123)
    assert r.time[-1] == pytest.approx(16.767) and r.angles[0].values[-1] == pytest.approx(-41.80666)
    steps = np.round(np.diff(r.time) * 1000)
    assert set(steps) == {33.0, 34.0}  # 30 fps rounded to integer ms


def test_linear_kinematics_legacy_unquoted(sample) -> None:
    r = read_file(*sample("k08x-09x_linear_kinematics_v1.csv"))
    assert (r.format, r.version, r.separator, r.decimal) == (
        "kinovea-kinematics-csv", "Kinovea 0.8.26-0.9.5", ",", ".")
    assert [a.name for a in r.angles] == ["HEAD", "Knee", "ankle", "food"]
    assert r.time[0] == pytest.approx(0.040) and r.time[-1] == pytest.approx(5.040)
    assert r.angles[0].values[0] == 65.1052398681641  # 15 significant digits kept
    assert r.angles[3].values[-1] == 189.288864135742


# --- synthetic files --------------------------------------------------------------------------


def test_trajectory_csv_2024(synthetic) -> None:
    r = read_file(*synthetic("S1_trajectory-csv_2024.1_en-US.csv"))
    assert r.format == "kinovea-trajectory-csv" and r.kind == "positions"
    assert [p.label for p in r.points] == ["C7", "Angle 1/o", "Angle 1/a", "Angle 1/b", "Tragus"]
    assert [p.column for p in r.points] == [2, 4, 6, 8, 10]
    tragus = r.points[4]
    assert np.isnan(tragus.x[:3]).all() and tragus.x[3] == pytest.approx(27.55221)
    assert r.points[3].y[-1] == pytest.approx(199.2)
    assert "inferred from the median step 0.033" in r.time_source and r.extra["time_unit_from"] == "inferred"


def test_trajectory_csv_2025_fr_backing_tracks(synthetic) -> None:
    r = read_file(*synthetic("S2_trajectory-csv_2025.x_fr-FR_with-backing-tracks.csv"))
    assert [p.label for p in r.points] == ["C7", "Angle 1/o", "Angle 1/a", "Angle 1/b"]
    assert r.points[0].column == 4  # the drawing's own columns, not the hidden "C7.0"
    assert (r.separator, r.decimal, r.version) == (";", ",", "Kinovea 2025.1+")
    assert r.time[1] == pytest.approx(0.03333334) and r.points[3].x[1] == pytest.approx(22.81134)
    assert any("hidden backing track" in n for n in r.notes)


def test_angular_kinematics_holes(synthetic) -> None:
    r = read_file(*synthetic("S3_angular-kinematics-csv_2025.2_en-US.csv"))
    cva, vert = r.angles
    assert np.isnan(vert.values[:4]).all() and vert.values[4] == pytest.approx(0.4992133)
    assert np.isnan(cva.values[-2:]).all() and cva.values[0] == pytest.approx(41.18592)


def test_chronometer_is_refused(synthetic) -> None:
    with pytest.raises(UnsupportedFormatError, match="chronometer") as e:
        read_file(*synthetic("S6_chronometer-csv_2023.1+_en-US.csv"))
    assert "Trajectory CSV" in e.value.fault.expected and "Angular kinematics" in e.value.fault.expected


# --- locale and layout variants written by these tests -----------------------------------------

TRAJ_EN = ('"Time","C7/0/X","C7/0/Y","Angle 1/o/X","Angle 1/o/Y"\r\n'
           '"0","-60","140",,\r\n"0.033","-59.2","139.7","1E-05","-2.5E+02"\r\n')


@pytest.mark.parametrize(
    ("data", "sep", "dec"),
    [
        (TRAJ_EN.encode(), ",", "."),
        (TRAJ_EN.replace(",", ";").replace(".", ",").encode(), ";", ","),
        (TRAJ_EN.replace('","', '"\t"').replace('",,', '"\t\t').encode("utf-16"), "\t", "."),
        (b"\xef\xbb\xbf" + TRAJ_EN.replace("\r\n", "\n").encode(), ",", "."),
        (TRAJ_EN.replace(",", ";").encode("cp1252"), ";", "."),  # decimal Point forced on a French machine
    ],
    ids=["en-US", "fr-FR", "utf16-tab", "bom-lf", "semicolon-point"],
)
def test_trajectory_csv_locales(data: bytes, sep: str, dec: str) -> None:
    r = read_file(data, "t.csv")
    assert (r.separator, r.decimal) == (sep, dec)
    np.testing.assert_allclose(r.time, [0.0, 0.033])
    assert np.isnan(r.points[1].x[0]) and r.points[1].x[1] == 1e-05 and r.points[1].y[1] == -250.0
    assert r.points[0].y[1] == pytest.approx(139.7)


def test_trajectory_names_with_slashes_dots_quotes_and_repeats() -> None:
    data = (b'"Time","a/b/0/X","a/b/0/Y","Mr. ""X""/0/X","Mr. ""X""/0/Y","C7/0/X","C7/0/Y","C7/0/X","C7/0/Y"\r\n'
            b'"0","1","2","3","4","5","6","7","8"\r\n"0.04","1","2","3","4","5","6","7","8"\r\n')
    r = read_file(data, "names.csv")
    assert [p.label for p in r.points] == ["a/b", 'Mr. "X"', "C7", "C7 #2"]
    assert [p.obj for p in r.points] == ["a/b", 'Mr. "X"', "C7", "C7"]
    assert r.points[3].x[0] == 7.0
    assert any("'C7 #2'" in n for n in r.notes)


def test_trajectory_negative_non_uniform_times_keep_file_order() -> None:
    data = b'"Time","P/0/X","P/0/Y"\r\n"-0.1","1","2"\r\n"0","1","2"\r\n"0.25","1","2"\r\n"0.2","1","2"\r\n'
    r = read_file(data, "t.csv")
    np.testing.assert_allclose(r.time, [-0.1, 0.0, 0.25, 0.2])
    assert any("not in increasing order" in n for n in r.notes)


@pytest.mark.parametrize(
    ("times", "unit", "expected"),
    [(["0", "33", "67", "100"], None, [0, 0.033, 0.067, 0.1]),
     (["0", "1", "2", "3"], "frames@25", [0, 0.04, 0.08, 0.12]),
     (["0", "33", "67", "100"], "ms", [0, 0.033, 0.067, 0.1]),
     (["0", "0.5", "1", "1.5"], "s", [0, 0.5, 1, 1.5])],
)
def test_trajectory_time_units(times: list[str], unit: str | None, expected: list[float]) -> None:
    body = "".join(f'"{t}","1","2"\r\n' for t in times)
    r = read_file(('"Time","P/0/X","P/0/Y"\r\n' + body).encode(), "t.csv", time_unit=unit)
    np.testing.assert_allclose(r.time, expected)
    assert r.extra["time_unit_from"] == ("inferred" if unit is None else "user")


@pytest.mark.parametrize("times", [["0", "1", "2"], ["0", "1.5", "3"]], ids=["frames", "slow"])
def test_unsafe_time_inference_asks_for_the_unit(times: list[str]) -> None:
    body = "".join(f'"{t}","1","2"\r\n' for t in times)
    with pytest.raises(ReaderError, match="cannot tell the unit") as e:
        read_file(('"Time","P/0/X","P/0/Y"\r\n' + body).encode(), "t.csv")
    assert "time_unit" in e.value.fault.expected


def test_bad_time_unit_and_contradiction() -> None:
    with pytest.raises(InputError, match="not a unit of time"):
        read_file(TRAJ_EN.encode(), "t.csv", time_unit="fortnights")
    kin = b'"Time (ms)","Angle 1"\r\n"0","1"\r\n"33","2"\r\n'
    with pytest.raises(ReaderError, match="contradicts"):
        read_file(kin, "k.csv", time_unit="s")
    assert read_file(kin, "k.csv", time_unit="ms").time[1] == pytest.approx(0.033)


def test_trajectory_header_errors_are_located() -> None:
    with pytest.raises(ReaderError, match="expected 'P/0/Y'") as e:
        read_file(b'"Time","P/0/X","Q/0/Y"\r\n"0","1","2"\r\n', "t.csv")
    assert (e.value.fault.line, e.value.fault.column) == (1, 3)


def test_header_only_and_empty_time_cells() -> None:
    with pytest.raises(ReaderError, match="no data rows"):
        read_file(b'"Time","P/0/X","P/0/Y"\r\n', "t.csv")
    with pytest.raises(ReaderError, match="time cell is empty") as e:
        read_file(b'"Time","P/0/X","P/0/Y"\r\n"0","1","2"\r\n,"1","2"\r\n', "t.csv")
    assert (e.value.fault.line, e.value.fault.column) == (3, 1)


def test_kinematics_legacy_semicolon_comma_decimal_cp1252() -> None:
    data = "Zeit (ms);Hüfte;Winkel 2\r\n0;65,1052398681641;-3\r\n40;;-2,5\r\n".encode("cp1252")
    r = read_file(data, "k.csv")
    assert r.version == "Kinovea 0.8.26-0.9.5" and r.decimal == ","
    assert r.angles[0].name == "Hüfte" and r.encoding == "Windows-1252 (cp1252)"
    assert np.isnan(r.angles[0].values[1]) and r.angles[1].values[1] == -2.5


def test_kinematics_normalized_time_is_refused() -> None:
    with pytest.raises(UnsupportedFormatError, match="normalized"):
        read_file(b'"Time","Angle 1"\r\n"0","1"\r\n"0.5","2"\r\n"1","3"\r\n', "k.csv")


def test_kinematics_header_unit_suffix() -> None:
    r = read_file(b'"Time (ms)","Trunk (deg)","Neck"\r\n"0","1","2"\r\n', "k.csv")
    assert [a.unit for a in r.angles] == ["deg", None]


def test_angle_angle_is_refused() -> None:
    data = b'"Angle 1 Angle (\xc2\xb0)","Angle 2 Angle (\xc2\xb0)"\r\n"10","20"\r\n'
    with pytest.raises(UnsupportedFormatError, match="angle-angle") as e:
        read_file(data, "aa.csv")
    assert "Save to file" in e.value.fault.expected


@pytest.mark.parametrize(
    ("header", "rows", "unit"),
    [('"Time (s)","X (cm)","Y (cm)"', ['"0","1","2"', '"0.04","3","4"'], "cm"),
     ("t (ms),x (px),y (px)", ["0,1,2", "40,3,4"], "px")],
    ids=["2023", "legacy"],
)
def test_scatter_diagram(header: str, rows: list[str], unit: str) -> None:
    r = read_file(("\r\n".join([header, *rows]) + "\r\n").encode(), "s.csv")
    assert r.format == "kinovea-scatter-csv" and r.points[0].length_unit == unit
    np.testing.assert_allclose(r.time, [0, 0.04])
    assert r.points[0].y[1] == 4.0


def test_scatter_with_several_points_is_refused() -> None:
    data = b'"Time (s)","X (px)","Y (px)"\r\n"0","1","2"\r\n"0.04","1","2"\r\n"0","5","6"\r\n'
    with pytest.raises(UnsupportedFormatError, match="mixes several points"):
        read_file(data, "s.csv")


def test_arrays_are_read_only() -> None:
    r = read_file(TRAJ_EN.encode(), "t.csv")
    with pytest.raises(ValueError, match="read-only"):
        r.points[0].x[0] = 1.0
    assert not r.time.flags.writeable and math.isfinite(r.time[0])

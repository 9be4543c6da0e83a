"""Kinovea trajectory text ("gnuplot") exports: 0.8.x, 0.9.x and 2025.1+."""

from __future__ import annotations

import numpy as np
import pytest

from hns_core.errors import ReaderError
from hns_core.readers import read_file

HEAD = "#Kinovea Trajectory data export\r\n#T X Y\r\n"


def test_08x_unnamed_blocks(sample) -> None:
    r = read_file(*sample("k08x_gnuplot_trajectories_MCinta.txt"))
    assert (r.format, r.version) == ("kinovea-trajectory-txt", "Kinovea 0.8.15-0.8.25")
    assert [p.label for p in r.points] == ["Track 1", "Track 2", "Track 3", "Track 4"]
    # first row "0:00:00:00 295.00 467.00 ", last row of track 1 "0:00:01:33 298.00 465.00 "
    assert (r.points[0].x[0], r.points[0].y[0]) == (295.0, 467.0)
    assert (r.points[0].x[-1], r.points[0].y[-1]) == (298.0, 465.0)
    assert r.time[1] == pytest.approx(0.03) and r.time[-1] == pytest.approx(1.33)
    assert (r.points[3].x[-1], r.points[3].y[-1]) == (127.0, 43.0)
    assert "textual timecodes" in r.time_source


def test_09x_named_comma_decimals(sample) -> None:
    r = read_file(*sample("k09x_gnuplot_trajectories_pas_camera_01.txt"))
    assert r.version == "Kinovea 0.8.26-0.9.5" and r.decimal == ","
    assert [p.label for p in r.points] == ["métatarses", "tarse", "jarret", "hanche", "pointe dos"]
    # "0.000 77,20 -21,97 " and, at the end of the file, "0.825 -470,26 318,53 "
    assert (r.points[0].x[0], r.points[0].y[0]) == (77.2, -21.97)
    assert r.time[-1] == pytest.approx(0.825)
    assert (r.points[4].x[-1], r.points[4].y[-1]) == (-470.26, 318.53)
    assert any("times keep '.'" in n for n in r.notes)


def test_09x_duplicate_names_and_staggered_starts(sample) -> None:
    r = read_file(*sample("k09x_gnuplot_trajectories_pas_camera_06.txt"))
    assert [p.label for p in r.points] == ["métatarses", "tarse", "tarse #2"]
    t = np.asarray(r.time)
    assert t[0] == pytest.approx(0.308)
    first = {p.label: t[np.flatnonzero(np.isfinite(p.x))[0]] for p in r.points}
    assert first == pytest.approx({"métatarses": 0.608, "tarse": 0.575, "tarse #2": 0.308})
    met = r.points[0]
    assert met.x[np.argmin(np.abs(t - 0.608))] == -84.99  # "0.608 -84,99 -190,03 "
    assert np.isnan(met.x[0])  # a hole where the track did not exist yet


def test_2025_multi_point_objects(synthetic) -> None:
    r = read_file(*synthetic("S4_trajectory-txt_2025.1_en-US.txt"))
    assert r.version == "Kinovea 2025.1+"
    assert [p.label for p in r.points] == ["C7", "Angle 1/0", "Angle 1/1", "Angle 1/2", "Tragus"]
    assert r.points[3].x[1] == pytest.approx(22.81134) and r.points[3].y[-1] == pytest.approx(199.2)
    assert np.isnan(r.points[4].x[:3]).all() and r.points[4].x[3] == pytest.approx(27.55221)


def test_2025_comma_locale_and_backing_tracks() -> None:
    data = (HEAD + "\r\n# C7.0\r\n0 -60 140\r\n0,033 -59,2 139,7\r\n\r\n# C7\r\n0 -60 140\r\n0,033 -59,2 139,7\r\n"
            "\r\n# Angle 1.o\r\n0 1 2\r\n\r\n# Angle 1\r\n0 -60 140 40 140 20 210\r\n\r\n").encode()
    r = read_file(data, "t.txt")
    assert [p.label for p in r.points] == ["C7", "Angle 1/0", "Angle 1/1", "Angle 1/2"]
    assert r.points[0].x[1] == pytest.approx(-59.2) and r.time[1] == pytest.approx(0.033)
    assert any("hidden backing track" in n for n in r.notes)


def test_09x_time_and_frames_and_negative_timecodes() -> None:
    data = (HEAD + "\r\n# HEAD\r\n- 0:00.04 (-1) 1,5 2,5 \r\n0:00.00 (0) 1 2 \r\n1:10.48 (1762) 3 4 \r\n").encode()
    r = read_file(data, "t.txt")
    np.testing.assert_allclose(r.time, [-0.04, 0.0, 70.48])
    assert r.points[0].x[0] == 1.5
    assert any("frame numbers in parentheses" in n for n in r.notes)


def test_08x_classic_timecodes_with_thousandths_and_hours() -> None:
    data = (HEAD + "1:00:00:005 1 2 \r\n1:00:00:105 1 2 \r\n\r\n\r\n").encode()
    np.testing.assert_allclose(read_file(data, "t.txt").time, [3600.005, 3600.105])


def test_numeric_times_in_ms_are_inferred() -> None:
    data = (HEAD + "\r\n# P\r\n0 1 2\r\n33 1 2\r\n67 1 2\r\n").encode()
    r = read_file(data, "t.txt")
    np.testing.assert_allclose(r.time, [0, 0.033, 0.067])
    assert "milliseconds" in r.time_source


@pytest.mark.parametrize(
    ("body", "line", "match"),
    [("\r\n# P\r\n0 1 2\r\n0.1 1 abc\r\n", 6, "expected a number, found 'abc'"),
     ("\r\n# P\r\n0 1 2\r\n0.1 1\r\n", 6, "x y pairs"),
     ("\r\n# P\r\n0 1 2\r\n0.1 1 2 3 4\r\n", 6, "expected 2 coordinates"),
     ("\r\n# P\r\nxyz 1 2\r\n", 5, "expected a time")],
)
def test_errors_are_located(body: str, line: int, match: str) -> None:
    with pytest.raises(ReaderError, match=match) as e:
        read_file((HEAD + body).encode(), "t.txt")
    assert e.value.fault.line == line


def test_no_rows() -> None:
    with pytest.raises(ReaderError, match="no trajectory rows"):
        read_file((HEAD + "\r\n# P\r\n\r\n").encode(), "t.txt")

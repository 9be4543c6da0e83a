"""KVA project files: timestamps to seconds, pixels to calibrated coordinates, three generations of tracks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hns_core.errors import ReaderError, UnsupportedFormatError
from hns_core.readers import read_file


def test_2025_tracked_angle_matches_the_trajectory_csv(synthetic) -> None:
    r = read_file(*synthetic("S7_kva_2025.1_tracked-angle_ABRIDGED.kva"))
    csv = read_file(*synthetic("S1_trajectory-csv_2024.1_en-US.csv"))
    assert (r.format, r.version, r.frame_rate_hz) == ("kinovea-kva", "Kinovea 2025.1", 30.0)
    assert [p.label for p in r.points] == ["Angle 1/o", "Angle 1/a", "Angle 1/b"]
    np.testing.assert_allclose(r.time, np.arange(10) / 30)
    by_label = {p.label: p for p in csv.points}
    for p in r.points:  # the default calibration: image centre, Y up, 1 unit per pixel
        np.testing.assert_allclose(p.x, by_label[p.label].x, atol=1e-3)
        np.testing.assert_allclose(p.y, by_label[p.label].y, atol=1e-3)
        assert p.y_up and p.length_unit == "px"
    assert r.extra["calibration"]["kind"] == "line"


def test_0816_legacy_user_values(sample) -> None:
    r = read_file(*sample("k0816_kva_complete.kva"))
    assert r.version == "Kinovea 0.8.16" and [p.label for p in r.points] == ["Traj"]
    p = r.points[0]
    # <TrackPoint UserXInvariant="342.00" UserYInvariant="-8.00" UserTime="0:00:00:02">585;361;1502</TrackPoint>
    assert (p.x[1], p.y[1], r.time[1]) == (342.0, -8.0, 0.02)
    assert (p.x[-1], p.y[-1], r.time[-1]) == (-110.0, 206.0, 0.13)
    assert p.y_up and p.length_unit == "px"
    assert any("own start" in n for n in r.notes)


def test_project_without_tracks_is_refused(sample) -> None:
    with pytest.raises(ReaderError, match="no tracked trajectory or tracked drawing"):
        read_file(*sample("k094_kva_distorted.kva"))


def _kva(calibration: str, body: str, header: str = "") -> bytes:
    return ('\ufeff<?xml version="1.0" encoding="utf-8"?>\r\n<KinoveaVideoAnalysis><FormatVersion>2.0</FormatVersion>'
            "<Producer>Kinovea.2024.1</Producer><ImageSize>1000;800</ImageSize>"
            "<AverageTimeStampsPerFrame>100</AverageTimeStampsPerFrame><CaptureFramerate>50</CaptureFramerate>"
            f"<UserFramerate>25</UserFramerate><TimeOrigin>200</TimeOrigin>{header}<Calibration>{calibration}"
            f'<Unit Abbreviation="cm">Centimeters</Unit></Calibration><Unknown><Future/></Unknown>{body}'
            "</KinoveaVideoAnalysis>").encode()


LINE = ("<CalibrationLine><Length>{length}</Length><Segment><A>{a}</A><B>{b}</B></Segment><Origin>{origin}</Origin>"
        "<Offset>0;0</Offset><Axis>{axis}</Axis></CalibrationLine>")

TIMELINE = ('<Keyframes><Keyframe><Drawings><CrossMark id="m1" name="C7"><CenterPoint>1;1</CenterPoint></CrossMark>'
            '</Drawings></Keyframe></Keyframes><Trackability><TrackableDrawing id="m1"><TrackablePoint key="0">'
            '<Timeline><Frame time="200" location="500;400" source="Manual"/>'
            '<Frame time="300" location="{x};{y}" source="TemplateMatching"/></Timeline></TrackablePoint>'
            "</TrackableDrawing></Trackability>")


@pytest.mark.parametrize(
    ("axis", "a", "b", "point", "world"),
    [
        # 200 px for 50 cm (0.25 cm/px), line from (500, 400) to the right: +x right, +y up
        ("LineHorizontal", "500;400", "700;400", (540.0, 360.0), (10.0, 10.0)),
        # the same line tilted 90 degrees (pointing up in the image): the line is the world's +x
        ("LineHorizontal", "500;400", "500;200", (500.0, 360.0), (10.0, 0.0)),
        ("LineVertical", "500;400", "500;200", (540.0, 360.0), (10.0, 10.0)),
        ("ImageAxes", "500;400", "500;200", (540.0, 360.0), (10.0, 10.0)),
    ],
)
def test_line_calibration(axis: str, a: str, b: str, point: tuple[float, float], world: tuple[float, float]) -> None:
    cal = LINE.format(length=50, a=a, b=b, origin="0;50", axis=axis)
    r = read_file(_kva(cal, TIMELINE.format(x=point[0], y=point[1])), "c.kva")
    p = r.points[0]
    assert p.label == "C7" and p.length_unit == "cm" and p.y_up
    np.testing.assert_allclose(r.time, [0.0, 0.02])  # (ts - 200) / 100 frames at 50 per second
    np.testing.assert_allclose((p.x[0], p.y[0]), (0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose((p.x[1], p.y[1]), world, atol=1e-9)
    assert any("tilts" in n for n in r.notes) == (axis == "LineHorizontal" and b == "500;200")


def test_moved_origin_and_offset() -> None:
    cal = ("<CalibrationLine><Length>100</Length><Segment><A>0;100</A><B>100;100</B></Segment><Origin>10;90</Origin>"
           "<Offset>1;2</Offset><Axis>LineHorizontal</Axis></CalibrationLine>")
    r = read_file(_kva(cal, TIMELINE.format(x=50, y=50)), "c.kva")
    # calibrated plane (50, 50) -> world (50 - 10 + 1, 90 - 50 + 2)
    assert (r.points[0].x[1], r.points[0].y[1]) == pytest.approx((41.0, 42.0))


def test_plane_calibration_stays_in_pixels_y_down() -> None:
    cal = "<CalibrationPlane><Size>1;1</Size></CalibrationPlane>"
    r = read_file(_kva(cal, TIMELINE.format(x=510, y=390)), "c.kva")
    p = r.points[0]
    assert not p.y_up and p.length_unit == "px" and (p.x[1], p.y[1]) == (510.0, 390.0)
    assert any("plane (perspective) calibration is not applied" in n for n in r.notes)


def test_2025_track_ids_and_standalone_tracks() -> None:
    cal = LINE.format(length=100, a="500;400", b="600;400", origin="0;100", axis="LineHorizontal")
    body = ('<Tracks><Track id="t1" name="Angle 1.o"><TrackPointList><TrackPoint>500;400;200;0</TrackPoint>'
            "<TrackPoint>510;390;300;0</TrackPoint></TrackPointList></Track>"
            '<Track id="t2" name="Hip path"><TrackPointList><TrackPoint>400;500;400</TrackPoint></TrackPointList>'
            '</Track></Tracks><Trackability><TrackableDrawing id="d1" name="Angle 1"><TrackablePoint key="o">'
            "<TrackId>t1</TrackId></TrackablePoint></TrackableDrawing></Trackability>")
    r = read_file(_kva(cal, body), "t.kva")
    assert [p.label for p in r.points] == ["Angle 1/o", "Hip path"]
    np.testing.assert_allclose(r.time, [0.0, 0.02, 0.04])
    np.testing.assert_allclose(r.points[0].x, [0.0, 10.0, np.nan])
    np.testing.assert_allclose(r.points[1].y, [np.nan, np.nan, -100.0])


def test_timestamps_round_to_frames() -> None:
    cal = LINE.format(length=100, a="0;0", b="100;0", origin="0;100", axis="LineHorizontal")
    body = ('<Tracks><Track name="P"><TrackPointList><TrackPoint>1;1;200</TrackPoint><TrackPoint>1;1;301</TrackPoint>'
            "<TrackPoint>1;1;399.5</TrackPoint></TrackPointList></Track></Tracks>")
    np.testing.assert_allclose(read_file(_kva(cal, body), "t.kva").time, [0.0, 0.02, 0.04])


@pytest.mark.parametrize(
    ("body", "match"),
    [("<Tracks><Track name='P'><TrackPointList><TrackPoint>1;x;3</TrackPoint></TrackPointList></Track></Tracks>",
      "track 'P', point 1: expected 'x;y;t'"),
     ('<Trackability><TrackableDrawing name="A"><TrackablePoint key="o"><Timeline><Frame time="a" location="1;2"/>'
      "</Timeline></TrackablePoint></TrackableDrawing></Trackability>", "frame time")],
)
def test_malformed_points_are_named(body: str, match: str) -> None:
    with pytest.raises(ReaderError, match=match):
        read_file(_kva("", body), "bad.kva")


def test_missing_frame_rate() -> None:
    data = _kva("", "<Tracks><Track name='P'><TrackPointList><TrackPoint>1;1;3</TrackPoint></TrackPointList>"
                "</Track></Tracks>").replace(b"<CaptureFramerate>50</CaptureFramerate>", b"") \
        .replace(b"<UserFramerate>25</UserFramerate>", b"")
    with pytest.raises(ReaderError, match="CaptureFramerate"):
        read_file(data, "nofps.kva")


def test_other_xml_and_xhtml_are_refused() -> None:
    with pytest.raises(UnsupportedFormatError, match="neither a Kinovea project"):
        read_file(b"<?xml version='1.0'?><svg/>", "a.xml")
    with pytest.raises(UnsupportedFormatError, match="Web") as e:
        read_file(b"<?xml version='1.0'?><html><table/></html>", "a.html")
    assert "kva" in e.value.fault.expected
    with pytest.raises(ReaderError, match="malformed XML") as e:
        read_file(b"<?xml version='1.0'?>\n<KinoveaVideoAnalysis><Tracks>", "cut.kva")
    assert e.value.fault.line == 2 and math.isfinite(e.value.fault.column)

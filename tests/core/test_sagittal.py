"""hns_core.sagittal on small hand-made recordings: axes, Gram-Schmidt, refusals, the out-of-plane share."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hns_core import sagittal as sg
from hns_core.errors import InputError, MappingError
from hns_core.recording import PointChannel, Recording

LM = {"base": "B", "c7": "C", "head_joint": ["L", "R"], "vertex": "V"}


def recording(points: dict[str, np.ndarray], *, up_axis: str | None = "+z", three_d: bool = True) -> Recording:
    n = next(iter(points.values())).shape[0]
    chans = tuple(PointChannel(name, name, "", k + 1, p[:, 0], p[:, 1], "mm", y_up=False,
                               z=p[:, 2] if three_d else None) for k, (name, p) in enumerate(points.items()))
    return Recording("t.c3d", "c3d", "C3D", "test", np.arange(n) / 100.0, "test", points=chans, up_axis=up_axis)


def upright(n: int = 3, lateral_lean: float = 0.0) -> dict[str, np.ndarray]:
    """Z up, facing +x: trunk 500 mm, neck 100 mm leaning sideways by ``lateral_lean`` rad, head 200 mm."""
    base = np.tile([0.0, 0.0, 1000.0], (n, 1))
    c7 = base + [0.0, 0.0, 500.0]
    hj = c7 + [0.0, -100.0 * math.sin(lateral_lean), 100.0 * math.cos(lateral_lean)]
    return {"B": base, "C": c7, "L": hj + [0, 70.0, 0], "R": hj - [0, 70.0, 0], "V": hj + [0.0, 0.0, 200.0]}


@pytest.mark.parametrize(("spec", "expected"), [("+x", [1, 0, 0]), ("-y", [0, -1, 0]), ("z", [0, 0, 1]),
                                                ("+Z", [0, 0, 1]), ((3, 4, 0), [0.6, 0.8, 0])])
def test_parse_axis(spec, expected) -> None:
    np.testing.assert_allclose(sg.parse_axis(spec), expected)


@pytest.mark.parametrize("spec", ["+w", "--x", "", (0, 0, 0), (1, 2), (1, float("nan"), 0), "x y"])
def test_parse_axis_refuses(spec) -> None:
    with pytest.raises(InputError) as e:
        sg.parse_axis(spec, path=("mapping", "forward"))
    assert e.value.fault.path == ("mapping", "forward")


def test_frame_is_orthonormal_and_right_handed() -> None:
    rec = recording(upright())
    fr = sg.sagittal_frame(rec, forward=(1.0, 1.0, 0.3), landmarks=LM)  # tilted: the horizontal part is used
    np.testing.assert_allclose(fr.forward, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-15)
    np.testing.assert_allclose(fr.up, [0, 0, 1])
    np.testing.assert_allclose(fr.lateral, [math.sqrt(0.5), -math.sqrt(0.5), 0.0], atol=1e-15)  # the right side
    assert any("above the horizontal plane" in n for n in fr.notes)
    basis = np.stack([fr.forward, fr.up, fr.lateral])
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(basis) == pytest.approx(1.0)


def test_forward_parallel_to_up_is_refused() -> None:
    rec = recording(upright())
    with pytest.raises(InputError, match="from the vertical") as e:
        sg.sagittal_frame(rec, forward=(0.05, 0.0, -1.0), landmarks=LM)  # 2.9° from down
    assert e.value.fault.path == ("mapping", "forward") and e.value.fault.file == "t.c3d"
    sg.sagittal_frame(rec, forward=(0.1, 0.0, 1.0), landmarks=LM)    # 5.7°: accepted


def test_up_is_needed_when_the_file_states_none() -> None:
    rec = recording(upright(), up_axis=None)
    with pytest.raises(InputError) as e:
        sg.sagittal_frame(rec, forward="+x", landmarks=LM)
    assert e.value.fault.path == ("mapping", "up")
    fr = sg.sagittal_frame(rec, forward="+x", up="+z", landmarks=LM)
    assert fr.info["up_from"] == "given"


def test_angles_of_a_known_posture() -> None:
    rec = recording(upright())
    fr = sg.sagittal_frame(rec, forward="+x", landmarks=LM)
    # neck tipped 30° forward: hj = c7 + 100 (sin 30°, 0, cos 30°) in (x forward, -, z up)
    c7 = np.array([[0.0, 0.0, 1500.0]])
    hj = c7 + 100 * np.array([[math.sin(math.pi / 6), 0.0, math.cos(math.pi / 6)]])
    vx = hj + 200 * np.array([[-math.sin(0.2), 0.0, math.cos(0.2)]])   # head tipped 0.2 rad backward
    th = sg.segment_angles(np.array([[0.0, 0.0, 1000.0]]), c7, hj, vx, fr)
    np.testing.assert_allclose(th, [[0.0, math.pi / 6, -0.2]], atol=1e-15)
    x, y = sg.project(hj[0], fr)
    assert (x, y) == pytest.approx((50.0, 1500.0 + 100 * math.cos(math.pi / 6)))


def test_out_of_plane_share_is_the_sine_of_the_lean_and_noted() -> None:
    lean = math.radians(20)
    fr = sg.sagittal_frame(recording(upright(lateral_lean=lean)), forward="+x", landmarks=LM)
    assert fr.info["out_of_plane"]["neck"] == pytest.approx(math.sin(lean))
    assert fr.info["out_of_plane"]["trunk"] == pytest.approx(0.0, abs=1e-15)
    assert any("neck leans out of the sagittal plane by about 20°" in n for n in fr.notes)
    quiet = sg.sagittal_frame(recording(upright(lateral_lean=math.radians(10))), forward="+x", landmarks=LM)
    assert not any("leans out" in n for n in quiet.notes)


def test_landmark_errors_list_what_is_there() -> None:
    rec = recording(upright())
    with pytest.raises(MappingError, match="no marker 'RTRAG'") as e:
        sg.sagittal_frame(rec, forward="+x", landmarks={**LM, "head_joint": ["L", "RTRAG"]})
    assert e.value.available == ["B", "C", "L", "R", "V"]
    assert e.value.fault.path == ("mapping", "landmarks", "head_joint") and e.value.fault.file == "t.c3d"
    with pytest.raises(MappingError, match="named twice"):
        sg.landmark_trajectory(rec, ["L", "L"])
    with pytest.raises(MappingError, match="exactly base, c7"):
        sg.sagittal_frame(rec, forward="+x", landmarks={"base": "B"})
    with pytest.raises(MappingError, match="2-D point"):
        sg.landmark_trajectory(recording(upright(), three_d=False), "B")


def test_mean_of_markers_and_missing_members() -> None:
    pts = upright(n=2)
    pts["L"][1] = np.nan
    pos, used = sg.landmark_trajectory(recording(pts), ["L", "R"])
    np.testing.assert_allclose(pos[0], [0.0, 0.0, 1600.0])
    assert np.isnan(pos[1]).all() and used == ["L", "R"]


def test_auto_refuses_a_subject_standing_still_without_pelvis_markers() -> None:
    with pytest.raises(InputError, match="cannot tell which way the subject faces") as e:
        sg.sagittal_frame(recording(upright()), forward="auto", landmarks=LM)
    assert e.value.fault.path == ("mapping", "forward")


def test_auto_from_pelvis_markers_notes_a_turning_pelvis() -> None:
    n = 50
    yaw = np.radians(np.linspace(-40, 40, n))   # the pelvis turns 80° over the recording
    pts = upright(n)
    heading = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros(n)])
    side = np.column_stack([np.sin(yaw), -np.cos(yaw), np.zeros(n)])
    for name, fwd, right in (("LASI", 90, -120), ("RASI", 90, 120), ("LPSI", -90, -50), ("RPSI", -90, 50)):
        pts[name] = pts["B"] + fwd * heading + right * side
    fr = sg.sagittal_frame(recording(pts), forward="auto", landmarks=LM)
    np.testing.assert_allclose(fr.forward, [1, 0, 0], atol=1e-12)    # the mean heading
    assert any("pelvis turns by" in n for n in fr.notes)

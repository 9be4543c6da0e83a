"""hns_core.mapping: from a Recording to θ1 (trunk), θ2 (neck), θ3 (head)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hns_core.errors import InputError, MappingError
from hns_core.mapping import select_angles
from hns_core.readers import read_file
from hns_core.recording import AngleChannel, PointChannel, Recording

SQ3 = math.sqrt(3.0)


def _points(coords: dict[str, list[tuple[float, float]]], *, y_up: bool = True, units: str | None = "cm",
            y_up_of: dict[str, bool] | None = None) -> Recording:
    n = len(next(iter(coords.values())))
    chans = tuple(
        PointChannel(label, label, "0", 2 * i + 2, np.array([c[0] for c in xy], dtype=float),
                     np.array([c[1] for c in xy], dtype=float), units, (y_up_of or {}).get(label, y_up))
        for i, (label, xy) in enumerate(coords.items()))
    return Recording("p.csv", "kinovea-trajectory-csv", "test", "test", np.arange(n) / 30.0, "test", points=chans)


# base (0,0) -> C7 (0,10): upright trunk; C7 -> tragus (1,11): 45 degrees forward if facing +x;
# tragus -> vertex (0, 11 + sqrt 3): 30 degrees backward if facing +x.
UPRIGHT = {"Hip": [(0.0, 0.0)], "C7": [(0.0, 10.0)], "Tragus": [(1.0, 11.0)], "Vertex": [(0.0, 11.0 + SQ3)]}
MAP = {"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}


@pytest.mark.parametrize(("facing", "expected_deg"), [("right", (0.0, 45.0, -30.0)), ("left", (0.0, -45.0, 30.0))])
def test_landmarks_both_facings_y_up(facing: str, expected_deg: tuple[float, float, float]) -> None:
    sel = select_angles(_points(UPRIGHT), landmarks=MAP, facing=facing, convention="absolute")
    np.testing.assert_allclose(np.rad2deg(sel.theta[0]), expected_deg, atol=1e-12)
    assert sel.convention == "absolute" and sel.source["facing"] == facing and sel.source["y_up"] is True
    assert sel.source["landmarks"]["c7"]["label"] == "C7" and sel.source["unit"] == "rad"


@pytest.mark.parametrize(("facing", "expected_deg"), [("right", (0.0, 45.0, -30.0)), ("left", (0.0, -45.0, 30.0))])
def test_landmarks_both_facings_y_down(facing: str, expected_deg: tuple[float, float, float]) -> None:
    flipped = {k: [(x, 100.0 - y) for x, y in v] for k, v in UPRIGHT.items()}  # image pixels, Y down
    sel = select_angles(_points(flipped, y_up=False), landmarks=MAP, facing=facing, convention="absolute")
    np.testing.assert_allclose(np.rad2deg(sel.theta[0]), expected_deg, atol=1e-12)
    assert sel.source["y_up"] is False


def test_landmarks_are_guessed_from_unambiguous_names() -> None:
    sel = select_angles(_points(UPRIGHT), facing="right", convention="absolute")
    assert sel.source["guessed"] is True and sel.source["landmarks"]["base"]["label"] == "Hip"


def test_landmark_guess_refuses_ambiguity_and_lists_points() -> None:
    rec = _points({**UPRIGHT, "Left hip": [(0.0, 0.0)]})
    with pytest.raises(MappingError, match="several points could be base") as e:
        select_angles(rec, facing="right", convention="absolute")
    assert e.value.available == ["Hip", "C7", "Tragus", "Vertex", "Left hip"]


def test_unwrap_across_180_degrees_and_a_hole() -> None:
    deg = np.array([170.0, 175.0, np.nan, 185.0, 190.0])  # the head pointing down, crossing ±180
    rad = np.deg2rad(deg)
    coords = {"Hip": [(0.0, 0.0)] * 5, "C7": [(0.0, 10.0)] * 5, "Tragus": [(0.0, 11.0)] * 5,
              "Vertex": [(float(np.sin(a)), 11.0 + float(np.cos(a))) for a in rad]}
    sel = select_angles(_points(coords), landmarks=MAP, facing="right", convention="absolute")
    got = np.rad2deg(sel.theta[:, 2])
    np.testing.assert_allclose(got[[0, 1, 3, 4]], [170, 175, 185, 190], atol=1e-9)
    assert np.isnan(got[2]) and any("unwrapped" in n for n in sel.notes)


def test_nan_rows_stay_nan_and_arrays_are_read_only() -> None:
    coords = {**UPRIGHT, "C7": [(np.nan, np.nan)]}
    sel = select_angles(_points(coords), landmarks=MAP, facing="right", convention="absolute")
    assert np.isnan(sel.theta[0, :2]).all() and not np.isnan(sel.theta[0, 2])
    with pytest.raises(ValueError, match="read-only"):
        sel.theta[0, 0] = 1.0


def test_landmark_errors() -> None:
    rec = _points(UPRIGHT)
    with pytest.raises(MappingError, match="facing must be given") as e:
        select_angles(rec, landmarks=MAP, convention="absolute")
    assert e.value.available == ["left", "right"]
    with pytest.raises(MappingError, match="no tracked point 'Nose'") as e:
        select_angles(rec, landmarks={**MAP, "vertex": "Nose"}, facing="right", convention="absolute")
    assert "Vertex" in e.value.available
    with pytest.raises(MappingError, match="c7 and vertex are both mapped to 'C7'"):
        select_angles(rec, landmarks={**MAP, "vertex": "C7"}, facing="right", convention="absolute")
    with pytest.raises(InputError, match="facing must be"):
        select_angles(rec, landmarks=MAP, facing="up", convention="absolute")
    mixed = _points(UPRIGHT, y_up_of={"Vertex": False})
    with pytest.raises(MappingError, match="do not share one Y orientation"):
        select_angles(mixed, landmarks=MAP, facing="right", convention="absolute")


def test_upside_down_trunk_is_flagged() -> None:
    upside = {k: [(x, -y) for x, y in v] for k, v in UPRIGHT.items()}
    sel = select_angles(_points(upside), landmarks=MAP, facing="right", convention="absolute")
    assert any("trunk points downward" in n for n in sel.notes)


def test_relative_convention_with_points_is_noted() -> None:
    sel = select_angles(_points(UPRIGHT), landmarks=MAP, facing="right", convention="relative")
    assert sel.convention == "absolute" and any("relative" in n for n in sel.notes)


def _angles(names: list[str], units: list[str | None] | None = None, values: float = 10.0) -> Recording:
    units = units or [None] * len(names)
    chans = tuple(AngleChannel(n, j + 2, np.full(3, values + j), u)
                  for j, (n, u) in enumerate(zip(names, units, strict=True)))
    return Recording("a.csv", "generic-csv", "test", "test", np.array([0.0, 0.01, 0.02]), "test", angles=chans)


def test_columns_guessed_by_names_with_units_from_the_file() -> None:
    rec = _angles(["trunk_deg", "Neck (deg)", "head angle (deg)"], ["deg", "deg", "deg"])
    sel = select_angles(rec, convention="absolute")
    np.testing.assert_allclose(sel.theta[0], np.deg2rad([10, 11, 12]))
    assert sel.source["columns"]["theta2"] == {"name": "Neck (deg)", "column": 3, "unit": "deg", "unit_from": "file"}
    assert sel.source["guessed"] is True


def test_columns_guessed_by_theta_names() -> None:
    sel = select_angles(_angles(["θ3", "theta_1", "Theta2"]), angle_unit="rad", convention="relative")
    np.testing.assert_allclose(sel.theta[0], [11, 12, 10])
    assert sel.convention == "relative"


@pytest.mark.parametrize("names", [["Angle 1", "Angle 2", "Angle 3"], ["trunk", "neck", "head", "knee"],
                                   ["head-neck", "trunk", "neck"]])
def test_columns_are_not_guessed_when_ambiguous(names: list[str]) -> None:
    with pytest.raises(MappingError, match="cannot tell which") as e:
        select_angles(_angles(names), angle_unit="deg", convention="absolute")
    assert e.value.available == names


def test_columns_by_name_and_number() -> None:
    rec = _angles(["Angle 1", "Angle 1", "Angle 2"])
    with pytest.raises(MappingError, match="columns 2 and 3 are all named 'Angle 1'"):
        select_angles(rec, columns={"theta1": "Angle 1", "theta2": 3, "theta3": "Angle 2"}, angle_unit="deg",
                      convention="absolute")
    sel = select_angles(rec, columns={"theta1": 2, "theta2": 3, "theta3": "angle 2"}, angle_unit="deg",
                        convention="absolute")
    np.testing.assert_allclose(np.rad2deg(sel.theta[0]), [10, 11, 12])
    assert sel.source["columns"]["theta1"]["unit_from"] == "user"
    with pytest.raises(MappingError, match="no angle column number 9"):
        select_angles(rec, columns={"theta1": 9, "theta2": 3, "theta3": 4}, angle_unit="deg", convention="absolute")
    with pytest.raises(MappingError, match="no angle column 'Trunk'") as e:
        select_angles(rec, columns={"theta1": "Trunk", "theta2": 3, "theta3": 4}, angle_unit="deg",
                      convention="absolute")
    assert e.value.available == ["Angle 1", "Angle 1", "Angle 2"]


def test_angle_unit_must_be_stated_and_agree() -> None:
    rec = _angles(["trunk", "neck", "head"])
    with pytest.raises(MappingError, match="the angle unit must be stated") as e:
        select_angles(rec, convention="absolute")
    assert e.value.available == ["deg", "rad"]
    stated = _angles(["trunk", "neck", "head"], ["rad", "rad", "rad"])
    with pytest.raises(MappingError, match="contradicts"):
        select_angles(stated, angle_unit="deg", convention="absolute")
    assert select_angles(stated, angle_unit="rad", convention="absolute").theta[0, 0] == 10.0


def test_small_values_stated_as_degrees_are_flagged_not_changed() -> None:
    sel = select_angles(_angles(["trunk", "neck", "head"], values=0.1), angle_unit="deg", convention="absolute")
    np.testing.assert_allclose(sel.theta[0], np.deg2rad([0.1, 1.1, 2.1]))
    assert any("within ±2π" in n for n in sel.notes)
    big = select_angles(_angles(["trunk", "neck", "head"], values=30.0), angle_unit="rad", convention="absolute")
    assert any("exceed 2π" in n for n in big.notes)


def test_convention_is_required() -> None:
    with pytest.raises(InputError, match="convention must be given"):
        select_angles(_angles(["trunk", "neck", "head"]), angle_unit="deg")
    with pytest.raises(InputError, match="angle_unit must be"):
        select_angles(_angles(["trunk", "neck", "head"]), angle_unit="grad", convention="absolute")


def test_both_mappings_or_empty_recording() -> None:
    with pytest.raises(MappingError, match="not both"):
        select_angles(_angles(["trunk", "neck", "head"]), columns={}, landmarks={}, convention="absolute")
    empty = Recording("e.csv", "generic-csv", "t", "t", np.zeros(0), "t")
    with pytest.raises(MappingError, match="neither angle columns nor tracked points"):
        select_angles(empty, convention="absolute")


def test_end_to_end_from_a_trajectory_csv() -> None:
    data = ('"Time","Hip/0/X","Hip/0/Y","C7/0/X","C7/0/Y","Tragus/0/X","Tragus/0/Y","Vertex/0/X","Vertex/0/Y"\r\n'
            '"0","0","0","0","10","1","11","0","12,732"\r\n"0.033","0","0","1","10",,,"0","12"\r\n').replace(
        "12,732", "12.7320508").encode()
    sel = select_angles(read_file(data, "e.csv"), facing="right", convention="absolute")
    np.testing.assert_allclose(np.rad2deg(sel.theta[0]), [0, 45, -30], atol=1e-6)
    assert np.isnan(sel.theta[1, 1:]).all() and sel.theta[1, 0] == pytest.approx(math.atan2(1, 10))


def test_mapping_the_wrong_kind_of_file() -> None:
    with pytest.raises(MappingError, match="no angle columns") as e:
        select_angles(_points(UPRIGHT), columns={"theta1": 1, "theta2": 2, "theta3": 3}, angle_unit="deg",
                      convention="absolute")
    assert e.value.available == ["Hip", "C7", "Tragus", "Vertex"]
    with pytest.raises(MappingError, match="no tracked points"):
        select_angles(_angles(["a", "b", "c"]), landmarks=MAP, facing="right", convention="absolute")


def test_a_landmark_on_the_same_point_as_another_is_refused_not_answered_with_zeros() -> None:
    """Two labels tracked at the same place (vertex copied from the tragus): θ3 would be 0 in every frame."""
    coords = {**UPRIGHT, "Vertex": UPRIGHT["Tragus"] * 1}
    rec = _points({k: v * 5 for k, v in coords.items()})
    with pytest.raises(MappingError, match=r"head_joint→vertex .* zero length in every frame") as e:
        select_angles(rec, landmarks=MAP, facing="right", convention="absolute")
    assert e.value.fault.path == ("mapping", "landmarks", "vertex")


def test_a_segment_that_collapses_in_some_frames_is_refused_naming_the_frames() -> None:
    n = 40
    coords = {k: v * n for k, v in UPRIGHT.items()}
    coords["Tragus"] = list(coords["Tragus"])
    for i in (7, 31):  # a tracking glitch: the tragus jumps onto C7
        coords["Tragus"][i] = (0.05, 10.05)
    with pytest.raises(MappingError) as e:
        select_angles(_points(coords), landmarks=MAP, facing="right", convention="absolute")
    assert "c7→head_joint" in str(e.value) and "2 frame(s): 7, 31" in str(e.value)
    assert [f.detail.split(" at frame ")[1].split(" ")[0] for f in e.value.faults] == ["7", "31"]
    assert all(f.column_name == "Tragus" for f in e.value.faults)


def test_a_segment_shortened_by_a_modest_turn_is_kept() -> None:
    """A projection shortened to 0.3 of its length (a 73° turn) is still a direction."""
    n = 40
    coords = {k: v * n for k, v in UPRIGHT.items()}
    coords["Tragus"] = list(coords["Tragus"])
    coords["Tragus"][7] = (0.3, 10.3)
    sel = select_angles(_points(coords), landmarks=MAP, facing="right", convention="absolute")
    assert np.isfinite(sel.theta).all()


def test_the_same_column_for_two_angles_is_refused_naming_both() -> None:
    rec = _angles(["a", "b", "c"])
    with pytest.raises(MappingError, match="theta1 and theta3 are both column") as e:
        select_angles(rec, columns={"theta1": "a", "theta2": "b", "theta3": "a"}, angle_unit="deg",
                      convention="absolute")
    assert e.value.fault.path == ("mapping", "columns", "theta3")

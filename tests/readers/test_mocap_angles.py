"""From a motion-capture file to θ1..θ3: reading, the sagittal frame (known forward and "auto"),
projection and segment angles reproduce the analytic movement the file was generated from.

Tolerances: the TRC and .mot files hold the coordinates as shortest round-trip decimals, so the
angles come back to rounding (1e-9 rad is asserted). The C3D stores 32-bit floats: each coordinate
c is off by at most |c|·2^-24, so a segment vector of length L is off by at most 2·√3·M·2^-24 with
M the largest coordinate, and its angle by that over L; with M ≈ 1.7 m and the neck's 91 mm this is
about 4e-6 rad. The bound is computed from the file itself.
"""

from __future__ import annotations

import json
import math
import types

import numpy as np
import pytest

from hns_core import sagittal as sg
from hns_core.readers import c3d, opensim_table, trc
from tests import mocap_fixtures as fx


def probe(data: bytes, name: str) -> types.SimpleNamespace:
    return types.SimpleNamespace(data=data, head=data[:65536], filename=name)


MOV = fx.movement()
FILES = {"c3d": (c3d, fx.c3d_bytes(MOV), "z"), "trc": (trc, fx.trc_bytes(MOV), "y")}


def angles(rec, frame, landmarks=fx.LANDMARKS) -> np.ndarray:
    pts = [sg.landmark_trajectory(rec, landmarks[role], role=role)[0] for role in sg.LANDMARKS]
    return sg.segment_angles(*pts, frame)


def float32_bound(rec) -> float:
    m = max(float(np.nanmax(np.abs(np.column_stack([p.x, p.y, p.z])))) for p in rec.points)
    return 2 * math.sqrt(3) * m * 2.0 ** -24 / (min(MOV.lengths) * 1000)


@pytest.mark.parametrize("kind", ["c3d", "trc"])
@pytest.mark.parametrize("forward", ["known", "auto"])
def test_angles_reproduce_the_movement(kind: str, forward: str) -> None:
    module, data, up = FILES[kind]
    rec = module.read(probe(data, f"walk.{kind}"))
    f_lab, u_lab, _ = fx.lab_axes(up)
    frame = sg.sagittal_frame(rec, forward=f_lab if forward == "known" else "auto", landmarks=fx.LANDMARKS)
    np.testing.assert_allclose(frame.up, u_lab, atol=0)
    tol = 1e-9 if kind == "trc" else float32_bound(rec)
    assert tol < 1e-5
    np.testing.assert_allclose(frame.forward, f_lab, atol=tol)
    th = angles(rec, frame)
    gap = np.zeros(MOV.time.size, dtype=bool)
    gap[fx.GAP] = True
    assert np.isnan(th[gap][:, 1:]).all() and not np.isnan(th[~gap]).any()  # the tragus gap: neck and head
    np.testing.assert_allclose(th[~gap], MOV.theta[~gap], rtol=0, atol=tol)
    assert max(frame.info["out_of_plane"].values()) < 1e-5
    json.dumps(frame.info)
    if forward == "auto":
        assert "pelvis markers" in frame.info["forward_from"]


def test_auto_from_progression_without_pelvis_markers() -> None:
    markers = ("C7", "LTRAG", "RTRAG", "VERTEX", "LPSI", "RPSI")   # PSIS only: no anterior markers
    rec = trc.read(probe(fx.trc_bytes(MOV, markers=markers), "walk.trc"))
    lm = {**fx.LANDMARKS, "base": ["LPSI", "RPSI"]}
    frame = sg.sagittal_frame(rec, forward="auto", landmarks=lm)
    f_lab, _, _ = fx.lab_axes("y")
    np.testing.assert_allclose(frame.forward, f_lab, atol=1e-12)  # the base walks straight forward
    assert "progression" in frame.info["forward_from"] and any("moves forwards" in n for n in frame.notes)
    # the PSIS midpoint is behind the pelvis centre: the trunk angle differs, neck and head do not
    th = angles(rec, frame, lm)
    ok = ~np.isnan(th).any(axis=1)
    np.testing.assert_allclose(th[ok, 1:], MOV.theta[ok, 1:], rtol=0, atol=1e-9)


def test_sagittal_angles_in_one_call() -> None:
    rec = trc.read(probe(FILES["trc"][1], "walk.trc"))
    theta, frame = sg.sagittal_angles(rec, forward="auto", landmarks=fx.LANDMARKS)
    ok = ~np.isnan(theta).any(axis=1)
    assert ok.sum() == MOV.time.size - 5
    np.testing.assert_allclose(theta[ok], MOV.theta[ok], rtol=0, atol=1e-9)
    assert frame.info["landmarks"]["head_joint"] == ["LTRAG", "RTRAG"]


def test_mot_angles_reproduce_the_movement() -> None:
    rec = opensim_table.read(probe(fx.mot_bytes(MOV), "angles.mot"))
    th = np.column_stack([np.radians(a.values) for a in rec.angles])
    np.testing.assert_allclose(th, MOV.theta, rtol=0, atol=1e-9)


def test_other_segment_lengths_and_movement() -> None:
    mov = fx.movement(theta=lambda t: np.column_stack([-0.2 + 0 * t, 0.6 * np.cos(t), -0.4 + 0.1 * t]),
                      lengths=(0.45, 0.12, 0.2), duration=1.0)
    rec = trc.read(probe(fx.trc_bytes(mov, gap=False), "walk.trc"))
    frame = sg.sagittal_frame(rec, forward="auto", landmarks=fx.LANDMARKS)
    np.testing.assert_allclose(angles(rec, frame), mov.theta, rtol=0, atol=1e-9)

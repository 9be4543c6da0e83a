"""The moving base through HTTP: base accelerations or positions in JSON, a base landmark in files."""

from __future__ import annotations

import numpy as np
import pytest

from hns_core.dynamics import Chain
from hns_core.subject import Subject
from tests.service.test_files_api import motion, upload

FS = 200.0


def walking(fs: float = FS, seconds: float = 5.0):
    t = np.arange(0, seconds, 1 / fs)
    w = 2 * np.pi * np.array([[0.5, 0.8, 1.1]])
    amp = np.radians([8.0, 20.0, 30.0])
    wt = w * t[:, None]
    th, thd, thdd = amp * np.sin(wt), amp * w * np.cos(wt), -amp * w ** 2 * np.sin(wt)
    f = 2 * np.pi * 1.8
    base = np.column_stack([1.2 * t + 0.02 * np.sin(f * t), 0.9 + 0.025 * np.cos(f * t)])
    acc = np.column_stack([-0.02 * f ** 2 * np.sin(f * t), -0.025 * f ** 2 * np.cos(f * t)])
    return t, th, thd, thdd, base, acc


def body(t, th, **extra):
    return {"time": t.tolist(), "angle_unit": "rad", **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}, **extra}


def test_given_base_accelerations_give_the_closed_form_forces_and_base_force(client) -> None:
    t, th, thd, thdd, _, acc = walking()
    req = body(t, th, **{f"theta{j + 1}_dot": thd[:, j].tolist() for j in range(3)},
               **{f"theta{j + 1}_ddot": thdd[:, j].tolist() for j in range(3)},
               base_x_ddot=acc[:, 0].tolist(), base_y_ddot=acc[:, 1].tolist())
    r = client.post("/v1/inverse-dynamics", json=req)
    assert r.status_code == 200, r.text
    js = r.json()
    truth = Chain(Subject.default()).inverse_dynamics(th, thd, thdd, base_acceleration=acc)
    np.testing.assert_allclose(np.column_stack([js[f"F{j}"] for j in (1, 2, 3)]), truth.F, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.column_stack([js["base_force_x"], js["base_force_y"]]), truth.base_force,
                               rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(js["components"]["base"]["F1"], truth.base[:, 0], rtol=1e-12, atol=1e-9)
    assert js["input"]["base"] == "accelerations" and js["units"]["base_force_x"] == "N"
    assert js["kinematics"]["base_x_ddot"] == acc[:, 0].tolist()


def test_base_positions_at_200_hz_give_forces_within_half_a_percent(client) -> None:
    t, th, thd, thdd, base, acc = walking()
    js = client.post("/v1/inverse-dynamics", json=body(t, th, base_x=base[:, 0].tolist(),
                                                       base_y=base[:, 1].tolist())).json()
    truth = Chain(Subject.default()).inverse_dynamics(th, thd, thdd, base_acceleration=acc)
    inner = slice(int(FS), -int(FS))
    F = np.column_stack([js[f"F{j}"] for j in (1, 2, 3)])
    for j in range(3):
        assert np.abs(F[inner, j] - truth.F[inner, j]).max() <= 0.005 * np.abs(truth.F[:, j]).max()
    assert js["input"]["base"] == "positions" and js["processing"]["base"]["given"] == "positions"
    assert any("base of the trunk moves" in n for n in js["notes"])


def test_a_fixed_base_answers_its_support_force(client) -> None:
    t, th = motion()
    js = client.post("/v1/inverse-dynamics", json=body(t, np.radians(th))).json()
    assert "base" not in js["input"] and not np.any(js["components"]["base"]["F1"])
    weight = sum(s.mass for s in Subject.default().segments) * 9.81
    assert np.mean(js["base_force_y"]) == pytest.approx(weight, rel=0.01)


@pytest.mark.parametrize("extra, pointer", [
    ({"base_x": [0.0] * 60, "base_y": [0.0] * 60, "base_x_ddot": [0.0] * 60, "base_y_ddot": [0.0] * 60},
     "/base_x_ddot"),
    ({"base_x": [0.0] * 60}, "/base_y"),
    ({"base_x": [0.0] * 60, "base_y": [0.0] * 59}, "/base_y"),
    ({"base_x_ddot": [0.0] * 59 + [1e9], "base_y_ddot": [0.0] * 60}, "/base_x_ddot/59"),
])
def test_unusable_base_input_is_a_422_with_the_pointer(client, extra, pointer) -> None:
    t = np.arange(60) / 30.0
    r = client.post("/v1/inverse-dynamics", json=body(t, np.zeros((60, 3)), **extra))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    assert pointer in [e.get("pointer") for e in r.json()["errors"]], r.json()


def test_nan_in_a_base_series_is_refused(client) -> None:
    t = np.arange(60) / 30.0
    zeros = [0.0] * 60
    text = (f'{{"time": {t.tolist()}, "angle_unit": "rad", "theta1": {zeros}, "theta2": {zeros}, "theta3": {zeros}, '
            f'"base_x": {[0.0] * 59 + ["NaN"]}, "base_y": {zeros}}}')
    r = client.post("/v1/inverse-dynamics", content=text.replace("'NaN'", "NaN"),
                    headers={"content-type": "application/json"})
    assert r.status_code in (400, 422) and r.headers["content-type"] == "application/problem+json"


def trajectory_csv(scale: float) -> bytes:
    """A Kinovea-style Trajectory CSV of four landmarks of the walking motion, the subject facing
    right (scale: file units per m); like Kinovea's, it does not state its length unit."""
    t, th, _, _, base, _ = walking(fs=100.0, seconds=5.0)
    L = np.array([0.504, 0.091, 0.2275])
    pts = [base]
    for j in range(3):
        pts.append(pts[-1] + np.column_stack([L[j] * np.sin(th[:, j]), L[j] * np.cos(th[:, j])]))
    names = ["Hip", "C7", "Tragus", "Vertex"]
    head = ['"Time"'] + [f'"{n}/0/{c}"' for n in names for c in ("X", "Y")]
    lines = [",".join(head)] + [",".join([f'"{t[i]:.3f}"'] + [f'"{p[i, c] * scale:.6f}"' for p in pts for c in (0, 1)])
                                for i in range(t.size)]
    return ("\r\n".join(lines) + "\r\n").encode()


def test_a_calibrated_file_moves_the_base_with_its_landmark(client) -> None:
    """A Kinovea Trajectory CSV states no length unit: the base is held fixed, and a note says why;
    with length_unit given it moves with its landmark, and the forces are the JSON endpoint's."""
    data = trajectory_csv(100.0)
    opts = {"facing": "right", "landmarks": {"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}}
    unstated = upload(client, [("w.csv", data)], opts).json()["files"][0]["result"]
    assert "base" not in unstated["input"] and any("held fixed" in n and "length_unit" in n
                                                   for n in unstated["notes"])
    moving = upload(client, [("w.csv", data)], {**opts, "length_unit": "cm"}).json()["files"][0]
    assert moving["status"] == "ok", moving
    res = moving["result"]
    assert res["input"]["base"] == "positions" and "base_x" in res["kinematics"]
    assert any("moves with its landmark 'Hip'" in n for n in res["notes"])
    t, th, thd, thdd, base, acc = walking(fs=100.0)
    truth = Chain(Subject.default()).inverse_dynamics(th, thd, thdd, base_acceleration=acc)
    inner = slice(100, -100)
    F1 = np.asarray(res["F1"])
    assert np.abs(F1[inner] - truth.F[inner, 0]).max() <= 0.01 * np.abs(truth.F[:, 0]).max()
    assert np.abs(np.subtract(res["F1"], unstated["F1"])).max() > 1.0  # the base's part matters
    fixed = upload(client, [("w.csv", data)], {**opts, "length_unit": "cm", "base_motion": "fixed"}).json()
    fixed = fixed["files"][0]["result"]
    assert "base" not in fixed["input"] and any("base_motion = 'fixed'" in n for n in fixed["notes"])
    text = upload(client, [("w.csv", data)], {**opts, "length_unit": "cm"}, accept="text/csv").text
    header = text.splitlines()[0].split(",")
    assert {"base_force_x_N", "base_force_y_N", "F1_base_Nm", "base_x_ddot_m_per_s2"} <= set(header)

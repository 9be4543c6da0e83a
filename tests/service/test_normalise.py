"""Normalised outputs (issue 18, item 5): ``normalise: "mass"`` divides every N·m and N series by the body mass
(N·m/kg, N/kg), ``"mass_height"`` the moments by body weight × height m·g·h (dimensionless, OpenCap's
torques_BWht) and the forces by body weight m·g; the uncertainty with them; M and strength_pct unchanged; the
units in every format."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

T = np.arange(200) / 100.0
SUBJECT = {"height": 1.8, "mass": 70.0}
G = 9.81


def body(**extra):
    return {"time": T.tolist(), "theta1": (10 + 8 * np.sin(2 * np.pi * 0.5 * T)).tolist(),
            "theta2": (25 + 10 * np.sin(2 * np.pi * 0.8 * T)).tolist(),
            "theta3": (30 + 12 * np.sin(2 * np.pi * 1.1 * T)).tolist(), "subject": SUBJECT, **extra}


def post(client, payload, accept="application/json"):
    r = client.post("/v1/inverse-dynamics", json=payload, headers={"accept": accept})
    assert r.status_code == 200, r.text[:500]
    return r


MOMENTS = ["F1", "F2", "F3", "F1_sd", "F2_sd", "F3_sd"]
NESTED_MOMENTS = ["joint_moments", "joint_moments_sd", "components"]


def _leaves(node):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from ((f"{k}.{p}", x) for p, x in _leaves(v))
    else:
        yield "", node


@pytest.mark.parametrize(("by", "moment_divisor", "force_divisor", "moment_unit", "force_unit"), [
    ("mass", 70.0, 70.0, "N·m/kg", "N/kg"),
    ("mass_height", 70.0 * G * 1.8, 70.0 * G, "BW·h", "BW"),  # 1236.06 N·m and 686.7 N
])
def test_every_moment_and_force_is_divided_and_its_unit_says_so(client, by, moment_divisor, force_divisor,
                                                                   moment_unit, force_unit) -> None:
    raw = post(client, body()).json()
    res = post(client, body(normalise=by)).json()
    for key in MOMENTS:
        np.testing.assert_allclose(res[key], np.asarray(raw[key]) / moment_divisor, rtol=1e-12)
        assert res["units"][key] == moment_unit
    for group in NESTED_MOMENTS:
        for path, values in _leaves(raw[group]):
            got = dict(_leaves(res[group]))[path]
            np.testing.assert_allclose(got, np.asarray(values, dtype=float) / moment_divisor, rtol=1e-12)
        assert res["units"][group] == moment_unit
    for part in ("noise", "smoothing", "subject"):
        np.testing.assert_allclose(res["uncertainty"][part]["F2"], np.asarray(raw["uncertainty"][part]["F2"])
                                   / moment_divisor, rtol=1e-12)
    for key in ("base_force_x", "base_force_y"):
        np.testing.assert_allclose(res[key], np.asarray(raw[key]) / force_divisor, rtol=1e-12)
        assert res["units"][key] == force_unit
    cg_raw = np.asarray(raw["cg_forces"]["F1"], dtype=float)
    np.testing.assert_allclose(np.asarray(res["cg_forces"]["F1"], dtype=float), cg_raw / force_divisor, rtol=1e-12)
    # not normalised: the mass matrix, the load against strength, the subject, the stiffness matrices
    assert res["M"] == raw["M"] and res["strength_pct"] == raw["strength_pct"] and res["K"] == raw["K"]
    assert res["units"]["M"] == "kg·m²" and res["units"]["subject.mass"] == "kg" and res["units"]["K"] == "N·m/rad"
    echo = res["normalisation"]
    assert echo["by"] == by and echo["moment_divisor"] == pytest.approx(moment_divisor, rel=1e-12)
    assert echo["force_divisor"] == pytest.approx(force_divisor, rel=1e-12) and echo["mass_kg"] == 70.0
    assert any(n.startswith("normalised by") for n in res["notes"])
    assert raw["normalisation"] == {"by": "none"}


def test_opencaps_convention_a_held_posture_in_bwht(client) -> None:
    """Held still, F3 is the head's gravity moment −g m3 a3 sin θ3 (docs/model.md); in BW·h it is that over
    m·g·h, so g cancels: −m3 a3 sin θ3 / (m h), worked out here from the echoed subject."""
    still = {"time": T.tolist(), "theta1": [0.0] * T.size, "theta2": [0.0] * T.size, "theta3": [30.0] * T.size,
             "subject": SUBJECT, "normalise": "mass_height"}
    res = post(client, still).json()
    head = res["subject"]["head"]
    expected = -head["mass"] * head["com"] * np.sin(np.radians(30.0)) / (70.0 * 1.8)
    np.testing.assert_allclose(res["F3"], expected, rtol=1e-9)


def test_the_tables_name_the_normalised_columns(client) -> None:
    payload = body(normalise="mass_height")
    js = post(client, payload).json()
    csv = post(client, payload, "text/csv").text
    table = np.genfromtxt(io.StringIO(csv), delimiter=",", names=True, comments="#")
    names = table.dtype.names
    assert "F1_BWht" in names and "moment_lumbosacral_BWht" in names and "F2_sd_BWht" in names
    assert "base_force_y_BW" in names and "Fcg1_BW" in names and "F1_inertial_BWht" in names
    assert not any(n.endswith("_Nm") or n.endswith("_N") for n in names), names
    np.testing.assert_allclose(table["F2_BWht"], js["F2"], rtol=1e-12)
    assert "# normalised by body weight × height" in csv or any("normalised by" in line for line in
                                                                   csv.splitlines() if line.startswith("#"))
    sto = post(client, payload, "application/vnd.opensim.sto").text
    head, data = sto.split("endheader")
    assert "moments in BW·h" in head.splitlines()[0] and "normalised by" in head
    labels = data.splitlines()[1].split("\t")
    assert labels[:4] == ["time", "F1", "F2", "F3"] and "moment_cervicothoracic_BWht" in labels
    per_kg = post(client, body(normalise="mass"), "text/csv").text
    assert "F1_Nm_per_kg" in per_kg and "base_force_x_N_per_kg" in per_kg


def test_files_take_normalise_and_a_wrong_value_is_a_problem_where_it_is(client) -> None:
    csv = "time,trunk,neck,head\n" + "\n".join(f"{t:.2f},10,20,{30 + 5 * np.sin(t):.4f}" for t in T) + "\n"
    opts = {"columns": {"theta1": "trunk", "theta2": "neck", "theta3": "head"}, "angle_unit": "deg",
            "subject": SUBJECT, "normalise": "mass"}
    r = client.post("/v1/inverse-dynamics/files", files=[("files", ("a.csv", csv.encode(), "text/csv"))],
                    data={"options": json.dumps(opts)})
    out = r.json()["files"][0]
    assert out["status"] == "ok", out
    assert out["result"]["normalisation"]["by"] == "mass" and out["result"]["units"]["F1"] == "N·m/kg"
    bad = client.post("/v1/inverse-dynamics", json=body(normalise="weight"))
    assert bad.status_code == 422 and any(e["pointer"] == "/normalise" for e in bad.json()["errors"]), bad.text


def test_a_json_file_that_says_normalise_means_what_it_means_to_the_json_endpoint(client) -> None:
    """Issue 18, item 2 with item 5: a JSON file's own normalise is honoured, as the JSON endpoint honours it."""
    payload = body(normalise="mass_height", angle_unit="deg")
    direct = post(client, payload).json()
    r = client.post("/v1/inverse-dynamics/files", files=[("files", ("a.json", json.dumps(payload).encode(),
                                                                     "application/json"))])
    out = r.json()["files"][0]
    assert out["status"] == "ok", out
    assert out["result"]["F1"] == direct["F1"] and out["result"]["normalisation"]["by"] == "mass_height"


@pytest.mark.parametrize("by, tag", [("mass", "Nm_per_kg"), ("mass_height", "BWht")])
def test_an_uncertain_divisor_has_its_own_subject_part_in_every_format(client, by, tag) -> None:
    """With the body mass given with an sd, the normalised series' subject part is that of F/M (the core's
    central-difference test, tests/core/test_uncertainty.py): not the N·m subject part divided (F/M with the
    segments' masses fractions of M hardly moves with M), and the total is the normalised parts' root-sum-square;
    the CSV and Storage columns are the JSON's numbers."""
    subject = {**SUBJECT, "sd": {"mass": 4.0}}
    raw = post(client, {**body(), "subject": subject}).json()
    payload = {**body(normalise=by), "subject": subject}
    res = post(client, payload).json()
    divisor = res["normalisation"]["moment_divisor"]
    sub = np.asarray(res["uncertainty"]["subject"]["F1"])
    old = np.asarray(raw["uncertainty"]["subject"]["F1"]) / divisor
    assert np.median(sub / old) < 0.9  # M's share is mostly gone
    for part in ("noise", "smoothing"):  # these do not reach the divisor: divided as they are
        np.testing.assert_allclose(res["uncertainty"][part]["F1"],
                                   np.asarray(raw["uncertainty"][part]["F1"]) / divisor, rtol=1e-12)
    rss = np.sqrt(sum(np.asarray(res["uncertainty"][p]["F1"]) ** 2 for p in ("noise", "smoothing", "subject")))
    np.testing.assert_allclose(res["F1_sd"], rss, rtol=1e-12)
    table = np.genfromtxt(io.StringIO(post(client, payload, "text/csv").text), delimiter=",", names=True,
                          comments="#")
    np.testing.assert_allclose(table[f"F1_sd_subject_{tag}"], sub, rtol=1e-12)
    np.testing.assert_allclose(table[f"moment_lumbosacral_sd_{tag}"], res["joint_moments_sd"]["lumbosacral"],
                               rtol=1e-12)
    head, data = post(client, payload, "application/vnd.opensim.sto").text.split("endheader")
    sto = np.genfromtxt(io.StringIO(data), delimiter="\t", names=True)
    np.testing.assert_allclose(sto[f"F1_sd_subject_{tag}"], sub, rtol=1e-12)
    assert "divisor's own uncertainty" in head

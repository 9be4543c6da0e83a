"""POST /v1/inverse-dynamics: results equal the core's, defaults echoed, every error a located problem."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from hns_core.chain import relative_from_absolute
from hns_core.dynamics import Chain
from hns_core.subject import Subject
from service.app import create_app
from service.schemas import InverseDynamicsResult
from service.settings import Settings
from tests.service.test_files_api import generic_csv, upload

PROBLEM = "application/problem+json"


def trajectory(n: int = 300, fps: float = 100.0) -> dict:
    t = np.arange(n) / fps
    w = 2 * np.pi * np.array([0.4, 0.9, 1.3])
    A = np.radians([8.0, 25.0, 35.0])
    th = A * np.sin(w * t[:, None])
    return {"t": t, "theta": th, "theta_dot": A * w * np.cos(w * t[:, None]),
            "theta_ddot": -A * w**2 * np.sin(w * t[:, None])}


def body_with_derivatives(tr: dict, unit: str = "rad") -> dict:
    scale = 1.0 if unit == "rad" else 180 / np.pi
    b = {"time": tr["t"].tolist(), "angle_unit": unit}
    for j in range(3):
        b[f"theta{j + 1}"] = (tr["theta"][:, j] * scale).tolist()
        b[f"theta{j + 1}_dot"] = (tr["theta_dot"][:, j] * scale).tolist()
        b[f"theta{j + 1}_ddot"] = (tr["theta_ddot"][:, j] * scale).tolist()
    return b


def test_given_derivatives_give_exactly_the_core_result(client) -> None:
    tr = trajectory()
    subject = {"height": 1.68, "mass": 61, "stiffness": [500, 800, 300], "neck": {"inertia": 0.001}}
    r = client.post("/v1/inverse-dynamics", json={**body_with_derivatives(tr, "deg"), "subject": subject})
    assert r.status_code == 200, r.text
    body = r.json()
    InverseDynamicsResult.model_validate(body)
    core = Chain(Subject.create(height=1.68, mass=61, stiffness=[500, 800, 300], neck={"inertia": 0.001}))
    expected = core.inverse_dynamics(tr["theta"], tr["theta_dot"], tr["theta_ddot"])
    F = np.column_stack([body["F1"], body["F2"], body["F3"]])
    np.testing.assert_allclose(F, expected.F, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(body["M"], expected.M, rtol=1e-12)
    np.testing.assert_allclose(body["K"], expected.K, rtol=1e-15)
    np.testing.assert_allclose(body["joint_moments"]["lumbosacral"], expected.joint_moments[:, 0], rtol=1e-12)
    parts = sum(np.column_stack([body["components"][p][f"F{j}"] for j in (1, 2, 3)])
                for p in ("inertial", "coriolis", "gravity", "spring"))
    np.testing.assert_allclose(parts, F, rtol=1e-12, atol=1e-12)
    assert body["input"] == {"angle_unit": "deg", "angle_unit_from": "given", "convention": "absolute", "frames": 300,
                             "derivatives": "given"}
    assert body["processing"]["filter"]["type"] == "none" and not any(body["kinematics"]["edge"])
    assert body["subject"]["neck"]["inertia"] == 0.001 and body["subject"]["sources"]["neck.inertia"] == "given"
    assert body["units"]["F1"] == "N·m" and body["units"]["cg_forces"] == "N"


def test_estimated_derivatives_are_accurate_and_every_default_is_echoed(client) -> None:
    tr = trajectory(n=600)
    body = {"time": tr["t"].tolist(), **{f"theta{j + 1}": np.degrees(tr["theta"][:, j]).tolist() for j in range(3)}}
    r = client.post("/v1/inverse-dynamics", json=body)
    assert r.status_code == 200, r.text
    res = r.json()
    truth = Chain(Subject.default()).inverse_dynamics(tr["theta"], tr["theta_dot"], tr["theta_ddot"]).F
    F = np.column_stack([res["F1"], res["F2"], res["F3"]])
    interior = ~np.array(res["kinematics"]["edge"])
    assert interior.sum() > 500
    err = np.abs(F - truth)[interior].max(axis=0) / np.abs(truth).max(axis=0)
    assert err.max() < 1e-3, err
    applied = res["processing"]
    assert applied["spec"]["filter"] == "whittaker" and applied["spec"]["derivative"] == "central"
    assert applied["changed"] == []
    assert applied["time"]["sample_rate_hz"] == pytest.approx(100.0)
    assert res["input"]["derivatives"] == "estimated" and res["input"]["angle_unit"] == "deg"


def test_relative_convention_gives_the_same_forces(client) -> None:
    tr = trajectory()
    absolute = client.post("/v1/inverse-dynamics", json=body_with_derivatives(tr)).json()
    rel = {k: relative_from_absolute(v) if k.startswith("theta") else v for k, v in tr.items()}
    r = client.post("/v1/inverse-dynamics", json={**body_with_derivatives(rel), "convention": "relative"})
    assert r.status_code == 200
    for f in ("F1", "F2", "F3"):
        np.testing.assert_allclose(r.json()[f], absolute[f], rtol=1e-11, atol=1e-11)


def test_linear_model_and_optional_mass_matrix(client) -> None:
    tr = trajectory()
    r = client.post("/v1/inverse-dynamics", json={**body_with_derivatives(tr), "model": "linear",
                                                  "include_mass_matrix": False})
    body = r.json()
    chain = Chain(Subject.default())
    expected = tr["theta_ddot"] @ chain.M0 + tr["theta"] @ chain.K
    np.testing.assert_allclose(np.column_stack([body["F1"], body["F2"], body["F3"]]), expected, rtol=1e-12,
                               atol=1e-12)
    assert body["M"] is None and body["model"] == "linear"
    assert body["components"]["coriolis"]["F1"] == [0.0] * 300


def test_cg_forces_are_null_where_a_segment_is_horizontal(client) -> None:
    t = np.arange(50) / 50
    body = {"time": t.tolist(), "theta1": [0.0] * 50, "theta2": [10.0] * 50,
            "theta3": np.linspace(60, 120, 50).tolist(), "theta1_dot": [0.0] * 50, "theta2_dot": [0.0] * 50,
            "theta3_dot": [0.0] * 50, "theta1_ddot": [0.0] * 50, "theta2_ddot": [0.0] * 50,
            "theta3_ddot": [0.0] * 50}
    res = client.post("/v1/inverse-dynamics", json=body).json()
    head = np.linspace(60, 120, 50)
    near = np.abs(head - 90) < 5
    assert [v is None for v in res["cg_forces"]["F3"]] == near.tolist()
    assert res["cg_forces"]["singular_frames"] == int(near.sum())
    assert any("horizontal" in n for n in res["notes"])


@pytest.mark.parametrize(
    "change, status, pointer",
    [
        ({"theta2": [0.0, 1.0]}, 422, "/theta2"),
        ({"time": [0.0, 0.02, 0.01, 0.03, 0.04, 0.05, 0.06, 0.07]}, 422, "/time/2"),
        ({"theta1": "up"}, 422, "/theta1"),
        ({"theta1": [0, 1, 2, 3, 4, 5, 6, "x"]}, 422, "/theta1/7"),
        ({"angle_unit": "grad"}, 422, "/angle_unit"),
        ({"subject": {"trunk": {"mass": -3}}}, 422, "/subject/trunk/mass"),
        ({"subject": {"head": {"com": 0.5}}}, 422, "/subject/head/com"),
        ({"subject": {"height": 175}}, 422, "/subject/height"),
        ({"processing": {"filter": "butterworth", "cutoff_hz": 60}}, 422, "/processing/cutoff_hz"),
        ({"processing": {"filter": "kalman"}}, 422, "/processing/filter"),
        ({"processing": {"max_gap": 1}}, 422, "/processing/max_gap"),
        ({"theta1_dot": [0.0] * 8}, 422, "/theta2_dot"),
        ({"surprise": 1}, 422, "/surprise"),
    ],
)
def test_invalid_input_is_a_problem_that_points_at_the_fault(client, change, status, pointer) -> None:
    base = {"time": [i / 100 for i in range(8)], "theta1": [0.0] * 8, "theta2": [0.0] * 8, "theta3": [0.0] * 8}
    r = client.post("/v1/inverse-dynamics", json={**base, **change})
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM
    body = r.json()
    assert {"type", "title", "status", "detail"} <= set(body) and body["status"] == status
    pointers = [e.get("pointer") for e in body["errors"]]
    assert pointer in pointers, body


def test_centimetres_for_metres_is_caught_with_a_hint(client) -> None:
    base = {"time": [0.0, 0.1], "theta1": [0.0, 0.0], "theta2": [0.0, 0.0], "theta3": [0.0, 0.0]}
    r = client.post("/v1/model", json={"subject": {"height": 175}})
    assert r.status_code == 422
    r = client.post("/v1/inverse-dynamics", json={**base, "subject": {"height": 1.75, "trunk": {"length": 50.4}}})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/subject/trunk/length"


@pytest.mark.parametrize(
    "content, ctype, status",
    [
        (b'{"time": [0, 1], ', "application/json", 400),
        (b"\xff\xfe\x00garbage", "application/json", 400),
        (b'{"time": [0]}', "text/plain", 415),
        (b'{"time": [0]}', "application/x-www-form-urlencoded", 415),
        (b"[1, 2, 3]", "application/json", 422),
    ],
)
def test_malformed_bodies_and_wrong_media_types(client, content, ctype, status) -> None:
    r = client.post("/v1/inverse-dynamics", content=content, headers={"content-type": ctype})
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM and r.json()["status"] == status


def test_body_over_the_limit_gets_413_without_being_read() -> None:
    from fastapi.testclient import TestClient

    with TestClient(create_app(Settings(max_body_bytes=2000))) as small:
        big = {"time": list(range(500)), "theta1": [0.0] * 500, "theta2": [0.0] * 500, "theta3": [0.0] * 500}
        r = small.post("/v1/inverse-dynamics", json=big)
        assert r.status_code == 413 and r.headers["content-type"] == PROBLEM
        assert "2000 bytes" in r.json()["detail"]

        def chunks():  # no Content-Length: the limit is enforced while the body streams in
            for _ in range(100):
                yield b" " * 100

        r = small.post("/v1/inverse-dynamics", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413 and r.headers["content-type"] == PROBLEM
        ok = small.post("/v1/inverse-dynamics", json={"time": [i / 10 for i in range(12)],
                                                      **{f"theta{j}": [0.0] * 12 for j in (1, 2, 3)}})
        assert ok.status_code == 200


def test_too_many_frames_is_413() -> None:
    from fastapi.testclient import TestClient

    with TestClient(create_app(Settings(max_frames=10))) as small:
        r = small.post("/v1/inverse-dynamics", json={"time": [i / 10 for i in range(11)],
                                                     **{f"theta{j}": [0.0] * 11 for j in (1, 2, 3)}})
        assert r.status_code == 413 and r.json()["errors"][0]["pointer"] == "/time"


SERVER_TIMING = re.compile(r"^([a-z]+);dur=(\d+\.\d{3})$")


def server_timing(response) -> dict[str, float]:
    """The stages of a Server-Timing header (W3C: name;dur=milliseconds, comma-separated)."""
    out = {}
    for part in response.headers["server-timing"].split(", "):
        match = SERVER_TIMING.match(part)
        assert match, part
        out[match.group(1)] = float(match.group(2))
    return out


def test_server_timing_names_each_stage_and_leaves_the_body_alone(client) -> None:
    tr = trajectory()
    body = {"time": tr["t"].tolist(), "angle_unit": "rad",
            **{f"theta{j + 1}": tr["theta"][:, j].tolist() for j in range(3)}}  # smoothed and differentiated
    started = time.perf_counter()
    r = client.post("/v1/inverse-dynamics", json=body)
    elapsed_ms = (time.perf_counter() - started) * 1e3
    stages = server_timing(r)
    assert list(stages) == ["parse", "process", "dynamics", "uncertainty", "encode"]
    assert all(v >= 0 for v in stages.values()) and sum(stages.values()) <= elapsed_ms
    again = client.post("/v1/inverse-dynamics", json=body)
    assert again.content == r.content and again.headers["server-timing"] != ""


def test_server_timing_of_a_batch_sums_its_files(client) -> None:
    for accept in (None, "application/zip"):
        r = upload(client, [("a.csv", generic_csv()), ("b.csv", b"not,a\nfile")], {}, accept=accept)
        assert r.status_code == 200
        assert list(server_timing(r)) == ["read", "process", "dynamics", "uncertainty", "encode"]
    r = upload(client, [("a.csv", generic_csv())], {}, accept="text/csv")
    assert set(server_timing(r)) == {"read", "process", "dynamics", "uncertainty", "encode"}


def test_omitted_parts_are_left_out_and_the_rest_is_unchanged(client) -> None:
    tr = trajectory()
    body = {"time": tr["t"].tolist(), "angle_unit": "rad",
            **{f"theta{j + 1}": tr["theta"][:, j].tolist() for j in range(3)}}
    full = client.post("/v1/inverse-dynamics", json=body).json()
    assert full["omitted"] == []
    r = client.post("/v1/inverse-dynamics", json={**body, "omit": ["kinematics", "components", "kinematics"]})
    assert r.status_code == 200, r.text
    lean = r.json()
    assert lean["omitted"] == ["components", "kinematics"]  # in the answer's order, once each
    assert "components" not in lean and "kinematics" not in lean
    assert {k: v for k, v in full.items() if k not in ("components", "kinematics", "omitted")} == \
           {k: v for k, v in lean.items() if k != "omitted"}
    assert len(r.content) < 0.7 * len(client.post("/v1/inverse-dynamics", json=body).content)
    r = client.post("/v1/inverse-dynamics", json={**body, "omit": ["kinematics", "components", "uncertainty"]})
    assert r.status_code == 200 and r.json()["omitted"] == ["components", "kinematics", "uncertainty"]
    assert len(r.content) < 0.4 * len(client.post("/v1/inverse-dynamics", json=body).content)
    bad = client.post("/v1/inverse-dynamics", json={**body, "omit": ["F1"]})
    assert bad.status_code == 422 and bad.json()["errors"][0]["pointer"] == "/omit/0"


def test_omitted_parts_leave_the_csv_too(client) -> None:
    opts = {"omit": ["kinematics", "cg_forces"]}
    r = upload(client, [("a.csv", generic_csv())], opts, accept="text/csv")
    assert r.status_code == 200
    lines = r.text.splitlines()
    header = lines[0].split(",")
    assert not any(c.startswith(("theta", "Fcg")) for c in header)
    assert {"time_s", "F1_Nm", "moment_lumbosacral_Nm", "F2_gravity_Nm", "M33_kg_m2", "edge"} <= set(header)
    assert any(line.startswith('# omitted: cg_forces, kinematics') for line in lines)
    # per file: the second file keeps everything
    body = upload(client, [("a.csv", generic_csv()), ("b.csv", generic_csv())],
                  {**opts, "per_file": [None, {"omit": []}]}).json()
    assert [("kinematics" in f["result"], f["result"]["omitted"]) for f in body["files"]] == [
        (False, ["cg_forces", "kinematics"]), (True, [])]


@pytest.mark.parametrize("accept, answered", [
    ("application/json;q=0, */*", "text/csv"),  # the most specific range decides (RFC 9110 §12.5.1)
    ("text/csv;q=0.1, text/*;q=0.9, application/json;q=0.5", "application/json"),
    ("application/*;q=0, text/csv;q=0.2", "text/csv"),
    ("application/json;Q=0, text/csv;q=0.2", "text/csv"),  # parameter names are case-insensitive
    ("*/*;q=0.1, application/vnd.opensim.sto", "application/vnd.opensim.sto"),
])
def test_accept_honours_the_most_specific_range(client, accept, answered) -> None:
    """A client that refuses JSON outright (q=0) and takes anything else is not answered JSON: an offer's
    quality was the largest q of every range naming it, so */* overrode application/json;q=0."""
    tr = trajectory(60)
    r = client.post("/v1/inverse-dynamics", json={"time": tr["t"].tolist(), "angle_unit": "rad",
                                                   **{f"theta{j + 1}": tr["theta"][:, j].tolist() for j in range(3)}},
                    headers={"accept": accept})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].split(";")[0] == answered
    r = client.post("/v1/inverse-dynamics", json={"time": tr["t"].tolist(), "angle_unit": "rad",
                                                   **{f"theta{j + 1}": tr["theta"][:, j].tolist() for j in range(3)}},
                    headers={"accept": "application/json;q=0, text/*;q=0, application/vnd.opensim.sto;q=0, */*"})
    assert r.status_code == 406 and r.headers["content-type"] == "application/problem+json"

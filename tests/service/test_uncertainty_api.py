"""The per-frame uncertainty over HTTP: the same numbers as the core in JSON, CSV, .sto and ZIP; omit;
subject.sd and stated noise; every bad input a 422 naming the field."""

from __future__ import annotations

import csv
import io
import zipfile

import numpy as np
import pytest

from hns_core import uncertainty
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.results import JOINT_NAMES
from service.schemas import InverseDynamicsResult
from tests.service.test_files_api import generic_csv, upload
from tests.service.test_inverse_dynamics_api import body_with_derivatives, trajectory

PROBLEM = "application/problem+json"


def noisy_body(n: int = 400, fs: float = 100.0, seed: int = 3) -> dict:
    tr = trajectory(n, fs)
    rng = np.random.default_rng(seed)
    th = np.degrees(tr["theta"]) + rng.normal(0, 0.3, tr["theta"].shape)
    return {"time": tr["t"].tolist(), **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}}


def test_json_answer_carries_the_core_uncertainty(client) -> None:
    body = noisy_body()
    r = client.post("/v1/inverse-dynamics", json={**body, "subject": {"height": 1.7, "sd": {"height": 0.01}}})
    assert r.status_code == 200, r.text
    out = r.json()
    InverseDynamicsResult.model_validate(out)
    core = analyse(np.asarray(body["time"]), np.column_stack([body[f"theta{j}"] for j in (1, 2, 3)]),
                   AnalysisOptions.create(subject={"height": 1.7, "sd": {"height": 0.01}}))
    u = core.uncertainty
    for j in range(3):
        np.testing.assert_allclose(out[f"F{j + 1}_sd"], u.F[:, j], rtol=1e-12)
        for part in uncertainty.PARTS:
            np.testing.assert_allclose(out["uncertainty"][part][f"F{j + 1}"], u.parts[part]["F"][:, j], rtol=1e-12)
    for j, joint in enumerate(JOINT_NAMES):
        np.testing.assert_allclose(out["joint_moments_sd"][joint], u.joint_moments[:, j], rtol=1e-12)
    # the totals are the root-sum-square of the parts
    rss = np.sqrt(sum(np.asarray(out["uncertainty"][p]["F1"]) ** 2 for p in uncertainty.PARTS))
    np.testing.assert_allclose(out["F1_sd"], rss, rtol=1e-12)
    applied = out["uncertainty"]["applied"]
    assert applied["parts"] == ["noise", "smoothing", "subject"]
    assert applied["subject"]["parameters"]["height"] == {"sd": 0.01, "source": "subject.sd.height given"}
    assert any("does not include the model's own error" in note for note in out["notes"])
    assert out["subject"]["sd"] == {"height": 0.01}
    assert out["units"]["F1_sd"] == "N·m"


def test_omit_uncertainty_leaves_it_out(client) -> None:
    r = client.post("/v1/inverse-dynamics", json={**noisy_body(), "omit": ["uncertainty"]})
    assert r.status_code == 200, r.text
    out = r.json()
    assert "F1_sd" not in out and "uncertainty" not in out and "joint_moments_sd" not in out
    assert "strength_pct_sd" not in out and "strength_pct" in out
    assert "uncertainty" in out["omitted"]
    r = client.post("/v1/inverse-dynamics", json={**noisy_body(), "omit": ["joint_moments"]})
    out = r.json()
    assert "F1_sd" in out and "joint_moments_sd" not in out and "joint_moments" not in out["uncertainty"]["noise"]


def test_tables_carry_the_columns(client) -> None:
    r = upload(client, [("a.csv", generic_csv())], {}, accept="text/csv")
    assert r.status_code == 200, r.text
    rows = [line for line in r.text.splitlines() if not line.startswith("#")]
    header = next(csv.reader([rows[0]]))
    for name in ("F1_sd_Nm", "F2_sd_Nm", "F3_sd_Nm", "moment_lumbosacral_sd_Nm", "F1_sd_noise_Nm",
                 "F3_sd_subject_Nm", "moment_craniocervical_sd_smoothing_Nm", "strength_pct_sd_cervicothoracic",
                 "strength_pct_sd_lumbosacral"):
        assert name in header
    values = np.array([[float(v) for v in next(csv.reader([row]))] for row in rows[1:6]])
    sd = values[:, header.index("F1_sd_Nm")]
    parts = values[:, [header.index(f"F1_sd_{p}_Nm") for p in uncertainty.PARTS]]
    np.testing.assert_allclose(sd, np.sqrt((parts ** 2).sum(axis=1)), rtol=1e-9)
    assert any("does not include the model's own error" in line for line in r.text.splitlines()
               if line.startswith("#"))
    r = upload(client, [("a.csv", generic_csv())], {"table_format": "sto"}, accept="application/zip")
    assert r.status_code == 200, r.text
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        sto = next(z.read(n).decode() for n in z.namelist() if n.endswith(".sto"))
    header = sto.split("endheader", 1)[1].strip().splitlines()[0].split("\t")
    assert "F1_sd_Nm" in header and "moment_cervicothoracic_sd_Nm" in header
    assert "strength_pct_sd_cervicothoracic" in header
    r = upload(client, [("a.csv", generic_csv())], {"omit": ["uncertainty"]}, accept="text/csv")
    assert "F1_sd_Nm" not in r.text and "strength_pct_sd_" not in r.text


def test_stated_noise_and_given_derivatives(client) -> None:
    tr = trajectory()
    body = body_with_derivatives(tr, "deg")
    r = client.post("/v1/inverse-dynamics", json=body)
    assert r.status_code == 200, r.text
    assert np.all(np.asarray(r.json()["uncertainty"]["noise"]["F1"]) == 0)
    r = client.post("/v1/inverse-dynamics", json={**body, "theta_ddot_sd": [5.0, 5.0, 5.0]})
    assert r.status_code == 200, r.text
    assert np.all(np.asarray(r.json()["uncertainty"]["noise"]["F1"]) > 0)
    r = client.post("/v1/inverse-dynamics", json={**noisy_body(), "theta_sd": [0.5, 0.5, 0.5]})
    assert r.status_code == 200, r.text
    assert [round(np.degrees(a["sd_rad"]), 9) for a in r.json()["uncertainty"]["applied"]["noise"]["angles"]] == \
        [0.5, 0.5, 0.5]


@pytest.mark.parametrize("extra, pointer", [
    ({"subject": {"sd": {"height": -0.1}}}, "/subject/sd/height"),
    ({"subject": {"sd": {"weight": 1.0}}}, "/subject/sd/weight"),
    ({"subject": {"sd": {"trunk": {"colour": 1.0}}}}, "/subject/sd/trunk/colour"),
    ({"subject": {"sd": {"stiffness": [1.0, -2.0, 0.0]}}}, "/subject/sd/stiffness/1"),
    ({"theta_sd": [0.1, -0.2, 0.3]}, "/theta_sd/1"),
    ({"theta_sd": [0.1, 0.2]}, "/theta_sd"),
    ({"theta_dot_sd": [1.0, 1.0, 1.0]}, "/theta_dot_sd"),
    ({"theta_ddot_sd": [1.0, 1.0, 1.0]}, "/theta_ddot_sd"),
])
def test_bad_uncertainty_input_is_a_422_naming_the_field(client, extra, pointer) -> None:
    r = client.post("/v1/inverse-dynamics", json={**noisy_body(120), **extra})
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    problem = r.json()
    pointers = [e.get("pointer") for e in problem.get("errors", [])] + [problem.get("pointer")]
    assert any(p is not None and p.startswith(pointer) for p in pointers), problem


def test_sds_beyond_a_human_movement_are_refused_and_the_largest_answer_finite(client) -> None:
    """A stated sd is capped as the values are (MAX_ABS_VALUES: 200π rad, 1e5 rad/s, 1e9 rad/s²): theta_sd
    1e300° answered 200 with every F_sd null (its square is infinite) and no note, theta_dot_sd 1e300 was a
    500 (OverflowError). At the caps the band is finite; beyond them a 422 at the sd, for files too."""
    cap = {"theta_sd": [200 * np.pi] * 3, "theta_dot_sd": [1e5] * 3, "theta_ddot_sd": [1e9] * 3}
    body = body_with_derivatives(trajectory(), "rad")
    for extra in ({"theta_sd": cap["theta_sd"]}, cap):
        for given in (noisy_body(120) | {"angle_unit": "rad"}, body):
            if given is not body and "theta_dot_sd" in extra:
                continue
            r = client.post("/v1/inverse-dynamics", json={**given, **extra})
            assert r.status_code == 200, r.text
            out = r.json()
            sd = np.asarray([out[f"F{j}_sd"] for j in (1, 2, 3)], dtype=float)  # a null would be NaN
            assert np.all(np.isfinite(sd)) and np.all(sd > 0)
    for name, rest in (("theta_sd", noisy_body(120)), ("theta_dot_sd", body), ("theta_ddot_sd", body)):
        r = client.post("/v1/inverse-dynamics", json={**rest, name: [0.1, 1e300, 0.1]})
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith(PROBLEM)
        assert f"/{name}/1" in [e.get("pointer") for e in r.json()["errors"]], r.text
    r = upload(client, [("a.csv", generic_csv())], {"theta_sd": [1e300, 0.1, 0.1]})
    assert r.status_code == 422, r.text
    assert "theta_sd" in r.text


def test_files_refuse_derivative_sds(client) -> None:
    r = upload(client, [("a.csv", generic_csv())], {"theta_dot_sd": [1.0, 1.0, 1.0]})
    assert r.status_code == 422, r.text
    assert "theta_dot_sd" in r.text


@pytest.mark.parametrize("extra, pointer", [
    ('"subject": {"sd": {"mass": NaN}}', "/subject/sd/mass"),
    ('"subject": {"sd": {"trunk": {"length": 1e999}}}', "/subject/sd/trunk/length"),
    ('"subject": {"sd": {"stiffness": [0, -1e999, 0]}}', "/subject/sd/stiffness/1"),
    ('"theta_sd": [0.1, 1e999, 0.1]', "/theta_sd/1"),
])
def test_non_finite_sd_is_refused_naming_the_field(client, extra, pointer) -> None:
    """NaN (which Python's JSON reads) and 1e999 (read as infinity) are refused where they stand."""
    text = __import__("json").dumps(noisy_body(120))[:-1] + ", " + extra + "}"
    r = client.post("/v1/inverse-dynamics", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    assert pointer in [e.get("pointer") for e in r.json().get("errors", [])], r.text


def test_short_recording_says_the_band_assumes_white_noise_in_every_format(client) -> None:
    """2 s at 30 Hz: too few ordinates above the cutoff to see the noise's correlation; the band is still
    given, the note says it assumes white noise, and the echo gives the estimate's basis."""
    body = noisy_body(60, 30.0)
    r = client.post("/v1/inverse-dynamics", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert np.all(np.asarray(out["F1_sd"]) > 0)
    assert any("too short to estimate the correlation of the noise" in n for n in out["notes"])
    for a in out["uncertainty"]["applied"]["noise"]["angles"]:
        assert a["model"] == "white" and a["why"].startswith("too short")
        assert a["frames"] == 60 and 0 < a["band_ordinates"] < 48 and a["band_hz"][0] > 0
    r = client.post("/v1/inverse-dynamics", json=body, headers={"accept": "text/csv"})
    assert r.status_code == 200, r.text
    assert any("too short to estimate the correlation" in line for line in r.text.splitlines()
               if line.startswith("#"))

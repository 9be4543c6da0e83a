"""The small things a newcomer hit (issue 18, item 10): exact output times, "did you mean", units of the
subject, partial marker sets suggested with a note, what scripts/bootstrap says on a first run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests import mocap_fixtures as fx
from tests.service.test_files_api import failed_alone, kinematics_csv_es, upload

ROOT = Path(__file__).resolve().parents[2]


def body(t, **extra):
    th = [list(np.round(10 * np.sin(np.asarray(t) * (j + 1)), 4)) for j in range(3)]
    return {"time": list(t), "theta1": th[0], "theta2": th[1], "theta3": th[2], **extra}


@pytest.mark.parametrize("step, decimals", [(0.02, 2), (0.005, 3), (0.1, 1), (0.0125, 4)])
def test_output_times_are_the_inputs_grid_at_its_precision(client, step, decimals) -> None:
    t = [round(k * step, decimals) for k in range(200)]
    r = client.post("/v1/inverse-dynamics", json=body(t))
    assert r.status_code == 200, r.text[:300]
    assert r.json()["time"] == t  # 0.0, 0.02, ... exactly: not -2.2e-16, not 0.01999999999999978
    text = client.post("/v1/inverse-dynamics", json=body(t), headers={"accept": "text/csv"}).text
    rows = [ln.split(",", 1)[0] for ln in text.splitlines()[1:] if not ln.startswith("#")]
    assert rows[:3] == [repr(t[0]), repr(t[1]), repr(t[2])]


def test_a_30_fps_export_in_whole_milliseconds_comes_back_on_the_exact_30_hz_grid(client) -> None:
    out = upload(client, [("f.csv", kinematics_csv_es())], {"angle_unit": "deg"}).json()["files"][0]["result"]
    n = len(out["time"])
    assert out["time"] == (np.arange(n) / 30).tolist()


def test_a_misspelt_key_is_answered_with_the_one_meant(client) -> None:
    r = upload(client, [("f.csv", kinematics_csv_es())], {"colums": {}, "angle_unit": "deg"})
    assert r.status_code == 422  # the request's options: a problem of the request, not of a file
    p = r.json()
    assert p["errors"][0]["pointer"] == "/colums" and "did you mean 'columns'?" in p["detail"]
    r = client.post("/v1/inverse-dynamics", json=body([0, 0.01, 0.02], procesing={}, subject={"trunk": {"lenght": 1}}))
    assert r.status_code == 422
    details = {e["pointer"]: e["detail"] for e in r.json()["errors"]}
    assert "did you mean 'processing'?" in details["/procesing"]
    assert "did you mean 'length'?" in details["/subject/trunk/lenght"]
    r = client.post("/v1/inverse-dynamics", json=body([0, 0.01, 0.02], zzz=1))
    assert "unknown field 'zzz': expected one of" in r.json()["errors"][0]["detail"]


@pytest.mark.parametrize(("subject", "pointer", "says"), [
    ({"height": 175}, "/subject/height", "heights are in metres: 175 looks like centimetres; give 1.75"),
    ({"height": 1750}, "/subject/height", "1750 looks like millimetres; give 1.75"),
    ({"mass": 75000}, "/subject/mass", "masses are in kilograms: 75000 looks like grams; give 75"),
    ({"head": {"length": 22}}, "/subject/head/length", "lengths are in metres: 22 looks like centimetres"),
])
def test_a_subject_value_in_the_wrong_unit_says_which_unit_is_meant(client, subject, pointer, says) -> None:
    r = client.post("/v1/inverse-dynamics", json=body([0, 0.01, 0.02], subject=subject))
    assert r.status_code == 422
    err = next(e for e in r.json()["errors"] if e["pointer"] == pointer)
    assert says in err["detail"], err
    # the same in a file's options, and in a JSON file's own settings
    r = upload(client, [("f.csv", kinematics_csv_es())], {"angle_unit": "deg", "subject": subject})
    assert r.status_code == 422 and says in r.json()["detail"]
    data = json.dumps(body([0, 0.01, 0.02, 0.03], subject=subject)).encode()
    p = failed_alone(upload(client, [("b.json", data)], {}))
    assert says in p["errors"][0]["detail"] and p["errors"][0]["file"] == "b.json"


def test_a_partial_marker_set_is_suggested_with_a_note_and_used_so(client) -> None:
    """Both ASIS without PSIS, one tragus: /v1/inspect suggests the landmarks and says what is partial; the
    analysis without a mapping uses the suggestion and carries the same notes."""
    markers = ("LASI", "RASI", "C7", "RTRAG", "VERTEX", "LSHO", "RSHO")
    data = fx.c3d_bytes(fx.movement(duration=3.0), markers=markers, gap=False)
    ins = client.post("/v1/inspect", files=[("files", ("p.c3d", data))]).json()["files"][0]
    suggested = ins["suggested"]
    assert suggested["landmarks"] == {"base": ["LASI", "RASI"], "c7": "C7", "head_joint": "RTRAG", "vertex": "VERTEX"}
    notes = suggested["notes"]
    assert any(n.startswith("base: only the ASIS are there") for n in notes)
    assert any(n.startswith("head_joint: one tragus or ear marker only (RTRAG)") for n in notes)
    out = upload(client, [("p.c3d", data)], {"forward": fx.lab_axes("z")[0].tolist()}).json()["files"][0]
    assert out["status"] == "ok", out
    for n in notes:
        assert n in out["result"]["notes"]
    # one ASIS and one PSIS make a base too
    ins = client.post("/v1/inspect", files=[("files", ("q.c3d", fx.c3d_bytes(
        fx.movement(duration=3.0), markers=("LASI", "RPSI", "C7", "LTRAG", "RTRAG", "VERTEX"), gap=False)))]).json()
    assert ins["files"][0]["suggested"]["landmarks"]["base"] == ["LASI", "RPSI"]


def test_bootstrap_says_what_it_installs_on_a_first_run(tmp_path) -> None:
    """scripts/bootstrap in a copy of the project whose .venv's python is a stand-in that records its calls."""
    (tmp_path / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "bootstrap", tmp_path / "scripts" / "bootstrap")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    bin_ = tmp_path / ".venv" / "bin"
    bin_.mkdir(parents=True)
    stub = bin_ / "python"
    stub.write_text(f"#!/bin/sh\necho \"$@\" >> {tmp_path / 'calls'}\n")
    stub.chmod(0o755)
    env = {**os.environ, "PYTHON": sys.executable}
    first = subprocess.run(["bash", str(tmp_path / "scripts" / "bootstrap"), "test"], capture_output=True, text=True,
                           env=env, timeout=60)
    assert first.returncode == 0, first.stderr
    assert "hns: installing hns with [test] and its dependencies into .venv (first run; about a minute" \
        in first.stderr
    assert "hns: installed in" in first.stderr
    assert "-m pip install --quiet --editable .[test]" in (tmp_path / "calls").read_text()
    again = subprocess.run(["bash", str(tmp_path / "scripts" / "bootstrap"), "test"], capture_output=True, text=True,
                           env=env, timeout=60)
    assert again.returncode == 0 and again.stderr == ""  # nothing to do: silent


@pytest.mark.parametrize("path, hint", [
    ("/v1/files", "did you mean POST /v1/inverse-dynamics/files?"),  # the same last segment
    ("/v1/inverse-dynamics/file", "did you mean POST /v1/inverse-dynamics/files?"),
    ("/v1/inverse-dynamic", "did you mean POST /v1/inverse-dynamics?"),
    ("/formats", "did you mean GET /v1/formats?"),
    ("/v1/modle/urdf", "did you mean GET /v1/model/urdf?"),
    ("/v1", ""),  # nothing near: no guess
])
def test_a_path_that_is_no_endpoint_is_told_the_nearest_one(client, path, hint) -> None:
    r = client.get(path)
    assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"
    detail = r.json()["detail"]
    assert detail == f"no endpoint at {path}: {hint}{' ' if hint else ''}the endpoints are listed at /docs and in " \
                     "/openapi.json", detail
    if hint:  # the endpoint named exists, with that method
        method, named = hint.removeprefix("did you mean ").rstrip("?").split(" ")
        assert method.lower() in client.get("/openapi.json").json()["paths"][named]


@pytest.mark.parametrize("method, path, takes", [("POST", "/livez", "GET"), ("GET", "/v1/inverse-dynamics", "POST"),
                                                 ("DELETE", "/v1/model", "POST")])
def test_a_method_an_endpoint_does_not_take_is_told_the_one_it_does(client, method, path, takes) -> None:
    r = client.request(method, path)
    assert r.status_code == 405 and r.headers["content-type"] == "application/problem+json"
    assert r.json()["detail"] == f"{path} takes {takes}, not {method}"
    assert r.headers["allow"] == takes


def test_a_resource_that_is_not_there_keeps_its_own_detail(client) -> None:
    """Only the router's bare 404 is rewritten: a route's own not-found says what it says."""
    r = client.get("/static/no-such-file.js")
    assert r.status_code == 404 and r.json()["detail"] == "no such file: /static/no-such-file.js"

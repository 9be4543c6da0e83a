"""Motion-capture files in, OpenSim files out, through HTTP.

Noise-free 100 Hz files of one analytic movement (tests/mocap_fixtures.py): a C3D (z up) and a
TRC (y up) of 3-D markers whose sagittal plane is turned 30° from the lab axes, mapped with marker
lists and forward, and a .mot of the three angles: each gives F within 1 % of the closed form,
with the default processing. A .sto answer is what OpenSim reads, and equals the JSON answer.
"""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import opensim
import pytest

from hns_core.dynamics import Chain
from hns_core.subject import Subject
from tests import mocap_fixtures as fx
from tests.readers.c3d_builder import build_c3d
from tests.service.test_files_api import failed_alone, upload

STO = "application/vnd.opensim.sto"
MOV = fx.movement(duration=6.0)


def exact_forces(mov: fx.Movement) -> np.ndarray:
    """The closed form: θ of the fixture and its analytic derivatives (the base walks at constant speed)."""
    t = mov.time
    w = 2 * np.pi * np.array([0.5, 0.8, 1.1])
    amp, phase = np.array([0.15, 0.20, 0.30]), np.array([0.0, 0.5, 1.0])
    th = np.array([0.10, 0.25, 0.05]) + amp * np.sin(w * t[:, None] + phase)
    np.testing.assert_allclose(th, mov.theta, atol=1e-12)  # the fixture's θ, written out again
    thd = amp * w * np.cos(w * t[:, None] + phase)
    thdd = -amp * w ** 2 * np.sin(w * t[:, None] + phase)
    return Chain(Subject.default()).inverse_dynamics(th, thd, thdd).F


CASES = {
    "c3d": ("walk.c3d", lambda: fx.c3d_bytes(MOV),
            {"landmarks": fx.LANDMARKS, "forward": fx.lab_axes("z")[0].tolist()}),
    "trc": ("walk.trc", lambda: fx.trc_bytes(MOV),
            {"landmarks": fx.LANDMARKS, "forward": fx.lab_axes("y")[0].tolist()}),
    "mot": ("walk.mot", lambda: fx.mot_bytes(MOV),
            {"columns": {"theta1": "trunk", "theta2": "neck", "theta3": "head"}}),
}


@pytest.mark.parametrize("kind", list(CASES))
def test_mocap_files_give_the_closed_form_forces_with_defaults(client, kind) -> None:
    name, data, opts = CASES[kind]
    out = upload(client, [(name, data())], opts).json()["files"][0]
    assert out["status"] == "ok", out
    res = out["result"]
    F = np.column_stack([res[f"F{j}"] for j in (1, 2, 3)])
    truth = exact_forces(MOV)
    inner = ~np.asarray(res["kinematics"]["edge"])
    assert inner.sum() > 0.5 * inner.size
    for j in range(3):
        err = np.abs(F[inner, j] - truth[inner, j]).max()
        assert err <= 0.01 * np.abs(truth[:, j]).max(), (kind, j, err)
    if kind != "mot":
        assert res["input"]["source"]["kind"] == "markers"
        assert res["input"]["source"]["landmarks"]["head_joint"] == ["LTRAG", "RTRAG"]
        assert any(n.startswith("forward:") for n in res["notes"])
        assert res["input"]["base"] == "positions"  # mm: the base walks with its markers (at constant speed)


def test_forward_auto_says_how_it_was_found(client) -> None:
    name, data, opts = CASES["c3d"]
    res = upload(client, [(name, data())], {"landmarks": fx.LANDMARKS, "forward": "auto"}).json()["files"][0]
    assert res["status"] == "ok", res
    assert "from the pelvis markers" in res["result"]["input"]["source"]["sagittal"]["forward_from"]
    f = np.array(res["result"]["input"]["source"]["sagittal"]["forward"])
    assert np.degrees(np.arccos(np.clip(f @ fx.lab_axes("z")[0], -1, 1))) < 1.0


def read_sto(text: bytes, tmp_path) -> opensim.TimeSeriesTable:
    path = tmp_path / "answer.sto"
    path.write_bytes(text)
    return opensim.TimeSeriesTable(str(path))


def test_a_single_file_answered_as_opensim_storage_equals_the_json(client, tmp_path) -> None:
    name, data, opts = CASES["trc"]
    js = upload(client, [(name, data())], opts).json()["files"][0]["result"]
    r = upload(client, [(name, data())], opts, accept=STO)
    assert r.status_code == 200 and r.headers["content-type"].startswith(STO)
    head = r.content.split(b"endheader")[0].decode()
    assert head.splitlines()[1:5] == ["version=1", f"nRows={len(js['time'])}", head.splitlines()[3], "inDegrees=no"]
    table = read_sto(r.content, tmp_path)
    labels = list(table.getColumnLabels())
    assert labels[:3] == ["F1", "F2", "F3"] and "moment_lumbosacral_Nm" in labels and "base_force_y_N" in labels
    np.testing.assert_allclose(np.array(table.getIndependentColumn()), js["time"], rtol=1e-12)
    for label, values in (("F1", js["F1"]), ("F3", js["F3"]), ("moment_cervicothoracic_Nm",
                                                               js["joint_moments"]["cervicothoracic"]),
                          ("theta2_ddot_rad_per_s2", js["kinematics"]["theta2_ddot"])):
        col = table.getDependentColumn(label)
        np.testing.assert_allclose([col[i] for i in range(col.size())], values, rtol=1e-12, atol=1e-12)


def test_the_json_endpoint_answers_opensim_storage_too(client, tmp_path) -> None:
    t = MOV.time
    body = {"time": t.tolist(), "angle_unit": "rad", **{f"theta{j + 1}": MOV.theta[:, j].tolist() for j in range(3)}}
    js = client.post("/v1/inverse-dynamics", json=body).json()
    r = client.post("/v1/inverse-dynamics", json=body, headers={"accept": STO})
    assert r.status_code == 200
    table = read_sto(r.content, tmp_path)
    col = table.getDependentColumn("F2")
    np.testing.assert_allclose([col[i] for i in range(col.size())], js["F2"], rtol=1e-12)


def test_a_zip_of_storage_files(client, tmp_path) -> None:
    files = [(CASES[k][0], CASES[k][1]()) for k in ("c3d", "mot")]
    per_file = [{"landmarks": fx.LANDMARKS, "forward": fx.lab_axes("z")[0].tolist()}, CASES["mot"][2]]
    r = upload(client, files, {"table_format": "sto", "per_file": per_file}, accept="application/zip")
    z = zipfile.ZipFile(io.BytesIO(r.content))
    manifest = json.loads(z.read("manifest.json"))["files"]
    assert [m["member"].rsplit(".", 1)[1] for m in manifest] == ["sto", "sto"]
    table = read_sto(z.read(manifest[1]["member"]), tmp_path)
    assert table.getNumRows() == MOV.time.size


def _problem(client, name: str, data: bytes, opts: dict) -> dict:
    return failed_alone(upload(client, [(name, data)], opts))


def test_bad_mocap_input_is_a_problem_with_file_location_and_field(client) -> None:
    # a C3D with no points
    p = _problem(client, "empty.c3d", build_c3d(np.zeros((0, 10, 3))), {})
    assert p["status"] == 422 and p["errors"][0]["file"] == "empty.c3d" and "point" in p["detail"].lower()
    # a truncated C3D: the frame where the data stop
    whole = fx.c3d_bytes(MOV, analog=False)
    p = _problem(client, "cut.c3d", whole[: len(whole) - 5000], {})
    frame = p["errors"][0]["line"]  # for a binary file the line is the frame, and said so
    assert p["status"] == 422 and 0 < frame < MOV.time.size and f"frame {frame} is incomplete" in p["detail"]
    assert p["errors"][0]["line_kind"] == "frame" and p["detail"].startswith(f"cut.c3d, frame {frame}, column data")
    # a TRC whose marker count disagrees with its columns
    trc = fx.trc_bytes(MOV).decode().splitlines()
    trc[2] = trc[2].replace("\t10\tmm", "\t11\tmm")
    p = _problem(client, "bad.trc", ("\n".join(trc) + "\n").encode(), {})
    assert p["errors"][0]["file"] == "bad.trc" and p["errors"][0]["line"] in (3, 4) and "11" in p["detail"], p
    # a .mot without endheader
    mot = fx.mot_bytes(MOV).replace(b"endheader\n", b"")
    p = _problem(client, "bad.mot", mot, {})
    assert p["errors"][0]["file"] == "bad.mot" and "endheader" in p["detail"]
    # a marker list naming an absent marker
    name, data, opts = CASES["c3d"]
    p = _problem(client, name, data(), {**opts, "landmarks": {**fx.LANDMARKS, "head_joint": ["LTRAG", "XTRAG"]}})
    assert p["type"] == "urn:hns:problem:mapping-required" and "XTRAG" in p["detail"]
    assert p["errors"][0]["pointer"] == "/landmarks/head_joint" and p["errors"][0]["parameter"] == "options"
    # a forward vector parallel to up
    p = _problem(client, name, data(), {**opts, "forward": [0.0, 0.01, 1.0]})
    assert p["errors"][0]["pointer"] == "/forward" and p["errors"][0]["file"] == name


def test_forward_for_a_2d_file_is_refused(client) -> None:
    from tests.service.test_files_api import kinovea_trajectory_csv

    data, _ = kinovea_trajectory_csv()
    p = _problem(client, "t.csv", data, {"facing": "left", "forward": "+x"})
    assert p["errors"][0]["pointer"] == "/forward"


def test_a_fault_in_a_c3d_sample_is_located_by_the_files_own_frame_number(client) -> None:
    """C3D has no lines: a sample is its frame, counted as the file counts them (here from 101)."""
    data = fx.c3d_bytes(MOV, first_frame=101)  # LTRAG missing on stored frames 50-54 (0-based)
    opts = {"landmarks": fx.LANDMARKS, "forward": fx.lab_axes("z")[0].tolist(), "processing": {"max_gap_s": 0.02}}
    problem = failed_alone(upload(client, [("walk.c3d", data)], opts))
    first = problem["errors"][0]
    assert (first["line"], first["line_kind"]) == (101 + fx.GAP.start, "frame"), first
    assert problem["detail"].startswith(f"walk.c3d, frame {101 + fx.GAP.start}"), problem["detail"]


def test_a_fault_in_a_sheet_is_located_by_its_row(client) -> None:
    """A spreadsheet has rows, not lines: the problem says "row"."""
    from tests.readers.conftest import make_xlsx

    t = np.arange(40) / 25.0
    data = []
    for k, name in enumerate(("Hip", "C7", "Ear", "Top")):
        data += [["Track"], ["Label:", name], ["Coordinates (x,y: cm; t:time)"], ["x", "y", "t"]]
        for i, ti in enumerate(t):
            gone = name == "Ear" and 10 <= i < 20  # 0.4 s missing: longer than max_gap_s
            cs = round(ti * 100)
            data.append([None if gone else 10.0 + k, None if gone else 50.0 * k + i * 0.1,
                         f"0:00:{cs // 100:02d}:{cs % 100:02d}"])
        data.append([])
    landmarks = {"base": "Hip", "c7": "C7", "head_joint": "Ear", "vertex": "Top"}
    sheet = make_xlsx([(r + 1, cells) for r, cells in enumerate(data)])
    problem = failed_alone(upload(client, [("old.xlsx", sheet)], {"landmarks": landmarks, "facing": "right"}))
    first = problem["errors"][0]
    assert first.get("line_kind") == "row" and " row " in problem["detail"], problem


def _marker_c3d(mov: fx.Movement, **kw) -> bytes:
    """The fixture's markers (mm, z up) through the project's own C3D writer (tests/readers/c3d_builder.py),
    which can write what capture software writes and ezc3d's writer cannot."""
    lab = fx.lab_markers(mov, up="z")
    pts = np.stack([lab[m] for m in fx.MARKERS])
    groups = kw.pop("groups", {})
    groups.setdefault("POINT", {})["LABELS"] = list(fx.MARKERS)
    return build_c3d(pts, groups=groups, rate=100.0, **kw)


def test_real_c3d_quirks_are_read_through_http_as_ezc3d_reads_them(client) -> None:
    """Issue 18, item 9: an empty 80×0 parameter (Vicon Nexus) and counts past the data's end when the data end
    on a whole frame (NDI Optotrak: header 1 to 1149, POINT:FRAMES 1149, 29 frames held) are read, with a note,
    and give the same forces as the same markers written plainly."""
    mov = fx.movement(duration=3.0)
    opts = {"landmarks": fx.LANDMARKS, "forward": fx.lab_axes("z")[0].tolist()}
    plain = upload(client, [("plain.c3d", _marker_c3d(mov))], opts).json()["files"][0]
    assert plain["status"] == "ok", plain
    empty = _marker_c3d(mov, groups={"POINT": {"DESCRIPTIONS": ("text", (80, 0), b"")}})
    n = mov.time.size
    counted = _marker_c3d(mov, groups={"POINT": {"FRAMES": n + 1120}}, header_last=n + 1120)
    data_start = int.from_bytes(counted[16:18], "little")
    counted = counted[: (data_start - 1) * 512 + n * len(fx.MARKERS) * 16]
    r = upload(client, [("nexus.c3d", empty), ("optotrak.c3d", counted)], opts)
    assert r.status_code == 200 and r.json()["failed"] == 0, r.text[:600]
    for out in r.json()["files"]:
        assert out["status"] == "ok", out
        np.testing.assert_allclose(out["result"]["F2"], plain["result"]["F2"], rtol=1e-9, atol=1e-9)
    notes = r.json()["files"][1]["result"]["notes"]
    assert any(f"declares {n + 1120} frames" in x and f"after {n}" in x for x in notes), notes


def test_markerless_segment_poses_give_the_closed_form_forces(client) -> None:
    """Issue 18, item 9: a Theia3D C3D (no points, 4×4 poses of pelvis, torso, neck, head, ...) is suggested a
    segments mapping by /v1/inspect, and mapped with it gives the fixture's θ and the closed-form forces, the
    base walking with the pelvis's origin and forward found from the pelvis's anterior axis."""
    data = fx.theia_c3d_bytes(MOV)
    ins = client.post("/v1/inspect", files=[("files", ("theia.c3d", data))]).json()["files"][0]
    assert ins["status"] == "ok" and ins["kind"] == "segments" and not ins["points"]
    assert [s["label"] for s in ins["segments"]] == list(fx.THEIA_SEGMENTS)
    assert ins["supplies"]["segments"]["possible"] and not ins["supplies"]["landmarks"]["possible"]
    segments = {"theta1": "torso_4X4", "theta2": "neck_4X4", "theta3": "head_4X4", "base": "pelvis_4X4"}
    assert ins["suggested"]["segments"] == segments
    for opts in ({"segments": segments}, {}):  # given, and guessed from the names as suggested
        out = upload(client, [("theia.c3d", data)], opts).json()["files"][0]
        assert out["status"] == "ok", out
        res = out["result"]
        np.testing.assert_allclose(np.column_stack([res["kinematics"][f"theta{j}_raw"] for j in (1, 2, 3)]),
                                   MOV.theta, atol=1e-6)
        F = np.column_stack([res[f"F{j}"] for j in (1, 2, 3)])
        truth = exact_forces(MOV)
        inner = ~np.asarray(res["kinematics"]["edge"])
        for j in range(3):
            assert np.abs(F[inner, j] - truth[inner, j]).max() <= 0.01 * np.abs(truth[:, j]).max()
        source = res["input"]["source"]
        assert source["kind"] == "segments" and source["segments"] == segments
        assert source["guessed"] == (not opts) and res["input"]["base"] == "positions"
        assert source["segment_lengths"]["head"] is None
        np.testing.assert_allclose(source["segment_lengths"]["trunk"], 1000 * MOV.lengths[0], rtol=1e-6)
        assert any("local +y (pelvis_4X4)" in n for n in res["notes"])


@pytest.mark.parametrize(("segments", "pointer", "message"), [
    ({"theta1": "torso_4X4", "theta2": "neck_4X4", "theta3": "skull", "base": "pelvis_4X4"}, "/segments/theta3",
     "'skull' is not a segment"),
    ({"theta1": "torso_4X4", "theta2": "torso_4X4", "theta3": "head_4X4", "base": "pelvis_4X4"},
     "/segments/theta2", "each angle needs its own segment"),
])
def test_a_segments_mapping_that_names_the_wrong_segments_is_a_problem_where_it_is(client, segments, pointer,
                                                                                      message) -> None:
    p = _problem(client, "theia.c3d", fx.theia_c3d_bytes(fx.movement(duration=1.0)), {"segments": segments})
    assert p["status"] == 422 and message in p["detail"], p
    assert p["errors"][0]["pointer"] == pointer and p["errors"][0]["file"] == "theia.c3d"


def test_segments_for_a_marker_file_are_refused(client) -> None:
    p = _problem(client, "walk.c3d", fx.c3d_bytes(fx.movement(duration=1.0)),
                 {"segments": {"theta1": "a", "theta2": "b", "theta3": "c", "base": "d"}})
    assert p["status"] == 422 and "no segment poses" in p["detail"] and p["errors"][0]["pointer"] == "/segments"

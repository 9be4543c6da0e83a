"""Every answer's bytes against the previous main's, for a fixed set of requests (issue 22's check).

Runs the same requests through this checkout's app and through a pinned copy of the baseline's
(``git archive`` of ``--baseline`` into a temporary directory, run in a second process), each
in-process with Starlette's TestClient, and compares the bodies: identical bytes, or else the
largest difference of any number, relative to the largest magnitude of its array (JSON) or
column (CSV). The requests: the JSON endpoint with every processing variant (filters, λ rules,
orders, derivative methods, given derivatives, conventions, units, models, omit, a moving base,
springs, non-uniform and gappy times) as JSON, CSV and OpenSim Storage; the project's example
files and shared/'s Kinovea samples as uploads, answered as JSON and as CSV, each mapped as
``/v1/inspect`` suggests; ``/v1/inspect`` itself; ``/v1/model``.

    .venv/bin/python bench/compare_answers.py [--baseline 9c64aaf] [--list]
"""

from __future__ import annotations

import argparse
import base64
import csv
import io
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "kinovea"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_analysis import BASELINE, unpack_baseline  # noqa: E402


def _motion(n: int, fps: float, seed: int = 3):
    import numpy as np

    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    return t, A * np.sin(w * t[:, None]) + rng.normal(0, 0.2, (n, 3)), A, w


def json_requests() -> list[tuple[str, dict, str]]:
    """(name, body, accept) for POST /v1/inverse-dynamics."""
    import numpy as np

    t, th, A, w = _motion(1000, 100.0)
    base = {"time": t.tolist(), **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}}
    t30, th30, _, _ = _motion(240, 30.0, seed=4)
    video = {"time": np.round(t30, 3).tolist(), **{f"theta{j + 1}": th30[:, j].tolist() for j in range(3)}}
    t240, th240, _, _ = _motion(2400, 240.0, seed=5)
    th240 += 0.3 * np.sin(2 * np.pi * 15 * t240[:, None])  # correlated artifact: block CV decides
    mocap = {"time": t240.tolist(), **{f"theta{j + 1}": th240[:, j].tolist() for j in range(3)}}
    jitter = dict(base, time=(t + np.random.default_rng(6).uniform(-0.003, 0.003, t.size)).tolist())
    gappy = {k: [v for i, v in enumerate(vals) if not 300 <= i < 305] for k, vals in base.items()}  # dropped frames
    given = dict(base, **{f"theta{j + 1}_dot": (A[j] * w[j] * np.cos(w[j] * t)).tolist() for j in range(3)})
    given2 = dict(given, **{f"theta{j + 1}_ddot": (-A[j] * w[j] ** 2 * np.sin(w[j] * t)).tolist() for j in range(3)})
    moving = dict(base, base_x=(0.5 * t).tolist(), base_y=(0.01 * np.sin(4 * t)).tolist())
    moving_acc = dict(base, base_x_ddot=(0.2 * np.sin(3 * t)).tolist(), base_y_ddot=(0.1 * np.cos(2 * t)).tolist())
    p = "processing"
    out = [
        ("default", base, "application/json"),
        ("default as CSV", base, "text/csv"),
        ("default as .sto", base, "application/vnd.opensim.sto"),
        ("video 30 fps, ms times", video, "application/json"),
        ("mocap 240 Hz, correlated artifact", mocap, "application/json"),
        ("gcv", dict(base, **{p: {"whittaker_lambda": "gcv"}}), "application/json"),
        ("gcv, video", dict(video, **{p: {"whittaker_lambda": "gcv"}}), "application/json"),
        ("fixed λ", dict(base, **{p: {"whittaker_lambda": 1e4}}), "application/json"),
        ("whittaker order 2", dict(base, **{p: {"whittaker_order": 2}}), "application/json"),
        ("whittaker order 3", dict(base, **{p: {"whittaker_order": 3}}), "application/json"),
        ("butterworth auto", dict(base, **{p: {"filter": "butterworth"}}), "application/json"),
        ("butterworth 6 Hz", dict(base, **{p: {"filter": "butterworth", "cutoff_hz": 6}}), "application/json"),
        ("filter none", dict(base, **{p: {"filter": "none"}}), "application/json"),
        ("savgol", dict(base, **{p: {"derivative": "savgol"}}), "application/json"),
        ("spline gcv", dict(base, **{p: {"filter": "none", "derivative": "spline"}}), "application/json"),
        ("spline fixed", dict(base, **{p: {"derivative": "spline", "spline_lambda": 1e-6}}), "application/json"),
        ("central 2", dict(base, **{p: {"central_accuracy": 2}}), "application/json"),
        ("jittered times (resampled)", jitter, "application/json"),
        ("dropped frames filled", gappy, "application/json"),
        ("θ̇ given", given, "application/json"),
        ("θ̇ and θ̈ given", given2, "application/json"),
        ("relative, rad", dict(base, convention="relative", angle_unit="rad",
                                **{f"theta{j + 1}": (np.radians(th[:, j]) * 0.5).tolist() for j in range(3)}),
         "application/json"),
        ("linear model", dict(base, model="linear"), "application/json"),
        ("no M, omit components", dict(base, include_mass_matrix=False, omit=["components", "cg_forces"]),
         "application/json"),
        ("moving base (positions)", moving, "application/json"),
        ("moving base (accelerations)", moving_acc, "text/csv"),
        ("subject with springs", dict(base, subject={"height": 1.62, "mass": 58, "stiffness": [900, 900, 900],
                                                      "neck": {"inertia": 0.001}}), "application/json"),
    ]
    # bodies over 256 KiB: parsed on the thread pool, their arrays in pieces (service/jsonarrays.py)
    t_long, th_long, _, _ = _motion(25_000, 100.0, seed=7)
    long = {"time": t_long.tolist(), **{f"theta{j + 1}": th_long[:, j].tolist() for j in range(3)}}
    t5, th5, _, _ = _motion(5000, 100.0, seed=8)
    every = {"time": t5.tolist(), **{f"theta{j + 1}{s}": (th5[:, j] * k).tolist() for j in range(3)
                                     for s, k in (("", 1.0), ("_dot", w[j]), ("_ddot", -w[j] ** 2))},
             "base_x": (0.5 * t5).tolist(), "base_y": (0.01 * np.sin(4 * t5)).tolist()}
    out += [("25,000 frames (a large body)", long, "application/json"),
            ("θ, θ̇, θ̈ and the base given, 5000 frames (a large body)", every, "text/csv")]
    return out


def sample_files() -> list[Path]:
    files = [ROOT / "examples" / "trial_angles.csv", ROOT / "examples" / "trial_points.csv"]
    if SHARED.is_dir():
        files += sorted((SHARED / "synthetic").glob("S*"))
        files += [SHARED / "samples" / n for n in ("k09x_gnuplot_trajectories_pas_camera_01.txt",
                                                     "k08x_msxml_box_jump_with_missing_frames.xml",
                                                     "k0816_kva_complete.kva", "k2024_xlsx_01_01_G1_C.xlsx")]
    return [f for f in files if f.is_file() and f.suffix != ".md"]


def _from_candidates(info: dict) -> dict:
    """A mapping when inspect suggests none: per slot its first unused candidate, else the file's next
    unused point or angle (the answer may then be a refusal: it is compared all the same)."""
    candidates = info.get("candidates") or {}
    spare = [p["label"] for p in info.get("points") or []] or [a["name"] for a in info.get("angles") or []]
    used: list = []
    pick = {}
    for slot, names in candidates.items():
        name = next((x for x in [*names, *spare] if x not in used), None)
        if name is None:
            return {}
        used.append(name)
        pick[slot] = name
    if set(pick) == {"theta1", "theta2", "theta3"}:
        return {"columns": pick}
    if {"base", "c7", "head_joint", "vertex"} <= set(pick):
        return {"landmarks": {k: pick[k] for k in ("base", "c7", "head_joint", "vertex")}}
    return {}


def record() -> list[dict]:
    """Every request's answer, from the app on sys.path (this checkout's or the baseline's)."""
    from fastapi.testclient import TestClient

    from service.app import create_app

    answers = []
    logging.disable(logging.INFO)  # the access log of every request
    with TestClient(create_app()) as client:
        def keep(name: str, r) -> None:
            answers.append({"name": name, "status": r.status_code, "type": r.headers.get("content-type", ""),
                            "body": base64.b64encode(r.content).decode()})

        for name, body, accept in json_requests():
            keep(f"JSON: {name}", client.post("/v1/inverse-dynamics", json=body, headers={"accept": accept}))
        files = sample_files()
        ins = client.post("/v1/inspect", files=[("files", (f.name, f.read_bytes())) for f in files])
        keep("inspect: every sample", ins)
        for f, info in zip(files, ins.json()["files"]):
            options = dict(info.get("suggested") or {}) or _from_candidates(info)
            if not options:
                continue
            if "columns" in options:
                options["angle_unit"] = "deg"
            if "landmarks" in options and "forward" not in options:
                options.setdefault("facing", "right")
            for accept in ("application/json", "text/csv"):
                r = client.post("/v1/inverse-dynamics/files", files=[("files", (f.name, f.read_bytes()))],
                                data={"options": json.dumps(options)}, headers={"accept": accept})
                keep(f"file: {f.name} as {accept.split('/')[1]}", r)
        keep("model", client.post("/v1/model", json={"subject": {"height": 1.62, "mass": 58,
                                                                  "stiffness": [9000, 9000, 9000]}}))
    return answers


# --- comparing ------------------------------------------------------------------------------

def _arrays(x, path: str, out: dict[str, list[float]]) -> None:
    """Numbers of a JSON document by array (path with indices dropped)."""
    if isinstance(x, dict):
        for k, v in x.items():
            _arrays(v, f"{path}/{k}", out)
    elif isinstance(x, list):
        for v in x:
            _arrays(v, path + "[]", out)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        out.setdefault(path, []).append(float(x))


def _numbers(body: bytes, ctype: str) -> dict[str, list[float]] | None:
    out: dict[str, list[float]] = {}
    if "json" in ctype:
        _arrays(json.loads(body), "", out)
        return out
    text = body.decode()
    if "sto" in ctype and "endheader" in text:  # OpenSim Storage: the names row follows its header block
        text = text.split("endheader", 1)[1].lstrip("\r\n")
    rows = [r for r in csv.reader(io.StringIO(text), delimiter="\t" if "sto" in ctype else ",")
            if r and not r[0].startswith("#")]
    names: list[str] = []
    for row in rows:
        for j, cell in enumerate(row):
            try:
                value = float(cell)
                out.setdefault(names[j] if j < len(names) else f"column {j}", []).append(value)
            except ValueError:
                if not out and not names:
                    names = row  # the header row
    return out


def relative_difference(a: dict, b: dict) -> float | str:
    if a["status"] != b["status"]:
        return f"status {a['status']} vs {b['status']}"
    x, y = base64.b64decode(a["body"]), base64.b64decode(b["body"])
    if x == y:
        return 0.0
    na, nb = _numbers(x, a["type"]), _numbers(y, b["type"])
    if na is None or nb is None:
        return "different structure"
    added, gone = sorted(na.keys() - nb.keys()), sorted(nb.keys() - na.keys())
    # arrays (JSON paths, table columns) only one side has are named; the numbers of the others compared
    extra = "".join(f"; {label}: {', '.join(keys[:6])}{' …' if len(keys) > 6 else ''}"
                    for label, keys in (("new", added), ("gone", gone)) if keys)
    worst, where = 0.0, set()
    for k in na.keys() & nb.keys():
        u, v = na[k], nb[k]
        if len(u) != len(v):
            return f"{k}: {len(u)} vs {len(v)} numbers"
        scale = max((abs(t) for t in v if math.isfinite(t)), default=0.0) or 1.0
        for p, q in zip(u, v):
            if p != q and not (math.isnan(p) and math.isnan(q)):
                worst = max(worst, abs(p - q) / scale)
                where.add(k)
    if not worst:
        return ("same numbers, other bytes" if not extra else "the same numbers in every array both have") + extra
    return f"differ: {worst:.2e} relative, in {', '.join(sorted(where))}" + extra


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE)
    ap.add_argument("--record-to", help=argparse.SUPPRESS)  # the baseline's worker writes its answers here
    args = ap.parse_args()
    if args.record_to:
        Path(args.record_to).write_text(json.dumps(record()))
        return
    with tempfile.TemporaryDirectory() as tmp:
        full = unpack_baseline(args.baseline, Path(tmp), parts=("hns_core", "service"))
        out = Path(tmp) / "baseline.json"
        subprocess.run([sys.executable, __file__, "--record-to", str(out)], check=True, cwd=tmp,
                       env={**os.environ, "PYTHONPATH": tmp})
        before = json.loads(out.read_text())
    now = record()
    assert [a["name"] for a in now] == [b["name"] for b in before], "the two sides made different requests"
    print(f"{len(now)} requests, this checkout against hns_core and service of {full[:10]}:")
    same = 0
    for a, b in zip(now, before):
        d = relative_difference(a, b)
        same += d == 0.0
        print(f"  {'identical bytes' if d == 0.0 else d}  {a['name']} ({a['status']})")
    print(f"{same} of {len(now)} answers identical byte for byte")


if __name__ == "__main__":
    main()

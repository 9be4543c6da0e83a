"""Between the HTTP models and hns_core values: no physics here, only names and shapes."""

from __future__ import annotations

from dataclasses import replace
from collections.abc import Sequence
from typing import Any

import numpy as np

from hns_core.angles import suggest_mapping
from hns_core.errors import InputError
from hns_core.kinematics import ProcessingSpec
from hns_core.pipeline import Analysis
from hns_core.recording import Recording
from hns_core.stability import Stability
from hns_core.subject import Subject

from . import __version__
from .encoding import dumps, to_csv
from .problems import Problem
from .schemas import ProcessingIn, SubjectIn

__all__ = ["subject_from", "subject_from_query", "stability_dict", "result_dict", "result_csv",
           "processing_from", "inspection_dict", "MATRIX_UNITS", "RESULT_UNITS"]

MATRIX_UNITS = {"M": "kg·m²", "M0": "kg·m²", "K": "N·m/rad", "K_g": "N·m/rad", "K_s": "N·m/rad"}


def subject_from(spec: SubjectIn | None, *, pointer: str = "/subject") -> Subject:
    """Resolve a subject; core faults get ``pointer`` prefixed so they point into the request."""
    spec = spec or SubjectIn()
    segs = {name: (getattr(spec, name).model_dump() if getattr(spec, name) is not None else None)
            for name in ("trunk", "neck", "head")}
    try:
        return Subject.create(height=spec.height, mass=spec.mass, stiffness=spec.stiffness,
                              gravity=spec.gravity, **segs)
    except InputError as e:
        faults = [replace(f, pointer=pointer + (f.pointer or "")) for f in e.faults]
        raise type(e)(e.detail, faults=faults) from None


def subject_from_query(spec: SubjectIn) -> Subject:
    """As :func:`subject_from`, for subject fields given as query parameters (``trunk_mass``):
    faults name the parameter."""
    try:
        return subject_from(spec, pointer="")
    except InputError as e:
        errors = []
        for f in e.faults:
            parts = (f.pointer or "").strip("/").split("/")
            name = "_".join(parts[:2]) if parts[0] in ("trunk", "neck", "head") else parts[0]
            errors.append({"detail": f.detail, "parameter": name, "in": "query",
                           **({"expected": f.expected} if f.expected else {})})
        raise Problem("invalid-subject", str(e.detail), errors=errors) from None


def stability_dict(st: Stability) -> dict[str, Any]:
    return {
        "stable": st.stable,
        "modes": [{"kind": m.kind, "eigenvalue": m.eigenvalue, "frequency_hz": m.frequency_hz,
                   "growth_rate": m.growth_rate, "shape": list(m.shape)} for m in st.modes],
        "stiffness_eigenvalues": list(st.stiffness_eigenvalues),
        "critical_common_stiffness": st.critical_common_stiffness,
        "critical_scale": st.critical_scale,
    }


# --- inverse dynamics results ----------------------------------------------------------------------

RESULT_UNITS: dict[str, str] = {
    "time": "s", "F1": "N·m", "F2": "N·m", "F3": "N·m", **MATRIX_UNITS,
    "joint_moments": "N·m", "components": "N·m", "cg_forces": "N",
    "kinematics.theta": "rad", "kinematics.theta_dot": "rad/s", "kinematics.theta_ddot": "rad/s²",
    "kinematics.theta_raw": "rad", "subject.height": "m", "subject.mass": "kg", "subject.gravity": "m/s²",
    "subject.stiffness": "N/m", "subject.<segment>.length": "m", "subject.<segment>.mass": "kg",
    "subject.<segment>.com": "m", "subject.<segment>.inertia": "kg·m²", "cg_forces.margin_deg": "deg",
}

JOINTS = ("lumbosacral", "cervicothoracic", "craniocervical")
OMITTABLE = ("joint_moments", "components", "cg_forces", "kinematics")  # in the answer's order


def _forces3(a: Any) -> dict[str, Any]:
    return {"F1": a[:, 0], "F2": a[:, 1], "F3": a[:, 2]}


def result_dict(analysis: Analysis, omit: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON answer for one analysis (numpy arrays inside; encoding.dumps serialises them),
    without the parts named in ``omit``."""
    k, d = analysis.kinematics, analysis.dynamics
    parts: dict[str, Any] = {}
    if "joint_moments" not in omit:
        parts["joint_moments"] = {name: d.joint_moments[:, j] for j, name in enumerate(JOINTS)}
    if "components" not in omit:
        parts["components"] = {"inertial": _forces3(d.inertial), "coriolis": _forces3(d.coriolis),
                               "gravity": _forces3(d.gravity), "spring": _forces3(d.spring)}
    if "cg_forces" not in omit:
        parts["cg_forces"] = {**_forces3(d.cg_force), "singular_frames": int(d.cg_force_singular.any(axis=1).sum()),
                              "margin_deg": d.cg_margin_deg}
    if "kinematics" not in omit:
        kin: dict[str, Any] = {}
        for suffix, arr in (("", k.theta), ("_dot", k.theta_dot), ("_ddot", k.theta_ddot), ("_raw", k.theta_raw)):
            for j in range(3):
                kin[f"theta{j + 1}{suffix}"] = arr[:, j]
        kin["edge"] = k.edge
        kin["interpolated"] = k.interpolated
        parts["kinematics"] = kin
    return {
        "time": k.time,
        **_forces3(d.F),
        "M": d.M,
        "M0": d.M0, "K": d.K, "K_g": d.K_g, "K_s": d.K_s,
        **parts,
        "omitted": [name for name in OMITTABLE if name in omit],
        "model": d.model,
        "input": analysis.input,
        "subject": analysis.chain.subject.as_dict(),
        "processing": k.applied,
        "units": RESULT_UNITS,
        "notes": list(analysis.notes),
        "hns_version": __version__,
    }


def result_csv(analysis: Analysis, *, filename: str | None = None, omit: Sequence[str] = ()) -> bytes:
    """One row per frame, a unit in every column name; subject and processing in # lines. The
    columns of the parts named in ``omit`` are left out (θ, θ̇, θ̈ and raw θ for "kinematics";
    the edge and interpolated flags stay, as they qualify every row)."""
    k, d = analysis.kinematics, analysis.dynamics
    cols: list[tuple[str, Any]] = [("time_s", k.time)]
    if "kinematics" not in omit:
        for j in range(3):
            cols.append((f"theta{j + 1}_rad", k.theta[:, j]))
        for j in range(3):
            cols.append((f"theta{j + 1}_dot_rad_per_s", k.theta_dot[:, j]))
        for j in range(3):
            cols.append((f"theta{j + 1}_ddot_rad_per_s2", k.theta_ddot[:, j]))
        for j in range(3):
            cols.append((f"theta{j + 1}_raw_rad", k.theta_raw[:, j]))
    for j in range(3):
        cols.append((f"F{j + 1}_Nm", d.F[:, j]))
    if "joint_moments" not in omit:
        for j, name in enumerate(JOINTS):
            cols.append((f"moment_{name}_Nm", d.joint_moments[:, j]))
    if "components" not in omit:
        for part in ("inertial", "coriolis", "gravity", "spring"):
            arr = getattr(d, part)
            for j in range(3):
                cols.append((f"F{j + 1}_{part}_Nm", arr[:, j]))
    if "cg_forces" not in omit:
        for j in range(3):
            cols.append((f"Fcg{j + 1}_N", d.cg_force[:, j]))
    if d.M is not None:
        for i in range(3):
            for j in range(3):
                cols.append((f"M{i + 1}{j + 1}_kg_m2", d.M[:, i, j]))
    cols += [("edge", k.edge), ("interpolated", k.interpolated)]
    header = [f"hns {__version__}: head-neck-spine inverse dynamics ({d.model} model)"]
    if filename is not None:
        header.append(f"file: {filename}")
    header += [
        "input: " + dumps(analysis.input).decode(),
        "subject: " + dumps(analysis.chain.subject.as_dict()).decode(),
        "processing: " + dumps(k.applied).decode(),
        "K_Nm_per_rad: " + dumps(d.K).decode(),
        "M0_kg_m2: " + dumps(d.M0).decode(),
    ] + ([f"omitted: {', '.join(name for name in OMITTABLE if name in omit)}"] if omit else []) + [
        f"note: {n}" for n in analysis.notes]
    return to_csv(cols, header)


# --- processing, inspection ----------------------------------------------------------------------

def processing_from(spec: ProcessingIn | None) -> ProcessingSpec:
    """The core's processing spec from the request's; only the fields the caller set are passed,
    so every other field keeps the core's default (and the answer echoes all of them)."""
    given = spec.model_dump(exclude_unset=True) if spec is not None else {}
    return ProcessingSpec(**given)


def inspection_dict(rec: Recording) -> dict[str, Any]:
    """What a file holds, for POST /v1/inspect."""
    t = rec.time[np.isfinite(rec.time)]
    steps = np.diff(np.unique(t))
    rate = float(1.0 / np.median(steps)) if steps.size else None
    return {
        "filename": rec.filename, "status": "ok", "format": rec.format, "format_name": rec.format_name,
        "version": rec.version, "kind": rec.kind, "samples": rec.n_samples,
        "duration_s": float(t.max() - t.min()) if t.size else None,
        "sample_rate_hz": rate, "frame_rate_hz": rec.frame_rate_hz, "time_source": rec.time_source,
        "angles": [{"name": c.name, "column": c.column, "unit": c.unit} for c in rec.angles],
        "points": [{"label": p.label, "obj": p.obj, "key": p.key, "length_unit": p.length_unit, "y_up": p.y_up}
                   for p in rec.points],
        "suggested": suggest_mapping(rec),
        "encoding": rec.encoding, "separator": rec.separator, "decimal": rec.decimal, "notes": list(rec.notes),
    }

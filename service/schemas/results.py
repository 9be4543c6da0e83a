"""The shape of an inverse-dynamics result, for the OpenAPI document (JSON and file endpoints alike).

Answers are built as plain dicts of numpy arrays and serialised by orjson (``service/encoders``)
because large answers must be fast; these models document them, and the tests validate real
answers against them. Examples are short (two or three frames): enough to show shape and units.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

from pydantic import BaseModel, Field, create_model

from hns_core import subject
from hns_core.analysis import ANGLE_UNITS, CONVENTIONS, OMITTABLE
from hns_core.dynamics import MODELS
from hns_core.fields import described_fields

from .common import Matrix3

__all__ = ["out_field", "SegmentOut", "SubjectOut", "Forces3", "Components", "JointMoments", "CGForces",
           "UncertaintyPart", "UncertaintyOut",
           "KinematicsOut", "InputEcho", "InverseDynamicsResult", "AngleUnit", "Convention", "ModelKind",
           "Omittable", "SUBJECT_EXAMPLE", "PROBLEM_EXAMPLE", "M3_EXAMPLE", "K_EXAMPLE"]

AngleUnit = Literal[ANGLE_UNITS]  # type: ignore[valid-type]
Convention = Literal[CONVENTIONS]  # type: ignore[valid-type]
ModelKind = Literal[tuple(MODELS)]  # type: ignore[valid-type]
Omittable = Literal[OMITTABLE]  # type: ignore[valid-type]

M3_EXAMPLE = [[4.6993, 0.2528, 0.2838], [0.2528, 0.0441, 0.0512], [0.2838, 0.0512, 0.0897]]
K_EXAMPLE = [[-122.19, 0.0, 0.0], [0.0, -4.92, 0.0], [0.0, 0.0, -5.52]]
_SERIES_NM = [1.52, 1.61, 1.70]
_SERIES_RAD = [0.0, 0.0017, 0.0035]
_SEGMENT_EXAMPLE = {"length": 0.504, "mass": 37.275, "com": 0.252, "inertia": 0.789}
SUBJECT_EXAMPLE = {"height": 1.75, "mass": 75.0, "gravity": 9.81, "stiffness": [0.0, 0.0, 0.0],
                    "trunk": _SEGMENT_EXAMPLE, "neck": {"length": 0.091, "mass": 1.125, "com": 0.0455,
                                                        "inertia": 0.000776},
                    "head": {"length": 0.2275, "mass": 4.95, "com": 0.11375, "inertia": 0.02562},
                    "sources": {"height": "default", "trunk.mass": "default: 0.497 × body mass"}}
_FORCES_EXAMPLE = {"F1": _SERIES_NM, "F2": [0.11, 0.12, 0.12], "F3": [0.31, 0.33, 0.35]}
PROBLEM_EXAMPLE = {"type": "urn:hns:problem:unreadable-file", "title": "Unreadable file", "status": 422,
                    "detail": "trial.csv, line 17, column 2: expected a number, found 'abc'",
                    "errors": [{"detail": "expected a number, found 'abc'", "file": "trial.csv", "line": 17,
                                "column": 2}]}


def out_field(description: str, example: Any, default: Any = ...) -> Any:
    """A response field with its description (unit included) and one example."""
    return Field(default, description=description, examples=[example])

def _resolved(cls: type, resolved: type, example: dict[str, Any]) -> dict[str, Any]:
    """The answer's fields for the declared options the model resolves (those ``resolved``, the core's
    Subject or Segment, has): a number, a vector or a segment, described as declared (without the
    default, which the answer replaces with the value used)."""
    have = {f.name for f in dataclasses.fields(resolved)}
    out: dict[str, Any] = {}
    for name, (_, meta) in described_fields(cls).items():
        if name not in have or (meta.is_group and meta.kind not in (subject.SegmentOptions, subject.StrengthOptions)):
            continue  # not resolved by the model; subject.sd is echoed as given (below)
        what = meta.description.split(" Default")[0]
        kind: Any = (StrengthOut if meta.kind is subject.StrengthOptions else SegmentOut if meta.is_group
                     else list[float] if meta.kind is tuple else (str | None) if meta.kind is str else float)
        out[name] = (kind, out_field(what, example.get(name, meta.example)))
    return out


class JointStrengthOut(BaseModel):
    """One joint's maximal voluntary moments used for strength_pct, with their sds and sources."""

    flexion: float | None = out_field("Maximal voluntary flexion moment, N·m (null: unknown)", 30.0)
    extension: float | None = out_field("Maximal voluntary extension moment, N·m (null: unknown)", 51.0)
    sd: dict[str, float | None] = out_field("The published sd of each default, N·m (null for a value given)",
                                            {"flexion": 6.0, "extension": 11.0})
    source: dict[str, str] = out_field("Where each value came from: given, or the reference of its default",
                                       {"flexion": "default for males: measured ...; Fice JB ... (2014)"})


class StrengthOut(BaseModel):
    cervicothoracic: JointStrengthOut = out_field("The neck on the trunk (C7/T1)", {"flexion": 30.0})
    lumbosacral: JointStrengthOut = out_field("The trunk on the pelvis (L5/S1)", {"flexion": None})


SegmentOut = create_model("SegmentOut", **_resolved(subject.SegmentOptions, subject.Segment, _SEGMENT_EXAMPLE))
SubjectOut = create_model(
    "SubjectOut", __doc__="The subject actually used: every value resolved, with where it came from.",
    **_resolved(subject.SubjectOptions, subject.Subject, SUBJECT_EXAMPLE),
    sources=(dict[str, str], out_field("For each value: \"given\" or how its default was derived (no unit)",
                                       SUBJECT_EXAMPLE["sources"])),
    sd=(dict[str, Any] | None, out_field("The standard deviations given (subject.sd), shaped like the subject; absent "
                                         "when none were given (the uncertainty's applied.subject says which sd each "
                                         "value carried)", {"height": 0.005}, None)))


class StrengthPct(BaseModel):
    """Each joint moment as a percentage of the maximal voluntary moment in the direction it acts (flexion when
    the moment is positive, extension when negative): 100 |τ| / MVC, per frame; a joint whose strength is not
    known is absent, and a note says so (both joints have defaults: docs/model.md)."""

    cervicothoracic: list[float] | None = out_field("C7/T1, per frame, % of the maximal voluntary moment", [8.7, 8.8],
                                                    None)
    lumbosacral: list[float] | None = out_field("L5/S1, per frame, % of the maximal voluntary moment", [4.1, 4.2],
                                                None)


class Normalisation(BaseModel):
    """The moments' and forces' normalisation to body size (``normalise``)."""

    by: Literal["none", "mass", "mass_height"] = out_field("What they are divided by", "mass_height")
    moment_divisor: float | None = out_field("Every N·m series (F, joint moments, parts of F, their uncertainty) is "
                                             "divided by this: M (kg), or M·g·h (N·m); the uncertainty's subject "
                                             "part (and so its total) is the divided series' own, this divisor's "
                                             "uncertainty included", 1287.5, None)
    moment_unit: str | None = out_field("Their unit then: N·m/kg, or BW·h (dimensionless)", "BW·h", None)
    force_divisor: float | None = out_field("Every N series (base and CG forces) is divided by this: M (kg), or M·g "
                                            "(N)", 735.75, None)
    force_unit: str | None = out_field("Their unit then: N/kg, or BW (dimensionless)", "BW", None)
    mass_kg: float | None = out_field("The body mass used, kg", 75.0, None)
    height_m: float | None = out_field("The body height used, m", 1.75, None)
    gravity_m_per_s2: float | None = out_field("The gravity used, m/s²", 9.81, None)


class Forces3(BaseModel):
    F1: list[float] = out_field("Conjugate to θ1 (trunk), one value per frame, N·m", _FORCES_EXAMPLE["F1"])
    F2: list[float] = out_field("Conjugate to θ2 (neck), one value per frame, N·m", _FORCES_EXAMPLE["F2"])
    F3: list[float] = out_field("Conjugate to θ3 (head), one value per frame, N·m", _FORCES_EXAMPLE["F3"])


class Components(BaseModel):
    """The parts of F; they add up to F frame by frame."""

    inertial: Forces3 = out_field("M(θ) θ̈ (linear model: M0 θ̈), N·m", _FORCES_EXAMPLE)
    coriolis: Forces3 = out_field("Coriolis and centrifugal h(θ, θ̇) (zero in the linear model), N·m", _FORCES_EXAMPLE)
    gravity: Forces3 = out_field("G(θ) = −g (γ1 sin θ1, γ2 sin θ2, γ3 sin θ3) (linear model: K_g θ), N·m",
                                 _FORCES_EXAMPLE)
    spring: Forces3 = out_field("S(θ), the springs (linear model: K_s θ), N·m", _FORCES_EXAMPLE)
    base: Forces3 = out_field("B = γ_j (a_x cos θ_j − a_y sin θ_j), the base's acceleration acting on every mass "
                              "(zero for a fixed base; linear model: γ_j (a_x − a_y θ_j)), N·m", _FORCES_EXAMPLE)


class JointMoments(BaseModel):
    """Net moments at the joints: the torques conjugate to the relative joint angles."""

    lumbosacral: list[float] = out_field("Trunk on the base (hip level), τ1 = F1 + F2 + F3, per frame, N·m", _SERIES_NM)
    cervicothoracic: list[float] = out_field("Neck on the trunk (C7), τ2 = F2 + F3, per frame, N·m", [0.42, 0.45, 0.47])
    craniocervical: list[float] = out_field("Head on the neck, τ3 = F3, per frame, N·m", [0.31, 0.33, 0.35])


class UncertaintyPart(BaseModel):
    """One part of the per-frame standard uncertainty, shaped like the totals."""

    F1: list[float] = out_field("Of F1, per frame, N·m", [0.12, 0.12, 0.13])
    F2: list[float] = out_field("Of F2, per frame, N·m", [0.01, 0.01, 0.01])
    F3: list[float] = out_field("Of F3, per frame, N·m", [0.02, 0.02, 0.02])
    joint_moments: JointMoments | None = out_field("Of the joint moments, per frame, N·m (absent when the joint "
                                                   "moments are omitted)", None, None)


class UncertaintyOut(BaseModel):
    """The per-frame standard uncertainty's parts (the totals are their root-sum-square) and how each was
    obtained."""

    noise: UncertaintyPart = out_field("The measurement noise of the angles (and of the base) through the "
                                       "processing and the linearised dynamics", {"F1": [0.1], "F2": [0.01],
                                                                                 "F3": [0.02]})
    smoothing: UncertaintyPart = out_field("How much F depends on the smoothing choice where the data cannot "
                                           "settle it (zero where the criteria agree)",
                                           {"F1": [0.0], "F2": [0.0], "F3": [0.0]})
    subject: UncertaintyPart = out_field("The subject's values' spread (measured sds, or the between-person "
                                         "spread of the defaults)", {"F1": [2.5], "F2": [0.2], "F3": [0.4]})
    applied: dict[str, Any] = out_field("How each part was obtained: the noise level and correlation per angle, "
                                        "the range of smoothing considered, the parameter sds used with their "
                                        "sources, and what the band includes and excludes",
                                        {"parts": ["noise", "smoothing", "subject"]})


class CGForces(BaseModel):
    """Equivalent horizontal forces at the three centres of gravity, F_cg = solve(Jxᵀ, F)."""

    F1: list[float | None] = out_field("At CG1 (trunk), per frame, N; null where not defined", [2.1, 2.2, None])
    F2: list[float | None] = out_field("At CG2 (neck), per frame, N; null where not defined", [0.4, 0.4, None])
    F3: list[float | None] = out_field("At CG3 (head), per frame, N; null where not defined", [2.7, 2.9, None])
    singular_frames: int = out_field("Frames where a CG force is null because a segment it depends on is within "
                              "margin_deg of horizontal (count)", 1)
    margin_deg: float = out_field("The margin used, degrees", 5.0)


class KinematicsOut(BaseModel):
    """The kinematics the forces were computed from, in SI units (absolute angles, rad)."""

    theta1: list[float] = out_field("Trunk angle, smoothed, rad", _SERIES_RAD)
    theta2: list[float] = out_field("Neck angle, smoothed, rad", _SERIES_RAD)
    theta3: list[float] = out_field("Head angle, smoothed, rad", _SERIES_RAD)
    theta1_dot: list[float] = out_field("Trunk angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta2_dot: list[float] = out_field("Neck angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta3_dot: list[float] = out_field("Head angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta1_ddot: list[float] = out_field("Trunk angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta2_ddot: list[float] = out_field("Neck angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta3_ddot: list[float] = out_field("Head angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta1_raw: list[float] = out_field("Trunk angle on the output time base, before smoothing, rad", _SERIES_RAD)
    theta2_raw: list[float] = out_field("Neck angle on the output time base, before smoothing, rad", _SERIES_RAD)
    theta3_raw: list[float] = out_field("Head angle on the output time base, before smoothing, rad", _SERIES_RAD)
    edge: list[bool] = out_field("Frames whose derivative estimates are unreliable (ends of the record; no unit)",
                          [True, False, False])
    interpolated: list[bool] = out_field("Frames where an angle was filled by interpolation (gaps, resampling; no "
                                         "unit)", [False, False, False])
    base_x: list[float] | None = out_field("When the base moves: its forward position, smoothed, m", None, None)
    base_y: list[float] | None = out_field("When the base moves: its upward position, smoothed, m", None, None)
    base_x_dot: list[float] | None = out_field("The base's forward velocity, m/s", None, None)
    base_y_dot: list[float] | None = out_field("The base's upward velocity, m/s", None, None)
    base_x_ddot: list[float] | None = out_field("The base's forward acceleration used, m/s²", None, None)
    base_y_ddot: list[float] | None = out_field("The base's upward acceleration used, m/s²", None, None)
    base_x_raw: list[float] | None = out_field("The base's forward position before smoothing, m", None, None)
    base_y_raw: list[float] | None = out_field("The base's upward position before smoothing, m", None, None)


class InputEcho(BaseModel):
    """The input as the analysis received it (`source` says, for files, which columns or points were
    used and the unit each was read in)."""

    angle_unit: AngleUnit | None = out_field("Unit of the angles received: the one given or stated by the file; "
                                             "rad for angles computed from tracked points; null when a file's "
                                             "three columns differ (source says each)", "deg")
    angle_unit_from: Literal["given", "default", "file", "file and given", "computed"] = out_field(
        "Where the unit came from: given (angle_unit), default (not given: degrees, and a note when every angle "
        "lies within ±2π), file (stated by it), file and given (a file's columns, some of each), computed "
        "(angles from tracked points or markers)", "given")
    convention: Convention = out_field("Convention of the angles received", "absolute")
    frames: int = out_field("Samples received (count)", 1000)
    derivatives: Literal["given", "estimated"] = out_field("Whether θ̇ and θ̈ were given or estimated", "estimated")
    base: Literal["positions", "accelerations"] | None = out_field(
        "How the base of the trunk moved, when it did: its positions (given, or a file's base landmark; smoothed and "
        "differentiated) or its accelerations (given); absent for a fixed base", None, None)
    source: dict[str, Any] | None = out_field("For files: the file, its format, and which columns or tracked points "
                                       "became θ1..θ3 (with units, facing, y orientation)",
                                       {"file": "trial.csv", "kind": "columns", "format": "generic-csv"}, None)


class InverseDynamicsResult(BaseModel):
    """Generalized forces with everything needed to trust them."""

    time: list[float] = out_field("Output time base (uniform), s", [0.0, 0.01, 0.02])
    F1: list[float] = out_field("Generalized force conjugate to θ1 (trunk), per frame, N·m", _FORCES_EXAMPLE["F1"])
    F2: list[float] = out_field("Generalized force conjugate to θ2 (neck), per frame, N·m", _FORCES_EXAMPLE["F2"])
    F3: list[float] = out_field("Generalized force conjugate to θ3 (head), per frame, N·m", _FORCES_EXAMPLE["F3"])
    F1_sd: list[float] | None = out_field("Standard uncertainty of F1 per frame, N·m: the root-sum-square of the "
                                          "noise, smoothing and subject parts in `uncertainty` (absent when "
                                          "omitted); F ± 1.96 sd holds the true F in about 95 % of frames if the "
                                          "model is right", [0.31, 0.31, 0.32], None)
    F2_sd: list[float] | None = out_field("Standard uncertainty of F2 per frame, N·m", [0.02, 0.02, 0.02], None)
    F3_sd: list[float] | None = out_field("Standard uncertainty of F3 per frame, N·m", [0.04, 0.04, 0.04], None)
    M: list[Matrix3] | None = out_field("Mass matrix per frame, absolute coordinates, kg·m² (null when "
                                 "include_mass_matrix is false)", [M3_EXAMPLE])
    M0: Matrix3 = out_field("Mass matrix at upright, kg·m²", M3_EXAMPLE)
    K: Matrix3 = out_field("Stiffness at upright, K = K_g + K_s, N·m/rad", K_EXAMPLE)
    K_g: Matrix3 = out_field("Gravity part of K (negative definite), N·m/rad", K_EXAMPLE)
    K_s: Matrix3 = out_field("Spring part of K, N·m/rad", [[0.0] * 3] * 3)
    base_force_x: list[float] = out_field("Forward force the body below exerts on the trunk at its base, lab axes, "
                                          "per frame, N (with a fixed base, the support force)", [0.5, 0.4, 0.6])
    base_force_y: list[float] = out_field("Upward force at the base, lab axes, per frame, N", [640.2, 640.9, 641.3])
    joint_moments: JointMoments | None = out_field("Net joint moments, N·m (absent when omitted)",
                                            {"lumbosacral": _SERIES_NM, "cervicothoracic": [0.42, 0.45, 0.47],
                                             "craniocervical": [0.31, 0.33, 0.35]}, None)
    joint_moments_sd: JointMoments | None = out_field("Standard uncertainty of the joint moments per frame, N·m "
                                                      "(absent when omitted)",
                                                      {"lumbosacral": [0.4, 0.4, 0.4],
                                                       "cervicothoracic": [0.05, 0.05, 0.05],
                                                       "craniocervical": [0.04, 0.04, 0.04]}, None)
    uncertainty: UncertaintyOut | None = out_field("The uncertainty's parts and how each was obtained (absent when "
                                                   "omitted)", {"noise": {"F1": [0.1], "F2": [0.01], "F3": [0.02]},
                                                                "smoothing": {"F1": [0.0], "F2": [0.0], "F3": [0.0]},
                                                                "subject": {"F1": [2.5], "F2": [0.2], "F3": [0.4]},
                                                                "applied": {"parts": ["noise", "smoothing",
                                                                                      "subject"]}}, None)
    strength_pct: StrengthPct | None = out_field(
        "Joint moments as % of the maximal voluntary moment in the direction each acts (subject.strength, "
        "subject.sex; absent when joint_moments are omitted)", {"cervicothoracic": [8.7, 8.8]}, None)
    strength_pct_sd: StrengthPct | None = out_field(
        "Standard uncertainty of strength_pct per frame, % of the maximal voluntary moment, to first order: "
        "(100/S)² Var(τ) + (100 |τ|/S²)² Var(S), τ's the joint moment's total uncertainty (joint_moments_sd, N·m) "
        "and S's the strength's published between-person sd (0 for a given strength), taken as independent "
        "(absent where strength_pct is, and when the uncertainty is omitted)", {"cervicothoracic": [1.9, 1.9]}, None)
    components: Components | None = out_field("The split of F into inertial, Coriolis, gravity and spring parts, N·m "
                                       "(absent when omitted)",
                                       {"inertial": _FORCES_EXAMPLE, "coriolis": _FORCES_EXAMPLE,
                                        "gravity": _FORCES_EXAMPLE, "spring": _FORCES_EXAMPLE}, None)
    cg_forces: CGForces | None = out_field("Equivalent horizontal forces at the centres of gravity, N (absent when "
                                    "omitted)", {"F1": [2.1, 2.2], "F2": [0.4, 0.4], "F3": [2.7, 2.9],
                                                 "singular_frames": 0, "margin_deg": 5.0}, None)
    kinematics: KinematicsOut | None = out_field("θ, θ̇, θ̈ used (rad, rad/s, rad/s²), the raw angles, and frame flags "
                                          "(absent when omitted)",
                                          {"theta1": _SERIES_RAD, "edge": [True, False, False]}, None)
    omitted: list[Omittable] = out_field("The parts left out at the request's `omit`", [])
    model: ModelKind = out_field("The model used", "nonlinear")
    input: InputEcho = out_field("The input as received", {"angle_unit": "deg", "convention": "absolute",
                                                    "frames": 3, "derivatives": "estimated"})
    subject: SubjectOut = out_field("The subject used, every value resolved", SUBJECT_EXAMPLE)
    processing: dict[str, Any] = out_field("The processing actually applied, every default resolved, enough to "
                                    "reproduce the run (see docs/processing.md)",
                                    {"spec": {"filter": "whittaker"}, "time": {"sample_rate_hz": 100.0}})
    normalisation: Normalisation = out_field("How the moments and forces are normalised to body size (the request's "
                                             "`normalise`): by \"none\", \"mass\" or \"mass_height\", with the "
                                             "divisors and the units they give", {"by": "none"})
    units: dict[str, str] = out_field("Unit of every numeric field (the normalised ones' when `normalise` is set)",
                                      {"F1": "N·m", "time": "s"})
    notes: list[str] = out_field("What the service decided or noticed, in plain words",
                          ["the first and last 4 frame(s) (0.04 s) are flagged as edge frames"])
    hns_version: str = out_field("Version of hns that computed this", "0.1.0")

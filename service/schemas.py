"""Request and response models: the HTTP contract, with a unit and an example on every field.

Requests are validated by these models. Responses are built as plain dicts of numpy arrays
and serialised with orjson (see ``service/encoding.py``) because large answers must be
fast; the response models below document them in the OpenAPI document, and the tests
validate real answers against them.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from hns_core.kinematics import ProcessingSpec
from hns_core.subject import LIMITS

__all__ = [
    "SegmentIn", "SubjectIn", "ProcessingIn", "InverseDynamicsRequest", "FileOptions", "FileOverride",
    "SubjectOut", "ModelRequest", "ModelResponse", "InverseDynamicsResult", "BatchResult",
    "InspectResult", "Problem", "Version", "Health",
]

#: Time units a reader accepts for a unitless time column (hns_core.readers.series.parse_time_unit).
#: Empty means "not given" (HTML forms send empty fields).
TIME_UNIT_PATTERN = r"^(s|ms|us|min/100|hour/10000|frames@[0-9]+(\.[0-9]+)?)?$"

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


def _in(kind: str) -> Any:
    """A float within the core's accepted range for ``kind`` (hns_core.subject.LIMITS)."""
    lim = LIMITS[kind]
    low = {"ge": lim.low} if lim.low_inclusive else {"gt": lim.low}
    return Annotated[float, Field(le=lim.high, allow_inf_nan=False, **low)]
Matrix3 = Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                    Field(min_length=3, max_length=3)]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


# --- subject ----------------------------------------------------------------------------------

class SegmentIn(_In):
    """Overrides for one segment; every field is optional and defaults from height and mass."""

    length: _in("length") | None = Field(None, description="Segment length, proximal joint to distal joint "
                                    "(head: to the vertex), in m. Default: 0.288 H (trunk), 0.052 H (neck), "
                                    "0.130 H (head).", examples=[0.504])
    mass: _in("segment_mass") | None = Field(None, description="Segment mass in kg. Default: 0.497 M (trunk), "
                                  "0.015 M (neck), 0.066 M (head).", examples=[37.275])
    com: _in("com") | None = Field(None, description="Distance of the centre of gravity from the segment's "
                                 "proximal joint, in m; must be less than the length. Default: half the length.",
                                 examples=[0.252])
    inertia: _in("inertia") | None = Field(None, description="Moment of inertia about the segment's own centre of "
                                        "gravity for sagittal rotation, in kg·m². Default: m L²/12 (trunk, neck: "
                                        "uniform rods), m L²/10 (head: sphere of radius L/2).", examples=[0.789])


class SubjectIn(_In):
    """The subject. Every field is optional: the defaults are the paper's anthropometry for
    a 1.75 m, 75 kg subject without springs."""

    height: _in("height") | None = Field(None, description="Body height in m. Default 1.75 m.", examples=[1.75])
    mass: _in("mass") | None = Field(None, description="Body mass in kg. Default 75 kg.", examples=[75.0])
    stiffness: Annotated[list[_in("stiffness")], Field(min_length=3, max_length=3)] | None = Field(
        None, description="[k1, k2, k3]: stiffness of each of the two identical springs per element, in N/m "
        "(trunk, neck, head). Default [0, 0, 0]: no springs.", examples=[[0.0, 0.0, 0.0]])
    gravity: _in("gravity") | None = Field(None, description="Gravitational acceleration in m/s² (acting "
                                        "downward). Default 9.81 m/s².", examples=[9.81])
    trunk: SegmentIn | None = Field(None, description="Overrides for the trunk (segment 1, base at hip level to "
                                    "C7); lengths in m, masses in kg, inertia in kg·m².", examples=[{"mass": 36.0}])
    neck: SegmentIn | None = Field(None, description="Overrides for the neck (segment 2, C7 to the head–neck "
                                   "joint); lengths in m, masses in kg, inertia in kg·m².", examples=[{"length": 0.1}])
    head: SegmentIn | None = Field(None, description="Overrides for the head (segment 3, head–neck joint to "
                                   "vertex); lengths in m, masses in kg, inertia in kg·m².",
                                   examples=[{"mass": 4.8, "com": 0.1}])


# --- processing ---------------------------------------------------------------------------------

_P = ProcessingSpec()  # the core's defaults: the single source of every default below
Auto = Literal["auto"]
GCV = Literal["gcv"]
BlockCV = Literal["block_cv"]


class ProcessingIn(_In):
    """How angles become angular velocities and accelerations. Leave out a field to get its
    default (shown here); the answer's ``processing`` echoes every value used and what was
    resolved from the data (sample rate, cutoffs, smoothing, edge frames). See docs/processing.md."""

    sample_rate_hz: Annotated[float, Field(gt=0)] | Auto = Field(
        _P.sample_rate_hz, description="Output sample rate in Hz, or \"auto\": detected from the times.",
        examples=["auto"])
    snap_tolerance_s: Annotated[float, Field(ge=0)] | Auto = Field(
        _P.snap_tolerance_s, description="How far a time (s) may lie from a uniform grid and still be snapped "
        "to it (Kinovea rounds times to 1 ms); \"auto\": from the resolution the times are written with.",
        examples=["auto"])
    resample: Literal["auto", "never", "always"] = Field(
        _P.resample, description="\"auto\": snap times that fit a uniform grid, resample others; \"never\": "
        "refuse non-uniform times; \"always\": interpolate onto the grid.", examples=["auto"])
    interpolation: Literal["cubic", "linear", "pchip"] = Field(
        _P.interpolation, description="How gaps are filled and times resampled.", examples=["cubic"])
    max_gap_s: Annotated[float, Field(ge=0)] = Field(
        _P.max_gap_s, description="Longest run of missing samples that is interpolated, in s; longer gaps "
        "are refused with their location.", examples=[0.1])
    filter: Literal["whittaker", "butterworth", "none"] = Field(
        _P.filter, description="Smoothing before differentiation: a Whittaker smoother with its smoothing "
        "chosen from the data (the discrete counterpart of a smoothing spline), a zero-lag Butterworth, or none.",
        examples=["whittaker"])
    cutoff_hz: Annotated[float, Field(gt=0)] | Auto = Field(
        _P.cutoff_hz, description="Butterworth cutoff of the whole zero-lag filter in Hz (below Nyquist), or "
        "\"auto\": by residual analysis, per angle.", examples=["auto"])
    filter_order: Annotated[int, Field(ge=1, le=8)] = Field(
        _P.filter_order, description="Butterworth order of each pass (run forward and backward).", examples=[2])
    winter_correction: bool = Field(
        _P.winter_correction, description="Design each Butterworth pass so that the two passes together have "
        "their −3 dB point at cutoff_hz (Winter).", examples=[True])
    pad_s: Annotated[float, Field(ge=0)] | Auto = Field(
        _P.pad_s, description="Odd-reflection padding at each end before Butterworth filtering, s; \"auto\": "
        "two periods of the cutoff.", examples=["auto"])
    whittaker_order: Literal[2, 3, 4] = Field(
        _P.whittaker_order, description="Order of the difference the Whittaker smoother penalises (2 cubic, "
        "3 quintic, 4 septic spline equivalent).", examples=[4])
    whittaker_lambda: Annotated[float, Field(gt=0)] | BlockCV | GCV = Field(
        _P.whittaker_lambda, description="Whittaker smoothing λ (dimensionless, > 0), or chosen per angle: "
        "\"block_cv\" (default): the larger λ of generalized and block cross-validation's, robust to noise "
        "correlated over less than cv_block_s (motion-capture marker noise, soft-tissue wobble); \"gcv\": "
        "generalized cross-validation alone, which assumes white noise (the default before block_cv).",
        examples=["block_cv"])
    cv_block_s: Annotated[float, Field(ge=0)] = Field(
        _P.cv_block_s, description="Block cross-validation: half-width in s (≥ 0) of the block of frames left "
        "out around each predicted frame, rounded down to whole frames (at least 1); 0: leave-one-out. Used only with "
        "whittaker_lambda \"block_cv\".", examples=[0.05])
    derivative: Literal["central", "savgol", "spline"] = Field(
        _P.derivative, description="How θ̇ and θ̈ are computed from the smoothed angles.", examples=["central"])
    central_accuracy: Literal[2, 4] = Field(
        _P.central_accuracy, description="Order of accuracy of the central differences (4: 5-point).",
        examples=[4])
    savgol_window_s: Annotated[float, Field(gt=0)] = Field(
        _P.savgol_window_s, description="Savitzky–Golay window, s (rounded to an odd number of frames).",
        examples=[0.6])
    savgol_polyorder: Annotated[int, Field(ge=2, le=12)] = Field(
        _P.savgol_polyorder, description="Savitzky–Golay polynomial order.", examples=[6])
    spline_lambda: Annotated[float, Field(gt=0)] | GCV = Field(
        _P.spline_lambda, description="Cubic smoothing spline λ (s³), or \"gcv\".", examples=["gcv"])
    edge_s: Annotated[float, Field(ge=0)] | Auto = Field(
        _P.edge_s, description="Frames this close to either end (s) are flagged `edge`; \"auto\": the reach "
        "of the smoother's end effects.", examples=["auto"])
    auto_max_frames: Annotated[int, Field(ge=100, le=10_000_000)] = Field(
        _P.auto_max_frames, description="GCV, block cross-validation and residual analysis look at most at "
        "this many frames (in 4 windows), so long recordings stay fast.", examples=[20000])


# --- inverse dynamics -----------------------------------------------------------------------------

AngleUnit = Literal["deg", "rad"]
Omittable = Literal["joint_moments", "components", "cg_forces", "kinematics"]
Convention = Literal["absolute", "relative"]
ModelKind = Literal["nonlinear", "linear"]


class _Settings(_In):
    """Options shared by the JSON and the file endpoints."""

    angle_unit: AngleUnit = Field("deg", description="Unit of the angles (and of their derivatives, per s and "
                                  "per s²): \"deg\" or \"rad\".", examples=["deg"])
    convention: Convention = Field("absolute", description="\"absolute\": segment angles from the upward "
                                   "vertical, positive tipping forward (the paper's θ). \"relative\": joint angles "
                                   "φ1 = θ1, φ2 = θ2 − θ1, φ3 = θ3 − θ2.", examples=["absolute"])
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject (SI units); defaults for "
                               "every field.", examples=[{"height": 1.75, "mass": 75.0}])
    processing: ProcessingIn = Field(default_factory=ProcessingIn,
                                     description="Filtering and differentiation; defaults are echoed.",
                                     examples=[{"filter": "whittaker", "derivative": "central"}])
    model: ModelKind = Field("nonlinear", description="\"nonlinear\": exact (Pinocchio RNEA plus springs). "
                             "\"linear\": the paper's small-angle equations M0 θ̈ + K θ, corrected.",
                             examples=["nonlinear"])
    include_mass_matrix: bool = Field(True, description="Return M, one 3×3 matrix per frame.", examples=[True])
    omit: list[Omittable] = Field(default_factory=list, description="Parts of the answer to leave out, for "
                                  "clients that need only some (a smaller answer is faster to encode and send): "
                                  "any of joint_moments, components, cg_forces, kinematics. Default: none; the "
                                  "answer's `omitted` lists what was left out.", examples=[["components", "kinematics"]])
    cg_margin_deg: float = Field(5.0, ge=0, lt=90, allow_inf_nan=False,
                                 description="CG forces are not computed (null) where a segment they depend "
                                 "on is within this many degrees of horizontal, where they do not exist.",
                                 examples=[5.0])


Series = Annotated[list[Finite], Field(min_length=1)]


class InverseDynamicsRequest(_Settings):
    """Angle trajectories in, generalized forces out."""

    time: Series = Field(description="Sample times in s, strictly increasing.", examples=[[0.0, 0.01, 0.02]])
    theta1: Series = Field(description="Trunk angle per sample, in angle_unit.", examples=[[0.0, 0.1, 0.2]])
    theta2: Series = Field(description="Neck angle per sample, in angle_unit.", examples=[[0.0, 0.5, 1.0]])
    theta3: Series = Field(description="Head angle per sample, in angle_unit.", examples=[[0.0, 1.0, 2.0]])
    theta1_dot: Series | None = Field(None, description="Trunk angular velocity, angle_unit per s. When the "
                                      "velocities (and accelerations) are given they are used as is.", examples=[None])
    theta2_dot: Series | None = Field(None, description="Neck angular velocity, angle_unit per s.", examples=[None])
    theta3_dot: Series | None = Field(None, description="Head angular velocity, angle_unit per s.", examples=[None])
    theta1_ddot: Series | None = Field(None, description="Trunk angular acceleration, angle_unit per s².",
                                       examples=[None])
    theta2_ddot: Series | None = Field(None, description="Neck angular acceleration, angle_unit per s².",
                                       examples=[None])
    theta3_ddot: Series | None = Field(None, description="Head angular acceleration, angle_unit per s².",
                                       examples=[None])


class FileOptions(_Settings):
    """The ``options`` field of the file endpoint: the JSON body's settings minus the arrays,
    plus how to find θ1..θ3 in the files."""

    columns: dict[Literal["theta1", "theta2", "theta3"], str | int] | None = Field(
        None, description="For angle files: which column is θ1, θ2, θ3 (header text, or 1-based column number).",
        examples=[{"theta1": "Trunk", "theta2": "Neck", "theta3": "Head"}])
    landmarks: dict[Literal["base", "c7", "head_joint", "vertex"], str] | None = Field(
        None, description="For position files: the tracked point for each landmark: base of the trunk (hip or "
        "lumbosacral level), C7, the head–neck joint (e.g. tragus or C1) and the top of the head.",
        examples=[{"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}])
    facing: Literal["left", "right"] | None = Field(
        None, description="For position files: the direction the subject faces in the image.", examples=["right"])
    time_unit: Annotated[str, Field(pattern=TIME_UNIT_PATTERN)] | None = Field(
        None, description="Unit of a unitless time column, when the file does not say (Kinovea's Trajectory "
        "CSV writes a bare \"Time\"): s, ms, us, min/100, hour/10000, or frames@<rate> (frames at <rate> "
        "per second, e.g. frames@30). Without it the unit is inferred from the time step and the answer says so.",
        examples=["ms"])
    angle_unit: AngleUnit | None = Field(  # type: ignore[assignment]
        None, description="Unit of angle columns whose file does not state it (Kinovea's kinematics CSV does "
        "not): \"deg\" or \"rad\". Required for such files: a unit is never guessed. Must agree with a unit the "
        "file states. Not used for tracked points.", examples=["deg"])

    per_file: list[FileOverride | None] | None = Field(
        None, description="Settings for individual files of a batch, one entry per uploaded file in upload "
        "order (null or {} for a file that uses the shared settings). Each field an entry gives replaces the "
        "shared one for that file only (a field left out or null keeps the shared value); subject and processing "
        "are replaced whole. Its length must equal the number of files. For batches whose files "
        "were tracked with different names, in different units, or of different subjects.",
        examples=[[None, {"columns": {"theta1": "Trunk", "theta2": "Cou", "theta3": "Tete"},
                          "subject": {"height": 1.62, "mass": 58.0}}]])


class FileOverride(_In):
    """One file's own settings within a batch (``FileOptions.per_file``): any of the shared settings;
    a field left out keeps the shared value."""

    angle_unit: AngleUnit | None = Field(None, description="As FileOptions.angle_unit.", examples=["rad"])
    convention: Convention | None = Field(None, description="As FileOptions.convention.", examples=["relative"])
    subject: SubjectIn | None = Field(None, description="This file's subject, replacing the shared one whole "
                                      "(SI units; defaults for every field left out).",
                                      examples=[{"height": 1.62, "mass": 58.0}])
    processing: ProcessingIn | None = Field(None, description="This file's processing, replacing the shared one "
                                            "whole.", examples=[{"sample_rate_hz": 50.0}])
    model: ModelKind | None = Field(None, description="As FileOptions.model.", examples=["linear"])
    include_mass_matrix: bool | None = Field(None, description="As FileOptions.include_mass_matrix.",
                                             examples=[False])
    cg_margin_deg: float | None = Field(None, ge=0, lt=90, allow_inf_nan=False,
                                        description="As FileOptions.cg_margin_deg, degrees.", examples=[10.0])
    omit: list[Omittable] | None = Field(None, description="As FileOptions.omit.", examples=[["kinematics"]])
    columns: dict[Literal["theta1", "theta2", "theta3"], str | int] | None = Field(
        None, description="As FileOptions.columns.", examples=[{"theta1": "Trunk", "theta2": "Neck", "theta3": "Head"}])
    landmarks: dict[Literal["base", "c7", "head_joint", "vertex"], str] | None = Field(
        None, description="As FileOptions.landmarks.",
        examples=[{"base": "Hip", "c7": "C7", "head_joint": "Tragus", "vertex": "Vertex"}])
    facing: Literal["left", "right"] | None = Field(None, description="As FileOptions.facing.", examples=["left"])
    time_unit: Annotated[str, Field(pattern=TIME_UNIT_PATTERN)] | None = Field(
        None, description="As FileOptions.time_unit.", examples=["ms"])

    def given(self) -> set[str]:
        """The fields this entry sets (null counts as left out)."""
        return {name for name in self.model_fields_set if getattr(self, name) is not None}

    def applied_to(self, shared: FileOptions) -> FileOptions:
        """The shared options with this file's fields in their place."""
        return shared.model_copy(update={**{name: getattr(self, name) for name in self.given()}, "per_file": None})


# --- responses ------------------------------------------------------------------------------------
# Examples are short (two or three frames): enough to show shape and units.

_M3_EXAMPLE = [[4.6993, 0.2528, 0.2838], [0.2528, 0.0441, 0.0512], [0.2838, 0.0512, 0.0897]]
_K_EXAMPLE = [[-122.19, 0.0, 0.0], [0.0, -4.92, 0.0], [0.0, 0.0, -5.52]]
_SERIES_NM = [1.52, 1.61, 1.70]
_SERIES_RAD = [0.0, 0.0017, 0.0035]
_SEGMENT_EXAMPLE = {"length": 0.504, "mass": 37.275, "com": 0.252, "inertia": 0.789}
_SUBJECT_EXAMPLE = {"height": 1.75, "mass": 75.0, "gravity": 9.81, "stiffness": [0.0, 0.0, 0.0],
                    "trunk": _SEGMENT_EXAMPLE, "neck": {"length": 0.091, "mass": 1.125, "com": 0.0455,
                                                        "inertia": 0.000776},
                    "head": {"length": 0.2275, "mass": 4.95, "com": 0.11375, "inertia": 0.02562},
                    "sources": {"height": "default", "trunk.mass": "default: 0.497 × body mass"}}
_FORCES_EXAMPLE = {"F1": _SERIES_NM, "F2": [0.11, 0.12, 0.12], "F3": [0.31, 0.33, 0.35]}
_PROBLEM_EXAMPLE = {"type": "urn:hns:problem:unreadable-file", "title": "Unreadable file", "status": 422,
                    "detail": "trial.csv, line 17, column 2: expected a number, found 'abc'",
                    "errors": [{"detail": "expected a number, found 'abc'", "file": "trial.csv", "line": 17,
                                "column": 2}]}


def _f(description: str, example: Any, default: Any = ...) -> Any:
    """A response field with its description (unit included) and one example."""
    return Field(default, description=description, examples=[example])


class SegmentOut(BaseModel):
    length: float = _f("Proximal to distal joint (head: to the vertex), m", 0.504)
    mass: float = _f("kg", 37.275)
    com: float = _f("Distance of the centre of gravity from the proximal joint, m", 0.252)
    inertia: float = _f("Moment of inertia about the centre of gravity (sagittal rotation), kg·m²", 0.789)


class SubjectOut(BaseModel):
    """The subject actually used: every value resolved, with where it came from."""

    height: float = _f("Body height, m", 1.75)
    mass: float = _f("Body mass, kg", 75.0)
    gravity: float = _f("Gravitational acceleration, m/s²", 9.81)
    stiffness: list[float] = _f("[k1, k2, k3], each of the two springs per element, N/m", [0.0, 0.0, 0.0])
    trunk: SegmentOut = _f("Segment 1: base at hip level to C7", _SEGMENT_EXAMPLE)
    neck: SegmentOut = _f("Segment 2: C7 to the head–neck joint", _SUBJECT_EXAMPLE["neck"])
    head: SegmentOut = _f("Segment 3: head–neck joint to the vertex", _SUBJECT_EXAMPLE["head"])
    sources: dict[str, str] = _f("For each value: \"given\" or how its default was derived (no unit)",
                                 _SUBJECT_EXAMPLE["sources"])


class Forces3(BaseModel):
    F1: list[float] = _f("Conjugate to θ1 (trunk), one value per frame, N·m", _FORCES_EXAMPLE["F1"])
    F2: list[float] = _f("Conjugate to θ2 (neck), one value per frame, N·m", _FORCES_EXAMPLE["F2"])
    F3: list[float] = _f("Conjugate to θ3 (head), one value per frame, N·m", _FORCES_EXAMPLE["F3"])


class Components(BaseModel):
    """The parts of F; they add up to F frame by frame."""

    inertial: Forces3 = _f("M(θ) θ̈ (linear model: M0 θ̈), N·m", _FORCES_EXAMPLE)
    coriolis: Forces3 = _f("Coriolis and centrifugal h(θ, θ̇) (zero in the linear model), N·m", _FORCES_EXAMPLE)
    gravity: Forces3 = _f("G(θ) = −g (γ1 sin θ1, γ2 sin θ2, γ3 sin θ3) (linear model: K_g θ), N·m", _FORCES_EXAMPLE)
    spring: Forces3 = _f("S(θ), the springs (linear model: K_s θ), N·m", _FORCES_EXAMPLE)


class JointMoments(BaseModel):
    """Net moments at the joints: the torques conjugate to the relative joint angles."""

    lumbosacral: list[float] = _f("Trunk on the base (hip level), τ1 = F1 + F2 + F3, per frame, N·m", _SERIES_NM)
    cervicothoracic: list[float] = _f("Neck on the trunk (C7), τ2 = F2 + F3, per frame, N·m", [0.42, 0.45, 0.47])
    craniocervical: list[float] = _f("Head on the neck, τ3 = F3, per frame, N·m", [0.31, 0.33, 0.35])


class CGForces(BaseModel):
    """Equivalent horizontal forces at the three centres of gravity, F_cg = solve(Jxᵀ, F)."""

    F1: list[float | None] = _f("At CG1 (trunk), per frame, N; null where not defined", [2.1, 2.2, None])
    F2: list[float | None] = _f("At CG2 (neck), per frame, N; null where not defined", [0.4, 0.4, None])
    F3: list[float | None] = _f("At CG3 (head), per frame, N; null where not defined", [2.7, 2.9, None])
    singular_frames: int = _f("Frames where a CG force is null because a segment it depends on is within "
                              "margin_deg of horizontal (count)", 1)
    margin_deg: float = _f("The margin used, degrees", 5.0)


class KinematicsOut(BaseModel):
    """The kinematics the forces were computed from, in SI units (absolute angles, rad)."""

    theta1: list[float] = _f("Trunk angle, smoothed, rad", _SERIES_RAD)
    theta2: list[float] = _f("Neck angle, smoothed, rad", _SERIES_RAD)
    theta3: list[float] = _f("Head angle, smoothed, rad", _SERIES_RAD)
    theta1_dot: list[float] = _f("Trunk angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta2_dot: list[float] = _f("Neck angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta3_dot: list[float] = _f("Head angular velocity, rad/s", [0.10, 0.10, 0.11])
    theta1_ddot: list[float] = _f("Trunk angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta2_ddot: list[float] = _f("Neck angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta3_ddot: list[float] = _f("Head angular acceleration, rad/s²", [0.5, 0.4, 0.3])
    theta1_raw: list[float] = _f("Trunk angle on the output time base, before smoothing, rad", _SERIES_RAD)
    theta2_raw: list[float] = _f("Neck angle on the output time base, before smoothing, rad", _SERIES_RAD)
    theta3_raw: list[float] = _f("Head angle on the output time base, before smoothing, rad", _SERIES_RAD)
    edge: list[bool] = _f("Frames whose derivative estimates are unreliable (ends of the record; no unit)",
                          [True, False, False])
    interpolated: list[bool] = _f("Frames where an angle was filled by interpolation (gaps, resampling; no unit)",
                                  [False, False, False])


class InputEcho(BaseModel):
    """The input as the pipeline received it. For files the angles arrive converted to radians by
    the reader (`source` says which columns or points were used and the unit each was read in)."""

    angle_unit: AngleUnit = _f("Unit of the angles received", "deg")
    convention: Convention = _f("Convention of the angles received", "absolute")
    frames: int = _f("Samples received (count)", 1000)
    derivatives: Literal["given", "estimated"] = _f("Whether θ̇ and θ̈ were given or estimated", "estimated")
    source: dict[str, Any] | None = _f("For files: the file, its format, and which columns or tracked points "
                                       "became θ1..θ3 (with units, facing, y orientation)",
                                       {"file": "trial.csv", "kind": "columns", "format": "generic-csv"}, None)


class InverseDynamicsResult(BaseModel):
    """Generalized forces with everything needed to trust them."""

    time: list[float] = _f("Output time base (uniform), s", [0.0, 0.01, 0.02])
    F1: list[float] = _f("Generalized force conjugate to θ1 (trunk), per frame, N·m", _FORCES_EXAMPLE["F1"])
    F2: list[float] = _f("Generalized force conjugate to θ2 (neck), per frame, N·m", _FORCES_EXAMPLE["F2"])
    F3: list[float] = _f("Generalized force conjugate to θ3 (head), per frame, N·m", _FORCES_EXAMPLE["F3"])
    M: list[Matrix3] | None = _f("Mass matrix per frame, absolute coordinates, kg·m² (null when "
                                 "include_mass_matrix is false)", [_M3_EXAMPLE])
    M0: Matrix3 = _f("Mass matrix at upright, kg·m²", _M3_EXAMPLE)
    K: Matrix3 = _f("Stiffness at upright, K = K_g + K_s, N·m/rad", _K_EXAMPLE)
    K_g: Matrix3 = _f("Gravity part of K (negative definite), N·m/rad", _K_EXAMPLE)
    K_s: Matrix3 = _f("Spring part of K, N·m/rad", [[0.0] * 3] * 3)
    joint_moments: JointMoments | None = _f("Net joint moments, N·m (absent when omitted)",
                                            {"lumbosacral": _SERIES_NM, "cervicothoracic": [0.42, 0.45, 0.47],
                                             "craniocervical": [0.31, 0.33, 0.35]}, None)
    components: Components | None = _f("The split of F into inertial, Coriolis, gravity and spring parts, N·m "
                                       "(absent when omitted)",
                                       {"inertial": _FORCES_EXAMPLE, "coriolis": _FORCES_EXAMPLE,
                                        "gravity": _FORCES_EXAMPLE, "spring": _FORCES_EXAMPLE}, None)
    cg_forces: CGForces | None = _f("Equivalent horizontal forces at the centres of gravity, N (absent when "
                                    "omitted)", {"F1": [2.1, 2.2], "F2": [0.4, 0.4], "F3": [2.7, 2.9],
                                                 "singular_frames": 0, "margin_deg": 5.0}, None)
    kinematics: KinematicsOut | None = _f("θ, θ̇, θ̈ used (rad, rad/s, rad/s²), the raw angles, and frame flags "
                                          "(absent when omitted)", {"theta1": _SERIES_RAD, "edge": [True, False, False]},
                                          None)
    omitted: list[Omittable] = _f("The parts left out at the request's `omit`", [])
    model: ModelKind = _f("The model used", "nonlinear")
    input: InputEcho = _f("The input as received", {"angle_unit": "deg", "convention": "absolute",
                                                    "frames": 3, "derivatives": "estimated"})
    subject: SubjectOut = _f("The subject used, every value resolved", _SUBJECT_EXAMPLE)
    processing: dict[str, Any] = _f("The processing actually applied, every default resolved, enough to "
                                    "reproduce the run (see docs/processing.md)",
                                    {"spec": {"filter": "whittaker"}, "time": {"sample_rate_hz": 100.0}})
    units: dict[str, str] = _f("Unit of every numeric field", {"F1": "N·m", "time": "s"})
    notes: list[str] = _f("What the service decided or noticed, in plain words",
                          ["the first and last 4 frame(s) (0.04 s) are flagged as edge frames"])
    hns_version: str = _f("Version of hns that computed this", "0.1.0")


class ProblemError(BaseModel):
    detail: str = _f("What is wrong, in plain words", "must be positive, got -1 kg")
    pointer: str | None = _f("JSON pointer into the request body (or into the options field)",
                             "/subject/trunk/mass", None)
    parameter: str | None = _f("Query parameter, form field or header", "options", None)
    file: str | None = _f("The uploaded file's name", "trial.csv", None)
    line: int | None = _f("1-based line (or row) in the file", 17, None)
    column: int | str | None = _f("1-based column number, or the column's name", 2, None)
    expected: str | None = _f("What would have been accepted", "a positive number in kg", None)


class Problem(BaseModel):
    """RFC 9457 problem details."""

    model_config = ConfigDict(extra="allow")
    type: str = _f("URI of the problem type", "urn:hns:problem:invalid-subject")
    title: str = _f("Short summary of the problem type", "Invalid subject")
    status: int = _f("HTTP status code", 422)
    detail: str = _f("What went wrong in this case", "/subject/trunk/mass: must be positive, got -1 kg")
    instance: str | None = _f("The request path", "/v1/inverse-dynamics", None)
    errors: list[ProblemError] | None = _f("Every fault, with its location",
                                           [{"detail": "must be positive, got -1 kg",
                                             "pointer": "/subject/trunk/mass"}], None)
    available: list[str] | None = _f("For mapping problems: the columns or points the file has",
                                     ["C7", "Tragus", "Hip", "Vertex"], None)
    file: str | None = _f("For per-file problems: the file's name", "trial.csv", None)


class FileOutcome(BaseModel):
    filename: str = _f("As uploaded; echoed, never used as a path", "trial.csv")
    status: Literal["ok", "error"] = _f("Whether this file has a result or a problem", "ok")
    format: str | None = _f("The format recognised", "kinovea-trajectory-csv", None)
    source: dict[str, Any] | None = _f("Which columns or points became θ1..θ3, and how",
                                       {"kind": "landmarks", "facing": "right"}, None)
    result: InverseDynamicsResult | None = _f("The result, for status ok", None, None)
    problem: Problem | None = _f("The problem, for status error", _PROBLEM_EXAMPLE, None)


class BatchResult(BaseModel):
    files: list[FileOutcome] = _f("One entry per uploaded file, in upload order",
                                  [{"filename": "bad.csv", "status": "error", "problem": _PROBLEM_EXAMPLE}])
    ok: int = _f("Files with a result (count)", 1)
    failed: int = _f("Files with a problem (count)", 0)


class AngleColumnInfo(BaseModel):
    name: str = _f("The column's header", "Angle 1")
    column: int = _f("1-based column number", 2)
    unit: AngleUnit | None = _f("Stated by the file, or null (not stated)", None)


class PointInfo(BaseModel):
    label: str = _f("The name to use in `landmarks`", "C7")
    obj: str = _f("The object's name in the file", "C7")
    key: str = _f("The point's key within its object", "0")
    length_unit: str | None = _f("Unit of the coordinates, when the file states it", "px")
    y_up: bool = _f("Whether +y points up in the file's coordinates", True)


class FileInspection(BaseModel):
    filename: str = _f("As uploaded", "trial.csv")
    status: Literal["ok", "error"] = _f("Whether the file could be read", "ok")
    format: str | None = _f("The format recognised", "kinovea-trajectory-csv", None)
    format_name: str | None = _f("The format, for people", "Kinovea Trajectory CSV", None)
    version: str | None = _f("The version family of the layout", "Kinovea 2023.1+", None)
    kind: Literal["angles", "positions", "mixed", "empty"] | None = _f("What the file carries", "positions", None)
    samples: int | None = _f("Rows of samples (count)", 300, None)
    duration_s: float | None = _f("Last time minus first time, s", 9.97, None)
    sample_rate_hz: float | None = _f("Estimated from the median time step, Hz", 30.0, None)
    frame_rate_hz: float | None = _f("Stated by the file, Hz", None, None)
    time_source: str | None = _f("How the times were read", "column 1 'Time': seconds", None)
    angles: list[AngleColumnInfo] = _f("Angle columns", [{"name": "Angle 1", "column": 2, "unit": None}], [])
    points: list[PointInfo] = _f("Tracked points", [{"label": "C7", "obj": "C7", "key": "0", "length_unit": None,
                                                     "y_up": True}], [])
    suggested: dict[str, Any] | None = _f("A mapping the service would use without being told, when the file "
                                          "makes it unambiguous", {"landmarks": {"base": "Hip", "c7": "C7",
                                                                                 "head_joint": "Tragus",
                                                                                 "vertex": "Vertex"}}, None)
    encoding: str | None = _f("Text encoding detected", "UTF-8", None)
    separator: str | None = _f("Column separator detected", ",", None)
    decimal: str | None = _f("Decimal mark detected", ".", None)
    notes: list[str] = _f("What the reader decided", ["encoding: UTF-8"], [])
    problem: Problem | None = _f("Why the file could not be read", _PROBLEM_EXAMPLE, None)


class InspectResult(BaseModel):
    files: list[FileInspection] = _f("One entry per uploaded file, in upload order",
                                     [{"filename": "trial.csv", "status": "ok"}])


# --- model -----------------------------------------------------------------------------------------

class ModelRequest(_In):
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject; defaults for every field.",
                               examples=[{"height": 1.75, "mass": 75.0}])


class ModeOut(BaseModel):
    kind: Literal["oscillatory", "divergent", "neutral"] = _f("How the mode moves", "divergent")
    eigenvalue: float = _f("λ of K v = λ M0 v, 1/s²", -518.3)
    frequency_hz: float | None = _f("Natural frequency of an oscillatory mode, Hz", None)
    growth_rate: float | None = _f("e-folding rate of a divergent mode, 1/s", 22.8)
    shape: list[float] = _f("(θ1, θ2, θ3) amplitudes, largest = +1 (no unit)", [-0.02, 1.0, -0.58])


class StabilityOut(BaseModel):
    stable: bool = _f("Upright is passively stable (K positive definite)", False)
    modes: list[ModeOut] = _f("The three modes, most unstable first",
                              [{"kind": "divergent", "eigenvalue": -518.3, "frequency_hz": None,
                                "growth_rate": 22.8, "shape": [-0.02, 1.0, -0.58]}])
    stiffness_eigenvalues: list[float] = _f("Eigenvalues of K, N·m/rad", [-122.18, -5.52, -4.92])
    critical_common_stiffness: float | None = _f("Upright is stable for k1 = k2 = k3 above this, N/m; null "
                                                 "without gravity, or when springs cannot hold some "
                                                 "direction (a segment with its CG at its joint)", 8292.2)
    critical_scale: float | None = _f("Scaling the given stiffnesses by more than this stabilises upright (no "
                                      "unit); null when some k is zero", None)


class ModelResponse(BaseModel):
    subject: SubjectOut = _f("The subject, every value resolved", _SUBJECT_EXAMPLE)
    M0: Matrix3 = _f("Mass matrix at upright, kg·m²", _M3_EXAMPLE)
    K: Matrix3 = _f("Stiffness at upright, N·m/rad", _K_EXAMPLE)
    K_g: Matrix3 = _f("Gravity part of K, N·m/rad", _K_EXAMPLE)
    K_s: Matrix3 = _f("Spring part of K, N·m/rad", [[0.0] * 3] * 3)
    stability: StabilityOut = _f("Eigen-analysis of (M0, K)", {"stable": False})
    units: dict[str, str] = _f("Unit of every numeric field", {"M0": "kg·m²", "K": "N·m/rad"})
    hns_version: str = _f("Version of hns", "0.1.0")


class Version(BaseModel):
    name: str = _f("The service", "hns")
    version: str = _f("hns version", "0.1.0")
    python: str = _f("Python version", "3.11.7")
    pinocchio: str = _f("Pinocchio (pin) version", "4.1.0")
    numpy: str = _f("numpy version", "2.4.6")
    scipy: str = _f("scipy version", "1.17.1")
    fastapi: str = _f("FastAPI version", "0.168.0")


class Health(BaseModel):
    status: Literal["ok", "ready", "starting"] = _f("Liveness (ok) or readiness (ready, starting)", "ok")


FileOptions.model_rebuild()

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

__all__ = [
    "SegmentIn", "SubjectIn", "ProcessingIn", "InverseDynamicsRequest", "FileOptions",
    "SubjectOut", "ModelRequest", "ModelResponse", "InverseDynamicsResult", "BatchResult",
    "InspectResult", "Problem", "Version", "Health",
]

#: Time units a reader accepts for a unitless time column (hns_core.readers.series.parse_time_unit).
TIME_UNIT_PATTERN = r"^(s|ms|us|min/100|hour/10000|frames@[0-9]+(\.[0-9]+)?)$"

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Matrix3 = Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                    Field(min_length=3, max_length=3)]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# --- subject ----------------------------------------------------------------------------------

class SegmentIn(_In):
    """Overrides for one segment; every field is optional and defaults from height and mass."""

    length: Positive | None = Field(None, description="Segment length, proximal joint to distal joint "
                                    "(head: to the vertex), in m. Default: 0.288 H (trunk), 0.052 H (neck), "
                                    "0.130 H (head).", examples=[0.504])
    mass: Positive | None = Field(None, description="Segment mass in kg. Default: 0.497 M (trunk), "
                                  "0.015 M (neck), 0.066 M (head).", examples=[37.275])
    com: Positive | None = Field(None, description="Distance of the centre of gravity from the segment's "
                                 "proximal joint, in m; must be less than the length. Default: half the length.",
                                 examples=[0.252])
    inertia: NonNegative | None = Field(None, description="Moment of inertia about the segment's own centre of "
                                        "gravity for sagittal rotation, in kg·m². Default: m L²/12 (trunk, neck: "
                                        "uniform rods), m L²/10 (head: sphere of radius L/2).", examples=[0.789])


class SubjectIn(_In):
    """The subject. Every field is optional: the defaults are the paper's anthropometry for
    a 1.75 m, 75 kg subject without springs."""

    height: Positive | None = Field(None, description="Body height in m. Default 1.75 m.", examples=[1.75])
    mass: Positive | None = Field(None, description="Body mass in kg. Default 75 kg.", examples=[75.0])
    stiffness: Annotated[list[NonNegative], Field(min_length=3, max_length=3)] | None = Field(
        None, description="[k1, k2, k3]: stiffness of each of the two identical springs per element, in N/m "
        "(trunk, neck, head). Default [0, 0, 0]: no springs.", examples=[[0.0, 0.0, 0.0]])
    gravity: NonNegative | None = Field(None, description="Gravitational acceleration in m/s² (acting "
                                        "downward). Default 9.81 m/s².", examples=[9.81])
    trunk: SegmentIn | None = Field(None, description="Overrides for the trunk (segment 1, base at hip level to C7).")
    neck: SegmentIn | None = Field(None, description="Overrides for the neck (segment 2, C7 to the head–neck joint).")
    head: SegmentIn | None = Field(None, description="Overrides for the head (segment 3, head–neck joint to vertex).")


class SegmentOut(BaseModel):
    length: float = Field(description="m", examples=[0.504])
    mass: float = Field(description="kg", examples=[37.275])
    com: float = Field(description="Distance of the CG from the proximal joint, m", examples=[0.252])
    inertia: float = Field(description="About the CG, kg·m²", examples=[0.789])


class SubjectOut(BaseModel):
    """The subject actually used: every value resolved, with where it came from."""

    height: float = Field(description="Body height, m", examples=[1.75])
    mass: float = Field(description="Body mass, kg", examples=[75.0])
    gravity: float = Field(description="m/s²", examples=[9.81])
    stiffness: list[float] = Field(description="[k1, k2, k3], N/m", examples=[[0.0, 0.0, 0.0]])
    trunk: SegmentOut
    neck: SegmentOut
    head: SegmentOut
    sources: dict[str, str] = Field(description="For each value: \"given\" or how its default was derived.",
                                    examples=[{"height": "default", "trunk.mass": "default: 0.497 × body mass"}])


# --- processing ---------------------------------------------------------------------------------

_P = ProcessingSpec()  # the core's defaults: the single source of every default below
Auto = Literal["auto"]
GCV = Literal["gcv"]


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
        _P.filter, description="Smoothing before differentiation: a Whittaker smoother with GCV (the "
        "discrete counterpart of a smoothing spline), a zero-lag Butterworth, or none.", examples=["whittaker"])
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
    whittaker_lambda: Annotated[float, Field(gt=0)] | GCV = Field(
        _P.whittaker_lambda, description="Whittaker smoothing λ (dimensionless), or \"gcv\": by generalized "
        "cross-validation, per angle.", examples=["gcv"])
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
        _P.auto_max_frames, description="GCV and residual analysis look at most at this many frames (in 4 "
        "windows), so long recordings stay fast.", examples=[20000])


# --- inverse dynamics -----------------------------------------------------------------------------

AngleUnit = Literal["deg", "rad"]
Convention = Literal["absolute", "relative"]
ModelKind = Literal["nonlinear", "linear"]


class _Settings(_In):
    """Options shared by the JSON and the file endpoints."""

    angle_unit: AngleUnit = Field("deg", description="Unit of the angles (and of their derivatives, per s and "
                                  "per s²): \"deg\" or \"rad\".", examples=["deg"])
    convention: Convention = Field("absolute", description="\"absolute\": segment angles from the upward "
                                   "vertical, positive tipping forward (the paper's θ). \"relative\": joint angles "
                                   "φ1 = θ1, φ2 = θ2 − θ1, φ3 = θ3 − θ2.", examples=["absolute"])
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject; defaults for every field.")
    processing: ProcessingIn = Field(default_factory=ProcessingIn,
                                     description="Filtering and differentiation; defaults are echoed.")
    model: ModelKind = Field("nonlinear", description="\"nonlinear\": exact (Pinocchio RNEA plus springs). "
                             "\"linear\": the paper's small-angle equations M0 θ̈ + K θ, corrected.",
                             examples=["nonlinear"])
    include_mass_matrix: bool = Field(True, description="Return M, one 3×3 matrix per frame.", examples=[True])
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


# --- responses ------------------------------------------------------------------------------------

class Forces3(BaseModel):
    F1: list[float] = Field(description="Conjugate to θ1, N·m")
    F2: list[float] = Field(description="Conjugate to θ2, N·m")
    F3: list[float] = Field(description="Conjugate to θ3, N·m")


class Components(BaseModel):
    """The parts of F; they add up to F frame by frame."""

    inertial: Forces3 = Field(description="M(θ) θ̈ (linear model: M0 θ̈), N·m")
    coriolis: Forces3 = Field(description="Coriolis and centrifugal h(θ, θ̇), N·m (zero in the linear model)")
    gravity: Forces3 = Field(description="G(θ) = −g (γ1 sin θ1, γ2 sin θ2, γ3 sin θ3) (linear: K_g θ), N·m")
    spring: Forces3 = Field(description="S(θ), the springs (linear: K_s θ), N·m")


class JointMoments(BaseModel):
    """Net moments at the joints: the torques conjugate to the relative joint angles."""

    lumbosacral: list[float] = Field(description="Trunk on the base (hip level), τ1 = F1 + F2 + F3, N·m")
    cervicothoracic: list[float] = Field(description="Neck on the trunk (C7), τ2 = F2 + F3, N·m")
    craniocervical: list[float] = Field(description="Head on the neck, τ3 = F3, N·m")


class CGForces(BaseModel):
    """Equivalent horizontal forces at the three centres of gravity, F = Jx⁻ᵀ Q (N)."""

    F1: list[float | None] = Field(description="At CG1 (trunk), N; null where not defined")
    F2: list[float | None] = Field(description="At CG2 (neck), N; null where not defined")
    F3: list[float | None] = Field(description="At CG3 (head), N; null where not defined")
    singular_frames: int = Field(description="Frames where at least one CG force is null because a segment "
                                 "is within margin_deg of horizontal", examples=[0])
    margin_deg: float = Field(description="The margin used, degrees", examples=[5.0])


class KinematicsOut(BaseModel):
    """The kinematics the forces were computed from, in SI units (absolute angles, rad)."""

    theta1: list[float] = Field(description="rad")
    theta2: list[float] = Field(description="rad")
    theta3: list[float] = Field(description="rad")
    theta1_dot: list[float] = Field(description="rad/s")
    theta2_dot: list[float] = Field(description="rad/s")
    theta3_dot: list[float] = Field(description="rad/s")
    theta1_ddot: list[float] = Field(description="rad/s²")
    theta2_ddot: list[float] = Field(description="rad/s²")
    theta3_ddot: list[float] = Field(description="rad/s²")
    theta1_raw: list[float] = Field(description="Input angle on the output time base, before smoothing, rad")
    theta2_raw: list[float] = Field(description="rad")
    theta3_raw: list[float] = Field(description="rad")
    edge: list[bool] = Field(description="Frames whose derivative estimates are unreliable (ends of the record)")
    interpolated: list[bool] = Field(description="Frames filled by interpolation (gaps, resampling)")


class InputEcho(BaseModel):
    """The input as the pipeline received it. For files the angles arrive converted to radians by
    the reader (`source` says which columns or points were used and the unit each was read in)."""

    angle_unit: AngleUnit = Field(description="Unit of the angles received", examples=["deg"])
    convention: Convention = Field(description="Convention of the angles received", examples=["absolute"])
    frames: int = Field(description="Samples received", examples=[1000])
    derivatives: Literal["given", "estimated"] = Field(description="Whether θ̇ and θ̈ were given or estimated",
                                                      examples=["estimated"])
    source: dict[str, Any] | None = Field(None, description="For files: the file, its format, and which columns "
                                          "or tracked points became θ1..θ3 (with units, facing, y orientation)",
                                          examples=[{"file": "trial.csv", "kind": "columns"}])


class InverseDynamicsResult(BaseModel):
    """Generalized forces with everything needed to trust them."""

    time: list[float] = Field(description="s")
    F1: list[float] = Field(description="Generalized force conjugate to θ1 (trunk), N·m")
    F2: list[float] = Field(description="Generalized force conjugate to θ2 (neck), N·m")
    F3: list[float] = Field(description="Generalized force conjugate to θ3 (head), N·m")
    M: list[Matrix3] | None = Field(description="Mass matrix per frame, absolute coordinates, kg·m²")
    M0: Matrix3 = Field(description="Mass matrix at upright, kg·m²")
    K: Matrix3 = Field(description="Stiffness at upright K = K_g + K_s, N·m/rad")
    K_g: Matrix3 = Field(description="Gravity part of K (negative definite), N·m/rad")
    K_s: Matrix3 = Field(description="Spring part of K, N·m/rad")
    joint_moments: JointMoments
    components: Components
    cg_forces: CGForces
    kinematics: KinematicsOut
    model: ModelKind
    input: InputEcho
    subject: SubjectOut
    processing: dict[str, Any] = Field(description="The processing actually applied, with every default "
                                       "resolved; enough to reproduce the run.")
    units: dict[str, str] = Field(description="Unit of every numeric field", examples=[{"F1": "N·m"}])
    notes: list[str] = Field(description="What the service decided or noticed, in plain words")
    hns_version: str = Field(examples=["0.1.0"])


class ProblemError(BaseModel):
    detail: str
    pointer: str | None = Field(None, description="JSON pointer into the request body")
    parameter: str | None = Field(None, description="Query parameter or form field")
    file: str | None = None
    line: int | None = Field(None, description="1-based")
    column: int | str | None = Field(None, description="1-based number or the column's name")
    expected: str | None = None


class Problem(BaseModel):
    """RFC 9457 problem details."""

    model_config = ConfigDict(extra="allow")
    type: str = Field(examples=["urn:hns:problem:invalid-subject"])
    title: str = Field(examples=["Invalid subject"])
    status: int = Field(examples=[422])
    detail: str = Field(examples=["/subject/trunk/mass: must be positive, got -1 kg"])
    instance: str | None = Field(None, examples=["/v1/inverse-dynamics"])
    errors: list[ProblemError] | None = None
    available: list[str] | None = Field(None, description="For mapping problems: the columns or points found")
    file: str | None = None


class FileOutcome(BaseModel):
    filename: str = Field(description="As uploaded; echoed, never used as a path")
    status: Literal["ok", "error"]
    format: str | None = Field(None, examples=["kinovea-angular-csv"])
    source: dict[str, Any] | None = Field(None, description="Which columns or points became θ1..θ3, and how")
    result: InverseDynamicsResult | None = None
    problem: Problem | None = None


class BatchResult(BaseModel):
    files: list[FileOutcome] = Field(description="One entry per uploaded file, in upload order")
    ok: int = Field(description="Files with a result", examples=[1])
    failed: int = Field(description="Files with a problem", examples=[0])


class AngleColumnInfo(BaseModel):
    name: str
    column: int
    unit: AngleUnit | None = Field(description="Stated by the file, or null")


class PointInfo(BaseModel):
    label: str = Field(description="The name to use in `landmarks`")
    obj: str
    key: str
    length_unit: str | None
    y_up: bool


class FileInspection(BaseModel):
    filename: str
    status: Literal["ok", "error"]
    format: str | None = None
    format_name: str | None = None
    version: str | None = None
    kind: Literal["angles", "positions", "mixed", "empty"] | None = None
    samples: int | None = None
    duration_s: float | None = None
    sample_rate_hz: float | None = Field(None, description="Estimated from the time column, Hz")
    frame_rate_hz: float | None = Field(None, description="Stated by the file, Hz")
    time_source: str | None = None
    angles: list[AngleColumnInfo] = []
    points: list[PointInfo] = []
    suggested: dict[str, Any] | None = Field(None, description="A mapping the service would use without being "
                                             "told, when the file makes it unambiguous")
    encoding: str | None = None
    separator: str | None = None
    decimal: str | None = None
    notes: list[str] = []
    problem: Problem | None = None


class InspectResult(BaseModel):
    files: list[FileInspection]


# --- model -----------------------------------------------------------------------------------------

class ModelRequest(_In):
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject; defaults for every field.")


class ModeOut(BaseModel):
    kind: Literal["oscillatory", "divergent", "neutral"]
    eigenvalue: float = Field(description="λ of K v = λ M0 v, s⁻²")
    frequency_hz: float | None = Field(description="Natural frequency of an oscillatory mode, Hz")
    growth_rate: float | None = Field(description="e-folding rate of a divergent mode, s⁻¹")
    shape: list[float] = Field(description="(θ1, θ2, θ3) amplitudes, largest = +1")


class StabilityOut(BaseModel):
    stable: bool = Field(description="Upright is passively stable (K positive definite)")
    modes: list[ModeOut]
    stiffness_eigenvalues: list[float] = Field(description="Eigenvalues of K, N·m/rad")
    critical_common_stiffness: float | None = Field(description="Upright is stable for k1 = k2 = k3 above this, N/m")
    critical_scale: float | None = Field(description="Scaling the given stiffnesses by more than this stabilises "
                                         "upright; null when some k is zero")


class ModelResponse(BaseModel):
    subject: SubjectOut
    M0: Matrix3 = Field(description="kg·m²")
    K: Matrix3 = Field(description="N·m/rad")
    K_g: Matrix3 = Field(description="N·m/rad")
    K_s: Matrix3 = Field(description="N·m/rad")
    stability: StabilityOut
    units: dict[str, str]
    hns_version: str


class Version(BaseModel):
    name: str = Field(examples=["hns"])
    version: str = Field(examples=["0.1.0"])
    python: str = Field(examples=["3.11.7"])
    pinocchio: str = Field(examples=["4.1.0"])
    numpy: str
    scipy: str
    fastapi: str


class Health(BaseModel):
    status: Literal["ok", "ready", "starting"] = Field(examples=["ok"])

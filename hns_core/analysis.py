"""One analysis: angles (or a file) and one frozen options value in, kinematics and dynamics out.

    file bytes ──read_file──> Recording ──select (Mapping)──> θ (n, 3) ─┐
                                                  JSON arrays: θ (n, 3) ─┴─> analyse
    analyse: radians, absolute angles (chain.absolute_from_relative)
             -> time base, smoothing, θ̇ and θ̈                  (kinematics.process)
             -> F1–F3, joint moments, parts, M, K, CG forces     (dynamics.Chain.inverse_dynamics)

:class:`AnalysisOptions` holds every choice of a request (subject, processing, mapping, model,
convention, units, omit); :func:`analyse` takes arrays, :func:`analyse_recording` a file's
Recording, :func:`analyse_file` a file's bytes and :func:`analyse_path` a file on disk. One
``angle_unit`` serves arrays (default degrees) and files (the unit of columns that state none). The
:class:`Analysis` they return carries the request's own options and subject: nothing in an answer
is read from a cached object.

Faults point at the caller's input with neutral paths (:mod:`hns_core.errors`); for files, the
faults about samples also carry the file's line, column and column name, from the reader.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping as MappingType
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from time import perf_counter
from typing import Any

import numpy as np

from . import kernels, strength
from .chain import T_INV, absolute_from_relative
from .dynamics import DEFAULT_CG_MARGIN_DEG, MODELS, Chain, InverseDynamics, chain_for
from .errors import Fault, InputError, LimitError, ProcessingError, TrajectoryError
from .fields import DefaultWord, is_default, option, validate
from .kinematics import MAX_ABS_VALUES, Kinematics, ProcessingSpec, process
from .mapping import AngleSelection, Mapping, angle_unit_notes, select
from .normalisation import normalisation
from .readers import read_file
from .recording import Recording
from .subject import Subject
from .uncertainty import Uncertainty
from .uncertainty import estimate as estimate_uncertainty
from .uncertainty import warm_up as warm_up_uncertainty
from .uncertainty.operators import BandBudgetError

__all__ = ["AnalysisOptions", "Analysis", "InputEcho", "analyse", "analyse_recording", "analyse_file", "analyse_path",
           "warm_up", "OMITTABLE", "ANGLE_UNITS", "CONVENTIONS"]

ANGLE_UNITS = ("deg", "rad")
#: The unit of arrays of angles when ``angle_unit`` is not given (files have none: a unit is never guessed).
ARRAY_ANGLE_UNIT = DefaultWord("deg")
CONVENTIONS = ("absolute", "relative")
#: Parts of an answer a client may leave out, in the answer's order.
OMITTABLE = ("joint_moments", "components", "cg_forces", "kinematics", "uncertainty")
#: The stated noise sds a request may give (one value per angle), and the unit of each, per angle unit.
NOISE_SDS = ("theta_sd", "theta_dot_sd", "theta_ddot_sd")
#: How moments and forces can be normalised to body size (hns_core.results.normalisation).
NORMALISE = ("none", "mass", "mass_height")


@dataclass(frozen=True)
class AnalysisOptions:
    """Every choice of one analysis, frozen. Build it from plain values with :meth:`create`
    (every fault at once, each with its path), or field by field.

    subject:    the resolved subject (:class:`~hns_core.subject.Subject`).
    processing: time base, filter and derivatives (:class:`~hns_core.kinematics.ProcessingSpec`).
    mapping:    how a file's columns or points become θ1..θ3 (:class:`~hns_core.mapping.Mapping`);
                unused for arrays.
    The other fields are declared below with their defaults, ranges and descriptions.
    """

    subject: Subject = field(default_factory=Subject.default)
    processing: ProcessingSpec = field(default_factory=ProcessingSpec)
    mapping: Mapping = field(default_factory=Mapping)
    angle_unit: str | None = option(
        None, doc="Unit of the angles, \"deg\" or \"rad\", for arrays and files alike. Arrays (and their "
        "derivatives, per s and per s²): default \"deg\". A file's angle columns that do not state their unit "
        "(Kinovea's kinematics CSV does not): required, as a unit is never guessed; it must agree with a unit the "
        "file states; not used for angles computed from tracked points or markers. The answer's "
        "input.angle_unit_from says whether it was given, defaulted or the file's, and a note says when degrees "
        "(given or defaulted) all lie within ±2π, or radians exceed 2π.",
        kind=str, choices=ANGLE_UNITS, nullable=True, example="deg")
    convention: str = option(
        "absolute", doc="\"absolute\": segment angles from the upward vertical, positive tipping forward (the "
        "paper's θ). \"relative\": joint angles φ1 = θ1, φ2 = θ2 − θ1, φ3 = θ3 − θ2.", kind=str,
        choices=CONVENTIONS, example="absolute")
    model: str = option(
        "nonlinear", doc="; ".join(f"\"{m.name}\": {m.description}" for m in MODELS.values()) + ".", kind=str,
        choices=tuple(MODELS), example="nonlinear")
    include_mass_matrix: bool = option(True, doc="Return M, one 3×3 matrix per frame.", kind=bool, example=True)
    cg_margin_deg: float = option(
        DEFAULT_CG_MARGIN_DEG, doc="CG forces are not computed (null) where a segment they depend on is within "
        "this many degrees of horizontal, where they do not exist.", unit="°", ge=0, lt=90, example=5.0)
    omit: tuple[str, ...] = option(
        (), doc="Parts of the answer to leave out, for clients that need only some (a smaller answer is faster to "
        "encode and send): any of " + ", ".join(OMITTABLE) + ". Default: none; the answer's `omitted` lists what "
        "was left out.", kind=list, choices=OMITTABLE, example=["components", "kinematics"])
    normalise: str = option(
        "none", doc="Moments and forces relative to body size: \"none\" (N·m, N); \"mass\": F, the joint moments, "
        "the parts of F and their uncertainty divided by the body mass (N·m/kg), the base and CG forces too (N/kg); "
        "\"mass_height\": the moments divided by body weight × height, m·g·h (dimensionless, BW·h: OpenCap's "
        "torques_BWht), the forces by body weight m·g (BW). The columns' names and the answer's units say which; "
        "strength_pct and M are not changed. The uncertainty's subject part is that of the normalised series, the "
        "divisor's own uncertainty included (a defaulted mass or height, or one given with subject.sd).", kind=str,
        choices=NORMALISE, example="mass")
    theta_sd: tuple[float, float, float] | None = option(
        None, doc="The measurement noise of θ1..θ3 stated, one standard deviation per angle in the angle unit: it "
        "replaces the level the uncertainty estimates from the data (the noise's correlation is still estimated). "
        "Default: estimated.", kind=tuple, length=3, ge=0.0, nullable=True, example=[0.3, 0.3, 0.3])
    theta_dot_sd: tuple[float, float, float] | None = option(
        None, doc="The noise of given θ̇1..θ̇3, one standard deviation per angle in the angle unit per s; only "
        "with given θ̇. Default: given derivatives carry no noise part.", kind=tuple, length=3, ge=0.0,
        nullable=True, example=[1.0, 1.0, 1.0])
    theta_ddot_sd: tuple[float, float, float] | None = option(
        None, doc="The noise of given θ̈1..θ̈3, one standard deviation per angle in the angle unit per s²; only "
        "with given θ̈. Default: given derivatives carry no noise part.", kind=tuple, length=3, ge=0.0,
        nullable=True, example=[10.0, 10.0, 10.0])

    def __post_init__(self) -> None:
        validate(self, InputError, (), "options")
        for name in NOISE_SDS:  # a list given is kept as the tuple the field holds
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(float(v) for v in value))

    @classmethod
    def create(cls, *, subject: MappingType[str, Any] | None = None,
               processing: MappingType[str, Any] | None = None, mapping: MappingType[str, Any] | None = None,
               **rest: Any) -> AnalysisOptions:
        """Options from plain values (what a request or a script gives): ``subject`` as the keyword
        arguments of :meth:`Subject.create`, ``processing`` of :class:`ProcessingSpec`, ``mapping``
        of :class:`Mapping`, the rest by name. Every fault is reported at once, each with its path;
        the error is that of the first part that failed."""
        faults: list[Fault] = []
        first: InputError | None = None

        def part(build: Any) -> Any:
            nonlocal first
            try:
                return build()
            except InputError as e:
                faults.extend(e.faults)
                first = first or e
                return None

        known = {f.name for f in fields(cls)} - {"subject", "processing", "mapping"}
        for name in sorted(set(rest) - known):
            faults.append(Fault(f"unknown option {name!r}{_did_you_mean(name, {f.name for f in fields(cls)})}",
                                path=(name,),
                                expected="one of " + ", ".join(sorted(known))))
        if mapping and "angle_unit" in mapping:
            faults.append(Fault("angle_unit is one option for arrays and files alike: give it beside mapping, not in "
                                "it", path=("mapping", "angle_unit"),
                                expected="AnalysisOptions.create(angle_unit=..., mapping={...})"))
            mapping = {k: v for k, v in mapping.items() if k != "angle_unit"}
        built = {
            "subject": part(lambda: Subject.create(**_segments(subject or {}), at=("subject",))),
            "processing": part(lambda: ProcessingSpec(**_known(processing or {}, ProcessingSpec, "processing"))),
            "mapping": part(lambda: Mapping(**_known(mapping or {}, Mapping, "mapping"))),
        }
        if "omit" in rest and isinstance(rest["omit"], list):
            rest = {**rest, "omit": tuple(rest["omit"])}
        given = {k: v for k, v in rest.items() if k in known}
        options = None
        if all(v is not None for v in built.values()):
            options = part(lambda: cls(**built, **given))
        elif given:
            part(lambda: cls(**given))  # the scalar options' own faults, reported with the others
        if faults:
            if first is None:  # only faults found here (unknown option names, angle_unit in the mapping)
                first = InputError(faults[0].detail, faults=faults)
            parts = {f.path[0] if f.path else None for f in faults}
            raise first.replaced(faults, None if len(parts) == 1 else f"{len(faults)} invalid options")
        assert options is not None
        return options

    @property
    def array_unit(self) -> str:
        """The unit of arrays of angles: ``angle_unit``, or degrees (a :class:`~hns_core.fields.DefaultWord`,
        so :func:`~hns_core.fields.is_default` tells it was not given) when it is not given."""
        return self.angle_unit if self.angle_unit is not None else ARRAY_ANGLE_UNIT

    def replaced(self, **changes: Any) -> AnalysisOptions:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _did_you_mean(name: str, names: Any) -> str:
    close = difflib.get_close_matches(name, sorted(names), n=1, cutoff=0.6)
    return f": did you mean {close[0]!r}?" if close else ""


def _known(values: MappingType[str, Any], cls: type, at: str) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise InputError(f"unknown {at} option {unknown[0]!r}{_did_you_mean(unknown[0], names)}", path=(at, unknown[0]),
                         expected="one of " + ", ".join(sorted(names)))
    return dict(values)


def _segments(values: MappingType[str, Any]) -> dict[str, Any]:
    """The subject's values as :meth:`Subject.create` takes them (it checks them against the subject's
    declarations, unknown names included)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


@dataclass(frozen=True)
class InputEcho:
    """The input as the analysis received it.

    angle_unit:  the unit the angles came in: the one given, or stated by the file, "rad" for angles
                 computed from points; None when a file's three columns differ (``source`` has each).
    angle_unit_from: where that unit came from: "given" (the caller's angle_unit), "default" (not given:
                 degrees), "file" (stated by the file), "file and given" (a file's columns, some of each),
                 "computed" (angles computed from points or markers).
    convention:  "absolute" or "relative".
    frames:      samples received.
    derivatives: "given" (θ̈ given by the caller) or "estimated".
    source:      for files: the file, its format, and which columns or points became θ1..θ3.
    base:        how the base of the trunk moved: "fixed", "positions" (given, or a file's base
                 landmark, smoothed and differentiated) or "accelerations" (given).
    """

    angle_unit: str | None
    convention: str
    frames: int
    derivatives: str
    source: dict[str, Any] | None = None
    base: str = "fixed"
    angle_unit_from: str = "given"

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"angle_unit": self.angle_unit, "angle_unit_from": self.angle_unit_from,
                             "convention": self.convention, "frames": self.frames, "derivatives": self.derivatives}
        if self.base != "fixed":
            d["base"] = self.base
        if self.source is not None:
            d["source"] = self.source
        return d


@dataclass(frozen=True, eq=False)
class Analysis:
    """Kinematics and dynamics of one trajectory, with what was done to get them.

    options:  the request's own options (its subject is the one echoed).
    input:    the input as received.
    notes:    every note of every stage, in order: reader, mapping, conversion, processing, dynamics,
              uncertainty.
    timings:  wall time of each stage, s (``read``, ``process``, ``dynamics``, ``uncertainty``); not part
              of the result (it varies run to run); the service reports it in Server-Timing.
    uncertainty: the per-frame standard uncertainties of F and the joint moments
              (:class:`~hns_core.uncertainty.Uncertainty`), or None when ``omit`` has "uncertainty".
    """

    kinematics: Kinematics
    dynamics: InverseDynamics
    options: AnalysisOptions
    input: InputEcho
    notes: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    uncertainty: Uncertainty | None = None

    @property
    def subject(self) -> Subject:
        return self.options.subject


def analyse(
    time: Any,
    theta: Any,
    options: AnalysisOptions | None = None,
    *,
    theta_dot: Any = None,
    theta_ddot: Any = None,
    base: Any = None,
    base_ddot: Any = None,
    chain: Chain | None = None,
    threads: int = 1,
    max_frames: int | None = None,
    allow_missing: bool = False,
    source: dict[str, Any] | None = None,
    notes: tuple[str, ...] = (),
    angle_unit: str | None = None,
    angle_unit_from: str | None = None,
) -> Analysis:
    """Angles in, forces out.

    Parameters
    ----------
    time:
        ``(n,)`` sample times in s.
    theta:
        ``(n, 3)`` trunk, neck and head angles in ``options.angle_unit``, in ``options.convention``.
    options:
        Every choice (default :class:`AnalysisOptions()`).
    theta_dot, theta_ddot:
        Optional ``(n, 3)`` angular velocities and accelerations (``angle_unit`` per s and per s²);
        when given they are used as given.
    base, base_ddot:
        The motion of the base of the trunk in the lab (x forward, y up), when it moves: ``(n, 2)``
        positions (m; smoothed and differentiated with the angles' processing) or accelerations
        (m/s², used as given). Neither: a fixed base.
    chain:
        The subject's chain, when the caller keeps one (it must be ``options.subject``'s); else the
        process's cached one (:func:`~hns_core.dynamics.chain_for`).
    threads:
        Threads for the batched RNEA.
    max_frames:
        The most frames the uniform grid may have; more is a :class:`~hns_core.errors.LimitError`.
    allow_missing:
        Accept NaN in the angles (gaps in a tracked file), for the time base to interpolate or refuse.
    source, notes, angle_unit, angle_unit_from:
        For :func:`analyse_recording`: where the angles came from, the notes made on the way, and
        the unit they came in and where from (echoed instead of ``options.angle_unit``). Without
        them the unit is ``options.angle_unit``, "given" or "default" (:func:`~hns_core.fields.is_default`),
        and a note says when the angles' values do not look like that unit.
    """
    options = options or AnalysisOptions()
    t, th, derivs, bases = _arrays(time, theta, theta_dot, theta_ddot, base, base_ddot, allow_missing)
    n = t.shape[0]
    if chain is None:
        chain = chain_for(options.subject)
    elif chain.subject != options.subject:
        raise ValueError("the chain given is not the options' subject's")
    unit = options.array_unit
    to_rad = np.pi / 180.0 if unit == "deg" else 1.0
    all_notes = list(notes)
    if angle_unit_from is None:
        angle_unit_from = "default" if is_default(unit) else "given"
        all_notes += angle_unit_notes(th, unit, angle_unit_from)

    def absolute(x: np.ndarray | None) -> np.ndarray | None:
        if x is None:
            return None
        x = x * to_rad
        return absolute_from_relative(x) if options.convention == "relative" else x

    if options.convention == "relative":
        all_notes.append("relative joint angles converted to absolute segment angles: θ1 = φ1, θ2 = φ1 + φ2, "
                         "θ3 = φ1 + φ2 + φ3 (the same for the derivatives)")
    sds = None if "uncertainty" in options.omit else _noise_sds(options, to_rad, derivs)  # refused before the work
    started = perf_counter()
    kin = process(t, absolute(th), options.processing, theta_dot=absolute(derivs[0]),
                  theta_ddot=absolute(derivs[1]), base=bases[0], base_ddot=bases[1], max_frames=max_frames)
    processed = perf_counter()
    dyn = chain.inverse_dynamics(kin.theta, kin.theta_dot, kin.theta_ddot, base_acceleration=kin.base_ddot,
                                 model=options.model,
                                 mass_matrix=options.include_mass_matrix, cg_margin_deg=options.cg_margin_deg,
                                 threads=threads)
    done = perf_counter()
    timings = {"process": processed - started, "dynamics": done - processed}
    all_notes += kin.notes
    unc = None
    if sds is not None:
        try:
            norm = normalisation(options.normalise, options.subject)
            divide = {} if norm is None else {
                "divisor": norm.exponents, "values": np.concatenate([dyn.F, dyn.joint_moments], axis=1)}
            unc = estimate_uncertainty(kin, options.subject, model=options.model, **sds, **divide)
        except BandBudgetError as e:  # checked before the rows' work: the answer is given, without the band
            all_notes.append(str(e))
        timings["uncertainty"] = perf_counter() - done
    all_notes += _force_notes(options, dyn)
    if unc is not None and "joint_moments" not in options.omit and any(st.known for st in
                                                                      options.subject.strength.values()):
        all_notes.append(strength.SD_NOTE)  # strength_pct_sd is in the answer
    moving = "positions" if bases[0] is not None else "accelerations" if bases[1] is not None else "fixed"
    echo = InputEcho(angle_unit or unit, options.convention, int(n),
                     "given" if derivs[1] is not None else "estimated", source, moving, angle_unit_from)
    if unc is not None:
        all_notes += unc.notes
    return Analysis(kin, dyn, options, echo, tuple(all_notes), timings, unc)


def _force_notes(options: AnalysisOptions, dyn: InverseDynamics) -> list[str]:
    """What the reader of the forces should know: the frames where CG forces are null (a segment near
    horizontal), what the strength percentages stand on, how the series are normalised."""
    notes = []
    singular = int(dyn.cg_force_singular.any(axis=1).sum())
    if singular:
        where = (f"within {options.cg_margin_deg:g}° of horizontal" if options.cg_margin_deg > 0 else
                 "horizontal (to float64's precision of the angle)")
        notes.append(f"{singular} frame(s) have a segment {where}: the CG forces that depend on it are null there "
                     "(Jx is singular)")
    notes += _strength_notes(options.subject, "joint_moments" in options.omit)
    if options.normalise != "none":
        norm = normalisation(options.normalise, options.subject)
        assert norm is not None
        notes.append(norm.note)
    return notes


_Arrays = tuple[np.ndarray, np.ndarray, list[np.ndarray | None], list[np.ndarray | None]]


def _arrays(time: Any, theta: Any, theta_dot: Any, theta_ddot: Any, base: Any, base_ddot: Any,
            allow_missing: bool) -> _Arrays:
    """:func:`analyse`'s arrays checked (shapes, lengths, finite values) as float arrays: the time, the
    angles, their given derivatives and the base's motion (None where not given)."""
    t = _array(time, "time", 1)
    n = t.shape[0]
    th = _array(theta, "theta", 2, n, allow_missing=allow_missing)
    derivs = [None if d is None else _array(d, name, 2, n) for d, name in ((theta_dot, "theta_dot"),
                                                                           (theta_ddot, "theta_ddot"))]
    bases = [None if b is None else _array(b, name, 2, n, columns=2, allow_missing=allow_missing and name == "base")
             for b, name in ((base, "base"), (base_ddot, "base_ddot"))]
    return t, th, derivs, bases


def _noise_sds(options: AnalysisOptions, to_rad: float, derivs: list[np.ndarray | None]) -> dict[str, Any]:
    """The stated noise sds in rad (absolute angles; relative ones give correlated absolute ones, θ = T⁻¹φ),
    refused where the derivative they belong to was not given, and beyond the largest value of a human
    movement (:data:`~hns_core.kinematics.MAX_ABS_VALUES`, as the values themselves are: a unit error;
    the squares of larger ones overflow)."""
    for name, d in (("theta_dot_sd", derivs[0]), ("theta_ddot_sd", derivs[1])):
        if getattr(options, name) is not None and d is None:
            what = name[:-3]
            raise ProcessingError(f"{name} was given without {what}: it is the noise of a given {what}",
                                  path=(name,), expected=f"{what} as well, or no {name}")
    out: dict[str, Any] = {}
    corr = None
    for name in NOISE_SDS:
        value = getattr(options, name)
        if value is None:
            continue
        sd = np.asarray(value, dtype=float) * to_rad
        what = name[:-3]
        unit = {"theta": "rad", "theta_dot": "rad/s", "theta_ddot": "rad/s²"}[what]
        cap = MAX_ABS_VALUES[what]
        for j in np.flatnonzero(sd > cap).tolist()[:1]:
            raise ProcessingError(f"{name}[{j}] = {sd[j]:.6g} {unit} is more noise than any {what} of a human "
                                  f"movement (more than {cap:.3g} {unit}); is the unit right?", path=(name, j),
                                  expected=f"{name} ≤ {cap:.3g} {unit}")
        if options.convention == "relative":
            V = T_INV @ np.diag(sd * sd) @ T_INV.T  # θ = T⁻¹φ
            sd = np.sqrt(np.diag(V))
            with np.errstate(divide="ignore", invalid="ignore"):
                corr = np.where(np.outer(sd, sd) > 0, V / np.outer(sd, sd), np.eye(3))
        out[name] = sd
    if corr is not None:
        out["correlation"] = corr
    return out


def analyse_recording(recording: Recording, options: AnalysisOptions | None = None, *, chain: Chain | None = None,
                      threads: int = 1, max_frames: int | None = None) -> Analysis:
    """A file's Recording in, forces out: ``options.mapping`` finds θ1..θ3, then :func:`analyse`.

    Faults about samples carry the file's name, line (or sheet row), column and column name, as
    the reader recorded them; every note of the reader and the mapping is in the result's notes."""
    options = options or AnalysisOptions()
    try:
        selection = select(recording, options.mapping, options.convention, options.subject,
                           angle_unit=options.angle_unit)
    except InputError as e:
        raise _in_file(e, recording, None) from None
    n = selection.time.shape[0]
    if max_frames is not None and n > max_frames:
        raise LimitError(f"{n} frames; the limit is {max_frames}", file=recording.filename, path=("time",),
                         limit=max_frames, requested=n)
    for name in ("theta_dot_sd", "theta_ddot_sd"):
        if getattr(options, name) is not None:
            raise _in_file(ProcessingError(f"{name} was given, but a file gives no {name[:-3]}", path=(name,),
                                           expected=f"no {name} for files"), recording, None)
    # theta_sd is in the angles' unit: the one given, else the one the file's columns state
    sd_unit = options.angle_unit or selection.angle_unit
    if options.theta_sd is not None and sd_unit is None:
        raise _in_file(ProcessingError("theta_sd was given, but the file's angle columns are in different units",
                                       path=("theta_sd",), expected="angle_unit stated, the unit of theta_sd"),
                       recording, None)
    to_rad = np.pi / 180.0 if sd_unit == "deg" else 1.0
    theta_sd = None if options.theta_sd is None else tuple(v * to_rad for v in options.theta_sd)
    per_file = replace(options, angle_unit="rad", convention=selection.convention, theta_sd=theta_sd)
    source = {"file": recording.filename, **selection.source}
    settings = recording.extra.get("settings")
    unapplied = ()
    if settings and not recording.extra.get("settings_applied"):
        unapplied = (f"the file carries settings ({', '.join(list(settings)[:8])}) that analyse_recording does not "
                     "apply: pass them in the options (the service's file endpoint and hns batch apply them as the "
                     "JSON endpoint does)",)
    try:
        analysis = analyse(selection.time, selection.theta, per_file, base=selection.base, chain=chain,
                           threads=threads, max_frames=max_frames, allow_missing=True, source=source,
                           notes=tuple(recording.notes) + unapplied + selection.notes,
                           angle_unit=selection.angle_unit,
                           angle_unit_from=_unit_from(selection.source))
    except InputError as e:
        raise _in_file(e, recording, selection) from None
    # the unit the angles came in: the selection's (None for columns of different units), not the radians
    # they were handed to analyse in
    return replace(analysis, options=options, input=replace(analysis.input, angle_unit=selection.angle_unit))


def analyse_file(data: bytes, filename: str, options: AnalysisOptions | None = None, *, chain: Chain | None = None,
                 threads: int = 1, max_frames: int | None = None) -> Analysis:
    """A file's bytes in, forces out: :func:`~hns_core.readers.read_file` (with the mapping's
    ``time_unit``) then :func:`analyse_recording`; ``timings["read"]`` is the reading and mapping."""
    options = options or AnalysisOptions()
    started = perf_counter()
    try:
        recording = read_file(data, filename, time_unit=options.mapping.time_unit)
    except InputError as e:
        raise _in_file(e, None, None, filename) from None
    read = perf_counter() - started
    analysis = analyse_recording(recording, options, chain=chain, threads=threads, max_frames=max_frames)
    return replace(analysis, timings={"read": read, **analysis.timings})


def analyse_path(path: str | os.PathLike[str], options: AnalysisOptions | None = None, *,
                 chain: Chain | None = None, threads: int = 1, max_frames: int | None = None) -> Analysis:
    """A file on disk in, forces out: its bytes read (the file closed again at once), then
    :func:`analyse_file` with the file's name (echoed and used to break ties between formats, as an
    upload's is); ``timings["read"]`` includes reading it from disk::

        from hns_core import AnalysisOptions, analyse_path
        analysis = analyse_path("examples/trial_angles.csv", AnalysisOptions.create(angle_unit="deg"))

    Raises
    ------
    OSError
        The path cannot be read (FileNotFoundError, IsADirectoryError, PermissionError).
    InputError
        As :func:`analyse_file`.
    """
    p = Path(path)
    started = perf_counter()
    data = p.read_bytes()
    loaded = perf_counter() - started
    analysis = analyse_file(data, p.name, options, chain=chain, threads=threads, max_frames=max_frames)
    return replace(analysis, timings={**analysis.timings, "read": loaded + analysis.timings.get("read", 0.0)})


# --------------------------------------------------------------------------------------------


def _strength_notes(subject: Subject, omitted: bool) -> list[str]:
    """What strength_pct is measured against, and why a joint's is absent."""
    if omitted:
        return []
    notes = []
    if any(st.men_for_unsexed for st in subject.strength.values()):
        notes.append("strength_pct uses the men's published strengths: subject.sex is not given (give \"female\" "
                     "or \"male\", or subject.strength)")
    for joint, st in subject.strength.items():
        if not st.known:
            missing = [d for d in ("flexion", "extension") if getattr(st, d) is None]
            notes.append(f"strength_pct.{joint} is absent: no maximal {' and '.join(missing)} moment for this joint "
                         f"(no published value is built in; give subject.strength.{joint})")
    return notes


def _unit_from(source: MappingType[str, Any]) -> str:
    """Where a file's angle unit came from (:attr:`InputEcho.angle_unit_from`)."""
    if source.get("kind") != "columns":
        return "computed"
    origins = {c.get("unit_from") for c in source.get("columns", {}).values()}
    if len(origins) == 1 and origins <= {"file", "default"}:
        return origins.pop()
    return "given" if origins == {"user"} else "file and given"


def _in_file(err: InputError, rec: Recording | None, sel: AngleSelection | None, filename: str | None = None
             ) -> InputError:
    """The error with every fault placed in the file: its name, and for a sample of an angle or of
    the time, the line (or row), column and column name the reader recorded."""
    name = rec.filename if rec is not None else filename
    faults = []
    for f in err.faults:
        path = f.path
        if sel is not None and rec is not None and path and path[0] in ("theta", "theta_dot", "theta_ddot", "time",
                                                                        "base"):
            row = path[1] if len(path) > 1 and isinstance(path[1], int) else None
            j = path[2] if len(path) > 2 and isinstance(path[2], int) else None
            chans = sel.channels[j] if j is not None and j < len(sel.channels) else ()
            if path[0] in ("time", "base") and sel.channels:
                chans = sel.channels[0]
            ch = _channel_at(chans, row)
            if ch is not None:
                line = _locate(rec, row, ch) if row is not None else None
                col = getattr(ch, "column", None)
                label = getattr(ch, "label", None) or getattr(ch, "name", None)
                kind = rec.line_kind if f.line is None and line is not None and rec.line_kind != "line" else None
                f = replace(f, line=f.line if f.line is not None else line, line_kind=f.line_kind or kind,
                            column=f.column if f.column is not None else (None if path[0] == "time" else col),
                            column_name=f.column_name or ("time" if path[0] == "time" else label))
        faults.append(replace(f, file=f.file or name))
    return err.replaced(faults)


def _channel_at(chans: tuple[Any, ...], row: int | None) -> Any:
    """The channel a fault at ``row`` is about: the first whose value there is missing, else the first."""
    if not chans:
        return None
    if row is not None:
        for ch in chans:
            values = getattr(ch, "values", None)
            if values is None:
                values = ch.x
            if 0 <= row < values.shape[0] and np.isnan(values[row]):
                return ch
    return chans[0]


def _locate(rec: Recording, row: int, channel: Any) -> int | None:
    locate = getattr(rec, "locate", None)
    return locate(row, channel) if locate is not None else None


def _array(x: Any, name: str, ndim: int, n: int | None = None, *, allow_missing: bool = False,
           columns: int = 3) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be an array of numbers", path=(name,)) from None
    shape = "(n,)" if ndim == 1 else f"({n if n is not None else 'n'}, {columns})"
    if a.ndim != ndim or a.shape[0] < 1 or (ndim == 2 and a.shape[1] != columns) or (n is not None
                                                                                    and a.shape[0] != n):
        raise TrajectoryError(f"{name} must be a non-empty array of shape {shape}, got shape {a.shape}", path=(name,),
                              expected=f"an array of shape {shape}")
    bad = np.isinf(a) if allow_missing else ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)
        faults = [Fault(f"{name}{list(map(int, i))} is {float(a[tuple(i)])!r}", path=(name, *map(int, i)),
                        expected="a finite number") for i in idx[:20]]
        more = f" (and {len(idx) - 20} more)" if len(idx) > 20 else ""
        raise TrajectoryError(f"{name} has {len(idx)} non-finite value(s), first at {list(map(int, idx[0]))}{more}",
                              faults=faults)
    return a


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of :mod:`hns_core.kernels` by running one small
    analysis of each kind that uses them; nothing when the kernels are off."""
    if not kernels.ENABLED:
        return
    t = np.arange(400) / 100.0
    th = np.column_stack([np.sin(t), 0.5 * np.sin(2 * t), 0.3 * np.cos(3 * t)])
    analyse(t, th, AnalysisOptions(angle_unit="rad"))
    analyse(t, th, AnalysisOptions.create(angle_unit="rad", processing={"whittaker_lambda": "gcv"}))
    analyse(t, th, AnalysisOptions(angle_unit="rad"), base=np.column_stack([0.1 * t, 0.01 * np.sin(t)]))
    warm_up_uncertainty()

"""Anthropometry: the three segments of a subject, their defaults and sources, and validation.

The default subject follows the paper's table: segment lengths are Drillis–Contini
fractions of body height, masses are fractions of body mass, centres of gravity at
mid-length. The paper's table lost the trunk's mass fraction; we use Dempster's trunk
(hip to shoulder) 49.7 %, as tabulated by Winter, which fits the rest of the table
(neck 1.5 % + head 6.6 % = Dempster's head-and-neck 8.1 %). Every value can be overridden.

Derived values follow overrides: a new length moves the default CG to the new mid-length
and changes the default inertia; a new mass changes the default inertia.

Units: metres, kilograms, kg·m² (about the segment's own CG, for rotation in the sagittal
plane), N/m, m/s².
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from . import strength
from .errors import Fault, SubjectError
from .fields import Meta, described_fields, option

__all__ = ["SEGMENT_NAMES", "DEFAULTS", "SegmentOptions", "JointStrengthOptions", "StrengthOptions", "SubjectOptions",
           "SegmentSdOptions", "SubjectSdOptions", "Segment", "Subject", "check_sd"]

SEGMENT_NAMES: tuple[str, str, str] = ("trunk", "neck", "head")

#: The default anthropometry, with where each number comes from.
DEFAULTS: dict[str, Any] = {
    "height": 1.75,  # m; the subject of the paper's worked numbers (DERIVATION.md)
    "mass": 75.0,  # kg
    "gravity": 9.81,  # m/s²
    "stiffness": (0.0, 0.0, 0.0),  # N/m per spring; the paper gives no values
    "segments": {
        "trunk": {
            "length_fraction": 0.288,  # of height: shoulder (0.818 H) minus hip (0.530 H), Drillis–Contini
            "mass_fraction": 0.497,  # of body mass: Dempster's trunk via Winter (the paper's cell is empty)
            "com_fraction": 0.5,  # of length, from the proximal (lower) joint
            "inertia_model": "rod",  # uniform rod: m L²/12 about the CG
        },
        "neck": {
            "length_fraction": 0.052,  # chin (0.870 H) minus shoulder (0.818 H)
            "mass_fraction": 0.015,
            "com_fraction": 0.5,
            "inertia_model": "rod",
        },
        "head": {
            "length_fraction": 0.130,  # 1 − 0.870 H
            "mass_fraction": 0.066,
            "com_fraction": 0.5,
            "inertia_model": "sphere",  # solid sphere of radius L/2: (2/5) m (L/2)² = m L²/10
        },
    },
}

def _fractions(key: str, of: str) -> str:
    return ", ".join(f"{DEFAULTS['segments'][n][key]:.3f} {of} ({n})" for n in SEGMENT_NAMES)


_INERTIA_FACTOR = {"rod": 1.0 / 12.0, "sphere": 1.0 / 10.0}
_INERTIA_TEXT = {"rod": "m L²/12 (uniform rod)", "sphere": "m L²/10 (solid sphere of radius L/2)"}

# The ranges below hold every human (and a generous margin); they are there to catch values given in
# the wrong unit (a height of 175 is centimetres, not metres) and to keep the numerics well
# conditioned, not to judge anthropometry.


@dataclass(frozen=True)
class SegmentOptions:
    """Overrides for one segment, as given: every field optional (None: the default, from height and mass).

    Declared once with :func:`~hns_core.fields.option`: :meth:`Subject.create` checks the values
    against these declarations, and the service builds its request models and the query parameters
    of ``GET /v1/model/urdf`` from them. A new segment field is one line here (and its use).
    """

    length: float | None = option(
        None, doc="Segment length, proximal joint to distal joint (head: to the vertex), in m. Default: "
        + _fractions("length_fraction", "H") + ".", label="Length", unit="m", gt=0.001, le=3.0, nullable=True,
        example=0.504)
    mass: float | None = option(
        None, doc="Segment mass in kg. Default: " + _fractions("mass_fraction", "M") + ".", label="Mass", unit="kg",
        gt=0.001, le=700.0, nullable=True, example=37.275)
    com: float | None = option(
        None, doc="Distance of the centre of gravity from the segment's proximal joint, in m; must be less than the "
        "length. Default: half the length.", label="CG from proximal joint", unit="m", gt=0.0, le=3.0, nullable=True,
        example=0.252)
    inertia: float | None = option(
        None, doc="Moment of inertia about the segment's own centre of gravity for sagittal rotation, in kg·m². "
        "Default: " + "; ".join(f"{_INERTIA_TEXT[DEFAULTS['segments'][n]['inertia_model']]} for the {n}"
                                for n in SEGMENT_NAMES) + ".", label="Inertia about CG", unit="kg·m²", ge=0.0,
        le=100.0, nullable=True, example=0.789)


@dataclass(frozen=True)
class JointStrengthOptions:
    """A joint's maximal voluntary isometric moments, as given (each optional: None, the default)."""

    flexion: float | None = option(
        None, doc="Maximal voluntary flexion moment (tipping the segment above forward), N·m.", label="Flexion",
        unit="N·m", gt=0.0, le=5000.0, nullable=True, example=30.0)
    extension: float | None = option(
        None, doc="Maximal voluntary extension moment (tipping it backward), N·m.", label="Extension", unit="N·m",
        gt=0.0, le=5000.0, nullable=True, example=51.0)


@dataclass(frozen=True)
class StrengthOptions:
    """The subject's own strength, per joint; what is left out comes from the defaults (hns_core.strength)."""

    cervicothoracic: JointStrengthOptions | None = option(
        None, doc="The neck on the trunk (C7/T1). Default: Fice et al. 2014 (men: flexion 30 ± 6, extension "
        "51 ± 11 N·m); women: those × 0.68 and × 0.80 (Vasavada et al. 2008).", kind=JointStrengthOptions,
        label="Cervicothoracic (C7/T1)", nullable=True, example={"flexion": 30.0, "extension": 51.0})
    lumbosacral: JointStrengthOptions | None = option(
        None, doc="The trunk on the pelvis (L5/S1). Default: Moreno Catalá et al. 2018 (healthy adults: flexion 2.06 ± "
        "0.37, extension 3.86 ± 1.08 N·m per kg of body mass, for both sexes; docs/model.md).",
        kind=JointStrengthOptions, label="Lumbosacral (L5/S1)", nullable=True,
        example={"flexion": 150.0, "extension": 250.0})


def _segment(name: str, what: str, label: str, example: dict[str, float]) -> Any:
    return option(None, doc=f"Overrides for the {name} ({what}); lengths in m, masses in kg, inertia in kg·m².",
                  kind=SegmentOptions, label=label, nullable=True, example=example)


@dataclass(frozen=True)
class _SubjectValues:
    """The subject's values as given (the fields of :class:`SubjectOptions` but its ``sd``)."""

    height: float | None = option(
        None, doc=f"Body height in m. Default {DEFAULTS['height']:g} m.", label="Body height", unit="m", gt=0.2,
        le=3.0, nullable=True, example=1.75)
    mass: float | None = option(
        None, doc=f"Body mass in kg. Default {DEFAULTS['mass']:g} kg.", label="Body mass", unit="kg", gt=0.5,
        le=700.0, nullable=True, example=75.0)
    stiffness: tuple[float, float, float] | None = option(
        None, doc="[k1, k2, k3]: stiffness of each of the two identical springs per element, in N/m (trunk, neck, "
        "head). Default [0, 0, 0]: no springs.", kind=tuple, length=3, label="Springs", unit="N/m", ge=0.0, le=1e8,
        nullable=True, example=[0.0, 0.0, 0.0])
    gravity: float | None = option(
        None, doc=f"Gravitational acceleration in m/s² (acting downward). Default {DEFAULTS['gravity']:g} m/s².",
        label="Gravity", unit="m/s²", ge=0.0, le=100.0, nullable=True, example=9.81)
    trunk: SegmentOptions | None = _segment("trunk", "segment 1, base at hip level to C7", "Trunk (base to C7)",
                                            {"mass": 36.0})
    neck: SegmentOptions | None = _segment("neck", "segment 2, C7 to the head–neck joint",
                                           "Neck (C7 to head–neck joint)", {"length": 0.1})
    head: SegmentOptions | None = _segment("head", "segment 3, head–neck joint to vertex",
                                           "Head (head–neck joint to vertex)", {"mass": 4.8, "com": 0.1})


#: An example sd, as a share of the value's example (the documentation's).
_SD_EXAMPLE = 0.02


def _sd_options(cls: type, name: str, of: str, groups: Mapping[type, type]) -> type:
    """The standard deviations of ``cls``'s values, shaped like it and declared from its declarations:
    each number's sd in its unit (≥ 0, at most the value's own bound), a vector's sds, a group's own
    class of sds (``groups``: the class made for each group's kind)."""
    fields: list[tuple[str, Any, Any]] = []
    for fname, (_, meta) in described_fields(cls).items():
        label = meta.label or fname
        if meta.is_group:
            kind = groups[meta.kind]
            declared = described_fields(kind)
            first = next(iter(declared))
            fields.append((fname, Any, option(
                None, doc=f"Standard deviations of the {fname}'s values ({', '.join(declared)}), in their units.",
                kind=kind, label=f"{label}: standard deviations", nullable=True,
                example={first: declared[first][1].example})))
        elif meta.kind is tuple:
            fields.append((fname, Any, option(
                None, doc=f"Standard deviations of {fname} ({meta.length} values), in {meta.unit}.", kind=tuple,
                length=meta.length, unit=meta.unit, ge=0.0, le=meta.le, label=f"{label}: sd", nullable=True,
                example=[0.0] * (meta.length or 0))))
        else:
            fields.append((fname, Any, option(
                None, doc=f"Standard deviation of the {fname} in {meta.unit}.", unit=meta.unit, ge=0.0, le=meta.le,
                label=f"{label}: sd", nullable=True, example=_SD_EXAMPLE * meta.example)))
    made = dataclasses.make_dataclass(name, fields, frozen=True)
    made.__module__ = __name__
    made.__doc__ = f"Standard deviations of the values of :class:`{of}`, shaped like it (every field optional)."
    return made


#: ``subject.sd``'s shape, made from the declarations above: a new subject field has its sd with it.
SegmentSdOptions = _sd_options(SegmentOptions, "SegmentSdOptions", "SegmentOptions", {})
SubjectSdOptions = _sd_options(_SubjectValues, "SubjectSdOptions", "SubjectOptions", {SegmentOptions: SegmentSdOptions})


@dataclass(frozen=True)
class SubjectOptions(_SubjectValues):
    """The subject as given: every field optional (None: the default). Declared like
    :class:`SegmentOptions`; :meth:`Subject.create` takes these names."""

    sd: SubjectSdOptions | None = option(  # type: ignore[valid-type]
        None, doc="Standard deviations of the subject's values, shaped like the subject (height, mass, stiffness, "
        "gravity, and per segment length, mass, com, inertia; the same units), for the answer's uncertainty. A value "
        "the request gives is taken as measured (sd 0) unless this gives its sd; a default carries the "
        "between-person spread of its source (docs/model.md).", kind=SubjectSdOptions, label="Standard deviations",
        nullable=True, example={"height": 0.005, "trunk": {"mass": 2.0}})
    sex: str | None = option(
        None, doc="\"male\" or \"female\": which published strength the joint moments are compared with "
        "(strength_pct). Default: not given, the men's values, said in the answer.", kind=str,
        choices=("male", "female"), label="Sex", nullable=True, example="female")
    strength: StrengthOptions | None = option(
        None, doc="Maximal voluntary moments per joint, N·m, for strength_pct: {\"cervicothoracic\": "
        "{\"flexion\": .., \"extension\": ..}, \"lumbosacral\": {...}}. What is left out is the default: the neck's "
        "for the subject's sex, the lower back's per kg of body mass (docs/model.md).", kind=StrengthOptions,
        label="Strength", nullable=True,
        example={"lumbosacral": {"flexion": 150.0, "extension": 250.0}})


@dataclass(frozen=True)
class Segment:
    """One rigid segment of the chain.

    length:  distance from the proximal joint to the distal joint (m); for the head,
             to the vertex.
    mass:    kg.
    com:     distance of the centre of gravity from the proximal joint, along the segment (m).
    inertia: moment of inertia about the CG, for rotation in the sagittal plane (kg·m²).
    """

    name: str
    length: float
    mass: float
    com: float
    inertia: float

    @property
    def inertia_about_joint(self) -> float:
        """Moment of inertia about the proximal joint, J_G + m a² (kg·m²)."""
        return self.inertia + self.mass * self.com * self.com


@dataclass(frozen=True)
class Subject:
    """A subject: body height and mass, three segments, springs and gravity.

    Build one with :meth:`Subject.create`; the constructor takes resolved values.

    height, mass: body height (m) and total body mass (kg), the source of the defaults.
    trunk, neck, head: the segments (proximal to distal).
    stiffness: (k1, k2, k3), the stiffness of each of the two identical springs per element (N/m).
    gravity: magnitude of the gravitational acceleration (m/s²), acting downward.
    sources: for every resolved value, "given" or how the default was derived.
    """

    height: float
    mass: float
    trunk: Segment
    neck: Segment
    head: Segment
    stiffness: tuple[float, float, float]
    gravity: float
    sources: Mapping[str, str] = field(default_factory=dict, compare=False)
    #: ``subject.sd`` as given, checked (plain numbers, shaped like the subject): for the answer's
    #: uncertainty; not a value of the model, so it does not enter the comparison.
    sd: Mapping[str, Any] = field(default_factory=dict, compare=False)
    sex: str | None = field(default=None, compare=False)  # neither changes the dynamics: a chain serves both
    strength: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def segments(self) -> tuple[Segment, Segment, Segment]:
        return (self.trunk, self.neck, self.head)

    @classmethod
    def default(cls) -> Subject:
        """The embedded default subject (1.75 m, 75 kg, no springs)."""
        return cls.create()

    @classmethod
    def create(cls, *, at: tuple[str, ...] = (), **given: Any) -> Subject:
        """Resolve a subject from body height and mass plus any overrides.

        Parameters (the fields of :class:`SubjectOptions`, each optional)
        ----------
        height, mass:
            Body height (m) and mass (kg); defaults 1.75 m and 75 kg.
        stiffness:
            (k1, k2, k3) in N/m, each the stiffness of one of the two springs of an element;
            default (0, 0, 0).
        gravity:
            m/s², default 9.81.
        trunk, neck, head:
            Optional overrides, each a mapping with any of the fields of :class:`SegmentOptions`:
            ``length`` (m), ``mass`` (kg), ``com`` (m from the proximal joint) and ``inertia``
            (kg·m² about the CG). A value of None means "use the default".
        sd:
            Standard deviations of the values, shaped like the subject (:class:`SubjectSdOptions`), for
            the answer's uncertainty; checked here, kept as :attr:`sd`.
        at:
            Where the subject is in the caller's input (``("subject",)`` in an analysis request):
            the faults' paths start there.

        Raises
        ------
        SubjectError
            Listing every impossible value and every unknown field, each with its path, such as
            ``(*at, "trunk", "mass")``; the ranges are those :class:`SubjectOptions` and
            :class:`SegmentOptions` declare.
        """
        faults: list[Fault] = []
        sources: dict[str, str] = {}
        declared = described_fields(SubjectOptions)
        _unknown(faults, given, declared, at, "subject field")

        def scalar(name: str, default: float) -> float:
            value = given.get(name)
            if value is None:
                sources[name] = "default"
                return default
            sources[name] = "given"
            return _check(faults, (*at, name), value, declared[name][1])

        H = scalar("height", DEFAULTS["height"])
        M = scalar("mass", DEFAULTS["mass"])
        g = scalar("gravity", DEFAULTS["gravity"])
        k = _stiffness(given.get("stiffness"), declared["stiffness"][1], faults, sources, (*at, "stiffness"))
        segments = []
        for name in SEGMENT_NAMES:
            overrides = _overrides(given.get(name), faults, (*at, name))
            segments.append(_resolve_segment(name, overrides, H, M, faults, sources, (*at, name)))
        sd = _sd_values(given.get("sd"), SubjectSdOptions, faults, (*at, "sd"))
        sex = given.get("sex")
        if sex is not None:
            _check_declared(faults, (*at, "sex"), sex, declared["sex"][1])
        strength_given = _strength(given.get("strength"), faults, (*at, "strength"))
        resolved_strength = strength.resolve(strength_given, sex if sex in strength.SEXES else None, M)
        sources["sex"] = "given" if sex is not None else "not given"
        sources["strength"] = ("given, the rest default" if strength_given else "default") + \
            " (each value's source: strength.<joint>.source)"
        for name, (_, meta) in declared.items():  # declared, and not (yet) a value of the model
            if name in ("sex", "strength"):
                continue
            if name not in _resolved(cls) and given.get(name) is not None:
                _check_declared(faults, (*at, name), given[name], meta)
                sources[name] = "given (the model does not use it)"

        if not faults:
            total = sum(s.mass for s in segments)
            if total > M * (1 + 1e-12):
                faults.append(Fault(
                    f"the three segment masses add up to {total:.6g} kg, more than the body mass "
                    f"{M:.6g} kg; give the subject's body mass too",
                    path=(*at, "mass"), expected=f"a body mass of at least {total:.6g} kg"))
        if faults:
            summary = faults[0].detail if len(faults) == 1 else f"{len(faults)} impossible subject values"
            raise SubjectError(summary, faults=faults)
        return cls(H, M, *segments, stiffness=tuple(float(x) for x in k), gravity=g, sources=sources, sd=sd,
                   sex=sex, strength=resolved_strength)

    def as_dict(self) -> dict[str, Any]:
        """The resolved parameters, JSON-serialisable, with units in the keys' documentation."""
        return {
            "height": self.height,
            "mass": self.mass,
            "gravity": self.gravity,
            "stiffness": list(self.stiffness),
            **{s.name: {"length": s.length, "mass": s.mass, "com": s.com, "inertia": s.inertia}
               for s in self.segments},
            "sex": self.sex,
            "strength": {joint: st.as_dict() for joint, st in self.strength.items()},
            "sources": dict(self.sources),
            **({"sd": _copy_sd(self.sd)} if self.sd else {}),
        }


def _resolved(cls: type) -> set[str]:
    """The values the model holds (a Subject's, a Segment's): the declared options it resolves."""
    return {f.name for f in dataclasses.fields(cls)}


def check_sd(sd: Any, at: tuple[str | int, ...] = ("subject", "sd")) -> dict[str, Any]:
    """``subject.sd`` checked against :class:`SubjectSdOptions` and resolved to plain numbers (a dict
    shaped like the subject: ``{"height": 0.005, "stiffness": [..], "trunk": {"mass": 2.0}}``);
    every fault at once, each with its path."""
    faults: list[Fault] = []
    out = _sd_values(sd, SubjectSdOptions, faults, at)
    if faults:
        raise SubjectError(faults[0].detail if len(faults) == 1 else f"{len(faults)} impossible standard deviations",
                           faults=faults)
    return out


def _sd_values(value: Any, cls: type, faults: list[Fault], at: tuple[str | int, ...]) -> dict[str, Any]:
    """The sds given for the fields of ``cls`` (an sd class), checked against their declarations."""
    if value is None:
        return {}
    declared = described_fields(cls)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {name: getattr(value, name) for name in declared}
    if not isinstance(value, Mapping):
        faults.append(Fault(f"must be an object of standard deviations shaped like the subject, got {value!r}",
                            path=at, expected="an object with any of " + ", ".join(declared)))
        return {}
    _unknown(faults, value, declared, at, "standard deviation (no such value of the subject)")
    out: dict[str, Any] = {}
    for name, (_, meta) in declared.items():
        v = value.get(name)
        if v is None:
            continue
        if meta.is_group:
            out[name] = _sd_values(v, meta.kind, faults, (*at, name))
        elif meta.kind is tuple:
            values = list(v) if isinstance(v, (list, tuple)) else None
            if values is None or len(values) != meta.length:
                faults.append(Fault(f"must be {meta.length} standard deviations in {meta.unit}", path=(*at, name),
                                    expected=f"an array of {meta.length} numbers ≥ 0"))
                continue
            out[name] = [_check(faults, (*at, name, i), x, meta) for i, x in enumerate(values)]
        else:
            out[name] = _check(faults, (*at, name), v, meta)
    return out


def _copy_sd(sd: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _copy_sd(v) if isinstance(v, Mapping) else list(v) if isinstance(v, (list, tuple)) else v
            for k, v in sd.items()}


def _unknown(faults: list[Fault], given: Mapping[str, Any], declared: Mapping[str, Any],
             at: tuple[str | int, ...], what: str) -> None:
    for key in sorted(set(given) - set(declared)):
        faults.append(Fault(f"unknown {what} {key!r}", path=(*at, key), expected="one of " + ", ".join(declared)))


def _stiffness(value: Any, meta: Meta, faults: list[Fault], sources: dict[str, str],
               at: tuple[str | int, ...]) -> tuple[float, ...]:
    if value is None:
        sources["stiffness"] = "default: no springs"
        return DEFAULTS["stiffness"]
    sources["stiffness"] = "given"
    values = list(value) if isinstance(value, (list, tuple)) else None
    if values is None or len(values) != meta.length:
        faults.append(Fault(f"must be three values [k1, k2, k3] in {meta.unit}", path=at,
                            expected=f"an array of {meta.length} non-negative numbers"))
        return (0.0,) * (meta.length or 3)
    return tuple(_check(faults, (*at, i), v, meta) for i, v in enumerate(values))


def _fields_of(value: Any, cls: type, faults: list[Fault], at: tuple[str | int, ...], what: str, expected: str,
               unknown: str) -> Mapping[str, Any] | None:
    """``value`` (an instance of the declared ``cls``, or a mapping) as a mapping of its declared fields,
    a fault for anything else and for unknown keys; None when it is not an object."""
    declared = described_fields(cls)
    if isinstance(value, cls):
        value = {name: getattr(value, name) for name in declared}
    if not isinstance(value, Mapping):
        faults.append(Fault(f"must be {what}, got {value!r}", path=at, expected=expected))
        return None
    _unknown(faults, value, declared, at, unknown)
    return value


def _strength(value: Any, faults: list[Fault], at: tuple[str | int, ...]) -> dict[str, dict[str, float]]:
    """``subject.strength`` as {joint: {direction: N·m}}, each value checked against its declaration."""
    if value is None:
        return {}
    value = _fields_of(value, StrengthOptions, faults, at, "an object of joints",
                       "an object with any of " + ", ".join(described_fields(StrengthOptions)), "strength joint")
    if value is None:
        return {}
    declared = described_fields(JointStrengthOptions)
    out: dict[str, dict[str, float]] = {}
    for joint in described_fields(StrengthOptions):
        own = value.get(joint)
        if own is None:
            continue
        own = _fields_of(own, JointStrengthOptions, faults, (*at, joint), "an object with flexion and extension in N·m",
                         "{\"flexion\": N·m, \"extension\": N·m}", "strength direction")
        if own is not None:
            out[joint] = {d: _check(faults, (*at, joint, d), own[d], declared[d][1]) for d in declared
                          if own.get(d) is not None}
    return out


def _overrides(value: Any, faults: list[Fault], at: tuple[str | int, ...]) -> dict[str, Any]:
    """A segment's overrides as a mapping of declared fields (faults for unknown ones)."""
    if value is None:
        return {}
    value = _fields_of(value, SegmentOptions, faults, at, "an object of segment fields",
                       "an object with any of " + ", ".join(described_fields(SegmentOptions)), "segment field")
    return {} if value is None else dict(value)


def _resolve_segment(name: str, given: dict[str, Any], H: float, M: float,
                     faults: list[Fault], sources: dict[str, str], at: tuple[str | int, ...]) -> Segment:
    d = DEFAULTS["segments"][name]
    declared = described_fields(SegmentOptions)

    def pick(key: str, default: float, how: str) -> float:
        value = given.get(key)
        if value is None:
            sources[f"{name}.{key}"] = how
            return default
        sources[f"{name}.{key}"] = "given"
        return _check(faults, (*at, key), value, declared[key][1])

    L = pick("length", d["length_fraction"] * H, f"default: {d['length_fraction']} × height")
    m = pick("mass", d["mass_fraction"] * M, f"default: {d['mass_fraction']} × body mass")
    a = pick("com", d["com_fraction"] * L, f"default: {d['com_fraction']} × length")
    shape = d["inertia_model"]
    J = pick("inertia", _INERTIA_FACTOR[shape] * m * L**2, f"default: {_INERTIA_TEXT[shape]}")
    for key in declared:  # declared, and not (yet) a value of the model
        if key not in _resolved(Segment) and given.get(key) is not None:
            _check_declared(faults, (*at, key), given[key], declared[key][1])
            sources[f"{name}.{key}"] = "given (the model does not use it)"
    if math.isfinite(L) and math.isfinite(a) and L > 0 and a > 0 and not a < L:
        faults.append(Fault(f"the centre of gravity ({a:.6g} m from the proximal joint) is not inside "
                            f"the segment (length {L:.6g} m)", path=(*at, "com"),
                            expected=f"a distance greater than 0 and less than {L:.6g} m"))
    return Segment(name, L, m, a, J)


def _check_declared(faults: list[Fault], path: tuple[str | int, ...], value: Any, meta: Meta) -> None:
    """A field the model does not use: checked against its declaration only."""
    if not meta.accepts(value):
        faults.append(Fault(f"must be {meta.describe()}, got {value!r}", path=path, expected=meta.describe()))


def _range(meta: Meta) -> str:
    """The accepted range in words: "more than 0.2 and at most 3 m"."""
    low = f"at least {meta.ge:g}" if meta.ge is not None else f"more than {meta.gt:g}"
    return f"{low} and at most {meta.le:g} {meta.unit}"


def _check(faults: list[Fault], path: tuple[str | int, ...], value: Any, meta: Meta) -> float:
    """Validate one number against its declared range; record a fault and return NaN when it is impossible."""
    unit = meta.unit
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        faults.append(Fault(f"must be a number ({unit}), got {value!r}", path=path, expected="a number"))
        return math.nan
    x = float(value)
    low = meta.ge if meta.ge is not None else meta.gt
    assert low is not None and meta.le is not None  # every number of the subject is declared with its range
    too_low = x < low or (x == low and meta.ge is None)
    if not math.isfinite(x) or too_low or x > meta.le:
        hint = ""
        if path[-1] == "height" and 30 <= x <= 300:
            hint = " (is it in centimetres? give metres)"
        elif x > meta.le and unit == "kg" and x <= 1000 * meta.le:
            hint = " (is it in grams? give kilograms)"
        faults.append(Fault(f"must be {_range(meta)}, got {x:g} {unit}{hint}", path=path,
                            expected=f"a number {_range(meta)}"))
        return math.nan if not math.isfinite(x) else x
    return x

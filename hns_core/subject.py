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

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import Fault, SubjectError

__all__ = ["SEGMENT_NAMES", "DEFAULTS", "LIMITS", "Limit", "Segment", "Subject"]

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

@dataclass(frozen=True)
class Limit:
    """The accepted range of one kind of value: (low, high], or [low, high] when ``low_inclusive``."""

    low: float
    high: float
    unit: str
    low_inclusive: bool = False

    def describe(self) -> str:
        lo = "at least" if self.low_inclusive else "more than"
        return f"{lo} {self.low:g} and at most {self.high:g} {self.unit}"


#: What the model accepts. The ranges hold every human (and a generous margin); they are there
#: to catch values given in the wrong unit (a height of 175 is centimetres, not metres) and to
#: keep the numerics well conditioned, not to judge anthropometry.
LIMITS: dict[str, Limit] = {
    "height": Limit(0.2, 3.0, "m"),
    "mass": Limit(0.5, 700.0, "kg"),
    "length": Limit(0.001, 3.0, "m"),
    "segment_mass": Limit(0.001, 700.0, "kg"),
    "com": Limit(0.0, 3.0, "m"),
    "inertia": Limit(0.0, 100.0, "kg·m²", low_inclusive=True),
    "stiffness": Limit(0.0, 1e8, "N/m", low_inclusive=True),
    "gravity": Limit(0.0, 100.0, "m/s²", low_inclusive=True),
}

_INERTIA_FACTOR = {"rod": 1.0 / 12.0, "sphere": 1.0 / 10.0}
_SEGMENT_FIELDS = ("length", "mass", "com", "inertia")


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

    @property
    def segments(self) -> tuple[Segment, Segment, Segment]:
        return (self.trunk, self.neck, self.head)

    @classmethod
    def default(cls) -> Subject:
        """The embedded default subject (1.75 m, 75 kg, no springs)."""
        return cls.create()

    @classmethod
    def create(
        cls,
        *,
        height: float | None = None,
        mass: float | None = None,
        stiffness: tuple[float, float, float] | list[float] | None = None,
        gravity: float | None = None,
        trunk: Mapping[str, float | None] | None = None,
        neck: Mapping[str, float | None] | None = None,
        head: Mapping[str, float | None] | None = None,
        at: tuple[str, ...] = (),
    ) -> Subject:
        """Resolve a subject from body height and mass plus any overrides.

        Parameters
        ----------
        height, mass:
            Body height (m) and mass (kg); defaults 1.75 m and 75 kg.
        stiffness:
            (k1, k2, k3) in N/m, each the stiffness of one of the two springs of an element;
            default (0, 0, 0).
        gravity:
            m/s², default 9.81.
        trunk, neck, head:
            Optional overrides, each a mapping with any of ``length`` (m), ``mass`` (kg),
            ``com`` (m from the proximal joint) and ``inertia`` (kg·m² about the CG).
            A value of None means "use the default".

        at:
            Where the subject is in the caller's input (``("subject",)`` in an analysis request):
            the faults' paths start there.

        Raises
        ------
        SubjectError
            Listing every impossible value, each with its path, such as ``(*at, "trunk", "mass")``.
        """
        faults: list[Fault] = []
        sources: dict[str, str] = {}

        def scalar(name: str, value: Any, default: float) -> float:
            if value is None:
                sources[name] = "default"
                return default
            sources[name] = "given"
            return _check(faults, (*at, name), value, LIMITS[name])

        H = scalar("height", height, DEFAULTS["height"])
        M = scalar("mass", mass, DEFAULTS["mass"])
        g = scalar("gravity", gravity, DEFAULTS["gravity"])

        if stiffness is None:
            k = DEFAULTS["stiffness"]
            sources["stiffness"] = "default: no springs"
        else:
            sources["stiffness"] = "given"
            k_list = list(stiffness) if isinstance(stiffness, (list, tuple)) else None
            if k_list is None or len(k_list) != 3:
                faults.append(Fault("must be three values [k1, k2, k3] in N/m", path=(*at, "stiffness"),
                                    expected="an array of 3 non-negative numbers"))
                k = (0.0, 0.0, 0.0)
            else:
                k = tuple(_check(faults, (*at, "stiffness", i), v, LIMITS["stiffness"])
                          for i, v in enumerate(k_list))

        overrides = {"trunk": trunk, "neck": neck, "head": head}
        segments = []
        for name in SEGMENT_NAMES:
            given = dict(overrides[name] or {})
            unknown = set(given) - set(_SEGMENT_FIELDS)
            for key in sorted(unknown):
                faults.append(Fault(f"unknown segment field {key!r}", path=(*at, name, key),
                                    expected="one of " + ", ".join(_SEGMENT_FIELDS)))
            segments.append(_resolve_segment(name, given, H, M, faults, sources, (*at, name)))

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
        return cls(H, M, *segments, stiffness=tuple(float(x) for x in k), gravity=g, sources=sources)

    def as_dict(self) -> dict[str, Any]:
        """The resolved parameters, JSON-serialisable, with units in the keys' documentation."""
        return {
            "height": self.height,
            "mass": self.mass,
            "gravity": self.gravity,
            "stiffness": list(self.stiffness),
            **{s.name: {"length": s.length, "mass": s.mass, "com": s.com, "inertia": s.inertia}
               for s in self.segments},
            "sources": dict(self.sources),
        }


def _resolve_segment(name: str, given: dict[str, Any], H: float, M: float,
                     faults: list[Fault], sources: dict[str, str], at: tuple[str, ...]) -> Segment:
    d = DEFAULTS["segments"][name]

    def pick(key: str, default: float, how: str, limit: str) -> float:
        value = given.get(key)
        if value is None:
            sources[f"{name}.{key}"] = how
            return default
        sources[f"{name}.{key}"] = "given"
        return _check(faults, (*at, key), value, LIMITS[limit])

    L = pick("length", d["length_fraction"] * H, f"default: {d['length_fraction']} × height", "length")
    m = pick("mass", d["mass_fraction"] * M, f"default: {d['mass_fraction']} × body mass", "segment_mass")
    a = pick("com", d["com_fraction"] * L, f"default: {d['com_fraction']} × length", "com")
    shape = d["inertia_model"]
    formula = "m L²/12 (uniform rod)" if shape == "rod" else "m L²/10 (solid sphere of radius L/2)"
    J = pick("inertia", _INERTIA_FACTOR[shape] * m * L**2, f"default: {formula}", "inertia")
    if math.isfinite(L) and math.isfinite(a) and L > 0 and a > 0 and not a < L:
        faults.append(Fault(f"the centre of gravity ({a:.6g} m from the proximal joint) is not inside "
                            f"the segment (length {L:.6g} m)", path=(*at, "com"),
                            expected=f"a distance greater than 0 and less than {L:.6g} m"))
    return Segment(name, L, m, a, J)


def _check(faults: list[Fault], path: tuple[str | int, ...], value: Any, limit: Limit) -> float:
    """Validate one number against its range; record a fault and return NaN when it is impossible."""
    unit = limit.unit
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        faults.append(Fault(f"must be a number ({unit}), got {value!r}", path=path, expected="a number"))
        return math.nan
    x = float(value)
    too_low = x < limit.low or (x == limit.low and not limit.low_inclusive)
    if not math.isfinite(x) or too_low or x > limit.high:
        hint = ""
        if path[-1] == "height" and 30 <= x <= 300:
            hint = " (is it in centimetres? give metres)"
        elif x > limit.high and unit == "kg" and x <= 1000 * limit.high:
            hint = " (is it in grams? give kilograms)"
        faults.append(Fault(f"must be {limit.describe()}, got {x:g} {unit}{hint}", path=path,
                            expected=f"a number {limit.describe()}"))
        return math.nan if not math.isfinite(x) else x
    return x

"""The subject part: how F moves with the subject's values, exactly to first order.

F = Y(θ, θ̇, θ̈, a) π + S(θ): linear in the nine lumped inertial parameters π (the regressor of
:func:`hns_core.equations.regressor_from`), and π a closed-form function of the lengths, masses,
CG distances and inertias (:func:`~hns_core.equations.lumped_jacobian`); the springs' term in
closed form too. Each resolved value is a function of the primary quantities it came from: a
given value is itself (sd 0 unless ``subject.sd`` gives one), a default is its ratio times the
values it follows (trunk length = 0.288 × height, its CG = 0.5 × its length, its inertia = m L²/12),
so ∂F/∂(primary) = ∂F/∂(resolved) · ∂(resolved)/∂(primary), and the subject part per frame is
√(gᵀ Σ g) with g that gradient and Σ the primaries' covariance (:mod:`.population`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import equations as eq
from ..subject import DEFAULTS, Subject, check_sd
from . import population as pop

__all__ = ["SubjectSpread", "subject_spread", "subject_echo", "check_sd"]

_INERTIA_FACTOR = {"rod": 1.0 / 12.0, "sphere": 1.0 / 10.0}
# the resolved values: 12 segment values (eq.RESOLVED_NAMES), then k1..k3, then g
_R = {name: i for i, name in enumerate(eq.RESOLVED_NAMES)}
_RK = 12
_RG = 15


@dataclass(frozen=True, eq=False)
class SubjectSpread:
    """The primaries with a spread: their names, the Jacobian of the 16 resolved values in them
    (16, P) and the factor of their covariance (P, P) (Σ = F Fᵀ). Numbers only: the echo is made per
    request (:func:`subject_echo`)."""

    names: tuple[str, ...]
    jacobian: np.ndarray
    factor: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.names) == 0

    def gradient_factor(self) -> np.ndarray:
        """(16, P) G with Var(F) = |∂F/∂resolved · G|² per output."""
        return self.jacobian @ self.factor

    def frame_factors(self, subject: Subject) -> tuple[np.ndarray, np.ndarray | None, bool, bool]:
        """What the estimate's per-frame pass needs, made once per spread (a spread is kept per subject value,
        :func:`subject_spread`, so ``subject`` is always the one it was made for): G (:meth:`gradient_factor`),
        LJG = ∂π/∂(resolved) G (None without a spread), the regressor's columns through the lumped parameters,
        and whether a spread reaches the springs' and gravity's columns (then G's rows for them are used too).
        Only the nine lumped parameters moving, LJG is the factor of their covariance, at most nine columns.
        The arrays are shared by every estimate with this spread: never written (they stay writeable, as the
        compiled kernel's one signature has them)."""
        hit = self.__dict__.get("_frame_factors")
        if hit is None:
            G = self.gradient_factor()
            springs = bool(any(subject.stiffness) or np.any(G[12:15]))
            gravity = bool(np.any(G[15]))
            LJG = eq.lumped_jacobian(subject) @ G[:12] if not self.empty else None
            if LJG is not None and not (springs or gravity):
                w, V = np.linalg.eigh(LJG @ LJG.T)
                keep = w > max(float(w.max()), 0.0) * 1e-14
                LJG = np.ascontiguousarray(V[:, keep] * np.sqrt(w[keep]))
            hit = self.__dict__["_frame_factors"] = (G, LJG, springs, gravity)
        return hit


def subject_spread(subject: Subject, sd: Mapping[str, Any] | None = None) -> SubjectSpread:
    """The primaries of ``subject`` with their spread: given values with ``sd``'s sd (0 unless given),
    defaults with the population's (:mod:`.population`), each resolved value's dependence on them.
    (Kept per subject value and sd: the same subject gives the same spread.)"""
    sd = check_sd(sd)
    key = (subject.height, subject.mass, subject.gravity, subject.stiffness,
           tuple((g.length, g.mass, g.com, g.inertia) for g in subject.segments),
           tuple(sorted(subject.sources.items())), repr(sorted(sd.items())))
    hit = _SPREADS.get(key)
    if hit is None:
        hit = _subject_spread(subject, sd)
        if len(_SPREADS) > 256:
            _SPREADS.clear()
        _SPREADS[key] = hit
    return hit


_SPREADS: dict[tuple, SubjectSpread] = {}


def _subject_spread(subject: Subject, sd: dict[str, Any]) -> SubjectSpread:
    """The primaries with a spread (sd > 0), their Jacobian and the factor of their covariance: the
    population's correlations among the correlated defaults, the rest independent."""
    chain = _Resolved(subject)
    spread = [(n, s) for n, (s, _) in _parameters(subject, sd).items() if s > 0]
    names = [n for n, _ in spread]
    P = len(names)
    J = np.stack([_column(n, subject, chain) for n in names], axis=1) if P else np.zeros((16, 0))
    R = np.eye(P)
    for a in range(P):
        for b in range(P):
            if a != b and names[a] in pop.CORRELATED and names[b] in pop.CORRELATED:
                R[a, b] = pop.CORRELATION[pop.CORRELATED.index(names[a]), pop.CORRELATED.index(names[b])]
    sds = np.asarray([s for _, s in spread])
    cov = R * np.outer(sds, sds)
    w, V = np.linalg.eigh(cov) if P else (np.zeros(0), np.zeros((0, 0)))
    factor = V * np.sqrt(np.maximum(w, 0.0)) if P else np.zeros((0, 0))
    return SubjectSpread(tuple(names), J, factor)


def _d_of(*pairs: tuple[int, float]) -> np.ndarray:
    """A change of the 16 resolved values: ``(index, amount)`` pairs, summed."""
    v = np.zeros(16)
    for i, c in pairs:
        v[i] += c
    return v


class _Resolved:
    """How each resolved segment value depends on the segment's own length and mass, where it is a default
    (its CG distance a fraction of the length, its inertia κ m L²): for the chain rule."""

    def __init__(self, subject: Subject) -> None:
        src = subject.sources
        self.segs = subject.segments
        self.deps: dict[str, dict[str, float]] = {}
        for s in self.segs:
            name = s.name
            d = DEFAULTS["segments"][name]
            com_default = src.get(f"{name}.com", "given") != "given"
            J_default = src.get(f"{name}.inertia", "given") != "given"
            kappa = _INERTIA_FACTOR[d["inertia_model"]]
            # resolved a_i and J_i as functions of L_i and m_i when they are defaults
            self.deps[name] = {"da_dL": d["com_fraction"] if com_default else 0.0,
                               "dJ_dL": 2.0 * kappa * s.mass * s.length if J_default else 0.0,
                               "dJ_dm": kappa * s.length ** 2 if J_default else 0.0}

    def through_length(self, i: int, dL: float) -> np.ndarray:
        """The resolved values moved by a change dL of segment i's length."""
        name = self.segs[i].name
        deps = self.deps[name]
        return _d_of((_R[f"{name}.length"], dL), (_R[f"{name}.com"], deps["da_dL"] * dL),
                     (_R[f"{name}.inertia"], deps["dJ_dL"] * dL))

    def through_mass(self, i: int, dm: float) -> np.ndarray:
        """The resolved values moved by a change dm of segment i's mass."""
        name = self.segs[i].name
        return _d_of((_R[f"{name}.mass"], dm), (_R[f"{name}.inertia"], self.deps[name]["dJ_dm"] * dm))


def _parameters(subject: Subject, sd: dict[str, Any]) -> dict[str, tuple[float, str]]:
    """Every primary of ``subject``, in the echo's order, with its sd and where that came from: ``sd``'s
    value where it gives one, 0 for a given value (taken as measured), else the population's sd of the
    default's ratio (:mod:`.population`). Which primary a value is decides its column too (:func:`_column`)."""
    src = subject.sources
    out: dict[str, tuple[float, str]] = {}
    for key, default_sd, unit in (("height", pop.HEIGHT_SD_M, "m"), ("mass", pop.MASS_SD_KG, "kg")):
        if key in sd:
            out[key] = (sd[key], f"subject.sd.{key} given")
        elif src.get(key) == "given":
            out[key] = (0.0, f"given: taken as measured ({unit})")
        else:
            out[key] = (default_sd, pop.SOURCES[key])
    out["gravity"] = (sd.get("gravity", 0.0), "subject.sd.gravity given" if "gravity" in sd
                      else "a constant (sd 0 unless subject.sd gives one)")
    k_sd = sd.get("stiffness", [0.0, 0.0, 0.0])
    for j in range(3):
        out[f"stiffness[{j}]"] = (k_sd[j], "subject.sd.stiffness given" if "stiffness" in sd else
                                  ("given: taken as measured" if src.get("stiffness") == "given" else
                                   "no springs by default"))
    for s in subject.segments:
        name = s.name
        d = DEFAULTS["segments"][name]
        seg_sd = sd.get(name, {})
        defaults = {"length": (pop.LENGTH_FRACTION_SD[name], "length_fraction", "m"),
                    "mass": (pop.MASS_FRACTION_RELATIVE_SD[name] * d["mass_fraction"], "mass_fraction", "kg"),
                    "com": (pop.COM_FRACTION_SD[name], "com_fraction", "m"),
                    "inertia": (pop.INERTIA_RELATIVE_SD[name] * _INERTIA_FACTOR[d["inertia_model"]],
                                "inertia_factor", "kg·m²")}
        for value, (default_sd, ratio, unit) in defaults.items():
            if value in seg_sd:
                out[f"{name}.{value}"] = (seg_sd[value], f"subject.sd.{name}.{value} given")
            elif src.get(f"{name}.{value}") == "given":
                out[f"{name}.{value}"] = (0.0, f"given: taken as measured ({unit})")
            else:
                out[f"{name}.{ratio}"] = (default_sd, pop.SOURCES[ratio])
    return out


def _column(name: str, subject: Subject, chain: _Resolved) -> np.ndarray:
    """(16,) how the resolved values move with the primary ``name`` (one of :func:`_parameters`' names):
    a given value is itself, a default's ratio moves it by the values the ratio multiplies (∂L/∂f = H,
    ∂m/∂f = M, ∂a/∂f = L, ∂J/∂κ = m L²), height and mass every default that follows them."""
    if name in ("height", "mass"):
        col = np.zeros(16)
        for i, s in enumerate(subject.segments):
            d = DEFAULTS["segments"][s.name]
            if name == "height" and subject.sources.get(f"{s.name}.length") != "given":
                col += chain.through_length(i, d["length_fraction"])
            if name == "mass" and subject.sources.get(f"{s.name}.mass") != "given":
                col += chain.through_mass(i, d["mass_fraction"])
        return col
    if name == "gravity":
        return _d_of((_RG, 1.0))
    if name.startswith("stiffness["):
        return _d_of((_RK + int(name[10]), 1.0))
    seg, value = name.split(".")
    i = [s.name for s in subject.segments].index(seg)
    s = subject.segments[i]
    if value in ("length", "length_fraction"):
        return chain.through_length(i, 1.0 if value == "length" else subject.height)
    if value in ("mass", "mass_fraction"):
        return chain.through_mass(i, 1.0 if value == "mass" else subject.mass)
    if value in ("com", "com_fraction"):
        return _d_of((_R[f"{seg}.com"], 1.0 if value == "com" else s.length))
    return _d_of((_R[f"{seg}.inertia"], 1.0 if value == "inertia" else s.mass * s.length ** 2))


def subject_echo(subject: Subject, sd: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The subject part's echo, made from this request's subject and sd each time (never the kept spread's):
    every primary with its sd and source, and which of those with a spread the population correlates."""
    params = _parameters(subject, check_sd(sd))
    used = sorted(n for n, (s, _) in params.items() if s > 0 and n in pop.CORRELATED)
    return {"parameters": {n: {"sd": s, "source": source} for n, (s, source) in params.items()},
            "correlated": used if len(used) > 1 else [],
            "correlation_source": "ANSUR II men (height, mass and the length fractions); the rest independent"}


def resolved_gradients(subject: Subject, s: np.ndarray, c: np.ndarray, Y: np.ndarray, linear: bool,
                       theta: np.ndarray, *, springs: bool = True, gravity: bool = True) -> np.ndarray:
    """∂F/∂(resolved values) (m, 3, 16) for frames with regressor Y (m, 3, 9), s = sin θ, c = cos θ
    (for the linear model the small-angle forms: θ for sin θ, 1 for cos θ). ``springs``/``gravity``
    False leave those columns zero (when no spread reaches them)."""
    m = Y.shape[0]
    D = np.zeros((m, 3, 16))
    D[:, :, :12] = Y @ eq.lumped_jacobian(subject)
    if springs:
        ss, cc = (theta, np.ones_like(theta)) if linear else (s, c)
        dk, dres = eq.spring_parameter_derivatives_from(subject, ss, cc)
        D[:, :, :12] += dres
        D[:, :, _RK:_RK + 3] = dk
    if gravity:
        gamma = eq.mass_moments(subject)
        D[:, :, _RG] = -gamma * (theta if linear else s)
    return D

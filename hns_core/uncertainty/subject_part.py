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
from ..subject import DEFAULTS, Segment, Subject, check_sd
from . import population as pop

__all__ = ["SubjectSpread", "subject_spread", "check_sd"]

_INERTIA_FACTOR = {"rod": 1.0 / 12.0, "sphere": 1.0 / 10.0}
# the resolved values: 12 segment values (eq.RESOLVED_NAMES), then k1..k3, then g
_R = {name: i for i, name in enumerate(eq.RESOLVED_NAMES)}
_RK = 12
_RG = 15


@dataclass(frozen=True, eq=False)
class SubjectSpread:
    """The primaries with a spread: their names, the Jacobian of the 16 resolved values in them
    (16, P), the factor of their covariance (P, P) (Σ = F Fᵀ), and the echo."""

    names: tuple[str, ...]
    jacobian: np.ndarray
    factor: np.ndarray
    echo: dict[str, Any]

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
    chain = _Resolved(subject)
    p = _Primaries()
    _body_primaries(p, chain, subject, sd)
    for i, s in enumerate(subject.segments):
        _segment_primaries(p, chain, subject, sd, i, s)
    return p.spread()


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
                               "dJ_dm": kappa * s.length ** 2 if J_default else 0.0,
                               "kappa": kappa}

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


class _Primaries:
    """The primaries found so far: each with its column of the Jacobian, its sd and the name it has in the
    population's correlations; every one echoed, those of sd 0 left out of the spread."""

    def __init__(self) -> None:
        self.cols: list[np.ndarray] = []
        self.names: list[str] = []
        self.sds: list[float] = []
        self.echo: dict[str, Any] = {}
        self.corr_names: list[str] = []

    def add(self, name: str, column: np.ndarray, s: float, source: str, key: str | None = None) -> None:
        self.echo[name] = {"sd": s, "source": source}
        if s > 0:
            self.cols.append(column)
            self.names.append(name)
            self.sds.append(s)
            self.corr_names.append(key or name)

    def spread(self) -> SubjectSpread:
        """The Jacobian (16, P), the factor of the covariance: the population's correlations among the
        correlated defaults, the rest independent."""
        names, corr_names = self.names, self.corr_names
        P = len(names)
        J = np.stack(self.cols, axis=1) if P else np.zeros((16, 0))
        R = np.eye(P)
        for a in range(P):
            for b in range(P):
                if a != b and corr_names[a] in pop.CORRELATED and corr_names[b] in pop.CORRELATED:
                    R[a, b] = pop.CORRELATION[pop.CORRELATED.index(corr_names[a]),
                                              pop.CORRELATED.index(corr_names[b])]
        s = np.asarray(self.sds)
        cov = R * np.outer(s, s)
        w, V = np.linalg.eigh(cov) if P else (np.zeros(0), np.zeros((0, 0)))
        factor = V * np.sqrt(np.maximum(w, 0.0)) if P else np.zeros((0, 0))
        used_corr = sorted({n for n in corr_names if n in pop.CORRELATED})
        return SubjectSpread(tuple(names), J, factor, {"parameters": self.echo,
                                                        "correlated": used_corr if len(used_corr) > 1 else [],
                                                        "correlation_source": "ANSUR II men (height, mass and the "
                                                        "length fractions); the rest independent"})


def _body_primaries(p: _Primaries, chain: _Resolved, subject: Subject, sd: dict[str, Any]) -> None:
    """Body height and mass (through every default that follows them), gravity, the springs."""
    src = subject.sources
    dL_dH = np.zeros(16)
    dm_dM = np.zeros(16)
    for i, s in enumerate(subject.segments):
        d = DEFAULTS["segments"][s.name]
        if src.get(f"{s.name}.length") != "given":
            dL_dH += chain.through_length(i, d["length_fraction"])
        if src.get(f"{s.name}.mass") != "given":
            dm_dM += chain.through_mass(i, d["mass_fraction"])
    for key, col, default_sd, unit in (("height", dL_dH, pop.HEIGHT_SD_M, "m"), ("mass", dm_dM, pop.MASS_SD_KG, "kg")):
        if key in sd:
            p.add(key, col, sd[key], f"subject.sd.{key} given")
        elif src.get(key) == "given":
            p.add(key, col, 0.0, f"given: taken as measured ({unit})")
        else:
            p.add(key, col, default_sd, pop.SOURCES[key])
    p.add("gravity", _d_of((_RG, 1.0)), sd.get("gravity", 0.0),
          "subject.sd.gravity given" if "gravity" in sd else "a constant (sd 0 unless subject.sd gives one)")
    k_sd = sd.get("stiffness", [0.0, 0.0, 0.0])
    for j in range(3):
        p.add(f"stiffness[{j}]", _d_of((_RK + j, 1.0)), k_sd[j],
              "subject.sd.stiffness given" if "stiffness" in sd else
              ("given: taken as measured" if src.get("stiffness") == "given" else "no springs by default"))


def _segment_primaries(p: _Primaries, chain: _Resolved, subject: Subject, sd: dict[str, Any], i: int,
                       s: Segment) -> None:
    """Segment i's length, mass, CG distance and inertia: its own sd if given, none when given without one,
    else the population's sd of its ratio (∂L/∂f = H, ∂m/∂f = M, ...)."""
    src = subject.sources
    H, M = subject.height, subject.mass
    name = s.name
    d = DEFAULTS["segments"][name]
    seg_sd = sd.get(name, {})
    if "length" in seg_sd:
        p.add(f"{name}.length", chain.through_length(i, 1.0), seg_sd["length"], f"subject.sd.{name}.length given")
    elif src.get(f"{name}.length") == "given":
        p.add(f"{name}.length", chain.through_length(i, 1.0), 0.0, "given: taken as measured (m)")
    else:
        p.add(f"{name}.length_fraction", chain.through_length(i, H), pop.LENGTH_FRACTION_SD[name],
              pop.SOURCES["length_fraction"])
    if "mass" in seg_sd:
        p.add(f"{name}.mass", chain.through_mass(i, 1.0), seg_sd["mass"], f"subject.sd.{name}.mass given")
    elif src.get(f"{name}.mass") == "given":
        p.add(f"{name}.mass", chain.through_mass(i, 1.0), 0.0, "given: taken as measured (kg)")
    else:
        p.add(f"{name}.mass_fraction", chain.through_mass(i, M),
              pop.MASS_FRACTION_RELATIVE_SD[name] * d["mass_fraction"], pop.SOURCES["mass_fraction"])
    if "com" in seg_sd:
        p.add(f"{name}.com", _d_of((_R[f"{name}.com"], 1.0)), seg_sd["com"], f"subject.sd.{name}.com given")
    elif src.get(f"{name}.com") == "given":
        p.add(f"{name}.com", _d_of((_R[f"{name}.com"], 1.0)), 0.0, "given: taken as measured (m)")
    else:
        p.add(f"{name}.com_fraction", _d_of((_R[f"{name}.com"], s.length)), pop.COM_FRACTION_SD[name],
              pop.SOURCES["com_fraction"])
    if "inertia" in seg_sd:
        p.add(f"{name}.inertia", _d_of((_R[f"{name}.inertia"], 1.0)), seg_sd["inertia"],
              f"subject.sd.{name}.inertia given")
    elif src.get(f"{name}.inertia") == "given":
        p.add(f"{name}.inertia", _d_of((_R[f"{name}.inertia"], 1.0)), 0.0, "given: taken as measured (kg·m²)")
    else:
        kappa = chain.deps[name]["kappa"]
        p.add(f"{name}.inertia_factor", _d_of((_R[f"{name}.inertia"], s.mass * s.length ** 2)),
              pop.INERTIA_RELATIVE_SD[name] * kappa, pop.SOURCES["inertia_factor"])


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

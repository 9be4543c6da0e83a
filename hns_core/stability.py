"""Passive stability of the upright posture: eigen-analysis of the linearised model M0 θ̈ + K θ = 0.

With K v = λ M0 v (M0 symmetric positive definite, K symmetric), each mode moves as
e^{±√(−λ) t} when λ < 0 (it diverges at the growth rate √(−λ) s⁻¹) and oscillates at
√λ rad/s when λ > 0. Upright is passively stable exactly when K is positive definite.

Gravity alone makes K = K_g negative definite (an inverted pendulum falls); the springs
add K_s = Σ k_i K_s,i with each K_s,i positive semi-definite. The smallest *common*
stiffness k1 = k2 = k3 = k* that makes K positive definite is the largest eigenvalue of
(−K_g) v = k K_s,1 v, where K_s,1 is K_s for unit stiffnesses.

This goes beyond the paper, whose stated future work is a parameterised analysis across
anthropometries.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from . import equations as eq
from .subject import Subject

__all__ = ["Mode", "Stability", "upright_stability"]

_NEUTRAL_TOL = 1e-9  # |λ| below this fraction of the largest |λ| counts as neutral


@dataclass(frozen=True)
class Mode:
    """One mode of the linearised chain about upright.

    kind:           "oscillatory" (λ > 0), "divergent" (λ < 0) or "neutral" (λ ≈ 0).
    eigenvalue:     λ of K v = λ M0 v (s⁻²).
    frequency_hz:   √λ / 2π for oscillatory modes, else None.
    growth_rate:    √(−λ) (s⁻¹) for divergent modes, else None; the time to grow e-fold
                    is its inverse.
    shape:          (θ1, θ2, θ3) amplitudes, scaled so the largest magnitude is +1.
    """

    kind: Literal["oscillatory", "divergent", "neutral"]
    eigenvalue: float
    frequency_hz: float | None
    growth_rate: float | None
    shape: tuple[float, float, float]


@dataclass(frozen=True)
class Stability:
    """Stability of upright for one subject.

    stable:          True when every mode is oscillatory (K positive definite).
    modes:           the three modes, most unstable first (ascending λ).
    stiffness_eigenvalues: eigenvalues of K alone (N·m/rad), ascending.
    critical_common_stiffness: k* (N/m): upright is passively stable for k1 = k2 = k3 > k*.
                     None when gravity is zero (any positive stiffness then suffices).
    critical_scale:  s* such that scaling the subject's own stiffnesses by any s > s*
                     stabilises upright; None when some k_i is zero (then scaling may never
                     suffice) or gravity is zero.

    Both thresholds come from K_s v = μ (−K_g) v: the threshold is 1/μ_min.
    """

    stable: bool
    modes: tuple[Mode, Mode, Mode]
    stiffness_eigenvalues: tuple[float, float, float]
    critical_common_stiffness: float | None
    critical_scale: float | None


def upright_stability(subject: Subject) -> Stability:
    """Eigen-analysis of (M0, K) for ``subject`` about θ = 0."""
    M0 = eq.mass_matrix_upright(subject)
    K_g = eq.gravity_stiffness(subject)
    K_s = eq.spring_stiffness(subject)
    K = K_g + K_s
    lam, vecs = scipy.linalg.eigh(K, M0)
    scale = max(float(np.max(np.abs(lam))), np.finfo(float).tiny)
    modes = tuple(_mode(float(l), vecs[:, i], scale) for i, l in enumerate(lam))

    critical_common = critical_scale = None
    if subject.gravity > 0:
        critical_common = _critical_scale(K_g, sum(eq.spring_stiffness_per_unit_k(subject)))
        if min(subject.stiffness) > 0:
            critical_scale = _critical_scale(K_g, K_s)
    return Stability(
        stable=bool(lam[0] > 0 and modes[0].kind == "oscillatory"),
        modes=modes,  # type: ignore[arg-type]
        stiffness_eigenvalues=tuple(float(x) for x in np.linalg.eigvalsh(K)),  # type: ignore[arg-type]
        critical_common_stiffness=critical_common,
        critical_scale=critical_scale,
    )


def _critical_scale(K_g: np.ndarray, K_s: np.ndarray) -> float | None:
    """The smallest s with K_g + s K_s positive definite, or None when no s suffices.

    With K_s v = μ (−K_g) v (−K_g is positive definite when g > 0), K_g + s K_s ≻ 0 exactly when
    s μ > 1 for every μ, i.e. s > 1/μ_min. A μ_min that is zero to rounding means K_s is singular
    in some direction gravity destabilises: no finite s."""
    mu = scipy.linalg.eigh(K_s, -K_g, eigvals_only=True)
    if mu[0] <= 1e-12 * max(abs(mu[-1]), np.finfo(float).tiny):
        return None
    return float(1.0 / mu[0])


def _mode(lam: float, v: np.ndarray, scale: float) -> Mode:
    v = v / v[np.argmax(np.abs(v))]
    shape = tuple(float(x) for x in v)
    if abs(lam) <= _NEUTRAL_TOL * scale:
        return Mode("neutral", lam, None, None, shape)  # type: ignore[arg-type]
    if lam > 0:
        return Mode("oscillatory", lam, float(np.sqrt(lam) / (2 * np.pi)), None, shape)  # type: ignore[arg-type]
    return Mode("divergent", lam, None, float(np.sqrt(-lam)), shape)  # type: ignore[arg-type]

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
from .errors import SubjectError
from .subject import SEGMENT_NAMES, Subject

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
                     None when gravity is zero (any positive stiffness then suffices), or
                     when the springs cannot hold some direction at all (K_s singular to
                     rounding, e.g. a segment whose CG is at its joint).
    critical_scale:  s* such that scaling the subject's own stiffnesses by any s > s*
                     stabilises upright; None when some k_i is zero (then scaling may never
                     suffice) or gravity is zero.

    Both thresholds are ν_max of (−K_g) v = ν K_s v (see _critical_scale).
    """

    stable: bool
    modes: tuple[Mode, Mode, Mode]
    stiffness_eigenvalues: tuple[float, float, float]
    critical_common_stiffness: float | None
    critical_scale: float | None


def upright_stability(subject: Subject, *, at: tuple[str, ...] = ()) -> Stability:
    """Eigen-analysis of (M0, K) for ``subject`` about θ = 0. ``at``: where the subject is in the
    caller's input (the faults' paths start there)."""
    M0 = eq.mass_matrix_upright(subject)
    K_g = eq.gravity_stiffness(subject)
    K_s = eq.spring_stiffness(subject)
    K = K_g + K_s
    try:
        lam, vecs = scipy.linalg.eigh(K, M0)
    except np.linalg.LinAlgError:  # M0 not positive definite to rounding
        raise _no_rotational_inertia(subject, at) from None
    scale = max(float(np.max(np.abs(lam))), np.finfo(float).tiny)
    modes = tuple(_mode(float(value), vecs[:, i], scale) for i, value in enumerate(lam))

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

    K_g + s K_s ≻ 0 exactly when s K_s ≻ −K_g, i.e. s > ν_max, the largest eigenvalue of
    (−K_g) v = ν K_s v. K_s is positive definite when every spring is stiff (both callers), and
    −K_g only semi-definite to rounding when gravity or a CG offset is tiny, so K_s is the
    pencil's right-hand matrix. A K_s singular to rounding (condition over 1e12) means some
    direction has no spring: no finite s makes K_g + s K_s positive definite there."""
    w = np.linalg.eigvalsh(K_s)
    if not w[0] > 1e-12 * abs(w[-1]):
        return None
    try:
        nu = scipy.linalg.eigh(-K_g, K_s, eigvals_only=True)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(nu)):
        return None
    return float(max(nu[-1], 0.0))


def _no_rotational_inertia(subject: Subject, at: tuple[str, ...]) -> SubjectError:
    """The fault when M0 is singular: the segment with the least inertia about its own joint."""
    about_joint = [s.mass * s.com ** 2 + s.inertia for s in subject.segments]
    i = int(np.argmin(about_joint))
    name = SEGMENT_NAMES[i]
    return SubjectError(f"the {name} has no rotational inertia about its joint to rounding (mass × com² + "
                        f"inertia = {about_joint[i]:.3g} kg·m²), so the upright modes are undefined",
                        path=(*at, name, "inertia"), expected="an inertia or a CG offset that is not vanishingly small")


def _mode(lam: float, v: np.ndarray, scale: float) -> Mode:
    v = v / v[np.argmax(np.abs(v))]
    shape = tuple(float(x) for x in v)
    if abs(lam) <= _NEUTRAL_TOL * scale:
        return Mode("neutral", lam, None, None, shape)  # type: ignore[arg-type]
    if lam > 0:
        return Mode("oscillatory", lam, float(np.sqrt(lam) / (2 * np.pi)), None, shape)  # type: ignore[arg-type]
    return Mode("divergent", lam, None, float(np.sqrt(-lam)), shape)  # type: ignore[arg-type]

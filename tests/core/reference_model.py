"""An independent closed-form implementation of the model, written from shared/model/DERIVATION.md.

One state at a time, plain scalars, the derivation's own names (Lcv, Lg, Lc, a1..a3,
m1..m3, μ12, μ13, μ23, γ1..γ3). It shares no code with hns_core beyond reading the
subject's numbers, so agreement with the Pinocchio path is evidence, not tautology.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin

import numpy as np

from hns_core.subject import Subject


@dataclass(frozen=True)
class Params:
    Lcv: float
    Lg: float
    Lc: float
    a1: float
    a2: float
    a3: float
    m1: float
    m2: float
    m3: float
    J1: float  # about each CG
    J2: float
    J3: float
    k1: float
    k2: float
    k3: float
    g: float

    @classmethod
    def of(cls, s: Subject) -> Params:
        t, n, h = s.trunk, s.neck, s.head
        return cls(t.length, n.length, h.length, t.com, n.com, h.com, t.mass, n.mass, h.mass,
                   t.inertia, n.inertia, h.inertia, *s.stiffness, s.gravity)


def mass_matrix(p: Params, th) -> np.ndarray:
    t1, t2, t3 = th
    mu12 = (p.m2 * p.a2 + p.m3 * p.Lg) * p.Lcv
    mu13 = p.m3 * p.a3 * p.Lcv
    mu23 = p.m3 * p.a3 * p.Lg
    JO1 = p.J1 + p.m1 * p.a1**2
    M11 = JO1 + (p.m2 + p.m3) * p.Lcv**2
    M22 = p.J2 + p.m2 * p.a2**2 + p.m3 * p.Lg**2
    M33 = p.J3 + p.m3 * p.a3**2
    M12 = mu12 * cos(t1 - t2)
    M13 = mu13 * cos(t1 - t3)
    M23 = mu23 * cos(t2 - t3)
    return np.array([[M11, M12, M13], [M12, M22, M23], [M13, M23, M33]])


def coriolis(p: Params, th, thd) -> np.ndarray:
    t1, t2, t3 = th
    w1, w2, w3 = thd
    mu12 = (p.m2 * p.a2 + p.m3 * p.Lg) * p.Lcv
    mu13 = p.m3 * p.a3 * p.Lcv
    mu23 = p.m3 * p.a3 * p.Lg
    h1 = mu12 * sin(t1 - t2) * w2**2 + mu13 * sin(t1 - t3) * w3**2
    h2 = -mu12 * sin(t1 - t2) * w1**2 + mu23 * sin(t2 - t3) * w3**2
    h3 = -mu13 * sin(t1 - t3) * w1**2 - mu23 * sin(t2 - t3) * w2**2
    return np.array([h1, h2, h3])


def gammas(p: Params) -> tuple[float, float, float]:
    return (p.m1 * p.a1 + (p.m2 + p.m3) * p.Lcv, p.m2 * p.a2 + p.m3 * p.Lg, p.m3 * p.a3)


def gravity(p: Params, th) -> np.ndarray:
    g1, g2, g3 = gammas(p)
    return -p.g * np.array([g1 * sin(th[0]), g2 * sin(th[1]), g3 * sin(th[2])])


def cg_x(p: Params, th) -> tuple[float, float, float]:
    s1, s2, s3 = (sin(t) for t in th)
    return (p.a1 * s1, p.Lcv * s1 + p.a2 * s2, p.Lcv * s1 + p.Lg * s2 + p.a3 * s3)


def cg_y(p: Params, th) -> tuple[float, float, float]:
    c1, c2, c3 = (cos(t) for t in th)
    return (p.a1 * c1, p.Lcv * c1 + p.a2 * c2, p.Lcv * c1 + p.Lg * c2 + p.a3 * c3)


def spring(p: Params, th) -> np.ndarray:
    x1, x2, x3 = cg_x(p, th)
    c1, c2, c3 = (cos(t) for t in th)
    return np.array([
        2 * c1 * (p.k1 * p.a1 * x1 + p.Lcv * (p.k2 * x2 + p.k3 * x3)),
        2 * c2 * (p.k2 * p.a2 * x2 + p.k3 * p.Lg * x3),
        2 * c3 * p.k3 * p.a3 * x3,
    ])


def generalized_forces(p: Params, th, thd, thdd) -> np.ndarray:
    """Q = M(θ) θ̈ + h(θ, θ̇) + G(θ) + S(θ)."""
    return mass_matrix(p, th) @ np.asarray(thdd) + coriolis(p, th, thd) + gravity(p, th) + spring(p, th)


def potential_energy(p: Params, th) -> float:
    """V = g Σ m_i y_i + Σ k_i x_i² (two springs of ½ k δ² per element)."""
    y = cg_y(p, th)
    x = cg_x(p, th)
    return p.g * (p.m1 * y[0] + p.m2 * y[1] + p.m3 * y[2]) + p.k1 * x[0] ** 2 + p.k2 * x[1] ** 2 + p.k3 * x[2] ** 2


def kinetic_energy(p: Params, th, thd) -> float:
    w = np.asarray(thd)
    return 0.5 * float(w @ mass_matrix(p, th) @ w)


def cg_forces(p: Params, th, Q) -> np.ndarray:
    """F_cg from Q = Jxᵀ F_cg, by the derivation's back-substitution."""
    c1, c2, c3 = (cos(t) for t in th)
    F3 = Q[2] / (p.a3 * c3)
    F2 = (Q[1] / c2 - p.Lg * F3) / p.a2
    F1 = (Q[0] / c1 - p.Lcv * (F2 + F3)) / p.a1
    return np.array([F1, F2, F3])


# --- a moving base (the body below accelerates the base of the trunk) ---------------------------

def levers(p: Params) -> np.ndarray:
    """d[i][j]: how far CG i moves along segment j's direction, per unit of that direction: the
    CG offset a_j on its own segment, the full length L_j for the segments below it, 0 above."""
    L = (p.Lcv, p.Lg, p.Lc)
    a = (p.a1, p.a2, p.a3)
    return np.array([[a[j] if i == j else (L[j] if j < i else 0.0) for j in range(3)] for i in range(3)])


def cg_accelerations(p: Params, th, thd, thdd) -> np.ndarray:
    """(3, 2): ẍ, ÿ of each CG relative to the base, differentiating x_i = Σ d_ij sin θj, y_i = Σ d_ij cos θj."""
    d = levers(p)
    out = np.zeros((3, 2))
    for i in range(3):
        for j in range(3):
            s, c = sin(th[j]), cos(th[j])
            out[i, 0] += d[i, j] * (c * thdd[j] - s * thd[j] ** 2)
            out[i, 1] += d[i, j] * (-s * thdd[j] - c * thd[j] ** 2)
    return out


def base_generalized_force(p: Params, th, acc) -> np.ndarray:
    """Σ_i m_i b̈ · ∂r_i/∂θ_j, with ∂r_i/∂θ_j = d_ij (cos θj, −sin θj): the base's acceleration acting
    on every mass, from d'Alembert, written out mass by mass."""
    d = levers(p)
    m = (p.m1, p.m2, p.m3)
    return np.array([sum(m[i] * d[i, j] * (acc[0] * cos(th[j]) - acc[1] * sin(th[j])) for i in range(3))
                     for j in range(3)])


def base_force(p: Params, th, thd, thdd, acc) -> np.ndarray:
    """The force the body below exerts on the trunk at its base (x forward, y up): Newton's second
    law for the whole chain, Σ m_i (b̈ + r̈_i) = F_base − (Σ m_i) g ŷ."""
    m = np.array([p.m1, p.m2, p.m3])
    r_dd = cg_accelerations(p, th, thd, thdd) + np.asarray(acc)[None, :]
    return (m[:, None] * r_dd).sum(axis=0) + np.array([0.0, m.sum() * p.g])

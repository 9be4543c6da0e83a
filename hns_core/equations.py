"""The equations of motion in closed form, in absolute segment angles, vectorised over frames.

This module is the one place where the model's equations are written out. They are the
corrected derivation of the paper under its own assumptions (``docs/model.md``; the
reference is ``shared/model/DERIVATION.md``):

    M(θ) θ̈ + h(θ, θ̇) + G(θ) + S(θ) = Q

* CG positions (x forward, y up; s_i = sin θi, c_i = cos θi)::

      CG1 = (a1 s1,                  a1 c1)
      CG2 = (L1 s1 + a2 s2,          L1 c1 + a2 c2)
      CG3 = (L1 s1 + L2 s2 + a3 s3,  L1 c1 + L2 c2 + a3 c3)

* Mass matrix: M_ii constant, M_ij = μ_ij cos(θi − θj) with
  μ12 = (m2 a2 + m3 L2) L1, μ13 = m3 a3 L1, μ23 = m3 a3 L2, and
  M11 = J1 + m1 a1² + (m2 + m3) L1², M22 = J2 + m2 a2² + m3 L2², M33 = J3 + m3 a3²
  (J_i about each segment's own CG).
* Gravity: G = ∂V_g/∂θ = −g (γ1 s1, γ2 s2, γ3 s3), γ1 = m1 a1 + (m2 + m3) L1,
  γ2 = m2 a2 + m3 L2, γ3 = m3 a3. Negative for a forward lean: gravity destabilises.
* Springs (two identical springs per element, acting horizontally at the CGs):
  V_s = Σ k_i x_i², S = ∂V_s/∂θ = 2 Jxᵀ diag(k) x, with x the horizontal CG coordinates
  and Jx = ∂x/∂θ (lower triangular, det = a1 a2 a3 c1 c2 c3).
* Linearisation about upright: M0 = M(0), K = K_g + K_s with K_g = −g diag(γ) and
  K_s = 2 Jx(0)ᵀ diag(k) Jx(0).

* The rigid-body part is linear in nine lumped inertial parameters (the planar form of the
  joint-torque regressor)::

      M θ̈ + h + G + B = Y(θ, θ̇, θ̈, a) π,   π = (M11, M22, M33, μ12, μ13, μ23, γ1, γ2, γ3)

  with Y_i,Mii = θ̈_i, Y_i,μij = cos(θi − θj) θ̈_j + sin(θi − θj) θ̇_j² (and the same with i, j
  swapped), Y_i,γi = a_x cos θi − (g + a_y) sin θi, zero elsewhere: h_i = Σ_j μ_ij sin(θi − θj) θ̇_j².
  The lengths, masses, CG distances and inertias enter F only through π (and the springs).
* Derivatives of F for the uncertainty (first order): ∂F/∂θ̈ = M(θ); with
  P_ij = μ_ij (cos(θi − θj) θ̇_j² − sin(θi − θj) θ̈_j),
  ∂F_i/∂θ_j = −P_ij (j ≠ i), ∂F_i/∂θ_i = Σ_{j≠i} P_ij − γ_i ((g + a_y) cos θi + a_x sin θi) + ∂S_i/∂θ_i;
  ∂F_i/∂θ̇_j = 2 μ_ij sin(θi − θj) θ̇_j (0 for j = i); ∂F_i/∂a = γ_i (cos θi, −sin θi);
  ∂S/∂θ = 2 diag(c) Lᵀ diag(k) L diag(c) − 2 diag(s ∘ Lᵀ diag(k) x), L = Jx(0).

Segment 1 is the trunk (L1 = Lcv), 2 the neck (L2 = Lg), 3 the head (L3 = Lc).
Arrays of angles are ``(n, 3)`` in radians; results keep the leading ``n``.
The batch pipeline takes the Coriolis/centrifugal vector h from Pinocchio's RNEA (see
:mod:`hns_core.dynamics`); its closed form, h_i = Σ_j μ_ij sin(θi − θj) θ̇_j², is written here
(:func:`coriolis_vector_from`) for the live stream's one-frame path (:mod:`hns_core.streaming`),
with the force at the base (:func:`base_force_from`); the tests check both against the RNEA.
The tests also check the regressor and the derivatives here against Pinocchio's own
(computeJointTorqueRegressor, computeRNEADerivatives).
"""

from __future__ import annotations

import numpy as np

from .subject import Subject

__all__ = [
    "mass_moments",
    "coupling_inertias",
    "mass_matrix",
    "mass_matrix_upright",
    "gravity_stiffness",
    "cg_positions",
    "cg_jacobian_x",
    "cg_forces_from",
    "mass_matrix_from",
    "gravity_vector_from",
    "base_vector_from",
    "spring_vector_from",
    "spring_vector",
    "spring_stiffness",
    "spring_stiffness_per_unit_k",
    "coriolis_vector_from",
    "base_force_from",
    "PAIRS",
    "LUMPED_NAMES",
    "RESOLVED_NAMES",
    "lumped_parameters",
    "lumped_jacobian",
    "regressor_from",
    "linear_regressor_from",
    "linearisation_from",
    "spring_jacobian_from",
    "spring_parameter_derivatives_from",
]


def _params(subject: Subject) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    L = np.array([s.length for s in subject.segments])
    m = np.array([s.mass for s in subject.segments])
    a = np.array([s.com for s in subject.segments])
    J = np.array([s.inertia for s in subject.segments])
    return L, m, a, J


def mass_moments(subject: Subject) -> np.ndarray:
    """γ = (m1 a1 + (m2+m3) L1, m2 a2 + m3 L2, m3 a3): first mass moments about each joint (kg·m)."""
    L, m, a, _ = _params(subject)
    return np.array([m[0] * a[0] + (m[1] + m[2]) * L[0], m[1] * a[1] + m[2] * L[1], m[2] * a[2]])


def coupling_inertias(subject: Subject) -> tuple[float, float, float]:
    """(μ12, μ13, μ23) in kg·m²: the coefficients of cos(θi − θj) in M."""
    L, m, a, _ = _params(subject)
    return ((m[1] * a[1] + m[2] * L[1]) * L[0], m[2] * a[2] * L[0], m[2] * a[2] * L[1])


def mass_matrix_upright(subject: Subject) -> np.ndarray:
    """M0 = M(θ = 0), ``(3, 3)`` kg·m²."""
    L, m, a, J = _params(subject)
    mu12, mu13, mu23 = coupling_inertias(subject)
    return np.array([
        [J[0] + m[0] * a[0] ** 2 + (m[1] + m[2]) * L[0] ** 2, mu12, mu13],
        [mu12, J[1] + m[1] * a[1] ** 2 + m[2] * L[1] ** 2, mu23],
        [mu13, mu23, J[2] + m[2] * a[2] ** 2],
    ])


def mass_matrix(subject: Subject, theta: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """M(θ) in absolute coordinates, ``(n, 3, 3)`` kg·m², for θ ``(n, 3)`` rad.

    M_ij(θ) = M0_ij cos(θi − θj): exact for a planar chain whose CGs lie on the segment axes.
    """
    return mass_matrix_from(mass_matrix_upright(subject), *_trig(theta), out=out)


def _trig(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    theta = np.asarray(theta, dtype=float)
    return np.sin(theta), np.cos(theta)


def mass_matrix_from(M0: np.ndarray, s: np.ndarray, c: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """M(θ) from M0 and s = sin θ, c = cos θ (``(n, 3)`` each), written into ``out`` when given.
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    if out is None:
        out = np.empty(s.shape[:-1] + (3, 3))
    for i in range(3):
        out[..., i, i] = M0[i, i]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        cos_ij = c[..., i] * c[..., j] + s[..., i] * s[..., j]  # cos(θi − θj)
        out[..., i, j] = out[..., j, i] = M0[i, j] * cos_ij
    return out


def gravity_vector_from(subject: Subject, s: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """G(θ) = −g (γ1 s1, γ2 s2, γ3 s3) ``(n, 3)`` N·m, from s = sin θ ``(n, 3)``, written into ``out`` when given."""
    return np.multiply(s, -subject.gravity * mass_moments(subject), out=out)


def base_vector_from(subject: Subject, s: np.ndarray, c: np.ndarray, a: np.ndarray | None, *,
                     out: np.ndarray | None = None) -> np.ndarray:
    """B(θ, a) = (γ_j (a_x cos θ_j − a_y sin θ_j))_j, ``(n, 3)`` N·m: the generalized force of the base's
    acceleration a = (a_x forward, a_y up) ``(n, 2)`` m/s² (None: zero), which acts on every mass as a
    uniform field; from s = sin θ, c = cos θ ``(n, 3)``, written into ``out`` when given.

    With the base at b(t), every CG is at b + ρ_i(θ); the terms of the kinetic energy that hold ḃ
    contribute Σ_i m_i b̈ · ∂ρ_i/∂θ_j to the j-th equation, and Σ_i m_i ∂ρ_i/∂θ_j = γ_j (cos θ_j, −sin θ_j).
    A base accelerating upward adds to gravity: B − (−g γ_j sin θ_j) is G with g + a_y.
    """
    out = np.empty(s.shape) if out is None else out
    if a is None:
        out[...] = 0.0
        return out
    gamma = mass_moments(subject)
    np.multiply(c, a[..., 0:1], out=out)
    out -= s * a[..., 1:2]
    out *= gamma
    return out


def gravity_stiffness(subject: Subject) -> np.ndarray:
    """K_g = ∂G/∂θ at upright = −g diag(γ), ``(3, 3)`` N·m/rad (negative definite)."""
    return np.diag(-subject.gravity * mass_moments(subject))


def cg_positions(subject: Subject, theta: np.ndarray) -> np.ndarray:
    """Centres of gravity, ``(n, 3, 2)``: [..., i, 0] = x (forward), [..., i, 1] = y (up), in m,
    relative to the base joint."""
    theta = np.asarray(theta, dtype=float)
    L, _, a, _ = _params(subject)
    unit = np.stack([np.sin(theta), np.cos(theta)], axis=-1)  # (n, 3, 2) segment directions
    joints = np.zeros_like(unit)  # proximal joint of each segment
    joints[..., 1, :] = L[0] * unit[..., 0, :]
    joints[..., 2, :] = joints[..., 1, :] + L[1] * unit[..., 1, :]
    return joints + a[:, None] * unit


def cg_jacobian_x(subject: Subject, theta: np.ndarray) -> np.ndarray:
    """Jx = ∂x_CG/∂θ, ``(n, 3, 3)`` m: row i is the horizontal CG i, column j the angle θj.

    ::

        | a1 c1    0      0    |
        | L1 c1    a2 c2  0    |
        | L1 c1    L2 c2  a3 c3|
    """
    theta = np.asarray(theta, dtype=float)
    L, _, a, _ = _params(subject)
    c = np.cos(theta)
    Jx = np.zeros(theta.shape[:-1] + (3, 3))
    Jx[..., 0, 0] = a[0] * c[..., 0]
    Jx[..., 1, 0] = Jx[..., 2, 0] = L[0] * c[..., 0]
    Jx[..., 1, 1] = a[1] * c[..., 1]
    Jx[..., 2, 1] = L[1] * c[..., 1]
    Jx[..., 2, 2] = a[2] * c[..., 2]
    return Jx


def spring_vector(subject: Subject, theta: np.ndarray) -> np.ndarray:
    """S(θ) = 2 Jxᵀ diag(k) x_CG, ``(n, 3)`` N·m: the exact (nonlinear) spring term."""
    return spring_vector_from(subject, *_trig(theta))


def spring_vector_from(subject: Subject, s: np.ndarray, c: np.ndarray, *, out: np.ndarray | None = None
                       ) -> np.ndarray:
    """S(θ) from s = sin θ and c = cos θ ``(n, 3)``, written into ``out`` when given."""
    k1, k2, k3 = subject.stiffness
    S = np.zeros(s.shape) if out is None else out
    if not (k1 or k2 or k3):
        S[...] = 0.0
        return S
    L, _, a, _ = _params(subject)
    # Horizontal CG coordinates x_i and the rows of 2 Jxᵀ diag(k) x written out
    # (Jx is lower triangular, so each S_i collects the springs at and above segment i).
    x1 = a[0] * s[..., 0]
    x2 = L[0] * s[..., 0] + a[1] * s[..., 1]
    x3 = L[0] * s[..., 0] + L[1] * s[..., 1] + a[2] * s[..., 2]
    S[..., 0] = 2 * c[..., 0] * (k1 * a[0] * x1 + L[0] * (k2 * x2 + k3 * x3))
    S[..., 1] = 2 * c[..., 1] * (k2 * a[1] * x2 + k3 * L[1] * x3)
    S[..., 2] = 2 * c[..., 2] * (k3 * a[2] * x3)
    return S


def cg_forces_from(subject: Subject, Q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The horizontal forces at the CGs equivalent to the generalized forces Q: F_cg = solve(Jxᵀ, Q),
    ``(n, 3)`` N, for Q ``(n, 3)`` N·m and c = cos θ ``(n, 3)``.

    Jxᵀ is upper triangular (see :func:`cg_jacobian_x`), so by back-substitution::

        F3 = Q3 / (a3 c3),  F2 = (Q2 / c2 − L2 F3) / a2,  F1 = (Q1 / c1 − L1 (F2 + F3)) / a1

    Where a segment is horizontal (c_j = 0) the forces that depend on it do not exist (inf or NaN
    here); the caller flags them. The linearised relation Q = Jx(0)ᵀ F_cg is c = 1.
    """
    L, _, a, _ = _params(subject)
    F3 = Q[:, 2] / (a[2] * c[:, 2])
    F2 = (Q[:, 1] / c[:, 1] - L[1] * F3) / a[1]
    F1 = (Q[:, 0] / c[:, 0] - L[0] * (F2 + F3)) / a[0]
    return np.stack([F1, F2, F3], axis=1)


def spring_stiffness_per_unit_k(subject: Subject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three matrices 2 Jx0ᵀ e_i e_iᵀ Jx0 (m²), so that K_s = Σ k_i · (matrix i)."""
    Jx0 = cg_jacobian_x(subject, np.zeros(3))
    return tuple(2.0 * np.outer(Jx0[i], Jx0[i]) for i in range(3))  # type: ignore[return-value]


def spring_stiffness(subject: Subject) -> np.ndarray:
    """K_s = 2 Jx(0)ᵀ diag(k) Jx(0), ``(3, 3)`` N·m/rad (positive semi-definite)."""
    parts = spring_stiffness_per_unit_k(subject)
    return sum(k * P for k, P in zip(subject.stiffness, parts))  # type: ignore[return-value]


def coriolis_vector_from(M0: np.ndarray, s: np.ndarray, c: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """h(θ, θ̇) = (Σ_j μ_ij sin(θi − θj) θ̇_j²)_i, ``(n, 3)`` N·m, from M0 (whose off-diagonal entries are
    the μ_ij) and s = sin θ, c = cos θ.

    With M_ij = μ_ij cos(θi − θj), the Lagrange equations give d/dt(∂T/∂θ̇_i) − ∂T/∂θ_i = Σ_j M_ij θ̈_j
    + Σ_j μ_ij sin(θi − θj) θ̇_j² (the terms in θ̇_i θ̇_j cancel)."""
    w2 = np.asarray(theta_dot, dtype=float) ** 2
    h = np.zeros(s.shape)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        sin_ij = s[..., i] * c[..., j] - c[..., i] * s[..., j]  # sin(θi − θj)
        h[..., i] += M0[i, j] * sin_ij * w2[..., j]
        h[..., j] -= M0[i, j] * sin_ij * w2[..., i]
    return h


def base_force_from(subject: Subject, s: np.ndarray, c: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray,
                    a: np.ndarray | None = None) -> np.ndarray:
    """The force the body below exerts on the trunk at the base, ``(n, 2)`` N (lab x forward, y up): the
    rate of change of the chain's momentum plus its weight, Σ m_i (a + r̈_i) + Σ m_i g ŷ.

    Each CG is at r_i = Σ_j c_ij (sin θj, cos θj) from the base, and Σ_i m_i c_ij = γ_j, so
    f_x = m a_x + Σ_j γ_j (cos θj θ̈j − sin θj θ̇j²), f_y = m (g + a_y) − Σ_j γ_j (sin θj θ̈j + cos θj θ̇j²)."""
    gamma = mass_moments(subject)
    m = float(sum(seg.mass for seg in subject.segments))
    w2 = np.asarray(theta_dot, dtype=float) ** 2
    acc = np.asarray(theta_ddot, dtype=float)
    out = np.empty(s.shape[:-1] + (2,))
    out[..., 0] = ((c * acc - s * w2) * gamma).sum(axis=-1)
    out[..., 1] = m * subject.gravity - ((s * acc + c * w2) * gamma).sum(axis=-1)
    if a is not None:
        out[..., 0] += m * a[..., 0]
        out[..., 1] += m * a[..., 1]
    return out


# --------------------------------------------------------------------------------------------
# Sensitivities: the regressor in the lumped parameters, and first derivatives of F

#: The pairs (i, j), i < j, of the coupling inertias μ_ij, in the order of :data:`LUMPED_NAMES`.
PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (0, 2), (1, 2))
#: The lumped inertial parameters π of :func:`regressor_from`: kg·m² (M_ii, μ_ij) and kg·m (γ_i).
LUMPED_NAMES = ("M11", "M22", "M33", "mu12", "mu13", "mu23", "gamma1", "gamma2", "gamma3")
#: The resolved subject values, in the column order of :func:`lumped_jacobian` and
#: :func:`spring_parameter_derivatives_from`: per segment (trunk, neck, head) length, mass, com, inertia.
RESOLVED_NAMES = tuple(f"{seg}.{key}" for key in ("length", "mass", "com", "inertia")
                       for seg in ("trunk", "neck", "head"))


def lumped_parameters(subject: Subject) -> np.ndarray:
    """π = (M11, M22, M33, μ12, μ13, μ23, γ1, γ2, γ3), ``(9,)``."""
    M0 = mass_matrix_upright(subject)
    return np.concatenate([np.diag(M0), [M0[i, j] for i, j in PAIRS], mass_moments(subject)])


def lumped_jacobian(subject: Subject) -> np.ndarray:
    """∂π/∂(L1, L2, L3, m1, m2, m3, a1, a2, a3, J1, J2, J3), ``(9, 12)``: how the lumped parameters
    move with each resolved segment value (:data:`RESOLVED_NAMES`; the head's length L3 enters none)."""
    L, m, a, _ = _params(subject)
    D = np.zeros((9, 12))
    iL, im, ia, iJ = 0, 3, 6, 9
    # M11 = J1 + m1 a1² + (m2 + m3) L1², M22 = J2 + m2 a2² + m3 L2², M33 = J3 + m3 a3²
    D[0, iJ] = 1.0
    D[0, im] = a[0] ** 2
    D[0, ia] = 2 * m[0] * a[0]
    D[0, im + 1] = D[0, im + 2] = L[0] ** 2
    D[0, iL] = 2 * (m[1] + m[2]) * L[0]
    D[1, iJ + 1] = 1.0
    D[1, im + 1] = a[1] ** 2
    D[1, ia + 1] = 2 * m[1] * a[1]
    D[1, im + 2] = L[1] ** 2
    D[1, iL + 1] = 2 * m[2] * L[1]
    D[2, iJ + 2] = 1.0
    D[2, im + 2] = a[2] ** 2
    D[2, ia + 2] = 2 * m[2] * a[2]
    # μ12 = (m2 a2 + m3 L2) L1, μ13 = m3 a3 L1, μ23 = m3 a3 L2
    D[3, iL] = m[1] * a[1] + m[2] * L[1]
    D[3, im + 1] = a[1] * L[0]
    D[3, ia + 1] = m[1] * L[0]
    D[3, im + 2] = L[1] * L[0]
    D[3, iL + 1] = m[2] * L[0]
    D[4, iL] = m[2] * a[2]
    D[4, im + 2] = a[2] * L[0]
    D[4, ia + 2] = m[2] * L[0]
    D[5, iL + 1] = m[2] * a[2]
    D[5, im + 2] = a[2] * L[1]
    D[5, ia + 2] = m[2] * L[1]
    # γ1 = m1 a1 + (m2 + m3) L1, γ2 = m2 a2 + m3 L2, γ3 = m3 a3
    D[6, im] = a[0]
    D[6, ia] = m[0]
    D[6, im + 1] = D[6, im + 2] = L[0]
    D[6, iL] = m[1] + m[2]
    D[7, im + 1] = a[1]
    D[7, ia + 1] = m[1]
    D[7, im + 2] = L[1]
    D[7, iL + 1] = m[2]
    D[8, im + 2] = a[2]
    D[8, ia + 2] = m[2]
    return D


def pair_trig(s: np.ndarray, c: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """cos(θi − θj) and sin(θi − θj) for the pairs of :data:`PAIRS`, from s = sin θ, c = cos θ."""
    return _pair_trig(s, c)


def _pair_trig(s: np.ndarray, c: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """cos(θi − θj) and sin(θi − θj) for the pairs of :data:`PAIRS`."""
    cos_d = [c[..., i] * c[..., j] + s[..., i] * s[..., j] for i, j in PAIRS]
    sin_d = [s[..., i] * c[..., j] - c[..., i] * s[..., j] for i, j in PAIRS]
    return cos_d, sin_d


def regressor_from(s: np.ndarray, c: np.ndarray, thd: np.ndarray, thdd: np.ndarray, gravity: float,
                   a: np.ndarray | None = None, *, out: np.ndarray | None = None,
                   trig: tuple[list[np.ndarray], list[np.ndarray]] | None = None) -> np.ndarray:
    """Y with M θ̈ + h + G + B = Y π (π as :func:`lumped_parameters`), ``(n, 3, 9)``, from s = sin θ,
    c = cos θ, θ̇, θ̈ ``(n, 3)``, g and the base's acceleration a ``(n, 2)`` (None: a fixed base).
    ``trig``: :func:`pair_trig` of s, c when already computed.
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    Y = np.zeros(s.shape[:-1] + (3, 9)) if out is None else out
    if out is not None:
        Y[...] = 0.0
    for i in range(3):
        Y[..., i, i] = thdd[..., i]
    cos_d, sin_d = _pair_trig(s, c) if trig is None else trig
    w2 = thd * thd
    for p, (i, j) in enumerate(PAIRS):
        Y[..., i, 3 + p] = cos_d[p] * thdd[..., j] + sin_d[p] * w2[..., j]
        Y[..., j, 3 + p] = cos_d[p] * thdd[..., i] - sin_d[p] * w2[..., i]
    for i in range(3):
        if a is None:
            Y[..., i, 6 + i] = -gravity * s[..., i]
        else:
            Y[..., i, 6 + i] = a[..., 0] * c[..., i] - (gravity + a[..., 1]) * s[..., i]
    return Y


def linear_regressor_from(theta: np.ndarray, thdd: np.ndarray, gravity: float, a: np.ndarray | None = None, *,
                          out: np.ndarray | None = None) -> np.ndarray:
    """Y of the small-angle model, M0 θ̈ + K_g θ + γ (a_x − a_y θ) = Y π, ``(n, 3, 9)``: Y_i,Mii = θ̈_i,
    Y_i,μij = θ̈_j (and the same with i, j swapped), Y_i,γi = a_x − (g + a_y) θ_i.
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    Y = np.zeros(theta.shape[:-1] + (3, 9)) if out is None else out
    if out is not None:
        Y[...] = 0.0
    for i in range(3):
        Y[..., i, i] = thdd[..., i]
    for p, (i, j) in enumerate(PAIRS):
        Y[..., i, 3 + p] = thdd[..., j]
        Y[..., j, 3 + p] = thdd[..., i]
    for i in range(3):
        if a is None:
            Y[..., i, 6 + i] = -gravity * theta[..., i]
        else:
            Y[..., i, 6 + i] = a[..., 0] - (gravity + a[..., 1]) * theta[..., i]
    return Y


def linearisation_from(subject: Subject, s: np.ndarray, c: np.ndarray, thd: np.ndarray, thdd: np.ndarray,
                       a: np.ndarray | None = None, *, trig: tuple[list[np.ndarray], list[np.ndarray]] | None = None,
                       out: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """∂F/∂θ and ∂F/∂θ̇ ``(n, 3, 3)`` ([..., i, j] = ∂F_i/∂θ_j) of the exact model, and ∂F/∂a
    ``(n, 3, 2)`` (None for a fixed base), from s = sin θ, c = cos θ, θ̇, θ̈ ``(n, 3)`` and the base's
    acceleration a; ∂F/∂θ̈ is M(θ) (:func:`mass_matrix_from`). ``trig``: :func:`pair_trig` of s, c when
    already computed; ``out``: the three arrays to write them into (views of a larger one will do; the
    third only with a base).
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    M0 = mass_matrix_upright(subject)
    gamma = mass_moments(subject)
    g = subject.gravity
    shape = s.shape[:-1] + (3, 3)
    if out is None:
        d_th = np.zeros(shape)
        d_thd = np.zeros(shape)
    else:
        d_th, d_thd = out[0], out[1]
        d_th[...] = 0.0
        d_thd[...] = 0.0
    cos_d, sin_d = _pair_trig(s, c) if trig is None else trig
    for p, (i, j) in enumerate(PAIRS):
        mu = M0[i, j]
        # T_ij = μ (cos Δ θ̈_j + sin Δ θ̇_j²) in F_i, Δ = θi − θj; T_ji = μ (cos Δ θ̈_i − sin Δ θ̇_i²) in F_j
        P_ij = mu * (cos_d[p] * thd[..., j] ** 2 - sin_d[p] * thdd[..., j])  # ∂T_ij/∂θ_i = −∂T_ij/∂θ_j
        P_ji = mu * (cos_d[p] * thd[..., i] ** 2 + sin_d[p] * thdd[..., i])  # ∂T_ji/∂θ_j = −∂T_ji/∂θ_i
        d_th[..., i, i] += P_ij
        d_th[..., i, j] -= P_ij
        d_th[..., j, j] += P_ji
        d_th[..., j, i] -= P_ji
        d_thd[..., i, j] = 2.0 * mu * sin_d[p] * thd[..., j]
        d_thd[..., j, i] = -2.0 * mu * sin_d[p] * thd[..., i]
    for i in range(3):
        if a is None:
            d_th[..., i, i] -= g * gamma[i] * c[..., i]
        else:
            d_th[..., i, i] -= gamma[i] * ((g + a[..., 1]) * c[..., i] + a[..., 0] * s[..., i])
    if any(subject.stiffness):
        d_th += spring_jacobian_from(subject, s, c)
    d_a = None
    if a is not None:
        d_a = np.empty(s.shape[:-1] + (3, 2)) if out is None or out[2] is None else out[2]
        d_a[..., 0] = gamma * c
        d_a[..., 1] = -gamma * s
    return d_th, d_thd, d_a


def _ell(subject: Subject) -> np.ndarray:
    """L = Jx(0): row k holds the horizontal lever arms of CG k on each angle (lower triangular)."""
    L, _, a, _ = _params(subject)
    return np.array([[a[0], 0.0, 0.0], [L[0], a[1], 0.0], [L[0], L[1], a[2]]])


def spring_jacobian_from(subject: Subject, s: np.ndarray, c: np.ndarray) -> np.ndarray:
    """∂S/∂θ ``(n, 3, 3)`` from s = sin θ and c = cos θ: S = 2 diag(c) Lᵀ diag(k) L s, L = Jx(0).
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    ell = _ell(subject)
    k = np.asarray(subject.stiffness, dtype=float)
    KL = k[:, None] * ell  # diag(k) L
    x = s @ ell.T  # horizontal CG coordinates (n, 3)
    q = (k * x) @ ell  # Lᵀ diag(k) x (n, 3)
    A = ell.T @ KL  # Lᵀ diag(k) L
    out = 2.0 * c[..., :, None] * A * c[..., None, :]
    for i in range(3):
        out[..., i, i] -= 2.0 * s[..., i] * q[..., i]
    return out


def spring_parameter_derivatives_from(subject: Subject, s: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∂S/∂(k1, k2, k3) ``(n, 3, 3)`` and ∂S/∂(resolved values of :data:`RESOLVED_NAMES`) ``(n, 3, 12)``
    from s = sin θ and c = cos θ (S = 2 diag(c) Lᵀ diag(k) L s; L = Jx(0) holds L1, L2, a1, a2, a3).
    Its per-frame twin (the uncertainty's compiled pass) is in hns_core/uncertainty/frames.py: keep the two alike.
    """
    ell = _ell(subject)
    k = np.asarray(subject.stiffness, dtype=float)
    x = s @ ell.T  # (n, 3): x_k = ℓ_k · s
    d_k = 2.0 * c[..., :, None] * ell.T[None] * x[..., None, :]  # [.., i, k] = 2 c_i ℓ_ki x_k
    d_res = np.zeros(s.shape[:-1] + (3, 12))
    # entries of L and the resolved value each is: (row k, column l, column of RESOLVED_NAMES)
    for kk, ll, col in ((0, 0, 6), (1, 0, 0), (2, 0, 0), (1, 1, 7), (2, 1, 1), (2, 2, 8)):
        # ∂S_i/∂ℓ_kl = 2 c_i k_k (δ_il x_k + ℓ_ki s_l)
        term = 2.0 * k[kk] * ell[kk][None, :] * s[..., ll:ll + 1]
        term[..., ll] += 2.0 * k[kk] * x[..., kk]
        d_res[..., :, col] += c * term
    return d_k, d_res

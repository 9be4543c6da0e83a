"""Inverse dynamics of the trunk–neck–head chain: from θ, θ̇, θ̈ to the generalized forces F1–F3.

The model variants, one entry each in :data:`MODELS`:

``"nonlinear"`` (default), exact under the paper's assumptions::

    F = M(θ) θ̈ + h(θ, θ̇) + G(θ) + S(θ) + B(θ, a_base)

  The rigid-body part M θ̈ + h + G + B comes from Pinocchio's RNEA on the chain with two
  prismatic joints (forward, up) below the trunk, whose accelerations are the base's: batched
  over frames with ``rneaInParallel`` on a ``ModelPool`` that belongs to the call (a Pinocchio
  ``Data`` is a workspace and is never shared). The prismatic joints' forces are the force the
  body below exerts on the trunk at the base. The spring term S(θ) is added in closed form.
  The split into parts uses the closed forms of :mod:`hns_core.equations`: inertial = M(θ) θ̈,
  gravity = G(θ), spring = S(θ), base = B (the base's acceleration acting on every mass as a
  uniform field, B_j = γ_j (a_x cos θ_j − a_y sin θ_j)), and Coriolis/centrifugal the rest of the RNEA.

``"linear"``, the paper's small-angle equations, corrected::

    F = M0 θ̈ + K θ + γ (a_x − a_y θ),   K = K_g + K_s

  a true matrix product (the printed paper sums rows instead; see docs/errata.md); the base term
  is B to first order in θ.

F are the generalized forces conjugate to the absolute angles θ1..θ3: torques in N·m,
though the paper calls them forces. Also returned: the net joint moments (the torques
conjugate to the relative joint angles, at the lumbosacral, cervicothoracic and
craniocervical joints), and the equivalent horizontal forces at the three centres of
gravity, F_cg = solve(Jxᵀ, F) in N, which do not exist where a segment is horizontal, and the
force at the base (lab axes, N): with a fixed base, the support force.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import equations as eq
from . import kernels
from .chain import T_INV, T, build_model, relative_from_absolute, rows_times
from .errors import TrajectoryError
from .subject import Subject

__all__ = ["Chain", "InverseDynamics", "ModelVariant", "MODELS", "DEFAULT_CG_MARGIN_DEG", "chain_for", "subject_key",
           "CHAIN_CACHE_SIZE", "HORIZONTAL_COS", "horizontal_cos"]

#: Equivalent CG forces are not computed within this many degrees of a horizontal segment.
DEFAULT_CG_MARGIN_DEG = 5.0
#: |cos θ| below this is a horizontal segment whatever the margin: for |θ| up to 200π rad (the largest
#: angle analysed) the float64 angle is itself uncertain by up to 5.7e-14 rad, so a cosine below 2^-42
#: (2.3e-13) cannot be told from 0. θ = 90° in float64 has cos θ = 6.1e-17, not 0: with cg_margin_deg 0 its
#: CG forces came out as 1e18 N instead of null.
HORIZONTAL_COS = 2.0 ** -42


@dataclass(frozen=True, eq=False)
class InverseDynamics:
    """The result of :meth:`Chain.inverse_dynamics` for n frames.

    F:             ``(n, 3)`` generalized forces conjugate to θ1..θ3 (N·m).
    joint_moments: ``(n, 3)`` net moments at the lumbosacral, cervicothoracic and
                   craniocervical joints (N·m): τ = T⁻ᵀ F, so τ3 = F3, τ2 = F2 + F3,
                   τ1 = F1 + F2 + F3.
    inertial, coriolis, gravity, spring, base: ``(n, 3)`` parts of F (N·m); they add up to F
                   (``base`` is zero for a fixed base).
    M:             ``(n, 3, 3)`` mass matrix per frame in absolute coordinates (kg·m²),
                   or None when not requested. Constant (M0) for the linear model.
    M0, K, K_g, K_s: ``(3, 3)`` upright mass matrix (kg·m²) and stiffness matrices (N·m/rad).
    cg_force:      ``(n, 3)`` equivalent horizontal forces at CG1..CG3 (N); NaN where
                   ``cg_force_singular``.
    cg_force_singular: ``(n, 3)`` True where the CG force is not defined because a segment
                   it depends on is within ``cg_margin_deg`` of horizontal (Jx singular).
    base_force:    ``(n, 2)`` the force the body below exerts on the trunk at the base, lab axes
                   (x forward, y up), N; with a fixed base, the support force.
    base_acceleration: ``(n, 2)`` the base's acceleration used (m/s²), or None for a fixed base.
    """

    model: str
    F: np.ndarray
    joint_moments: np.ndarray
    inertial: np.ndarray
    coriolis: np.ndarray
    gravity: np.ndarray
    spring: np.ndarray
    base: np.ndarray
    M: np.ndarray | None
    M0: np.ndarray
    K: np.ndarray
    K_g: np.ndarray
    K_s: np.ndarray
    cg_force: np.ndarray
    cg_force_singular: np.ndarray
    cg_margin_deg: float
    base_force: np.ndarray
    base_acceleration: np.ndarray | None

    @property
    def n_frames(self) -> int:
        return int(self.F.shape[0])


@dataclass(frozen=True)
class ModelVariant:
    """One way of computing F from the kinematics (an entry of :data:`MODELS`).

    name:        the value of the ``model`` option.
    description: what it computes, for the documentation and the API.
    uses_rnea:   whether the rigid-body part comes from Pinocchio's RNEA.
    mass_matrix_is_constant: whether M per frame is M0 (then it is broadcast, not computed).
    """

    name: str
    description: str
    uses_rnea: bool
    mass_matrix_is_constant: bool
    frames: Callable[[Chain, _Workspace, slice], None]


@dataclass(frozen=True, eq=False)
class _Workspace:
    """One call's inputs and preallocated outputs, written chunk by chunk."""

    th: np.ndarray
    thd: np.ndarray
    thdd: np.ndarray
    base_acc: np.ndarray | None
    rigid: np.ndarray | None  # (n, 3) RNEA's M θ̈ + h + G + B, absolute coordinates
    rigid_base: np.ndarray | None  # (n, 2) RNEA's force at the base, lab x and y (up); None: fixed base
    M: np.ndarray | None
    out: dict[str, np.ndarray]
    margin_deg: float


class Chain:
    """A subject's chain, ready for inverse dynamics.

    Holds the immutable Pinocchio models and the upright matrices; safe to share between
    threads (every call makes its own Pinocchio workspaces).

    model:      the fixed-base chain, nq = 3 (what the URDF describes).
    base_model: the same chain on two prismatic joints (forward, up), nq = 5, used for the
                inverse dynamics so that the base may move and the force at the base comes out.

    Parameters
    ----------
    subject:
        The resolved subject.
    """

    def __init__(self, subject: Subject) -> None:
        self.subject = subject
        self.model: pin.Model = build_model(subject)
        self.base_model: pin.Model = build_model(subject, moving_base=True)
        self.M0 = eq.mass_matrix_upright(subject)
        self.K_g = eq.gravity_stiffness(subject)
        self.K_s = eq.spring_stiffness(subject)
        self.K = self.K_g + self.K_s
        self.gamma = eq.mass_moments(subject)
        self.total_mass = float(sum(s.mass for s in subject.segments))
        for a in (self.M0, self.K_g, self.K_s, self.K, self.gamma):
            a.setflags(write=False)

    def inverse_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        theta_ddot: np.ndarray,
        *,
        base_acceleration: np.ndarray | None = None,
        model: str = "nonlinear",
        mass_matrix: bool = True,
        cg_margin_deg: float = DEFAULT_CG_MARGIN_DEG,
        threads: int = 1,
    ) -> InverseDynamics:
        """Generalized forces for n frames of absolute angles and their derivatives.

        Parameters
        ----------
        theta, theta_dot, theta_ddot:
            ``(n, 3)`` absolute segment angles (rad), angular velocities (rad/s) and
            accelerations (rad/s²), columns trunk, neck, head. Use
            :func:`hns_core.chain.absolute_from_relative` for joint angles.
        base_acceleration:
            ``(n, 2)`` acceleration of the base of the trunk in the lab, x forward and y up (m/s²);
            None for a fixed base.
        model:
            A key of :data:`MODELS`: ``"nonlinear"`` (exact) or ``"linear"`` (corrected small-angle
            equations).
        mass_matrix:
            Whether to return M per frame (9 numbers per frame).
        cg_margin_deg:
            Angular distance from horizontal within which CG forces are flagged, not computed.
        threads:
            Threads for Pinocchio's batched RNEA, and for the frame-by-frame numpy work on long
            trajectories.

        Raises
        ------
        TrajectoryError
            When the arrays are not all ``(n, 3)`` (the base ``(n, 2)``) with n ≥ 1, or hold
            non-finite values, or the forces overflow.
        """
        th, thd, thdd = (_frames(x, name) for x, name in
                         ((theta, "theta"), (theta_dot, "theta_dot"), (theta_ddot, "theta_ddot")))
        if not (th.shape == thd.shape == thdd.shape):
            raise TrajectoryError(
                f"theta, theta_dot and theta_ddot must have the same shape, got {th.shape}, "
                f"{thd.shape} and {thdd.shape}", path=("theta_dot",))
        n = th.shape[0]
        base = None if base_acceleration is None else _frames(base_acceleration, "base_ddot", columns=2, n=n)
        if not (np.isfinite(cg_margin_deg) and 0 <= cg_margin_deg < 90):
            raise TrajectoryError("cg_margin_deg must be within [0, 90) degrees", path=("cg_margin_deg",))
        variant = MODELS.get(model) if isinstance(model, str) else None
        if variant is None:
            raise TrajectoryError(f"unknown model {model!r}", path=("model",),
                                  expected=" or ".join(f'"{m}"' for m in MODELS))
        threads = max(1, int(threads))
        out = {name: np.empty((n, 3)) for name in ("inertial", "coriolis", "gravity", "spring", "base", "F", "cg",
                                                   "moments")}
        out["singular"] = np.empty((n, 3), dtype=bool)
        out["base_force"] = np.empty((n, 2))
        M = np.empty((n, 3, 3)) if mass_matrix and not variant.mass_matrix_is_constant else None
        # Huge but finite inputs can overflow; the results are checked for that below rather
        # than letting numpy warn (and return inf) along the way.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            rigid, rigid_base = self._rnea(th, thd, thdd, base, threads) if variant.uses_rnea else (None, None)
            ws = _Workspace(th, thd, thdd, base, rigid, rigid_base, M, out, float(cg_margin_deg))
            _in_chunks(n, threads, lambda sl: variant.frames(self, ws, sl))
        _check_finite(out["F"], out["moments"], out["base_force"])
        if mass_matrix and variant.mass_matrix_is_constant:
            M = np.broadcast_to(self.M0, (n, 3, 3))
        return InverseDynamics(
            model=variant.name, F=out["F"], joint_moments=out["moments"],
            inertial=out["inertial"], coriolis=out["coriolis"], gravity=out["gravity"], spring=out["spring"],
            base=out["base"], M=M, M0=self.M0, K=self.K, K_g=self.K_g, K_s=self.K_s,
            cg_force=out["cg"], cg_force_singular=out["singular"], cg_margin_deg=float(cg_margin_deg),
            base_force=out["base_force"], base_acceleration=base,
        )

    def _rnea(self, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray, base: np.ndarray | None, threads: int
              ) -> tuple[np.ndarray, np.ndarray]:
        """M(θ) θ̈ + h + G + B for every frame (absolute coordinates) and the force at the base (lab
        x, y), from Pinocchio's batched RNEA: on the chain with the two prismatic base joints when
        the base moves (their joint forces are the force at the base), on the fixed-base chain
        otherwise, whose joint torques are those of the other bit for bit (the prismatic joints at
        rest add exact zeros; tested) at 60 % of the cost; the force at the base is then None, for
        the closed form (:func:`hns_core.equations.base_force_from`)."""
        n = th.shape[0]
        fixed = base is None
        dof = 3 if fixed else 5
        q, v, a = (np.zeros((n, dof)) for _ in range(3))
        q[:, dof - 3:], v[:, dof - 3:], a[:, dof - 3:] = (relative_from_absolute(x) for x in (th, thd, thdd))  # φ = Tθ
        if not fixed:
            a[:, :2] = base  # the base's velocity does not enter: it only translates
        pool = pin.ModelPool(self.model if fixed else self.base_model, threads)  # this call's own Data workspaces
        tau = np.empty_like(q)
        # (n, 5) C-ordered arrays are (5, n) column-major matrices for Eigen: no copies. Pinocchio's
        # binding holds the interpreter lock while it runs, so long trajectories go in blocks: no
        # single call lasts long enough to stall the other threads of the process.
        for start in range(0, n, _RNEA_BLOCK):
            sl = slice(start, min(n, start + _RNEA_BLOCK))
            pin.rneaInParallel(threads, pool, q[sl].T, v[sl].T, a[sl].T, tau[sl].T)
        return forces_from_joint_moments(tau[:, dof - 3:]), None if fixed else tau[:, :2]  # Q_abs = Tᵀ τ_rel


def _nonlinear_frames(chain: Chain, ws: _Workspace, sl: slice) -> None:
    """The exact model, frames ``sl``: the parts from the closed-form M(θ), G(θ), B, S(θ), with
    Coriolis the rest of the RNEA."""
    t = ws.th[sl]
    o = {k: v[sl] for k, v in ws.out.items()}
    sin, cos = np.sin(t), np.cos(t)
    if _frames_kernel is not None:
        _nonlinear_compiled(chain, ws, sl, o, sin, cos)
        return
    M = eq.mass_matrix_from(chain.M0, sin, cos, out=None if ws.M is None else ws.M[sl])
    np.einsum("nij,nj->ni", M, ws.thdd[sl], out=o["inertial"])
    eq.gravity_vector_from(chain.subject, sin, out=o["gravity"])
    eq.base_vector_from(chain.subject, sin, cos, None if ws.base_acc is None else ws.base_acc[sl], out=o["base"])
    np.subtract(ws.rigid[sl], o["inertial"], out=o["coriolis"])
    o["coriolis"] -= o["gravity"]
    o["coriolis"] -= o["base"]
    eq.spring_vector_from(chain.subject, sin, cos, out=o["spring"])
    if ws.rigid_base is not None:
        o["base_force"][...] = ws.rigid_base[sl]
    else:
        o["base_force"][...] = eq.base_force_from(chain.subject, sin, cos, ws.thd[sl], ws.thdd[sl])
    _finish(chain, ws, sl, o, cos)


def _nonlinear_compiled(chain: Chain, ws: _Workspace, sl: slice, o: dict[str, np.ndarray], sin: np.ndarray,
                        cos: np.ndarray) -> None:
    """:func:`_nonlinear_frames` and :func:`_finish` in one compiled pass over the frames, operation
    for operation the numpy code's (sin and cos still numpy's): bit for bit the same parts, M, F,
    CG forces and joint moments (tests/core/test_kernels.py)."""
    L, _, a, _ = eq._params(chain.subject)
    k = np.asarray(chain.subject.stiffness, dtype=float)
    gamma = eq.mass_moments(chain.subject)
    has_base = ws.base_acc is not None
    base = ws.base_acc[sl] if has_base else np.zeros((0, 2))
    M = ws.M[sl] if ws.M is not None else np.zeros((0, 3, 3))
    rigid_base = ws.rigid_base[sl] if ws.rigid_base is not None else np.zeros((0, 2))
    _frames_kernel(sin, cos, ws.thd[sl], ws.thdd[sl], ws.rigid[sl], rigid_base, ws.rigid_base is not None,
                   chain.total_mass * chain.subject.gravity, base, has_base, chain.M0,
                   -chain.subject.gravity * gamma, gamma, L, a, k, bool(k[0] or k[1] or k[2]),
                   horizontal_cos(ws.margin_deg), M, ws.M is not None,
                   o["inertial"], o["gravity"], o["base"], o["coriolis"], o["spring"], o["F"], o["cg"],
                   o["singular"], o["moments"], o["base_force"])


def _frames_loops(s, c, thd, thdd, rigid, rigid_base, rnea_base, weight, acc, has_base, M0, gg, gamma, L, a, k,
                  springs, margin, M, want_M,
                  inertial, gravity, base, coriolis, spring, F, cg, singular, moments, base_force
                  ):  # pragma: no cover - compiled by numba
    """One pass over the frames: every expression as numpy evaluates it, in its order (einsum's
    three-term sum is (t0 + t2) + t1, the product F T⁻¹ sums in order; both start from +0)."""
    n = s.shape[0]
    nan = np.nan
    for f in range(n):
        s0, s1, s2 = s[f, 0], s[f, 1], s[f, 2]
        c0, c1, c2 = c[f, 0], c[f, 1], c[f, 2]
        # M(θ): M0 on the diagonal, M0_ij cos(θi − θj) off it
        m01 = M0[0, 1] * (c0 * c1 + s0 * s1)
        m02 = M0[0, 2] * (c0 * c2 + s0 * s2)
        m12 = M0[1, 2] * (c1 * c2 + s1 * s2)
        m00, m11, m22 = M0[0, 0], M0[1, 1], M0[2, 2]
        if want_M:
            M[f, 0, 0], M[f, 1, 1], M[f, 2, 2] = m00, m11, m22
            M[f, 0, 1] = M[f, 1, 0] = m01
            M[f, 0, 2] = M[f, 2, 0] = m02
            M[f, 1, 2] = M[f, 2, 1] = m12
        a0, a1, a2 = thdd[f, 0], thdd[f, 1], thdd[f, 2]
        i0 = 0.0 + ((m00 * a0 + m02 * a2) + m01 * a1)  # einsum adds onto a zeroed output: −0 becomes +0
        i1 = 0.0 + ((m01 * a0 + m12 * a2) + m11 * a1)
        i2 = 0.0 + ((m02 * a0 + m22 * a2) + m12 * a1)
        g0, g1, g2 = s0 * gg[0], s1 * gg[1], s2 * gg[2]
        if has_base:
            ax, ay = acc[f, 0], acc[f, 1]
            b0 = (c0 * ax - s0 * ay) * gamma[0]
            b1 = (c1 * ax - s1 * ay) * gamma[1]
            b2 = (c2 * ax - s2 * ay) * gamma[2]
        else:
            b0 = b1 = b2 = 0.0
        r0 = ((rigid[f, 0] - i0) - g0) - b0
        r1 = ((rigid[f, 1] - i1) - g1) - b1
        r2 = ((rigid[f, 2] - i2) - g2) - b2
        if springs:
            x1 = a[0] * s0
            x2 = L[0] * s0 + a[1] * s1
            x3 = (L[0] * s0 + L[1] * s1) + a[2] * s2
            p0 = (2 * c0) * ((k[0] * a[0]) * x1 + L[0] * (k[1] * x2 + k[2] * x3))
            p1 = (2 * c1) * ((k[1] * a[1]) * x2 + (k[2] * L[1]) * x3)
            p2 = (2 * c2) * ((k[2] * a[2]) * x3)
        else:
            p0 = p1 = p2 = 0.0
        F0 = (((i0 + r0) + g0) + b0) + p0
        F1 = (((i1 + r1) + g1) + b1) + p1
        F2 = (((i2 + r2) + g2) + b2) + p2
        inertial[f, 0], inertial[f, 1], inertial[f, 2] = i0, i1, i2
        gravity[f, 0], gravity[f, 1], gravity[f, 2] = g0, g1, g2
        base[f, 0], base[f, 1], base[f, 2] = b0, b1, b2
        coriolis[f, 0], coriolis[f, 1], coriolis[f, 2] = r0, r1, r2
        spring[f, 0], spring[f, 1], spring[f, 2] = p0, p1, p2
        F[f, 0], F[f, 1], F[f, 2] = F0, F1, F2
        if rnea_base:
            base_force[f, 0], base_force[f, 1] = rigid_base[f, 0], rigid_base[f, 1]
        else:  # equations.base_force_from with a fixed base, operation for operation
            d0, d1, d2 = thd[f, 0] * thd[f, 0], thd[f, 1] * thd[f, 1], thd[f, 2] * thd[f, 2]
            x0 = (c0 * a0 - s0 * d0) * gamma[0]
            x1 = (c1 * a1 - s1 * d1) * gamma[1]
            x2 = (c2 * a2 - s2 * d2) * gamma[2]
            y0 = (s0 * a0 + c0 * d0) * gamma[0]
            y1 = (s1 * a1 + c1 * d1) * gamma[1]
            y2 = (s2 * a2 + c2 * d2) * gamma[2]
            base_force[f, 0] = ((0.0 + x0) + x1) + x2
            base_force[f, 1] = weight - (((0.0 + y0) + y1) + y2)
        # CG forces: solve(Jxᵀ, F) by back-substitution; null where a segment they use is horizontal
        bad0 = abs(c0) < margin or c0 == 0
        bad1 = abs(c1) < margin or c1 == 0
        bad2 = abs(c2) < margin or c2 == 0
        q2 = F2 / (a[2] * c2)
        q1 = (F1 / c1 - L[1] * q2) / a[1]
        q0 = (F0 / c0 - L[0] * (q1 + q2)) / a[0]
        n0 = (bad0 or bad1 or bad2) or not np.isfinite(q0)
        n1 = (bad1 or bad2) or not np.isfinite(q1)
        n2 = bad2 or not np.isfinite(q2)
        cg[f, 0] = nan if n0 else q0
        cg[f, 1] = nan if n1 else q1
        cg[f, 2] = nan if n2 else q2
        singular[f, 0], singular[f, 1], singular[f, 2] = n0, n1, n2
        # τ = T⁻ᵀ F (τ3 = F3, τ2 = F2 + F3, τ1 = F1 + F2 + F3) as the product F T⁻¹ forms it: each
        # entry summed in order onto zero, the zeros of T⁻¹ included (they decide the sign of a zero)
        for j in range(3):
            moments[f, j] = ((0.0 + F0 * T_INV[0, j]) + F1 * T_INV[1, j]) + F2 * T_INV[2, j]


_frames_kernel = kernels.jit(_frames_loops)


def _linear_frames(chain: Chain, ws: _Workspace, sl: slice) -> None:
    """The corrected small-angle model, frames ``sl``: M0 θ̈, K_g θ, K_s θ, the base term to first
    order, no Coriolis term; the base force from the linearised CG accelerations."""
    t = ws.th[sl]
    o = {k: v[sl] for k, v in ws.out.items()}
    np.matmul(ws.thdd[sl], _rows(chain.M0), out=o["inertial"])
    o["coriolis"][...] = 0.0
    np.matmul(t, _rows(chain.K_g), out=o["gravity"])
    np.matmul(t, _rows(chain.K_s), out=o["spring"])
    g = chain.subject.gravity
    ax = np.zeros(t.shape[0]) if ws.base_acc is None else ws.base_acc[sl, 0]
    ay = np.zeros(t.shape[0]) if ws.base_acc is None else ws.base_acc[sl, 1]
    np.multiply(chain.gamma, ax[:, None] - ay[:, None] * t, out=o["base"])
    o["base_force"][:, 0] = chain.total_mass * ax + ws.thdd[sl] @ chain.gamma
    o["base_force"][:, 1] = chain.total_mass * (g + ay)
    _finish(chain, ws, sl, o, np.ones_like(t))  # the linearised relation Q = Jx(0)ᵀ F_cg


def horizontal_cos(margin_deg: float) -> float:
    """|cos θ| below which a segment counts as horizontal: sin(margin), and never less than HORIZONTAL_COS."""
    return max(float(np.sin(np.radians(margin_deg))), HORIZONTAL_COS)


def _finish(chain: Chain, ws: _Workspace, sl: slice, o: dict[str, np.ndarray], jx_cos: np.ndarray) -> None:
    """F as the sum of its parts, the CG forces and the joint moments."""
    F = o["F"]
    np.add(o["inertial"], o["coriolis"], out=F)
    F += o["gravity"]
    F += o["base"]
    F += o["spring"]
    bad = np.abs(jx_cos) < horizontal_cos(ws.margin_deg)
    bad |= jx_cos == 0  # exactly horizontal, even with a zero margin
    cg = eq.cg_forces_from(chain.subject, F, jx_cos)
    singular = np.stack([bad.any(axis=1), bad[:, 1] | bad[:, 2], bad[:, 2]], axis=1)
    singular |= ~np.isfinite(cg)
    cg[singular] = np.nan
    o["cg"][...], o["singular"][...] = cg, singular
    np.matmul(F, T_INV, out=o["moments"])  # τ = T⁻ᵀ F in row form: τ3 = F3, τ2 = F2 + F3, ...


#: The model variants, by the name the ``model`` option takes.
MODELS: dict[str, ModelVariant] = {
    "nonlinear": ModelVariant(
        "nonlinear", "exact: Pinocchio's RNEA (M(θ) θ̈ + h(θ, θ̇) + G(θ), with the base's acceleration) plus "
        "the springs S(θ)", uses_rnea=True, mass_matrix_is_constant=False, frames=_nonlinear_frames),
    "linear": ModelVariant(
        "linear", "the paper's small-angle equations, corrected: M0 θ̈ + K θ (a matrix product), plus the "
        "base's acceleration to first order", uses_rnea=False, mass_matrix_is_constant=True, frames=_linear_frames),
}


#: Frames per call of the batched RNEA (about 15 ms each: Pinocchio holds the interpreter lock, and so
#: the event loop waits, for the whole call; 200,000 frames held it 135 ms on a loaded 2-core machine).
_RNEA_BLOCK = 25_000

#: Frame-by-frame work runs in threads (numpy releases the GIL in its loops) only for chunks at
#: least this long; shorter ones cost more in thread hand-offs than they save.
_MIN_CHUNK_FRAMES = 20_000


def _in_chunks(n: int, threads: int, work: Callable[[slice], None]) -> None:
    """``work(slice)`` over ``range(n)``: in ``threads`` chunks on a thread pool when that pays."""
    chunks = min(threads, n // _MIN_CHUNK_FRAMES)
    if chunks <= 1:
        work(slice(0, n))
        return
    bounds = np.linspace(0, n, chunks + 1).astype(int)
    with ThreadPoolExecutor(chunks) as ex:
        list(ex.map(work, [slice(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:])]))


def _check_finite(F: np.ndarray, moments: np.ndarray, base_force: np.ndarray) -> None:
    """Refuse forces that overflowed. A finite F means finite parts too: an infinite part
    makes F infinite or NaN."""
    if np.isfinite(F).all() and np.isfinite(moments).all() and np.isfinite(base_force).all():
        return
    ok = np.isfinite(F).all(axis=1) & np.isfinite(moments).all(axis=1) & np.isfinite(base_force).all(axis=1)
    if not ok.all():
        frame = int(np.flatnonzero(~ok)[0])
        raise TrajectoryError(
            f"the forces at frame {frame} are too large to represent: the angles, angular velocities or "
            f"accelerations there are not of physical size", path=("theta", frame),
            expected="angles, velocities and accelerations of physical size")


def forces_from_joint_moments(tau: np.ndarray) -> np.ndarray:
    """Q = Tᵀ τ for ``(n, 3)`` rows: Q1 = τ1 − τ2, Q2 = τ2 − τ3, Q3 = τ3 (N·m)."""
    return rows_times(np.asarray(tau, dtype=float), _T_C)


_T_C = np.ascontiguousarray(T)


def _rows(A: np.ndarray) -> np.ndarray:
    """Aᵀ, C-contiguous, so that ``X @ _rows(A)`` is A x for every row x of X without OpenBLAS's
    slow path for a transposed right operand (see the note in chain.py)."""
    return np.ascontiguousarray(A.T)


def _frames(x: np.ndarray, name: str, columns: int = 3, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != columns or a.shape[0] < 1 or (n is not None and a.shape[0] != n):
        want = f"({n if n is not None else 'n_frames'}, {columns})"
        raise TrajectoryError(f"{name} must be an array of shape {want} with n_frames ≥ 1, "
                              f"got shape {a.shape}", path=(name,))
    if not np.isfinite(a).all():
        frame, col = (int(v) for v in np.argwhere(~np.isfinite(a))[0])
        raise TrajectoryError(f"{name} has a non-finite value at frame {frame}, column {col + 1}",
                              path=(name, frame, col), expected="finite numbers")
    return np.ascontiguousarray(a)



# --------------------------------------------------------------------------------------------
# The chains of the subjects seen recently, per process

#: Chains kept by :func:`chain_for` (least recently used dropped first): a few hundred kB each.
CHAIN_CACHE_SIZE = 128

_chains: OrderedDict[tuple, Chain] = OrderedDict()
_chains_lock = threading.Lock()


def subject_key(subject: Subject) -> tuple:
    """The whole resolved subject as a hashable value, its ``sources`` included (``Subject``'s own
    equality leaves them out, so two subjects that differ only in where a value came from would
    otherwise share a chain, and an answer that read them from the chain would echo the wrong
    ones: the stale-provenance bug of issue 9)."""
    return (subject, tuple(sorted(subject.sources.items())))


def chain_for(subject: Subject) -> Chain:
    """The subject's :class:`Chain`, built once per process and kept in a bounded LRU cache
    (:data:`CHAIN_CACHE_SIZE`) keyed by :func:`subject_key`. Safe from any thread: a chain holds
    only immutable models and matrices, and every call of :meth:`Chain.inverse_dynamics` makes
    its own Pinocchio ``Data``."""
    key = subject_key(subject)
    with _chains_lock:
        chain = _chains.get(key)
        if chain is not None:
            _chains.move_to_end(key)
            return chain
    chain = Chain(subject)  # built outside the lock: two threads may both build one, the first kept
    with _chains_lock:
        kept = _chains.setdefault(key, chain)
        _chains.move_to_end(key)
        while len(_chains) > CHAIN_CACHE_SIZE:
            _chains.popitem(last=False)
    return kept

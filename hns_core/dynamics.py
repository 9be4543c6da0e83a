"""Inverse dynamics of the trunk–neck–head chain: from θ, θ̇, θ̈ to the generalized forces F1–F3.

Two models:

``"nonlinear"`` (default), exact under the paper's assumptions::

    F = M(θ) θ̈ + h(θ, θ̇) + G(θ) + S(θ)

  The rigid-body part M θ̈ + h + G comes from Pinocchio's RNEA, batched over frames with
  ``rneaInParallel`` on a ``ModelPool`` that belongs to the call (a Pinocchio ``Data`` is a
  workspace and is never shared). The spring term S(θ) is added in closed form.
  The split into parts uses the closed-form M(θ) and G(θ) of :mod:`hns_core.equations`:
  inertial = M(θ) θ̈, gravity = G(θ), spring = S(θ), and Coriolis/centrifugal = RNEA − M θ̈ − G.

``"linear"``, the paper's small-angle equations, corrected::

    F = M0 θ̈ + K θ,   K = K_g + K_s

  a true matrix product (the printed paper sums rows instead; see docs/errata.md).

F are the generalized forces conjugate to the absolute angles θ1..θ3: torques in N·m,
though the paper calls them forces. Also returned: the net joint moments (the torques
conjugate to the relative joint angles, at the lumbosacral, cervicothoracic and
craniocervical joints), and the equivalent horizontal forces at the three centres of
gravity, F_cg = solve(Jxᵀ, F) in N, which do not exist where a segment is horizontal.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from . import equations as eq
from .chain import T, T_INV, build_model, relative_from_absolute
from .errors import TrajectoryError
from .subject import Subject

__all__ = ["Chain", "InverseDynamics", "DEFAULT_CG_MARGIN_DEG"]

ModelKind = Literal["nonlinear", "linear"]

#: Equivalent CG forces are not computed within this many degrees of a horizontal segment.
DEFAULT_CG_MARGIN_DEG = 5.0


@dataclass(frozen=True, eq=False)
class InverseDynamics:
    """The result of :meth:`Chain.inverse_dynamics` for n frames.

    F:             ``(n, 3)`` generalized forces conjugate to θ1..θ3 (N·m).
    joint_moments: ``(n, 3)`` net moments at the lumbosacral, cervicothoracic and
                   craniocervical joints (N·m): τ = T⁻ᵀ F, so τ3 = F3, τ2 = F2 + F3,
                   τ1 = F1 + F2 + F3.
    inertial, coriolis, gravity, spring: ``(n, 3)`` parts of F (N·m); they add up to F.
    M:             ``(n, 3, 3)`` mass matrix per frame in absolute coordinates (kg·m²),
                   or None when not requested. Constant (M0) for the linear model.
    M0, K, K_g, K_s: ``(3, 3)`` upright mass matrix (kg·m²) and stiffness matrices (N·m/rad).
    cg_force:      ``(n, 3)`` equivalent horizontal forces at CG1..CG3 (N); NaN where
                   ``cg_force_singular``.
    cg_force_singular: ``(n, 3)`` True where the CG force is not defined because a segment
                   it depends on is within ``cg_margin_deg`` of horizontal (Jx singular).
    """

    model: ModelKind
    F: np.ndarray
    joint_moments: np.ndarray
    inertial: np.ndarray
    coriolis: np.ndarray
    gravity: np.ndarray
    spring: np.ndarray
    M: np.ndarray | None
    M0: np.ndarray
    K: np.ndarray
    K_g: np.ndarray
    K_s: np.ndarray
    cg_force: np.ndarray
    cg_force_singular: np.ndarray
    cg_margin_deg: float

    @property
    def n_frames(self) -> int:
        return int(self.F.shape[0])


class Chain:
    """A subject's chain, ready for inverse dynamics.

    Holds the immutable Pinocchio model and the upright matrices; safe to share between
    threads (every call makes its own Pinocchio workspaces).

    Parameters
    ----------
    subject:
        The resolved subject.
    """

    def __init__(self, subject: Subject) -> None:
        self.subject = subject
        self.model: pin.Model = build_model(subject)
        self.M0 = eq.mass_matrix_upright(subject)
        self.K_g = eq.gravity_stiffness(subject)
        self.K_s = eq.spring_stiffness(subject)
        self.K = self.K_g + self.K_s
        for a in (self.M0, self.K_g, self.K_s, self.K):
            a.setflags(write=False)

    def inverse_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        theta_ddot: np.ndarray,
        *,
        model: ModelKind = "nonlinear",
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
        model:
            ``"nonlinear"`` (exact) or ``"linear"`` (corrected small-angle equations).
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
            When the arrays are not all ``(n, 3)`` with n ≥ 1, or hold non-finite values.
        """
        th, thd, thdd = (_frames(x, name) for x, name in
                         ((theta, "theta"), (theta_dot, "theta_dot"), (theta_ddot, "theta_ddot")))
        if not (th.shape == thd.shape == thdd.shape):
            raise TrajectoryError(
                f"theta, theta_dot and theta_ddot must have the same shape, got {th.shape}, "
                f"{thd.shape} and {thdd.shape}", pointer="/theta_dot")
        if not (np.isfinite(cg_margin_deg) and 0 <= cg_margin_deg < 90):
            raise TrajectoryError("cg_margin_deg must be within [0, 90) degrees", pointer="/cg_margin_deg")

        if model not in ("nonlinear", "linear"):
            raise TrajectoryError(f"unknown model {model!r}", pointer="/model",
                                  expected='"nonlinear" or "linear"')
        threads = max(1, int(threads))
        n = th.shape[0]
        out = {name: np.empty((n, 3)) for name in ("inertial", "coriolis", "gravity", "spring", "F", "cg",
                                                   "moments")}
        out["singular"] = np.empty((n, 3), dtype=bool)
        M = np.empty((n, 3, 3)) if model == "nonlinear" and mass_matrix else None
        # Huge but finite inputs can overflow; the results are checked for that below rather
        # than letting numpy warn (and return inf) along the way.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            rigid = self._rigid(th, thd, thdd, threads) if model == "nonlinear" else None
            _in_chunks(n, threads, lambda sl: self._per_frame(sl, th, thdd, rigid, M, out, cg_margin_deg))
        _check_finite(out["F"], out["moments"])
        if model == "linear" and mass_matrix:
            M = np.broadcast_to(self.M0, (n, 3, 3))
        return InverseDynamics(
            model=model, F=out["F"], joint_moments=out["moments"],
            inertial=out["inertial"], coriolis=out["coriolis"], gravity=out["gravity"], spring=out["spring"],
            M=M, M0=self.M0, K=self.K, K_g=self.K_g, K_s=self.K_s,
            cg_force=out["cg"], cg_force_singular=out["singular"], cg_margin_deg=float(cg_margin_deg),
        )

    def _rigid(self, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray, threads: int) -> np.ndarray:
        """M(θ) θ̈ + h + G for every frame, from Pinocchio's batched RNEA (absolute coordinates)."""
        q, v, a = (relative_from_absolute(x) for x in (th, thd, thdd))  # φ = T θ, for Pinocchio
        pool = pin.ModelPool(self.model, threads)  # this call's own Data workspaces
        tau = np.empty_like(q)
        # (n, 3) C-ordered arrays are (3, n) column-major matrices for Eigen: no copies.
        pin.rneaInParallel(threads, pool, q.T, v.T, a.T, tau.T)
        return forces_from_joint_moments(tau)  # Q_abs = Tᵀ τ_rel

    def _per_frame(self, sl: slice, th: np.ndarray, thdd: np.ndarray, rigid: np.ndarray | None,
                M_out: np.ndarray | None, out: dict[str, np.ndarray], margin_deg: float) -> None:
        """Everything computed frame by frame, for the frames ``sl``, written into ``out``.

        Nonlinear: the parts from the closed-form M(θ), G(θ), S(θ), with Coriolis the rest of
        the RNEA. Linear: M0 θ̈, K_g θ, K_s θ and no Coriolis term."""
        t = th[sl]
        inertial, coriolis, gravity, spring, F = (out[k][sl] for k in ("inertial", "coriolis", "gravity",
                                                                       "spring", "F"))
        if rigid is not None:
            sin, cos = np.sin(t), np.cos(t)
            M = eq._mass_matrix(self.M0, sin, cos, out=None if M_out is None else M_out[sl])
            np.einsum("nij,nj->ni", M, thdd[sl], out=inertial)
            eq._gravity_vector(self.subject, sin, out=gravity)
            np.subtract(rigid[sl], inertial, out=coriolis)
            coriolis -= gravity
            eq._spring_vector(self.subject, sin, cos, out=spring)
            jx_cos = cos
        else:
            np.matmul(thdd[sl], _rows(self.M0), out=inertial)
            coriolis[...] = 0.0
            np.matmul(t, _rows(self.K_g), out=gravity)
            np.matmul(t, _rows(self.K_s), out=spring)
            jx_cos = np.ones_like(t)  # the linearised relation Q = Jx(0)ᵀ F_cg
        np.add(inertial, coriolis, out=F)
        F += gravity
        F += spring
        out["cg"][sl], out["singular"][sl] = self._cg_forces(F, jx_cos, margin_deg)
        np.matmul(F, T_INV, out=out["moments"][sl])  # τ = T⁻ᵀ F in row form: τ3 = F3, τ2 = F2 + F3, ...

    def _cg_forces(self, Q: np.ndarray, c: np.ndarray, margin_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """Solve Jxᵀ F_cg = Q by back-substitution (Jxᵀ is upper triangular)."""
        L = [s.length for s in self.subject.segments]
        a = [s.com for s in self.subject.segments]
        bad = np.abs(c) < np.sin(np.radians(margin_deg))
        bad |= c == 0  # exactly horizontal, even with a zero margin
        F3 = Q[:, 2] / (a[2] * c[:, 2])
        F2 = (Q[:, 1] / c[:, 1] - L[1] * F3) / a[1]
        F1 = (Q[:, 0] / c[:, 0] - L[0] * (F2 + F3)) / a[0]
        singular = np.stack([bad.any(axis=1), bad[:, 1] | bad[:, 2], bad[:, 2]], axis=1)
        cg = np.stack([F1, F2, F3], axis=1)
        singular |= ~np.isfinite(cg)
        cg[singular] = np.nan
        return cg, singular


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


def _check_finite(F: np.ndarray, moments: np.ndarray) -> None:
    """Refuse forces that overflowed. A finite F means finite parts too: an infinite part
    makes F infinite or NaN."""
    if np.isfinite(F).all() and np.isfinite(moments).all():
        return
    ok = np.isfinite(F).all(axis=1) & np.isfinite(moments).all(axis=1)
    if not ok.all():
        frame = int(np.flatnonzero(~ok)[0])
        raise TrajectoryError(
            f"the forces at frame {frame} are too large to represent: the angles, angular velocities or "
            f"accelerations there are not of physical size", pointer=f"/theta1/{frame}",
            expected="angles, velocities and accelerations of physical size")


def forces_from_joint_moments(tau: np.ndarray) -> np.ndarray:
    """Q = Tᵀ τ for ``(n, 3)`` rows: Q1 = τ1 − τ2, Q2 = τ2 − τ3, Q3 = τ3 (N·m)."""
    return tau @ T


def _rows(A: np.ndarray) -> np.ndarray:
    """Aᵀ, C-contiguous, so that ``X @ _rows(A)`` is A x for every row x of X without OpenBLAS's
    slow path for a transposed right operand (see the note in chain.py)."""
    return np.ascontiguousarray(A.T)


def _frames(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise TrajectoryError(f"{name} must be an array of shape (n_frames, 3) with n_frames ≥ 1, "
                              f"got shape {a.shape}", pointer=f"/{name}")
    if not np.isfinite(a).all():
        frame, col = np.argwhere(~np.isfinite(a))[0]
        raise TrajectoryError(f"{name} has a non-finite value at frame {frame}, column {col + 1}",
                              pointer=f"/{name}/{frame}/{col}", expected="finite numbers")
    return np.ascontiguousarray(a)


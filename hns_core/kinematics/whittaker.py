"""The Whittaker smoother, solved exactly in the sine basis, its GCV curve, and the smoothing stage.

The smoother of order m fits z to the samples y (n of them) by

    minimise |y − z|² + λ |D z|²,   D the (n−m)×n matrix of m-th differences,

so z = (I + λDᵀD)⁻¹ y. Writing the residual through D (the push-through identity
D(I + λDᵀD)⁻¹ = (I + λDDᵀ)⁻¹D) gives

    y − z = λ Dᵀ w,   (I + λG) w = D y,   G = DDᵀ,

and G, unlike DᵀD, is a pure banded Toeplitz matrix of size p = n − m (every row of D
holds the whole difference stencil). G differs from Sᵐ, the m-th power of the tridiagonal
(−1, 2, −1) matrix, only in two (m−1)×(m−1) corner blocks: G = Sᵐ + U C Uᵀ, with U the
corner columns of the identity. Sᵐ is diagonal in the orthonormal DST-I basis Φ (eigenvalues
sₖᵐ, sₖ = 4 sin²(πk / 2(p+1))), so with B = I + λSᵐ and the Woodbury identity

    w = B⁻¹b − B⁻¹U K (I + UᵀB⁻¹U K)⁻¹ UᵀB⁻¹b,   K = λC,   b = D y,

where B⁻¹ = Φ diag(gₖ) Φ, gₖ = 1 / (1 + λsₖᵐ), and UᵀB⁻¹U is a 2(m−1)×2(m−1) matrix. One
DST of D y serves every λ: the residual sum of squares and the trace of the hat matrix

    RSS(λ) = |y − z|² = λ² wᵀGw,   tr H(λ) = m + tr (I + λG)⁻¹,

are then sums over the p sine coefficients, so the whole GCV curve on a grid of λ costs a
few matrix products instead of one banded factorisation per λ, and it is exact: no
approximation is made anywhere. It is also more accurate than a banded Cholesky solve of
I + λDᵀD, whose condition number reaches λ·4ᵐ: against exact rational arithmetic
(tests/core/test_whittaker.py) the residual sum of squares here is good to about 1e-9
relative at λ = 4e10 where the banded solve's is good to 1e-5.

Everything is numpy and scipy.fft; no loop runs over samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from math import comb
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import fft

from .. import kernels
from ..errors import ProcessingError
from . import bandwidth
from .auto import (
    AUTO_F_MAX,
    CONDITION_MAX,
    GCV_STEP_LOG10,
    GIVEN_CONDITION_MAX,
    gcv_choose,
    lambda_grid,
    stacked_solve,
    windows,
)
from .names import ANGLE_NAMES

if TYPE_CHECKING:
    from .spec import ProcessingSpec

__all__ = ["Whittaker", "difference_stencil", "whittaker_stage", "gain", "lambda_for", "equivalent_cutoff",
           "REACH_PERIODS"]

#: How far the smoother's end effects reach into the signal, in periods of its −3 dB cutoff
#: (measured in bench/bench_differentiation.py, "edge reach"; docs/processing.md): the edge frames.
REACH_PERIODS = 1.0


def difference_stencil(m: int) -> np.ndarray:
    """The m-th forward difference's coefficients, (−1)^(m−i) C(m, i), i = 0..m (as numpy.diff)."""
    return np.array([(-1) ** (m - i) * comb(m, i) for i in range(m + 1)], dtype=float)


@dataclass(frozen=True, eq=False)
class _Basis:
    """What depends only on the length p = n − m and the order m, split by parity.

    G and Sᵐ commute with reversing the order of the samples, so the problem splits into a
    symmetric half (odd k, sine modes symmetric about the middle) and an antisymmetric half
    (even k), each with only the top corner's m−1 columns: u± = (U_top ± J U_top)/√2, whose
    sine coefficients are √2·U_top on their own parity and zero on the other. Both halves are
    stored side by side along a leading axis of 2 and padded to the same length."""

    p: int
    order: np.ndarray  # (2, h): sine index (0-based) of each slot, p for a pad slot
    s_m: np.ndarray  # (2, h) sₖᵐ (0 in the pad slot)
    U: np.ndarray  # (2, h, q) √2 · sine coefficients of the top corner columns (0 in pad slots)
    UU: np.ndarray  # (2, h, q·q) Uₖₐ·Uₖᵦ
    E: np.ndarray  # (q, q) the top corner block of G − Sᵐ


def _g_minus_s_m(p: int, m: int) -> np.ndarray:
    """G − Sᵐ for size p, dense, exact (small integers)."""
    c = difference_stencil(m)
    D = np.zeros((p, p + m))
    for i in range(m + 1):
        D[np.arange(p), np.arange(p) + i] = c[i]
    S = 2.0 * np.eye(p) - np.eye(p, k=1) - np.eye(p, k=-1)
    return D @ D.T - np.linalg.matrix_power(S, m)


@lru_cache(maxsize=32)
def _basis(p: int, m: int) -> _Basis:
    q = m - 1
    # The corners: G − Sᵐ is zero but for E in the top-left q×q block and its reverse in the
    # bottom-right one, for every p ≥ m + 2 (tested); E does not depend on p.
    E = _g_minus_s_m(4 * m + 2, m)[:q, :q]
    h = (p + 1) // 2
    order = np.full((2, h), p)
    order[0, :(p + 1) // 2] = np.arange(0, p, 2)  # k = 1, 3, 5, …: symmetric modes
    order[1, :p // 2] = np.arange(1, p, 2)  # k = 2, 4, …: antisymmetric modes
    k = order + 1.0
    pad = order == p
    s_m = np.where(pad, 0.0, (4.0 * np.sin(np.pi * k / (2.0 * (p + 1))) ** 2) ** m)
    U = np.sqrt(2.0) * np.sqrt(2.0 / (p + 1)) * np.sin(np.pi * k[:, :, None] * np.arange(1, q + 1) / (p + 1))
    U[pad] = 0.0
    UU = (U[:, :, :, None] * U[:, :, None, :]).reshape(2, h, q * q)
    for a in (order, s_m, U, UU, E):
        a.setflags(write=False)
    return _Basis(p, order, s_m, U, UU, E)


class _SineTransform:
    """The orthonormal DST-I of length p along axis 0 (its own inverse).

    pocketfft computes it through a real FFT of length 2(p+1), fast when p + 1 has only small
    prime factors; for other lengths it is several times slower (2 s instead of 0.17 s for three
    columns of a million samples here), so those go through Bluestein's algorithm: with
    N = p + 1, X_c = Σ_a x_a sin(πac/N) = Im[χ_c Σ_a x_a χ_a χ̄_(c−a)], χ_t = exp(iπt²/2N), since
    2ac = a² + c² − (c − a)², a convolution done by FFTs of a fast length M ≥ 2p − 1."""

    def __init__(self, p: int) -> None:
        self.p = p
        self.direct = _smooth_number(p + 1)
        if self.direct:
            return
        N = p + 1
        self.M = M = fft.next_fast_len(2 * p - 1)
        t = np.arange(p + 1, dtype=np.int64)
        chi = np.exp(1j * np.pi * ((t * t) % (4 * N)) / (2 * N))  # χ_0..χ_p (t² mod 4N keeps the phase exact)
        kernel = np.zeros(M, dtype=complex)  # χ̄_d, d = −(p−1)..p−1, cyclically
        kernel[:p] = np.conj(chi[:p])
        kernel[M - p + 1:] = np.conj(chi[1:p][::-1])
        self.chirp = chi[1:, None]
        self.kernel = fft.fft(kernel)[:, None]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.direct:
            return fft.dst(x, type=1, norm="ortho", axis=0)
        u = fft.fft(x * self.chirp, n=self.M, axis=0)
        u *= self.kernel
        r = fft.ifft(u, axis=0, overwrite_x=True)[:self.p]
        r *= self.chirp
        return r.imag * np.sqrt(2.0 / (self.p + 1))


def _smooth_number(n: int) -> bool:
    """Whether n has no prime factor above 11 (pocketfft's fast radices)."""
    for f in (2, 3, 5, 7, 11):
        while n % f == 0:
            n //= f
    return n == 1


_CACHE_MAX = 1 << 16  # longer transforms are not kept between calls (their chirps take tens of MB)
_sine_transform_cached = lru_cache(maxsize=16)(_SineTransform)


def _sine_transform(p: int) -> _SineTransform:
    return _sine_transform_cached(p) if p <= _CACHE_MAX else _SineTransform(p)


class Whittaker:
    """The order-m Whittaker smoother on the columns of y (n, k): its GCV curve over any grid
    of λ (:meth:`gcv`) and its smoothed signal for any λ per column (:meth:`smooth`), from one
    sine transform of D y.

    For each λ, (I + λG) w = D y is solved in the sine basis: per parity, the capacitance
    system (I + UᵀB⁻¹U K) t = UᵀB⁻¹b (size m−1) gives v = K t and ŵ = g ∘ (b̂ − U v)."""

    def __init__(self, y: np.ndarray, m: int) -> None:
        n, k = y.shape
        if n < 2 * m + 2:  # p = n − m ≥ m + 2: the two corner blocks apart
            raise ValueError(f"the order-{m} Whittaker smoother needs at least {2 * m + 2} samples, got {n}")
        self.y, self.m, self.k, self.q = y, m, k, m - 1
        self.basis = basis = _basis(n - m, m)
        self._dst = _sine_transform(n - m)  # kept: smooth() transforms back with the same plan
        b_hat = self._dst(np.diff(y, n=m, axis=0))
        self.b = np.concatenate([b_hat, np.zeros((1, k))])[basis.order]  # (2, h, k), parity layout
        self._cols: tuple[np.ndarray, np.ndarray] | None = None

    def _columns(self) -> tuple[np.ndarray, np.ndarray]:
        """b̂ₖ·Uₖₐ and b̂ₖ² next to Uₖₐ·Uₖᵦ: every sum over k in :meth:`gcv` is one matrix product
        with these (built on first use, once for all λ)."""
        if self._cols is None:
            basis, k, q = self.basis, self.k, self.q
            BU = (self.b[:, :, :, None] * basis.U[:, :, None, :]).reshape(2, -1, k * q)
            self._cols = (np.concatenate([basis.UU, BU], axis=2),
                          np.concatenate([self.b * self.b, BU, basis.UU], axis=2))
        return self._cols

    def _solve(self, lam: np.ndarray) -> tuple[np.ndarray, ...]:
        """g (2, L, h), UᵀB⁻¹U (2, L, q, q), UᵀB⁻¹b (2, L, k, q), K (L, q, q), the capacitance
        matrices (2, L, q, q) and v (2, L, k, q), for each λ."""
        basis, k, q = self.basis, self.k, self.q
        g = lam[None, :, None] * basis.s_m[:, None, :]
        g += 1.0
        np.reciprocal(g, out=g)
        if basis.p % 2:  # the antisymmetric half has one slot fewer; its pad slot holds nothing
            g[1, :, -1] = 0.0
        # UᵀB⁻¹U and UᵀB⁻¹b, as sums over k (one product with b̂ₖUₖₐ for a few λ; a grid uses the columns)
        if lam.size > 4 or self._cols is not None:
            prod = g @ self._columns()[0]  # (2, L, q² + k·q)
            P = prod[..., :q * q].reshape(2, -1, q, q)
            rhs = prod[..., q * q:].reshape(2, -1, k, q)
        else:
            P = (g @ basis.UU).reshape(2, -1, q, q)
            rhs = np.swapaxes(g[:, :, :, None] * self.b[:, None], 2, 3) @ basis.U[:, None]
        K = lam[:, None, None] * basis.E
        Mc = np.eye(q) + P @ K
        v = np.swapaxes(K @ stacked_solve(Mc, np.swapaxes(rhs, 2, 3)), 2, 3)
        return g, P, rhs, K, Mc, v

    def gcv(self, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RSS(λ) per column (L, k) and tr H(λ) (L,), exactly, for each λ of lam (L,)."""
        lam = np.asarray(lam, dtype=float)
        basis, k, q = self.basis, self.k, self.q
        g, P, rhs, K, Mc, v = self._solve(lam)
        hw = g * g
        P2 = (hw @ basis.UU).reshape(2, -1, q, q)  # UᵀB⁻²U
        hw *= basis.s_m[:, None, :]  # sₖᵐgₖ², the weights of ŵᵀSᵐŵ
        # wᵀGw = ŵᵀSᵐŵ + (Uᵀŵ)ᵀE(Uᵀŵ) per parity, with ŵ = g ∘ (b̂ − U v) expanded into sums over k
        quad = hw @ self._columns()[1]  # (2, L, k + k·q + q²)
        q_bu = quad[..., k:k + k * q].reshape(2, -1, k, q)
        q_uu = quad[..., k + k * q:].reshape(2, -1, q, q)
        wsw = quad[..., :k] - np.einsum("slja,slja->slj", v, 2.0 * q_bu - v @ q_uu)
        Uw = rhs - v @ P  # Uᵀŵ = UᵀB⁻¹b − UᵀB⁻¹U v (P is symmetric)
        wew = np.einsum("slja,slja->slj", Uw @ basis.E, Uw)
        rss = (lam * lam)[:, None] * np.maximum((wsw + wew).sum(axis=0), 0.0)
        # tr H = m + tr (I + λG)⁻¹, and tr (I + λG)⁻¹ = Σ gₖ − tr(K Mc⁻¹ UᵀB⁻²U) per parity
        tr_inv = g.sum(axis=2) - np.einsum("lab,slba->sl", K, stacked_solve(Mc, P2))
        return rss, self.m + tr_inv.sum(axis=0)

    def smooth(self, lam: np.ndarray | float) -> np.ndarray:
        """argmin_z |y − z|² + λ|Dₘz|² per column, with lam one λ or one per column (k,)."""
        basis, k, m, p = self.basis, self.k, self.m, self.basis.p
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (k,))
        values = lam.tolist()  # np.unique(lam, return_inverse=True), without its sort machinery
        kept = sorted(set(values))
        distinct, which = np.array(kept), np.array([kept.index(v) for v in values])
        g, _, _, _, _, v = self._solve(distinct)
        cols = np.arange(k)
        # ŵ for column j at its own λ: g ∘ (b̂ − U v), in parity layout (2, h, k)
        corr = basis.U @ np.swapaxes(v[:, which, cols], 1, 2)  # (2, h, k)
        w2 = g[:, which, :].transpose(0, 2, 1) * (self.b - corr)
        w_hat = np.empty((p + 1, k))
        w_hat[basis.order] = w2
        w = self._dst(w_hat[:p]) * lam  # λ w
        c = difference_stencil(m)
        if _residual_kernel is not None:
            return _residual_kernel(self.y, w, c)
        resid = np.zeros_like(self.y)  # λ Dᵀ w = y − z
        for i in range(m + 1):
            resid[i:i + p] += c[i] * w
        return self.y - resid


def _residual_loops(y, w, c):  # pragma: no cover - compiled by numba
    """y − λDᵀw as :meth:`Whittaker.smooth`'s numpy code forms it: the stencil's terms added onto
    zero in order (c_0 w first), then subtracted from y."""
    n, k = y.shape
    p = w.shape[0]
    out = np.empty_like(y)
    for r in range(n):
        for j in range(k):
            acc = 0.0
            for i in range(c.size):
                if 0 <= r - i < p:
                    acc = acc + c[i] * w[r - i, j]
            out[r, j] = y[r, j] - acc
    return out


_residual_kernel = kernels.jit(_residual_loops)


# --------------------------------------------------------------------------------------------
# The smoothing stage: λ per angle (given, or by GCV over the exact curve above)

def gain(lam: np.ndarray | float, m: int, omega: np.ndarray) -> np.ndarray:
    """The smoother's gain at ω (rad/frame) away from the ends: 1 / (1 + λ (2 sin(ω/2))^(2m))."""
    return 1.0 / (1.0 + np.multiply.outer(lam, (2.0 * np.sin(omega / 2.0)) ** (2 * m)))


def lambda_for(f_hz: float | np.ndarray, fs: float, m: int) -> np.ndarray:
    """λ whose −3 dB point (gain 1/√2) is at f_hz."""
    s = (2.0 * np.sin(np.pi * np.asarray(f_hz) / fs)) ** (2 * m)
    return (math.sqrt(2.0) - 1.0) / s


def equivalent_cutoff(lam: float, fs: float, m: int) -> float | None:
    """The −3 dB frequency (Hz) of the smoother with this λ; None when it is above Nyquist."""
    arg = ((math.sqrt(2.0) - 1.0) / lam) ** (1.0 / (2 * m)) / 2.0
    return None if arg >= 1.0 else float(fs / np.pi * math.asin(arg))


def whittaker_stage(x: np.ndarray, fs: float, spec: ProcessingSpec, notes: list[str], what: str,
                    names: tuple[str, ...] = ANGLE_NAMES) -> tuple[np.ndarray, dict[str, Any], float]:
    """Smooth the ``(n, k)`` columns ``x`` (named ``names``) sampled at ``fs``; returns the result, what
    was applied and how far (s) the smoother's end effects reach (for the edge flags).

    ``whittaker_order = "auto"`` (the default) is order 4 per column, except where λ is searched and
    order 4's search ends at its most smoothing, a floor set by float64 accuracy (about 0.0068 × the
    sample rate: 6.8 Hz at 1000 Hz). That column's search is redone at order 3, whose floor is lower,
    and order 3 is kept for it when its search ends inside its range; the echo's ``order`` is per
    column and a note says which. An order the caller gave is used for every column."""
    n = x.shape[0]
    auto = spec.whittaker_order == "auto"
    m = DEFAULT_ORDER if auto else int(spec.whittaker_order)
    if auto and n < 2 * m + 2 and n >= 2 * 2 + 2:
        # a clip too short for order 4 (6 to 9 frames, the recording's minimum up): "auto" takes the highest order
        # it holds, for every column (no lower order is tried below it)
        m = (n - 2) // 2
        notes.append(f"the clip has {n} frames, fewer than order {DEFAULT_ORDER}'s {2 * DEFAULT_ORDER + 2}: "
                     f"whittaker_order \"auto\" used order {m} in {what} (the highest these frames hold)")
        auto = False
    if n < 2 * m + 2:
        raise ProcessingError(f"the Whittaker smoother of order {m} needs at least {2 * m + 2} frames, got {n}",
                              path=("processing", "whittaker_order"), expected="a longer clip or a lower order")
    k = x.shape[1]
    info: dict[str, Any] = {"type": "whittaker", "order": [m] * k,
                            "penalty": "λ·Σ(Δ^m θ)² per angle, m its order: the discrete counterpart of a "
                                       "degree-(2m − 1) smoothing spline with natural ends", "zero_lag": True}
    if spec.whittaker_lambda not in ("gcv", "block_cv"):
        lam_given = float(spec.whittaker_lambda)
        if lam_given * 4.0 ** m > GIVEN_CONDITION_MAX:
            most = GIVEN_CONDITION_MAX / 4.0 ** m
            raise ProcessingError(
                f"whittaker_lambda = {lam_given:.6g} is more than float64 can smooth with at order {m}: λ·4^{m} = "
                f"{lam_given * 4.0 ** m:.3g}, above {GIVEN_CONDITION_MAX:.0e}", path=("processing", "whittaker_lambda"),
                expected=f"at most {most:.6g} at order {m}" + (" (or a lower whittaker_order)" if m > 2 else ""))
        info["lambda_source"] = "given"
        return _apply(x, fs, np.full(k, lam_given), info, notes, what, names)
    wins = windows(n, spec.auto_max_frames)
    main = _search(x, fs, m, spec, wins, names, what)
    info.update(main["info"])
    lam = main["lam"].copy()
    floored = [j for j, b in enumerate(main["bound"]) if b == "most smoothing"]
    stay = set(range(k))  # columns whose order-m search stands
    tried: list[int] = []  # columns whose order m − 1 search ended at (or next to) its floor too
    if auto and floored:
        sub = _search(x[:, floored], fs, m - 1, spec, wins, tuple(names[j] for j in floored), what)
        # An optimum within one grid step of the bound is not told from the bound (a trajectory with
        # no curvature to keep, plus noise, lands there by chance).
        inside = float(_grid(fs, m - 1)[-1]) / 10.0 ** GCV_STEP_LOG10
        moved = [j for i, j in enumerate(floored)
                 if sub["bound"][i] != "most smoothing" and sub["lam"][i] <= inside]
        tried = [j for j in floored if j not in moved]
        if moved and tried:  # the notes of the lower order's search name only the columns it is kept for
            sub = _search(x[:, moved], fs, m - 1, spec, wins, tuple(names[j] for j in moved), what)
        if moved:
            stay -= set(moved)
            for i, j in enumerate(moved):
                info["order"][j] = m - 1
                lam[j] = sub["lam"][i]
            notes.append(f"the λ search at order {m} ended at its most smoothing in {what} of "
                         f"{', '.join(names[j] for j in moved)} (equivalent cutoff floor {main['floor']:.3g} Hz at "
                         f"{fs:.6g} Hz, set by float64 accuracy); order {m - 1} used there instead (floor "
                         f"{sub['floor']:.3g} Hz); whittaker_order = {m} keeps order {m} for every angle")
            info[f"order_{m - 1}_search"] = {
                "angles": [names[j] for j in moved],
                "reason": f"whittaker_order \"auto\": order {m}'s λ search ended at its floor "
                          f"({main['floor']:.3g} Hz) for these, and order {m - 1}'s more than one grid step "
                          "inside its range",
                **sub["info"]}
        if tried:
            info[f"order_{m - 1}_tried"] = {
                "angles": [names[j] for j in tried],
                "reason": f"order {m - 1}'s λ search ended at or within one grid step of its floor "
                          f"({sub['floor']:.3g} Hz) too, so order {m} was kept"}
    if len(stay) == k:
        notes.extend(main["notes"])
    else:  # each order's selection notes about the columns it smooths
        kept = sorted(stay)
        if kept:
            notes.extend(_search(x[:, kept], fs, m, spec, wins, tuple(names[j] for j in kept), what)["notes"])
        notes.extend(sub["notes"])
    notes.extend(_bound_notes(main, [j in stay for j in range(k)], [j in tried for j in range(k)], fs, m,
                              names, what))
    if len(stay) < k:
        notes.extend(_bound_notes(sub, [True] * len(sub["bound"]), [False] * len(sub["bound"]), fs, m - 1,
                                  tuple(names[j] for j in range(k) if j not in stay), what))
    return _apply(x, fs, lam, info, notes, what, names, main["whole"] if len(wins) == 1 else None)


DEFAULT_ORDER = 4
"""whittaker_order "auto": this order, and one lower for a column whose λ search ends at the float64 floor."""


@lru_cache(maxsize=64)
def _grid(fs: float, m: int) -> np.ndarray:
    """The λ searched at order m: cutoffs AUTO_F_MIN to AUTO_F_MAX × fs, as far as float64 allows
    (kept per rate and order, read-only: the same for every request at that rate)."""
    grid = lambda_grid(lambda f: lambda_for(f, fs, m), fs, CONDITION_MAX / 4.0 ** m)
    grid.setflags(write=False)
    return grid


def _search(x: np.ndarray, fs: float, m: int, spec: ProcessingSpec, wins: list[slice],
            names: tuple[str, ...], what: str) -> dict[str, Any]:
    """λ per column by GCV (and block cross-validation), at order m: λ, what was applied, the notes of the
    selection, which search bound each column ended at and who decided it."""
    parts = [Whittaker(x[w], m) for w in wins]
    grid = _grid(fs, m)

    def curve(lam_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rss, tr = parts[0].gcv(lam_)
        for part in parts[1:]:
            r, t = part.gcv(lam_)
            rss, tr = rss + r, tr + t
        return rss, tr

    lam, gcv = gcv_choose(curve, grid, wins, "RSS and tr H exact (solved in the sine basis, "
                                             "hns_core/kinematics/whittaker.py)", x.shape[1])
    info: dict[str, Any] = {"lambda_source": spec.whittaker_lambda, "gcv": gcv}
    bound = gcv["at_search_bound"]
    who = ["GCV"] * x.shape[1]
    sel_notes: list[str] = []
    if spec.whittaker_lambda == "block_cv":
        lam, sel, sel_notes = bandwidth.choose(x, fs, m, grid, wins, float(spec.cv_block_s), lam, bound,
                                               names=names, what=what)
        info["block_cv"] = sel
        bound = sel["at_search_bound"]
        who = ["block cross-validation" if d == "block_cv" else "GCV" for d in sel["decided_by"]]
    return {"lam": np.asarray(lam, dtype=float), "info": info, "bound": list(bound), "who": who,
            "notes": sel_notes, "floor": equivalent_cutoff(float(grid[-1]), fs, m), "whole": parts[0]}


def _bound_notes(search: dict[str, Any], keep: list[bool], tried_lower: list[bool], fs: float, m: int,
                 names: tuple[str, ...], what: str) -> list[str]:
    """Which of the columns kept at order m ended at an end of the search, said once per criterion
    (``tried_lower[j]``: order m − 1 was searched for column j and ended at its floor too)."""
    out = []
    bound, who = search["bound"], search["who"]
    reaches_lower = m > 2 and equivalent_cutoff(float(_grid(fs, m - 1)[-1]), fs, m - 1) < search["floor"]
    for kind, say in (("least smoothing", "found no noise to remove in"),
                      ("most smoothing", "wanted more smoothing of")):
        for crit in dict.fromkeys(who):
            for tried in (False, True):
                hit = [names[j] for j, b in enumerate(bound)
                       if keep[j] and b == kind and who[j] == crit and tried_lower[j] == tried]
                if not hit or (tried and kind == "least smoothing"):
                    continue
                if kind == "least smoothing":
                    out.append(f"{crit} {say} {what} of {', '.join(hit)}: smoothed only above "
                               f"{AUTO_F_MAX:g} × the sample rate")
                    continue
                if tried:
                    lower = (f"order {m - 1}, tried, ended at or next to its floor too: the motion has little "
                             "curvature to keep (a base at constant speed), or give whittaker_lambda")
                elif reaches_lower:
                    lower = f"whittaker_order = {m - 1} reaches lower, or give whittaker_lambda"
                else:
                    lower = "give whittaker_lambda"
                out.append(f"{crit} {say} {what} in {', '.join(hit)} than the search allows at "
                           f"{fs:.6g} Hz (equivalent cutoff floor {search['floor']:.3g} Hz, set by float64 "
                           f"accuracy); {lower}")
    return out


def _apply(x: np.ndarray, fs: float, lam: np.ndarray, info: dict[str, Any], notes: list[str], what: str,
           names: tuple[str, ...], whole: Whittaker | None = None) -> tuple[np.ndarray, dict[str, Any], float]:
    """Smooth each column at its order and λ (``whole``: the smoother of all of x at the first order,
    already built); record λ and the equivalent cutoffs; the reach of the end effects (s)."""
    order = info["order"]
    y = np.empty_like(x)
    for m in sorted(set(order), reverse=True):
        cols = [j for j, o in enumerate(order) if o == m]
        smoother = whole if whole is not None and whole.m == m and len(cols) == x.shape[1] else Whittaker(x[:, cols], m)
        y[:, cols] = smoother.smooth(lam[cols])
    fc = [equivalent_cutoff(float(v), fs, o) for v, o in zip(lam, order)]
    reach = max(max(REACH_PERIODS / (fs / 2.0 if f is None else f), o / fs) for f, o in zip(fc, order))
    info.update({"lambda": lam.tolist(), "equivalent_cutoff_hz": fc,
                 "equivalent_cutoff_note": "−3 dB point of the smoother's gain 1/(1 + λ(2 sin(πf/fs))^(2m)) "
                                           "away from the ends; null when above Nyquist"})
    orders = (f"order {order[0]}" if len(set(order)) == 1 else
              "order " + ", ".join(f"{o} for {names[j]}" for j, o in enumerate(order)))
    notes.append(f"{what} smoothed by a Whittaker smoother ({orders}, λ by {info['lambda_source']}); "
                 "equivalent cutoffs " + ", ".join(
                     f"{names[j]} {'above Nyquist' if fc[j] is None else f'{fc[j]:.3g} Hz'}"
                     for j in range(x.shape[1])))
    return y, info, reach

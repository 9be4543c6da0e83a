"""The processing as linear maps: from a measurement error to the errors it makes in x, ẋ, ẍ.

At the smoothing it chose, the processing of one angle (or one coordinate of the base) is linear in
the data: the time base passes snapped samples unchanged, the smoother is a fixed matrix, the
derivatives are fixed stencils. So an error e in the measured samples becomes the errors
(S e, D₁S e, D₂S e) in θ, θ̇, θ̈, and with e stationary of spectrum S_e(ω) their covariance at a frame
far from the ends is an integral over the spectrum,

    Cov(a, b) = (1/π) ∫₀^π Re(G_a(ω) G_b(ω)*) S_e(ω) dω,   G_a the transfer function of output a,

while within the reach of an end the operator's rows differ and are computed exactly, row by
row: the smoother applied to unit impulses on a truncated problem long enough that its far end
does not matter (for the default, the half-line's closed form; tested against the whole operator),
the rows' quadratic forms under the noise's covariance by FFT (under white noise, their inner
products). By symmetry the last frames mirror the first (the sign of θ̇ flips).

:class:`ChannelOperator` is one such map, built from what :func:`hns_core.kinematics.process`
applied (``applied["filter"]`` and ``applied["derivative"]``): the Whittaker smoother with central
differences (the default) has closed-form transfer functions and a symmetric hat matrix;
Savitzky–Golay and the cubic spline after it (or after no filter) take their end rows from the
method's own rows and one solve with the symmetric smoother (:func:`_composed_rows`); Butterworth is
applied to impulses.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy import fft, linalg, signal

from .. import kernels
from ..kinematics.butterworth import zero_lag
from ..kinematics.derivatives import _reinsch_matrix, reinsch, spline_cutoff, spline_derivatives
from ..kinematics.whittaker import Whittaker, difference_stencil, equivalent_cutoff
from .spectra import NoiseSpectrum

__all__ = ["ChannelOperator", "IDENTITY", "theta_operator", "derivative_operator", "base_operator",
           "savgol_rows", "spline_rows",
           "BandBudgetError", "APPLY_MAX_FRAMES", "ROWS_MAX_ENTRIES",
           "integration_grid", "interior_covariance", "end_rows", "end_block", "end_covariance",
           "end_residual_variance", "residual_profile", "row_covariance",
           "EDGE_TOLERANCE",
           "FAR_TOLERANCE"]

#: End rows are computed until the operator's end effect has decayed to this share (amplitude; the
#: covariance of a row then differs from the interior's by less than about 0.1 %) ...
EDGE_TOLERANCE = 5e-3
#: ... over the first input frames of the recording, as far as the kernels reach above this share.
FAR_TOLERANCE = 1e-4
#: A Whittaker end block at least this long takes its white-noise Gram matrices from the banded factor
#: (:func:`_selected_gram`, compiled); shorter ones, or with the kernels off, from its rows.
SELECTED_MIN_FRAMES = 16
#: An end block away from a whole recording takes them from the factor of a problem this many times its
#: length (the far end's reflection in the first K rows is then below e^(−2·decay·N), under 1e-8).
SELECTED_REACH = 2
#: ... for these orders: at order 2 the band's θ̈ entries lose about three digits more than the rows do
#: (1e-6 relative against 1e-9, tests/core/test_uncertainty_selected.py), so order 2 keeps the rows.
SELECTED_ORDERS = (1, 3, 4)
#: An end block has at least this many columns: the central derivative's one-sided second difference at an
#: end reads 4 frames, beyond the kernel of the second-order stencil alone (1 frame) with no filter before it.
END_BLOCK_MIN_COLUMNS = 4
#: The end blocks' budget, checked before their rows are made: an operator whose end effects reach far (a heavy
#: smoothing: a spline of large λ, a Butterworth cutoff far below the motion's, a Whittaker order 2 at a large λ)
#: has rows of that reach at each end, and making them cost O(reach²) time and memory (3000 frames of a spline
#: at λ 1e6: 16 s and 1.5 GB; 12,000 frames: out of memory). The processing itself, run on N unit impulses
#: (N² samples through it; ~0.4–1.8 µs each), or a method's own rows over N frames (:func:`_composed_rows`;
#: the rows' later forms are in K × N): at most this many frames ...
APPLY_MAX_FRAMES = 2048
#: ... and a Whittaker block's c × N rows (c ≈ K, N = K + the kernel's reach; its transforms take ~2× more): at
#: most this many values (64 MiB per output).
ROWS_MAX_ENTRIES = 1 << 23


class BandBudgetError(Exception):
    """The noise part's end rows of an operator would exceed :data:`APPLY_MAX_FRAMES` or
    :data:`ROWS_MAX_ENTRIES`: raised before they are made (:func:`hns_core.uncertainty.estimate` answers
    without the band, with this as its note)."""

    def __init__(self, op: ChannelOperator, needed: str, budget: str) -> None:
        super().__init__(
            f"no uncertainty band (F1_sd.., joint_moments_sd): the smoothing of {op.name} reaches "
            f"{op.edge_frames() + op.kernel_frames()} frames ({(op.edge_frames() + op.kernel_frames()) / op.fs:.3g} s) "
            f"from each end, and the band's exact rows there would take {needed}, beyond its budget of {budget}; "
            "a lighter smoothing (a higher cutoff or a smaller λ) or the default processing gives it")


#: Rows of an end block filtered and summed in lockstep by the autoregressive forms' kernel
#: (:func:`_ar_forms_loops`): the lanes of its work array, the row innermost (even: the rows go in pairs).
AR_LANES = 8

Block = tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]


@dataclass(frozen=True, eq=False)
class ChannelOperator:
    """One error's linear map into (x, ẋ, ẍ) of one channel (an angle or a base coordinate).

    name:      the channel, for messages ("θ1 (trunk)").
    reaches:   which of x, ẋ, ẍ the error reaches.
    apply:     the map on an ``(N, K)`` block of error columns (N frames): ``(x, ẋ, ẍ)``, None where
               not reached. Exactly what the processing does to data of N frames.
    decay:     the amplitude decay rate (per frame) of its kernels and end effects.
    stencil:   the frames at each end a derivative stencil reaches.
    transfer:  ω (rad per frame) → the three transfer functions ``(3, len(ω))`` (complex), or None:
               taken from the impulse response.
    symmetric: the smoothing is a symmetric matrix (Whittaker): its rows near an end are its columns.
    smoothing_transfer: ω → the transfer of the smoothing alone (the residual is 1 − it), or None
               when the error is not smoothed.
    rows_of:   (K, N) → the end block's first K rows over N frames, made from the method's own rows and
               one solve with the symmetric filter (:func:`_composed_rows`) instead of the processing run
               on N unit impulses; None: run on impulses.
    """

    name: str
    fs: float
    reaches: tuple[bool, bool, bool]
    apply: Callable[[np.ndarray], Block]
    decay: float
    stencil: int
    transfer: Callable[[np.ndarray], np.ndarray] | None = None
    symmetric: bool = False
    smoothing_transfer: Callable[[np.ndarray], np.ndarray] | None = None
    describe: dict[str, Any] | None = None
    identity: bool = False
    rows_of: Callable[[int, int], list[np.ndarray | None]] | None = None

    def kernel_frames(self) -> int:
        """Frames beyond which the stationary kernels are below FAR_TOLERANCE of their peak."""
        if self.decay == math.inf:
            return self.stencil
        return int(math.ceil(-math.log(FAR_TOLERANCE) / self.decay)) + self.stencil + 2

    def impulse_frames(self) -> int:
        """The half-length L of the impulse problem (2L + 1 frames, the impulse at L) whose response is the
        stationary kernel: its reach, and with no decay (a stencil of h frames on each side, after no filter)
        at least 2h + 1, so that every output the impulse reaches (L − h .. L + h) is at least h frames from
        either end and takes the interior stencil, not an end's (Savitzky–Golay's end polynomials)."""
        return max(self.kernel_frames(), 2 * self.stencil + 1)

    def edge_frames(self) -> int:
        """Frames from an end within which a row differs from the stationary one by more than
        EDGE_TOLERANCE."""
        if self.decay == math.inf:
            return self.stencil + 1
        return int(math.ceil(-math.log(EDGE_TOLERANCE) / self.decay)) + self.stencil + 1

    def transfers(self, omega: np.ndarray, n_grid: int) -> np.ndarray:
        """(3, len(ω)) transfer functions on the uniform grid ω_k = πk/(len(ω) − 1), from the closed
        form or from the impulse response (n_grid = 2(len(ω) − 1) ≥ the kernel's length); kept per grid."""
        cache = self.__dict__.setdefault("_T", {})
        if n_grid not in cache:
            T = self._transfers(omega, n_grid)
            T.setflags(write=False)
            cache[n_grid] = T
        return cache[n_grid]

    def residual_power(self, omega: np.ndarray, n_grid: int) -> np.ndarray:
        """|1 − T0(ω)|² on the grid of :meth:`transfers`: the power transfer of the smoothing's residual (the
        residual's spectrum over the noise's), kept per grid (read-only)."""
        cache = self.__dict__.setdefault("_res2", {})
        if n_grid not in cache:
            r = np.abs(1.0 - self.transfers(omega, n_grid)[0]) ** 2
            r.setflags(write=False)
            cache[n_grid] = r
        return cache[n_grid]

    def _transfers(self, omega: np.ndarray, n_grid: int) -> np.ndarray:
        if self.transfer is not None:
            return self.transfer(omega)
        L = min(self.impulse_frames(), n_grid // 2 - 1)
        N = 2 * L + 1
        e = np.zeros((N, 1))
        e[L, 0] = 1.0
        out = self.apply(e)
        T = np.zeros((3, omega.size), dtype=complex)
        for a, y in enumerate(out):
            if y is None:
                continue
            k = np.zeros(n_grid)
            k[:L + 1] = y[L:, 0]  # k(τ), τ = 0..L ...
            k[n_grid - L:] = y[:L, 0]  # ... and τ = −L..−1, circularly
            T[a] = np.fft.rfft(k)
        return T


def _gains(omega: np.ndarray, dt: float, accuracy: int) -> tuple[np.ndarray, np.ndarray]:
    """Transfer functions of the central-difference stencils away from the ends."""
    if accuracy == 4:
        d1 = 1j * (8.0 * np.sin(omega) - np.sin(2.0 * omega)) / (6.0 * dt)
        d2 = (32.0 * np.cos(omega) - 2.0 * np.cos(2.0 * omega) - 30.0) / (12.0 * dt * dt)
    else:
        d1 = 1j * np.sin(omega) / dt
        d2 = (2.0 * np.cos(omega) - 2.0) / (dt * dt)
    return d1, d2 + 0j


_ON_GRID: dict[tuple, tuple[np.ndarray, Any]] = {}


def _on_grid(omega: np.ndarray, key: tuple, make: Callable[[], Any]) -> Any:
    """``make()``, kept per integration grid (the read-only arrays of :func:`_grid_of`) and ``key``: the terms
    of the transfer functions that depend on the grid, the rate and the order only (the stencils' gains, the
    differences' power), which every angle of every request shares; computed anew for any other ω. The same
    expressions, so the same numbers."""
    if omega.flags.writeable:
        return make()
    entry = _ON_GRID.get((id(omega),) + key)
    if entry is not None and entry[0] is omega:
        return entry[1]
    value = make()
    for a in value if isinstance(value, tuple) else (value,):
        a.setflags(write=False)
    if len(_ON_GRID) >= 256:
        _ON_GRID.clear()
    _ON_GRID[(id(omega),) + key] = (omega, value)
    return value


def _whittaker_decay(lam: float, m: int) -> float:
    """The slowest decay rate (per frame) of the Whittaker smoother's impulse response: the poles
    of 1/(1 + λ (2 sin(ω/2))^(2m)) lie where 2 sin(ω/2) = λ^(−1/2m) e^(iπ(2k+1)/2m)."""
    z = lam ** (-1.0 / (2 * m)) * _unit_roots(m)  # 2 sin(ω/2), upper half
    w = 2.0 * np.arcsin(z / 2.0)
    return min(abs(v) for v in w.imag.tolist())  # m values: Python's min and abs, exact as numpy's (~3 µs less)


@lru_cache(maxsize=8)
def _unit_roots(m: int) -> np.ndarray:
    """e^(iπ(2k+1)/2m), k = 0..m−1 (read-only, kept per order)."""
    r = np.exp(1j * np.pi * (2 * np.arange(m) + 1) / (2 * m))
    r.setflags(write=False)
    return r


def _filter_fn(info: dict[str, Any], j: int, fs: float) -> tuple[Callable[[np.ndarray], np.ndarray], float,
                                                                   Callable[[np.ndarray], np.ndarray] | None, dict]:
    """The filter of column j as applied: (apply on (N, K), decay rate, its transfer or None, echo)."""
    kind = info.get("type", "none")
    if kind == "whittaker":
        m = int(info["order"][j])
        lam = float(info["lambda"][j])

        def apply(x: np.ndarray) -> np.ndarray:
            return Whittaker(x, m).smooth(lam)

        def transfer(omega: np.ndarray) -> np.ndarray:
            return 1.0 / (1.0 + lam * _on_grid(omega, ("difference", m),
                                               lambda: (2.0 * np.sin(omega / 2.0)) ** (2 * m)))

        fc = equivalent_cutoff(lam, fs, m)
        return apply, _whittaker_decay(lam, m), transfer, {"filter": "whittaker", "order": m, "lambda": lam,
                                                           "cutoff_hz": fc}
    if kind == "butterworth":
        sos = signal.butter(int(info["order_per_pass"]), float(info["design_cutoff_hz"][j]), fs=fs, output="sos")
        pad = int(info["pad_frames"])

        def apply(x: np.ndarray) -> np.ndarray:
            return zero_lag(x, sos, min(pad, x.shape[0] - 1))

        fc = float(info["cutoff_hz"][j])
        # the cascade's poles: a Butterworth of order p has its slowest pole at sin(π/2p) of its cutoff
        decay = 2.0 * math.pi * fc / fs * math.sin(math.pi / (2 * int(info["order_per_pass"])))
        return apply, decay, None, {"filter": "butterworth", "cutoff_hz": fc}
    return (lambda x: x), math.inf, (lambda omega: np.ones_like(omega)), {"filter": "none"}


def _derivative_fn(deriv: dict[str, Any], j: int, fs: float) -> tuple[Callable[[np.ndarray], Block], float, int, bool]:
    """The derivative method of column j as applied: (apply on (N, K), its own decay rate, stencil
    frames, whether it keeps its input as x)."""
    dt = 1.0 / fs
    method = deriv.get("method")
    if method == "savgol":
        w, p = int(deriv["window_frames"]), int(deriv["polyorder"])

        def apply(x: np.ndarray) -> Block:
            ww = w if w <= x.shape[0] else x.shape[0] - (1 - x.shape[0] % 2)
            return tuple(signal.savgol_filter(x, ww, p, deriv=d, delta=dt, axis=0, mode="interp")
                         for d in (0, 1, 2))  # type: ignore[return-value]

        return apply, math.inf, (w - 1) // 2, False
    if method == "spline":
        lam = float(deriv["lambda"][j])

        def apply(x: np.ndarray) -> Block:
            return spline_derivatives(x, dt, np.full(x.shape[1], lam))

        fc = spline_cutoff(lam, fs) or fs / 2.0
        return apply, 2.0 * math.pi * fc / fs * 0.5, 4, False
    accuracy = int(deriv.get("accuracy", 4))

    def apply(x: np.ndarray) -> Block:
        d1, d2 = central_rows(x, dt, accuracy)
        return x, d1, d2

    return apply, math.inf, accuracy // 2, True


def _savgol_gains(deriv: dict[str, Any], fs: float) -> Callable[[np.ndarray], np.ndarray] | None:
    """Savitzky–Golay's interior stencils as transfer functions, ω → (3, len(ω)): Σ_j c_j e^(iω(j − h)) for
    y_t = Σ_j c_j x_(t−h+j) (the convention of :func:`_gains`); None for another method."""
    if deriv.get("method") != "savgol":
        return None
    w, p = int(deriv["window_frames"]), int(deriv["polyorder"])
    h = (w - 1) // 2

    def make(omega: np.ndarray) -> np.ndarray:
        # in real arithmetic over the lags u = 1..h (a complex exponential per lag and ordinate took 12 ms):
        # Re = c_h + Σ (c_(h+u) + c_(h−u)) cos uω, Im = Σ (c_(h+u) − c_(h−u)) sin uω
        c = np.stack([_savgol_parts(w, p, d, 1.0 / fs)[0] for d in (0, 1, 2)])  # the rows' stencils, kept
        u = np.arange(1, h + 1)
        uw = np.multiply.outer(u, omega)
        T = np.empty((3, omega.size), dtype=complex)
        T.real = c[:, h:h + 1] + (c[:, h + 1:] + c[:, h - 1::-1][:, :h]) @ np.cos(uw)
        T.imag = (c[:, h + 1:] - c[:, h - 1::-1][:, :h]) @ np.sin(uw)
        return T

    def gains(omega: np.ndarray) -> np.ndarray:
        return _on_grid(omega, ("savgol", w, p, fs), lambda: make(omega))  # shared by the angles and requests

    return gains


def _filter_solve(info: dict[str, Any], j: int) -> Callable[[np.ndarray], np.ndarray] | None:
    """The filter of column j as a symmetric matrix on a problem of N frames, applied to the columns of an
    (N, k) block: the Whittaker smoother's H = (I + λDᵀD)⁻¹ by one banded solve, or no filter; None for a
    filter that is not (Butterworth: its end block runs it on impulses)."""
    kind = info.get("type", "none")
    if kind == "whittaker":
        m, lam = int(info["order"][j]), float(info["lambda"][j])
        return lambda X: linalg.solveh_banded(_whittaker_band(X.shape[0], m, lam), X, check_finite=False)
    if kind == "none":
        return lambda X: X
    return None


def _derivative_rows(deriv: dict[str, Any], j: int, fs: float) -> Callable[[int, int], Block] | None:
    """The derivative method of column j as rows: (K, N) → its first K rows of (x, ẋ, ẍ) on a problem of N
    frames, (K, N) each, made directly; None for central differences (the default path's own, or cheap on
    impulses)."""
    dt = 1.0 / fs
    method = deriv.get("method")
    if method == "savgol":
        w, p = int(deriv["window_frames"]), int(deriv["polyorder"])

        def rows(K: int, N: int) -> Block:
            out = []
            for d in (0, 1, 2):
                r = np.zeros((K, N))
                part = savgol_rows(w, p, d, dt, K, min(N, max(K + (w - 1) // 2, w)))
                r[:, :part.shape[1]] = part
                out.append(r)
            return tuple(out)  # type: ignore[return-value]

        return rows
    if method == "spline":
        lam = float(deriv["lambda"][j])
        return lambda K, N: spline_rows(N, dt, lam, K)
    return None


def _composed_rows(solve: Callable[[np.ndarray], np.ndarray] | None, rows: Callable[[int, int], Block] | None
                   ) -> Callable[[int, int], list[np.ndarray | None]] | None:
    """The end block of a symmetric filter H followed by a derivative method whose rows are at hand: the rows of
    (the method after H) are the method's rows r_t times H, so (H r_tᵀ)ᵀ: the method's first K rows and one
    solve with them as right-hand sides (K per output) replace the processing run on N unit impulses (for
    Savitzky–Golay after the Whittaker smoother at 1000 frames: 0.36 s before). The problem is the N frames
    of the block, as on impulses."""
    if solve is None or rows is None:
        return None

    def made(K: int, N: int) -> list[np.ndarray | None]:
        X = solve(np.concatenate([r.T for r in rows(K, N)], axis=1))  # (N, 3K): H r_tᵀ, each output's rows
        return [np.ascontiguousarray(X[:, a * K:(a + 1) * K].T) for a in range(3)]

    return made


def savgol_rows(w: int, p: int, deriv: int, dt: float, K: int, c: int) -> np.ndarray:
    """The first K rows (over the first c frames, c ≥ max(K + h, w), h = (w − 1)/2) of scipy's
    ``savgol_filter(x, w, p, deriv, delta=dt, mode="interp")`` as a matrix: inside, its stencil
    (``savgol_coeffs``, y_t = Σ c_j x_(t−h+j)); in the first h rows, the derivative at t of the degree-p
    polynomial fitted to the first w samples, divided by dt^deriv (its ``_fit_edge``), here from a
    least-squares projection in the window's centred, scaled time (u − h)/h, whose Vandermonde matrix is
    well conditioned. The same operator as the filter's (to rounding: tests/core/test_uncertainty.py)."""
    h = (w - 1) // 2
    coeffs, edge = _savgol_parts(w, p, deriv, dt)
    D = np.zeros((K, c))
    inner = np.arange(h, K)
    if inner.size:
        D[inner[:, None], inner[:, None] - h + np.arange(w)[None, :]] = coeffs
    D[:min(h, K), :w] = edge[:K]
    return D


@lru_cache(maxsize=64)
def _savgol_parts(w: int, p: int, deriv: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`savgol_rows`' stencil (w,) and its first h rows (h, w), kept per window, order, derivative and
    step (read-only): every angle of every request at the same settings shares them."""
    h = (w - 1) // 2
    coeffs = signal.savgol_coeffs(w, p, deriv=deriv, delta=dt, use="dot")
    scale = max(h, 1)
    x = (np.arange(w) - h) / scale
    V = x[:, None] ** np.arange(p + 1)[None, :]
    P = np.linalg.pinv(V)  # (p + 1, w): the fitted polynomial's coefficients in x
    t = (np.arange(h) - h) / scale
    k = np.arange(p + 1)
    fall = np.array([math.perm(int(i), deriv) for i in k], dtype=float)  # (x^k)⁽ᵈ⁾ = k!/(k − d)! x^(k−d)
    E = np.where(k >= deriv, fall * t[:, None] ** np.maximum(k - deriv, 0), 0.0)
    edge = (E @ P) / (scale * dt) ** deriv
    for a in (coeffs, edge):
        a.setflags(write=False)
    return coeffs, edge


def spline_rows(N: int, dt: float, lam: float, K: int) -> Block:
    """The first K rows (K, N) of :func:`~hns_core.kinematics.derivatives.spline_derivatives` on N frames: the
    fitted values g = G y (G = I − λQM⁻¹Qᵀ, symmetric: its rows are the spline of unit impulses), the second
    derivatives γ (row t ≥ 1 is (Q M⁻¹ e_(t−1))ᵀ, M = R + λQᵀQ; zero at the end knots) and the first, which the
    method forms from g and γ at t and t + 1 (the same combination of their rows). Banded solves with K + 1
    right-hand sides, against the method run on N impulses."""
    L = min(K + 1, N)
    E = np.zeros((N, L))
    E[np.arange(L), np.arange(L)] = 1.0
    g = reinsch(E, dt, lam)[0].T  # (L, N): G's first rows
    Ei = np.zeros((N - 2, L))
    Ei[np.arange(L - 1), np.arange(1, L)] = 1.0  # column t: e_(t−1) among the interior knots (t ≥ 1)
    u = linalg.solveh_banded(_reinsch_matrix(N, dt, lam), Ei, check_finite=False)
    gam = np.zeros((N, L))  # Q u, column by column: Q has 1/h, −2/h, 1/h at rows i, i + 1, i + 2 of column i
    gam[:-2] += u / dt
    gam[1:-1] -= 2 * u / dt
    gam[2:] += u / dt
    gam = gam.T  # (L, N): Γ's first rows (row 0 is zero: its column of Ei is)
    d1 = np.empty((K, N))
    last = K if K < N else N - 1  # rows t < N − 1 take t and t + 1; the last frame's row its own formula
    d1[:last] = (g[1:last + 1] - g[:last]) / dt - dt * (2 * gam[:last] + gam[1:last + 1]) / 6
    if last < K:
        d1[-1] = (g[-1] - g[-2]) / dt + dt * (gam[-2] + 2 * gam[-1]) / 6
    return g[:K], d1, gam[:K]


def theta_operator(j: int, name: str, applied: dict[str, Any], fs: float, *, through_derivatives: bool = True,
                   filter_info: dict[str, Any] | None = None) -> ChannelOperator:
    """The map of an error in the measured samples of column j into (x, ẋ, ẍ): the filter of
    ``filter_info`` (default ``applied["filter"]``), then, with ``through_derivatives``, the derivative
    method of ``applied["derivative"]``; without, the error reaches x only (θ̇ given)."""
    info = filter_info if filter_info is not None else applied["filter"]
    f_apply, f_decay, f_transfer, echo = _filter_fn(info, j, fs)
    if not through_derivatives:
        def apply_x(x: np.ndarray) -> Block:
            return f_apply(x), None, None

        def tr(om: np.ndarray) -> np.ndarray:
            T = np.zeros((3, om.size), dtype=complex)
            T[0] = f_transfer(om)
            return T

        tr = None if f_transfer is None else tr
        return ChannelOperator(name, fs, (True, False, False), apply_x, f_decay, 0, tr,
                               info.get("type") == "whittaker", f_transfer, echo)
    d_apply, d_decay, stencil, keeps = _derivative_fn(applied["derivative"], j, fs)

    def apply(x: np.ndarray) -> Block:
        return d_apply(f_apply(x))

    transfer = None
    stencils = _savgol_gains(applied["derivative"], fs)
    if stencils is not None and f_transfer is not None:
        # Savitzky–Golay inside: a fixed stencil after the filter, its transfer the stencils' times the filter's
        def transfer(omega: np.ndarray) -> np.ndarray:
            return f_transfer(omega)[None, :] * stencils(omega)
    elif keeps and f_transfer is not None:
        accuracy = int(applied["derivative"].get("accuracy", 4))

        def transfer(omega: np.ndarray) -> np.ndarray:
            T = np.empty((3, omega.size), dtype=complex)
            T[0] = f_transfer(omega)  # g + 0j
            d1, d2 = _on_grid(omega, ("gains", fs, accuracy), lambda: _gains(omega, 1.0 / fs, accuracy))
            np.multiply(T[0], d1, out=T[1])
            np.multiply(T[0], d2, out=T[2])
            return T

    smoothing = f_transfer if keeps else None
    decay = min(f_decay, d_decay)
    deriv = applied["derivative"]
    direct = _composed_rows(_filter_solve(info, j), _derivative_rows(deriv, j, fs))
    return ChannelOperator(name, fs, (True, True, True), apply, decay, stencil, transfer,
                           keeps and info.get("type") == "whittaker", smoothing,
                           {**echo, "derivative": deriv.get("method")}, rows_of=direct)


def derivative_operator(j: int, name: str, applied: dict[str, Any], fs: float) -> ChannelOperator:
    """θ̇ given alone: an error in θ̇ is θ̇'s error as it is and reaches θ̈ through θ̇'s filter and the
    derivative method's first derivative."""
    info = applied["derivative"].get("theta_dot_filter", {"type": "none"})
    f_apply, f_decay, _, echo = _filter_fn(info, j, fs)
    d_apply, d_decay, stencil, _ = _derivative_fn(applied["derivative"], j, fs)

    def apply(x: np.ndarray) -> Block:
        return None, x, d_apply(f_apply(x))[1]

    return ChannelOperator(name, fs, (False, True, True), apply, min(f_decay, d_decay), stencil, None, False, None,
                           {**echo, "of": "theta_dot"})


def identity_operator(name: str, fs: float, output: int) -> ChannelOperator:
    """A value used as given: its error is the output's error, frame by frame."""
    reaches = tuple(a == output for a in range(3))

    def apply(x: np.ndarray) -> Block:
        return tuple(x if a == output else None for a in range(3))  # type: ignore[return-value]

    def transfer(omega: np.ndarray) -> np.ndarray:
        T = np.zeros((3, omega.size), dtype=complex)
        T[output] = 1.0
        return T

    return ChannelOperator(name, fs, reaches, apply, math.inf, 0, transfer, True, None, {"used": "as given"},
                           identity=True)


IDENTITY = identity_operator


def base_operator(j: int, name: str, applied: dict[str, Any], fs: float) -> ChannelOperator:
    """An error in the base's measured position j (x or y), through its filter and derivatives."""
    base = applied["base"]
    return theta_operator(j, name, {"filter": base["filter"], "derivative": base["derivative"]}, fs)


# --------------------------------------------------------------------------------------------
# Covariances

def integration_grid(ops: list[ChannelOperator]) -> tuple[np.ndarray, np.ndarray, int]:
    """A uniform grid ω_k = πk/(K − 1) on [0, π] fine enough for every operator's transfer functions
    (spacing at most a quarter of the slowest decay rate) and long enough for their kernels; its
    trapezoid weights (summing to 1 over [0, π] after the 1/π) and n = 2(K − 1)."""
    return _grid_of(max((_grid_frames(op) for op in ops), default=1025))


def _grid_frames(op: ChannelOperator) -> int:
    """The grid's ordinates one operator needs (:func:`integration_grid` takes the most of its operators'), kept
    on the operator."""
    K = op.__dict__.get("_grid_frames")
    if K is None:
        K = 1025
        if op.decay < math.inf:
            K = max(K, int(math.ceil(4.0 * math.pi / op.decay)) + 1)
        if op.transfer is None:
            K = max(K, op.impulse_frames() + 2)
        op.__dict__["_grid_frames"] = K
    return K


@lru_cache(maxsize=64)
def _grid_of(K: int) -> tuple[np.ndarray, np.ndarray, int]:
    n = fft.next_fast_len(2 * (K - 1), real=True)
    n += n % 2
    K = n // 2 + 1
    omega = np.pi * np.arange(K) / (K - 1)
    w = np.full(K, 1.0 / (K - 1))
    w[0] = w[-1] = 0.5 / (K - 1)
    for a in (omega, w):
        a.setflags(write=False)
    return omega, w, n


def interior_covariance(Ta: np.ndarray, Tb: np.ndarray, S: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(3, 3) Cov of the outputs of two errors whose transfers are Ta, Tb (3, K) and cross-spectrum S (K,)
    on the grid of :func:`integration_grid`: (1/π)∫ Re(Ta Tb*) S dω. Compiled where the kernels are on
    (:func:`_interior_loops`: the einsum's terms and sums in its order, the same numbers bit for bit)."""
    if _interior_kernel is not None and Ta.dtype == Tb.dtype == np.complex128 and S.dtype == np.float64:
        out = np.empty((Ta.shape[0], Tb.shape[0]))
        _interior_kernel(Ta, Tb, S, weights, Ta is Tb, out)
        return out
    return np.einsum("ak,bk->ab", Ta * (S * weights), np.conj(Tb)).real


def _interior_loops(Ta, Tb, S, w, symmetric, out):  # pragma: no cover - compiled by numba
    """:func:`interior_covariance`: out[a, b] = Σ_k (Re Ta[a, k] S[k] w[k]) Re Tb[b, k] + (Im Ta[a, k] S[k] w[k])
    Im Tb[b, k], each term the real part of numpy's (Ta · S w) conj(Tb) product (a complex times a real is the
    real's two products) and the sum over the grid in its order, as numpy's einsum runs it: the same numbers bit
    for bit (tests/core/test_kernels.py), without the complex temporaries. With one error's three transfers
    (``symmetric``: Ta is Tb, the usual case) the nine sums in one pass over the grid, each transfer read once
    (out[b, a] is summed on its own, as the einsum does: its terms round otherwise); otherwise pair by pair."""
    A, K = Ta.shape
    B = Tb.shape[0]
    if symmetric and A == 3:
        s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0
        for k in range(K):
            sw = S[k] * w[k]
            x0, x1, x2 = Ta[0, k], Ta[1, k], Ta[2, k]
            r0, i0 = x0.real * sw, x0.imag * sw
            r1, i1 = x1.real * sw, x1.imag * sw
            r2, i2 = x2.real * sw, x2.imag * sw
            s00 += r0 * x0.real + i0 * x0.imag
            s01 += r0 * x1.real + i0 * x1.imag
            s02 += r0 * x2.real + i0 * x2.imag
            s10 += r1 * x0.real + i1 * x0.imag
            s11 += r1 * x1.real + i1 * x1.imag
            s12 += r1 * x2.real + i1 * x2.imag
            s20 += r2 * x0.real + i2 * x0.imag
            s21 += r2 * x1.real + i2 * x1.imag
            s22 += r2 * x2.real + i2 * x2.imag
        out[0, 0], out[0, 1], out[0, 2] = s00, s01, s02
        out[1, 0], out[1, 1], out[1, 2] = s10, s11, s12
        out[2, 0], out[2, 1], out[2, 2] = s20, s21, s22
        return
    for a in range(A):
        for b in range(B):
            acc = 0.0
            for k in range(K):
                sw = S[k] * w[k]
                x, y = Ta[a, k], Tb[b, k]
                acc += (x.real * sw) * y.real + (x.imag * sw) * y.imag
            out[a, b] = acc


_interior_kernel = kernels.jit(_interior_loops)


@dataclass(eq=False)
class EndBlock:
    """An operator's rows for the first K frames of a recording (the last K mirror them), over the first N
    input frames: ``rows`` (3, K, N), None for an output the error does not reach. Their Fourier
    transforms (zero-padded to nf ≥ 2N, so that a row's quadratic form under a stationary noise is exact
    for the autocovariance the spectrum's samples define) are made when a coloured spectrum needs them;
    a white one needs only the rows' inner products (:meth:`gram`) and the smoother's diagonal
    (:meth:`diagonal`), which a whole recording's Whittaker block takes from the banded factor
    (:func:`_selected_gram`) without making the rows: they are then made (``make``) only when asked for."""

    K: int
    N: int
    nf: int
    given_rows: list[np.ndarray | None] | None
    make: Callable[[], list[np.ndarray | None]] | None = None
    _transforms: dict = field(default_factory=dict)
    _gram: np.ndarray | None = None
    _diagonal: np.ndarray | None = None
    _white_residual: np.ndarray | None = None

    @property
    def rows(self) -> list[np.ndarray | None]:
        if self.given_rows is None:
            assert self.make is not None
            self.given_rows = self.make()
        return self.given_rows

    def transforms(self, nf: int) -> list[np.ndarray | None]:
        """The rows' transforms on nf frames, (K, nf/2 + 1) each."""
        if nf not in self._transforms:
            self._transforms[nf] = [None if r is None else np.fft.rfft(r, n=nf, axis=1) for r in self.rows]
        return self._transforms[nf]

    def gram(self) -> np.ndarray:
        """(K, 3, 3) the rows' inner products: their covariance under white noise of unit variance."""
        if self._gram is None:
            g = np.zeros((self.K, 3, 3))
            for a in range(3):
                if self.rows[a] is None:
                    continue
                for b in range(a, 3):
                    if self.rows[b] is not None:
                        g[:, a, b] = g[:, b, a] = np.einsum("kn,kn->k", self.rows[a], self.rows[b])
            g.setflags(write=False)
            self._gram = g
        return self._gram

    def white_residual(self) -> np.ndarray:
        """(K,) the residual rows' (e_t − x_t) inner products, 1 − 2 H[t, t] + x_tᵀx_t: the residual's variance
        under white noise of unit variance; kept (read-only)."""
        if self._white_residual is None:
            r = 1.0 - 2.0 * self.diagonal() + self.gram()[:, 0, 0]
            r.setflags(write=False)
            self._white_residual = r
        return self._white_residual

    def diagonal(self) -> np.ndarray:
        """(K,) x's rows at their own frame (the smoother's diagonal)."""
        if self._diagonal is None:
            x = self.rows[0]
            self._diagonal = x[np.arange(self.K), np.arange(self.K)]
        return self._diagonal

    def ar_forms(self, S: NoiseSpectrum) -> tuple[np.ndarray, np.ndarray, float]:
        """The rows' quadratic forms under S's autoregressive part, exactly (a stationary AR(1) or AR(2) of
        unit innovation variance): (K, 3, 3) for the outputs' rows, (K,) for the residual's rows e_t − x_t,
        and the factor (the part's level times the shape's innovation variance) that scales both to S's
        part. An AR noise is e = Φ⁻¹η (Φ the recursion, η white), so rᵀe = (Φ⁻ᵀr)ᵀη: each row filtered
        backwards by the recursion (z_u = r_u + a1 z_(u+1) + a2 z_(u+2)) and the filtered rows' inner
        products, including the terms before the first frame (the process's start in its stationary state),
        where the recursion runs on alone: their sum is a quadratic form of the state (z_0, z_1), in closed
        form (:func:`_ar_forms_loops`). Compiled, the rows in blocks in lockstep; kept per recursion."""
        a1, a2, innovation = S.ar_coefficients()
        key = ("ar", a1, a2)
        if key not in self._transforms:
            rows = self.rows
            zero = np.zeros((self.K, self.N))
            reach = np.array([rw is not None for rw in rows])
            cov = np.zeros((self.K, 3, 3))
            res = np.zeros(self.K)
            _ar_forms_kernel(*[zero if rw is None else rw for rw in rows], reach, a1, a2, cov, res)
            for a in (cov, res):
                a.setflags(write=False)
            self._transforms[key] = (cov, res)
        cov, res = self._transforms[key]
        return cov, res, S.level * innovation

    def for_spectrum(self, S: NoiseSpectrum) -> tuple[list[np.ndarray | None], np.ndarray, int]:
        """The transforms on a grid long enough for S's autocovariance (the spectrum's samples define
        the autocovariance aliased over nf frames: nf at least 16 of its decay lengths), the weights
        c_k S(ω_k) / nf (c_k = 2 but for ω = 0 and Nyquist) and nf."""
        nf = self.nf
        if S.kind != "white" and S.level > 0:
            a1, a2, _ = S.ar_coefficients()
            r = math.sqrt(max(-a2, 0.0)) if a2 != 0 else abs(a1)  # the poles' radius
            decay = -math.log(min(max(r, 1e-300), 1.0 - 1e-12))
            nf = max(nf, fft.next_fast_len(int(16.0 / decay) + 1, real=True))
        omega = 2.0 * np.pi * np.arange(nf // 2 + 1) / nf
        c = np.full(omega.size, 2.0)
        c[0] = 1.0
        if nf % 2 == 0:
            c[-1] = 1.0
        return self.transforms(nf), c * S(omega) / nf, nf


def _ar_forms_loops(x, d1, d2, reach, a1, a2, cov, res):  # pragma: no cover - compiled by numba
    """:meth:`EndBlock.ar_forms`: rows x, d1, d2 (K, N) (``reach``: which are the error's; the others zero),
    each filtered backwards by z_u = r_u + a1 z_(u+1) + a2 z_(u+2) over u = N − 1 .. 0, and the residual's
    rows δ_t − x_t likewise; their inner products over u ≥ 0 and over u < 0 into cov (K, 3, 3) and res (K,).

    The rows go through in blocks of :data:`AR_LANES`. Two rows at a time step through u side by side (their
    eight recursions' chains of a multiply and an add overlap; AR(1)'s without the a2 term), each z_u written
    into one work array with the row (the lane) innermost, wk[u, r, l]; then the seven inner products are summed
    over u for all the block's rows at once, which the compiler's loop vectoriser runs for several rows per
    instruction. Each row's operations are its own, in the order of one row filtered and summed alone (no
    fast-math): a row's numbers do not depend on the block or the pair it falls in (tests/core/test_kernels.py
    holds them to the one-row loops bit for bit). The lane count is a run-time value (a constant one is unrolled
    before the vectoriser sees the loop) and the work array's trailing strides are constants (AR_LANES wide
    whatever the block).

    Before the first frame the rows are zero and the recursion runs on alone: the state s_u = (z_u, z_(u+1))
    goes s_(u−1) = Φ s_u, Φ = [[a1, a2], [1, 0]], so Σ_(u<0) z_u z′_u = s_0ᵀ P s′_0 with P = Σ_(k≥1) Φᵀᵏ E Φᵏ
    (E = e₁e₁ᵀ), the solution of the 2×2 Lyapunov equation P = Φᵀ (E + P) Φ: with c = a1² (1 + a2)/(1 − a2)
    + a2² (< 1 for a stationary recursion), 1 + P₁₁ = 1/(1 − c), P₁₂ = a1 a2 (1 + P₁₁)/(1 − a2),
    P₂₂ = a2² (1 + P₁₁). Each sum starts from that form; it replaces stepping on until the poles decay (the
    same sums to rounding: tests/core/test_uncertainty.py)."""
    K, N = x.shape
    ar1 = a2 == 0.0
    c = a1 * a1 * (1.0 + a2) / (1.0 - a2) + a2 * a2
    g = 1.0 / (1.0 - c)
    p11 = c * g
    p12 = a1 * a2 * g / (1.0 - a2)
    p22 = a2 * a2 * g
    wk = np.zeros((N + 2, 4, AR_LANES))  # z_u of x, d1, d2 and the residual's row, by lane
    sm = np.zeros((7, AR_LANES))  # the seven inner products, by lane
    for t0 in range(0, K, AR_LANES):
        B = min(AR_LANES, K - t0)
        for lane in range(0, B, 2):  # two rows at a time, their eight recursions side by side
            ta = t0 + lane
            tb = min(ta + 1, K - 1)  # a tail's odd row runs beside a copy of itself, in a lane not read
            pa0 = pa1 = pa2 = pa3 = pb0 = pb1 = pb2 = pb3 = 0.0  # z(u + 1)
            qa0 = qa1 = qa2 = qa3 = qb0 = qb1 = qb2 = qb3 = 0.0  # z(u + 2)
            for u in range(N - 1, -1, -1):
                va0, va1, va2 = x[ta, u], d1[ta, u], d2[ta, u]
                vb0, vb1, vb2 = x[tb, u], d1[tb, u], d2[tb, u]
                va3 = (1.0 if u == ta else 0.0) - va0
                vb3 = (1.0 if u == tb else 0.0) - vb0
                if ar1:
                    za0 = va0 + a1 * pa0
                    za1 = va1 + a1 * pa1
                    za2 = va2 + a1 * pa2
                    za3 = va3 + a1 * pa3
                    zb0 = vb0 + a1 * pb0
                    zb1 = vb1 + a1 * pb1
                    zb2 = vb2 + a1 * pb2
                    zb3 = vb3 + a1 * pb3
                else:
                    za0 = va0 + a1 * pa0 + a2 * qa0
                    za1 = va1 + a1 * pa1 + a2 * qa1
                    za2 = va2 + a1 * pa2 + a2 * qa2
                    za3 = va3 + a1 * pa3 + a2 * qa3
                    zb0 = vb0 + a1 * pb0 + a2 * qb0
                    zb1 = vb1 + a1 * pb1 + a2 * qb1
                    zb2 = vb2 + a1 * pb2 + a2 * qb2
                    zb3 = vb3 + a1 * pb3 + a2 * qb3
                wk[u, 0, lane] = za0
                wk[u, 1, lane] = za1
                wk[u, 2, lane] = za2
                wk[u, 3, lane] = za3
                wk[u, 0, lane + 1] = zb0
                wk[u, 1, lane + 1] = zb1
                wk[u, 2, lane + 1] = zb2
                wk[u, 3, lane + 1] = zb3
                qa0, qa1, qa2, qa3, qb0, qb1, qb2, qb3 = pa0, pa1, pa2, pa3, pb0, pb1, pb2, pb3
                pa0, pa1, pa2, pa3, pb0, pb1, pb2, pb3 = za0, za1, za2, za3, zb0, zb1, zb2, zb3
        # the terms before the first frame: s_0 = (z_0, z_1)
        for lane in range(B):
            p0, p1, p2, p3 = wk[0, 0, lane], wk[0, 1, lane], wk[0, 2, lane], wk[0, 3, lane]
            q0, q1, q2, q3 = wk[1, 0, lane], wk[1, 1, lane], wk[1, 2, lane], wk[1, 3, lane]
            sm[0, lane] = p11 * p0 * p0 + p12 * (p0 * q0 + q0 * p0) + p22 * q0 * q0
            sm[1, lane] = p11 * p0 * p1 + p12 * (p0 * q1 + q0 * p1) + p22 * q0 * q1
            sm[2, lane] = p11 * p0 * p2 + p12 * (p0 * q2 + q0 * p2) + p22 * q0 * q2
            sm[3, lane] = p11 * p1 * p1 + p12 * (p1 * q1 + q1 * p1) + p22 * q1 * q1
            sm[4, lane] = p11 * p1 * p2 + p12 * (p1 * q2 + q1 * p2) + p22 * q1 * q2
            sm[5, lane] = p11 * p2 * p2 + p12 * (p2 * q2 + q2 * p2) + p22 * q2 * q2
            sm[6, lane] = p11 * p3 * p3 + p12 * (p3 * q3 + q3 * p3) + p22 * q3 * q3
        for i in range(N):
            for lane in range(B):
                z0, z1, z2, z3 = wk[i, 0, lane], wk[i, 1, lane], wk[i, 2, lane], wk[i, 3, lane]
                sm[0, lane] += z0 * z0
                sm[1, lane] += z0 * z1
                sm[2, lane] += z0 * z2
                sm[3, lane] += z1 * z1
                sm[4, lane] += z1 * z2
                sm[5, lane] += z2 * z2
                sm[6, lane] += z3 * z3
        for lane in range(B):
            t = t0 + lane
            cov[t, 0, 0] = sm[0, lane]
            cov[t, 0, 1] = cov[t, 1, 0] = sm[1, lane]
            cov[t, 0, 2] = cov[t, 2, 0] = sm[2, lane]
            cov[t, 1, 1] = sm[3, lane]
            cov[t, 1, 2] = cov[t, 2, 1] = sm[4, lane]
            cov[t, 2, 2] = sm[5, lane]
            res[t] = sm[6, lane]
    for a in range(3):  # an output the error does not reach: zero (its rows were zero)
        if not reach[a]:
            for t in range(K):
                for b in range(3):
                    cov[t, a, b] = 0.0
                    cov[t, b, a] = 0.0


_ar_forms_kernel = kernels.jit(_ar_forms_loops)


def _is_white(S: NoiseSpectrum) -> bool:
    return S.kind == "white" or S.level <= 0


def end_block(op: ChannelOperator, n: int) -> EndBlock:
    """The rows for the first K frames of a recording of n frames. K covers the reach of the end
    effects; N adds the kernel's length (at least END_BLOCK_MIN_COLUMNS in all), so that the rows equal
    the whole operator's to FAR_TOLERANCE (tested); a recording shorter than both ends' needs is
    computed whole. Kept on the operator, which every part of one estimate shares."""
    cache = op.__dict__.setdefault("_blocks", {})
    if n not in cache:
        cache[n] = _end_block(op, n)
    return cache[n]


def end_rows(op: ChannelOperator, n: int) -> tuple[np.ndarray, int]:
    """The rows themselves, (3, K, N) (zeros for an output the error does not reach), and K."""
    blk = end_block(op, n)
    W = np.zeros((3, blk.K, blk.N))
    for a, r in enumerate(blk.rows):
        if r is not None:
            W[a] = r
    return W, blk.K


def _end_block(op: ChannelOperator, n: int) -> EndBlock:
    K = op.edge_frames()
    N = max(K + op.kernel_frames(), END_BLOCK_MIN_COLUMNS)
    whole = 2 * N >= n
    if whole:
        N, K = n, (n + 1) // 2
    direct = not (op.identity or op.symmetric) and op.rows_of is not None
    if direct and whole:  # rows made directly need not reach the middle: past the end effects, the interior's
        K = min(K, op.edge_frames())
    if op.symmetric and not op.identity:
        c = min(N, K + op.stencil + 1)
        if c * N > ROWS_MAX_ENTRIES:
            raise BandBudgetError(op, f"{c} × {N} values", f"{ROWS_MAX_ENTRIES} values")
    elif direct:
        if N > APPLY_MAX_FRAMES:  # the impulses' budget: the rows' later work (their forms) is in K × N
            raise BandBudgetError(op, f"{K} rows of {N} frames", f"{APPLY_MAX_FRAMES} frames")
    elif not op.identity and N > APPLY_MAX_FRAMES:
        raise BandBudgetError(op, f"the processing run on {N} unit impulses of {N} frames",
                              f"{APPLY_MAX_FRAMES} frames")
    if op.identity:
        rows: list[np.ndarray | None] = []
        for a in range(3):
            if op.reaches[a]:
                r = np.zeros((K, N))
                r[np.arange(K), np.arange(K)] = 1.0
                rows.append(r)
            else:
                rows.append(None)
    elif op.symmetric:
        # H = (I + λDᵀD)⁻¹ is symmetric: its first rows are its first columns; the stencils need a few
        # rows beyond K. A whole (short) recording by one banded solve; otherwise the half-line closed form
        m, lam = op.describe["order"], op.describe["lambda"]  # c: the rows made, from the budget's check

        def whittaker_rows() -> list[np.ndarray | None]:
            if whole:
                E = np.zeros((N, c), order="F")  # LAPACK's order: solveh_banded then needs no copy of it
                E[np.arange(c), np.arange(c)] = 1.0
                B = linalg.solveh_banded(_whittaker_band(N, m, lam), E, check_finite=False).T
            else:
                B = half_line_rows(m, lam, c, N)
            x, d1, d2 = _time_derivatives(op, B)
            made = [np.ascontiguousarray(x[:K]), np.ascontiguousarray(d1[:K]), np.ascontiguousarray(d2[:K])]
            for r in made:
                r.setflags(write=False)
            return made

        if _selected_kernel is not None and N >= SELECTED_MIN_FRAMES and m in SELECTED_ORDERS:
            # white noise needs only the rows' Gram matrices and the diagonal: from the banded factor, in
            # O(N m²) instead of the rows (a banded solve with K right-hand sides, or the half-line's closed
            # form) and the stencils on their (K, N) block. Away from a whole recording the factor is that of
            # a problem SELECTED_REACH times the block's length (or the whole recording, if shorter), whose
            # far end is then as far below the rows as the half-line's infinitely distant one
            Ns = N if whole else min(n, SELECTED_REACH * N)
            G, diag = _selected_gram(m, lam, Ns, K, 1.0 / op.fs, op.stencil >= 2)
            return EndBlock(K, N, fft.next_fast_len(2 * N, real=True), None, make=whittaker_rows, _gram=G,
                            _diagonal=diag)
        rows = whittaker_rows()
    elif direct:
        assert op.rows_of is not None
        rows = op.rows_of(K, N)
    else:
        out = op.apply(np.eye(N))
        rows = [None if y is None else np.ascontiguousarray(y[:K, :]) for y in out]
    for r in rows:
        if r is not None:
            r.setflags(write=False)
    return EndBlock(K, N, fft.next_fast_len(2 * N, real=True), rows)  # type: ignore[arg-type]


def half_line_rows(m: int, lam: float, c: int, N: int) -> np.ndarray:
    """The first c rows (over the first N columns) of the order-m Whittaker smoother's matrix on the
    half-line (the far end at infinity): H(t, s) = h(t − s) + Σᵢ αᵢ(s) zᵢᵗ, with h the stationary kernel
    and zᵢ the m roots inside the unit circle of z^m + λ(−1)^m (z − 1)^(2m) = 0 (the homogeneous
    solutions of the interior equations that decay), αᵢ(s) from the m boundary rows of I + λDᵀD (the
    first rows of D, natural ends). Equal to a banded solve of the truncated problem (tested), at a
    fraction of its cost; compiled (:func:`_half_line_loops`) where the kernels are on."""
    if _half_line_kernel is not None:
        Ab = _boundary_block(m) * lam
        Ab[:, :m] += np.eye(m)
        out = np.empty((c, N))
        _half_line_kernel(m, float(lam), Ab, c, N, out)
        return out
    coef = np.zeros(2 * m + 1)
    coef[0] = 1.0
    sign = (-1.0) ** m / lam
    for k in range(m + 1):  # (1 + w)^m, w = z − 1, in w^(2m) + (−1)^m/λ (1 + w)^m = 0
        coef[2 * m - k] += sign * math.comb(m, k)
    z = 1.0 + np.roots(coef)
    z = z[np.abs(z) < 1.0]
    L = N + c
    h = _stationary_kernel(m, lam, L)
    Ab = _boundary_block(m) * lam
    Ab[:, :m] += np.eye(m)
    tp = np.arange(2 * m)
    M = Ab @ (z[None, :] ** tp[:, None])
    s = np.arange(N)
    rhs = -(Ab @ h[np.abs(tp[:, None] - s[None, :])])
    rhs[np.arange(m), np.arange(m)] += 1.0
    alpha = np.linalg.solve(M, rhs)
    t = np.arange(c)
    # h(|t − s|) for t < c, s < N: rows of a sliding window over h reflected about lag 0
    v = np.concatenate((h[c - 1:0:-1], h[:N]))
    out = np.lib.stride_tricks.sliding_window_view(v, N)[c - 1::-1].copy()
    P = z[None, :] ** t[:, None]
    out += P.real @ alpha.real
    out -= P.imag @ alpha.imag  # Re(P α), in real products (complex ones of this size are slow in BLAS)
    return out


def _half_line_loops(m, lam, Ab, c, N, out):  # pragma: no cover - compiled by numba
    """:func:`half_line_rows` in one compiled pass (Ab = I + λDᵀD's first m rows, first 2m columns, natural
    ends): the m roots inside the unit circle in closed form (z = e^(iω) where 2 sin(ω/2) = λ^(−1/2m) e^(iπ(2k+1)/2m),
    :func:`_whittaker_decay`'s poles), the stationary kernel h(τ) = Σᵢ zᵢ^(m+τ−1) / p′(zᵢ) by residues
    (p(z) = z^m + λ(−1)^m (z − 1)^(2m); exact, where the numpy code's inverse FFT is periodised), αᵢ(s) from
    the boundary rows, and H(t, s) = h(|t − s|) + Re Σᵢ αᵢ(s) zᵢᵗ into out (c, N). The same closed form as the
    numpy code, rounded otherwise: as close to refined solves as it (tests/core/test_kernels.py)."""
    z = np.empty(m, np.complex128)
    scale = lam ** (-1.0 / (2 * m))
    for k in range(m):
        ang = math.pi * (2 * k + 1) / (2 * m)
        zz = cmath.exp(2j * cmath.asin(scale * complex(math.cos(ang), math.sin(ang)) / 2.0))
        if abs(zz) > 1.0:
            zz = 1.0 / zz
        z[k] = zz
    L = N + c
    h = np.zeros(L)
    sign = 1.0 if m % 2 == 0 else -1.0
    for i in range(m):
        zi = z[i]
        r = zi ** (m - 1) / (m * zi ** (m - 1) + 2 * m * lam * sign * (zi - 1.0) ** (2 * m - 1))
        for tau in range(L):
            h[tau] += r.real
            r *= zi
    # the boundary rows: M α = rhs, M[k, i] = Σ_τ Ab[k, τ] zᵢ^τ, rhs[k, s] = δ_ks − Σ_τ Ab[k, τ] h(|τ − s|)
    M = np.zeros((m, m), np.complex128)
    for i in range(m):
        p = 1.0 + 0j
        for tp in range(2 * m):
            for k in range(m):
                M[k, i] += Ab[k, tp] * p
            p *= z[i]
    rhs = np.zeros((m, N), np.complex128)
    for k in range(m):
        for s in range(N):
            acc = 1.0 if k == s else 0.0
            for tp in range(2 * m):
                acc -= Ab[k, tp] * h[abs(tp - s)]
            rhs[k, s] = acc
    alpha = np.linalg.solve(M, rhs)
    ar = np.ascontiguousarray(alpha.real)
    ai = np.ascontiguousarray(alpha.imag)
    for t in range(c):
        for s in range(N):
            out[t, s] = h[abs(t - s)]
    P = np.ones(m, np.complex128)
    for t in range(c):
        for i in range(m):
            pr, pi = P[i].real, P[i].imag
            for s in range(N):
                out[t, s] += pr * ar[i, s] - pi * ai[i, s]
            P[i] *= z[i]


_half_line_kernel = kernels.jit(_half_line_loops)


def _stationary_kernel(m: int, lam: float, L: int) -> np.ndarray:
    """h(τ), τ = 0..L−1: the inverse transform of 1/(1 + λ (2 sin(ω/2))^(2m)) (periodised over ≥ 3L frames:
    the alias of lag τ is at 3L − τ ≥ 2L)."""
    n = fft.next_fast_len(3 * L, real=True)
    om = 2.0 * np.pi * np.arange(n // 2 + 1) / n
    return np.fft.irfft(1.0 / (1.0 + lam * (2.0 * np.sin(om / 2.0)) ** (2 * m)), n)[:L]


@lru_cache(maxsize=8)
def _boundary_block(m: int) -> np.ndarray:
    """The first m rows, first 2m columns of DᵀD (natural ends)."""
    c = difference_stencil(m)
    N0 = 4 * m + 2
    D = np.zeros((N0 - m, N0))
    for i in range(m + 1):
        D[np.arange(N0 - m), np.arange(N0 - m) + i] = c[i]
    out = (D.T @ D)[:m, :2 * m]
    out.setflags(write=False)
    return out


def end_covariance(op: ChannelOperator, n: int, S: NoiseSpectrum) -> np.ndarray:
    """(K, 3, 3) Cov of the error's outputs at the first K frames: the rows' exact quadratic forms, under
    white noise their inner products, under an autoregressive part those of the rows filtered by it
    (:meth:`EndBlock.ar_forms`); with the kernels off, Σ_k c_k Re(F_a F_b*) S(ω_k) / nf."""
    blk = end_block(op, n)
    if _is_white(S):
        return blk.gram() * S.white
    if _ar_forms_kernel is not None:
        cov, _, scale = blk.ar_forms(S)
        out = cov * scale
        if S.white > 0:
            out += blk.gram() * S.white
        return out
    Fs, w, _ = blk.for_spectrum(S)
    out = np.zeros((blk.K, 3, 3))
    Fw = [None if F is None else F * w for F in Fs]
    for a in range(3):
        if Fw[a] is None:
            continue
        for b in range(a, 3):
            if Fs[b] is None:
                continue
            v = np.einsum("kf,kf->k", Fw[a].real, Fs[b].real) + np.einsum("kf,kf->k", Fw[a].imag, Fs[b].imag)
            out[:, a, b] = v
            out[:, b, a] = v
    return out


def end_residual_variance(op: ChannelOperator, n: int, S: NoiseSpectrum) -> np.ndarray:
    """(K,) the variance of the smoothing's residual y − x at the first K frames (rows e_t − x_t):
    R(0) − 2 (x_t R)_t + x_t R x_tᵀ, R the noise's autocovariance."""
    blk = end_block(op, n)
    K = blk.K
    if _is_white(S):
        return S.white * blk.white_residual()
    if _ar_forms_kernel is not None:
        _, res, scale = blk.ar_forms(S)
        out = res * scale
        if S.white > 0:
            out += S.white * blk.white_residual()
        return out
    x = blk.rows[0]
    Fs, w, nf = blk.for_spectrum(S)
    F0 = Fs[0]
    xRx = (F0.real ** 2 + F0.imag ** 2) @ w
    c = np.full(w.size, 2.0)
    c[0] = 1.0
    if nf % 2 == 0:
        c[-1] = 1.0
    r = np.fft.irfft(w * nf / c, n=nf)  # the autocovariance the spectrum's samples define
    N = x.shape[1]
    lag = np.abs(np.arange(N)[None, :] - np.arange(K)[:, None])
    xR = np.einsum("kn,kn->k", x, r[lag])
    return r[0] - 2.0 * xR + xRx


def row_covariance(W: np.ndarray, spectrum: NoiseSpectrum) -> np.ndarray:
    """(K, 3, 3) Cov of an error's outputs at each of K rows W (3, K, N) (over the first N input
    frames) under the noise of the given spectrum: the rows' quadratic forms as :func:`end_covariance`
    computes them (for rows given directly)."""
    _, K, N = W.shape
    nf = fft.next_fast_len(2 * N, real=True)
    blk = EndBlock(K, N, nf, list(W))
    Fs, w, _ = blk.for_spectrum(spectrum)
    out = np.zeros((K, 3, 3))
    for a in range(3):
        for b in range(3):
            out[:, a, b] = (Fs[a] * np.conj(Fs[b])).real @ w
    return out


def residual_profile(op: ChannelOperator, n: int) -> np.ndarray:
    """(n,) the variance of the smoothing's residual y − x under white noise, relative to the interior's:
    1 away from the ends, the rows' own near them (the smoother follows the data more closely there)."""
    cache = op.__dict__.setdefault("_profiles", {})
    if n in cache:
        return cache[n]
    blk = end_block(op, n)
    ends = blk.white_residual()  # end_residual_variance under white noise of unit variance
    grid, weights, n_grid = integration_grid([op])
    inner = float((op.residual_power(grid, n_grid) * weights).sum())
    out = np.ones(n)
    if inner > 0:
        np.divide(ends, inner, out=out[:blk.K])
        out[n - blk.K:] = out[:blk.K][::-1]
    np.maximum(out, 1e-12, out=out)
    cache[n] = out
    return out


@lru_cache(maxsize=32)
def _dtd_band(N: int, m: int) -> np.ndarray:
    """DᵀD (D the (N − m) × N matrix of m-th differences) in LAPACK's upper banded form (m + 1, N)."""
    c = difference_stencil(m)
    p = N - m
    ab = np.zeros((m + 1, N))
    for k in range(m + 1):  # diagonal k: (DᵀD)_(i, i+k) = Σ_j c_j c_(j+k) over rows r = i − j in [0, p)
        d = np.zeros(N - k)
        for j in range(m - k + 1):
            d[j:j + p] += c[j] * c[j + k]
        ab[m - k, k:] = d
    ab.setflags(write=False)
    return ab


def _whittaker_band(N: int, m: int, lam: float) -> np.ndarray:
    """I + λDᵀD in upper banded form."""
    ab = lam * _dtd_band(N, m)
    ab[m] += 1.0
    return ab


def _time_derivatives(op: ChannelOperator, rows: np.ndarray) -> Block:
    """The central-difference outputs of a block of the smoother's rows (time along axis 0)."""
    accuracy = 4 if op.stencil >= 2 else 2
    d1, d2 = central_rows(rows, 1.0 / op.fs, accuracy)
    return rows, d1, d2


def central_rows(x: np.ndarray, dt: float, accuracy: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hns_core.kinematics.derivatives.central`'s stencils (the same formulas, ends included) on
    wide blocks of rows, time along axis 0, real or complex: the compiled pass there walks each column
    down the time axis, which for a block of a few rows and thousands of columns is slow.

    Each formula is evaluated in its own order of operations, into the output (no temporaries: on a
    whole recording's block each would be megabytes, mapped and zeroed anew); the second-order
    interior is computed only where the fourth-order one does not replace it."""
    n = x.shape[0]
    d1 = np.empty_like(x)
    d2 = np.empty_like(x)
    fourth = accuracy == 4 and n >= 5
    if _central_rows_kernel is not None and x.dtype == np.float64 and x.ndim == 2 and n >= 4:
        _central_rows_kernel(x, d1, d2, fourth, 2 * dt, dt ** 2, 12 * dt, 12 * dt ** 2)
        return d1, d2
    for lo, hi in ((1, 2), (n - 2, n - 1)) if fourth else ((1, n - 1),):
        _second_order(x, d1[lo:hi], d2[lo:hi], lo, hi, dt)
    if fourth:
        _fourth_order(x, d1[2:-2], d2[2:-2], dt)
    d1[0] = (-3 * x[0] + 4 * x[1] - x[2]) / (2 * dt)
    d1[-1] = (3 * x[-1] - 4 * x[-2] + x[-3]) / (2 * dt)
    d2[0] = (2 * x[0] - 5 * x[1] + 4 * x[2] - x[3]) / dt ** 2
    d2[-1] = (2 * x[-1] - 5 * x[-2] + 4 * x[-3] - x[-4]) / dt ** 2
    return d1, d2


def _central_rows_loops(x, d1, d2, fourth, h1, h2, f1, f2):  # pragma: no cover - compiled by numba
    """:func:`central_rows` on a real (n, k) block, element by element with the numpy code's operations in
    its order (h1 = 2 dt, h2 = dt², f1 = 12 dt, f2 = 12 dt²): the same numbers bit for bit
    (tests/core/test_kernels.py), in one pass instead of a dozen over the block."""
    n, k = x.shape
    for t in range(1, n - 1):
        inner = fourth and 2 <= t <= n - 3
        for j in range(k):
            if inner:
                p2, p1, m0, m1, m2 = x[t + 2, j], x[t + 1, j], x[t, j], x[t - 1, j], x[t - 2, j]
                d1[t, j] = (((-p2) + p1 * 8) - m1 * 8 + m2) / f1
                d2[t, j] = (((((-p2) + p1 * 16) - m0 * 30) + m1 * 16) - m2) / f2
            else:
                a, b, c = x[t + 1, j], x[t, j], x[t - 1, j]
                d1[t, j] = (a - c) / h1
                d2[t, j] = ((a - b * 2) + c) / h2
    for j in range(k):
        d1[0, j] = (-3 * x[0, j] + 4 * x[1, j] - x[2, j]) / h1
        d1[n - 1, j] = (3 * x[n - 1, j] - 4 * x[n - 2, j] + x[n - 3, j]) / h1
        d2[0, j] = (2 * x[0, j] - 5 * x[1, j] + 4 * x[2, j] - x[3, j]) / h2
        d2[n - 1, j] = (2 * x[n - 1, j] - 5 * x[n - 2, j] + 4 * x[n - 3, j] - x[n - 4, j]) / h2


_central_rows_kernel = kernels.jit(_central_rows_loops)


def _second_order(x: np.ndarray, o1: np.ndarray, o2: np.ndarray, lo: int, hi: int, dt: float) -> None:
    """(x[t+1] − x[t−1]) / (2 dt) and (x[t+1] − 2x[t] + x[t−1]) / dt² into o1, o2 for rows lo..hi−1,
    operation for operation as written."""
    a, b, c = x[lo + 1:hi + 1], x[lo:hi], x[lo - 1:hi - 1]
    np.subtract(a, c, out=o1)
    o1 /= 2 * dt
    np.multiply(b, 2, out=o2)
    np.subtract(a, o2, out=o2)
    o2 += c
    o2 /= dt ** 2


def _fourth_order(x: np.ndarray, o1: np.ndarray, o2: np.ndarray, dt: float) -> None:
    """(−x[t+2] + 8x[t+1] − 8x[t−1] + x[t−2]) / (12 dt) and
    (−x[t+2] + 16x[t+1] − 30x[t] + 16x[t−1] − x[t−2]) / (12 dt²) into o1, o2 (rows 2..n−3), operation
    for operation as written (left to right), with one scratch block."""
    p2, p1, m0, m1, m2 = x[4:], x[3:-1], x[2:-2], x[1:-3], x[:-4]
    tmp = np.empty_like(o1)
    np.negative(p2, out=o1)
    np.multiply(p1, 8, out=tmp)
    o1 += tmp
    np.multiply(m1, 8, out=tmp)
    o1 -= tmp
    o1 += m2
    o1 /= 12 * dt
    np.negative(p2, out=o2)
    np.multiply(p1, 16, out=tmp)
    o2 += tmp
    np.multiply(m0, 30, out=tmp)
    o2 -= tmp
    np.multiply(m1, 16, out=tmp)
    o2 += tmp
    o2 -= m2
    o2 /= 12 * dt ** 2


# --------------------------------------------------------------------------------------------
# A whole recording's end block under white noise, from the banded factor (selected inversion)

def _selected_gram(m: int, lam: float, N: int, K: int, dt: float, fourth: bool) -> tuple[np.ndarray, np.ndarray]:
    """The white-noise Gram matrices (K, 3, 3) of the order-m Whittaker smoother's rows and of their
    central differences (:func:`central_rows`' stencils, fourth order inside when ``fourth``) at the first K
    frames of a recording of N frames, and the smoother's diagonal H[t, t] (K,), without the rows.

    The rows' Gram matrix at frame t is s_aᵀ H² s_b (s_a the stencil of output a at t, H = A⁻¹,
    A = I + λDᵀD), so it needs only H²'s entries within the stencils' reach (4 apart). They come from
    H's: H² = H + λ dH/dλ (since dH/dλ = −H DᵀD H = (H² − H)/λ), and H's band and its derivative in λ
    from the Cholesky factor of A by Takahashi's recurrence, differentiated alongside (forward mode).
    The recurrence on A's own factor is as accurate as the banded solves it replaces: both carry the
    factor's rounding, which for λ of 10⁹ is about 10⁻⁵ relative (tests/core/test_uncertainty.py measures
    both against solves refined with extended-precision residuals); squaring A instead (a factor of A²)
    would square its condition number. O(N m²), against a solve with K right-hand sides and the stencils
    on its (K, N) block."""
    ab = _whittaker_band(N, m, lam)
    G, diag = _selected_kernel(ab, _dtd_band(N, m), lam, K, dt, fourth, True)
    G.setflags(write=False)
    diag.setflags(write=False)
    return G, diag


def _selected_loops(ab, q, lam, K, dt, fourth, fixed):  # pragma: no cover - compiled by numba
    """:func:`_selected_gram`'s arithmetic: ab = I + λDᵀD and q = DᵀD in LAPACK's upper banded form.

    With ``fixed`` (what :func:`_selected_gram` passes), order 4's rows whose whole band lies inside the matrix
    (all but the first and last four) run loops of fixed length, which the compiler unrolls: the same
    operations in the same order as the general loops (``fixed`` false; the two bit for bit,
    tests/core/test_kernels.py), in about half the time. Other orders and the ends take the general loops."""
    m = ab.shape[0] - 1
    N = ab.shape[1]
    w = max(m, 4)
    # rows first..last−1 of the factor, and rows below last of the recurrence, have their whole band inside
    first, last = (4, N - 4) if fixed and m == 4 and N >= 8 else (N, 0)
    # A = UᵀU and dU/dλ (dA/dλ = DᵀD); U[i, d] = U(i, i + d)
    U = np.zeros((N, m + 1))
    Ud = np.zeros((N, m + 1))
    for i in range(N):
        if first <= i < last:
            for d in range(5):
                j = i + d
                acc = ab[4 - d, j]
                accd = q[4 - d, j]
                for k in range(j - 4, i):
                    acc -= U[k, i - k] * U[k, j - k]
                    accd -= Ud[k, i - k] * U[k, j - k] + U[k, i - k] * Ud[k, j - k]
                if d == 0:
                    U[i, 0] = np.sqrt(acc)
                    Ud[i, 0] = accd / (2.0 * U[i, 0])
                else:
                    U[i, d] = acc / U[i, 0]
                    Ud[i, d] = (accd - U[i, d] * Ud[i, 0]) / U[i, 0]
            continue
        for d in range(m + 1):
            j = i + d
            if j >= N:
                break
            acc = ab[m - d, j]
            accd = q[m - d, j]
            for k in range(max(0, j - m), i):
                acc -= U[k, i - k] * U[k, j - k]
                accd -= Ud[k, i - k] * U[k, j - k] + U[k, i - k] * Ud[k, j - k]
            if d == 0:
                U[i, 0] = np.sqrt(acc)
                Ud[i, 0] = accd / (2.0 * U[i, 0])
            else:
                U[i, d] = acc / U[i, 0]
                Ud[i, d] = (accd - U[i, d] * Ud[i, 0]) / U[i, 0]
    # H = A⁻¹ within w of the diagonal (U H = U⁻ᵀ, lower triangular with diagonal 1/U(i, i)), and dH/dλ
    Hb = np.zeros((N, w + 1))
    Hd = np.zeros((N, w + 1))
    for i in range(N - 1, -1, -1):
        u = U[i, 0]
        ud = Ud[i, 0]
        if i < last:
            for d in range(4, -1, -1):
                acc = 0.0
                accd = 0.0
                for s in range(1, 5):  # k = i + s; H(k, j) for j = i + d
                    r = i + s if s < d else i + d
                    g = d - s if s < d else s - d
                    hk = Hb[r, g]
                    acc += U[i, s] * hk
                    accd += Ud[i, s] * hk + U[i, s] * Hd[r, g]
                if d == 0:
                    Hb[i, 0] = (1.0 / u - acc) / u
                    Hd[i, 0] = (-ud / (u * u) - accd) / u - Hb[i, 0] * ud / u
                else:
                    Hb[i, d] = -acc / u
                    Hd[i, d] = -accd / u - Hb[i, d] * ud / u
            continue
        for d in range(w, -1, -1):
            j = i + d
            if j >= N:
                continue
            acc = 0.0
            accd = 0.0
            for k in range(i + 1, min(i + m, N - 1) + 1):
                r = k if k < j else j
                hk = Hb[r, abs(k - j)]
                acc += U[i, k - i] * hk
                accd += Ud[i, k - i] * hk + U[i, k - i] * Hd[r, abs(k - j)]
            if d == 0:
                Hb[i, 0] = (1.0 / u - acc) / u
                Hd[i, 0] = (-ud / (u * u) - accd) / u - Hb[i, 0] * ud / u
            else:
                Hb[i, d] = -acc / u
                Hd[i, d] = -accd / u - Hb[i, d] * ud / u
    # the stencils of central_rows at rows t < K (K ≤ N − 3), over frames base .. base + 4
    G = np.zeros((K, 3, 3))
    diag = np.empty(K)
    S = np.zeros((3, 5))
    h1, h2 = 1.0 / (2.0 * dt), 1.0 / (dt * dt)
    f1, f2 = 1.0 / (12.0 * dt), 1.0 / (12.0 * dt * dt)
    for t in range(K):
        diag[t] = Hb[t, 0]
        base = max(0, t - 2)
        S[:, :] = 0.0
        o = t - base
        S[0, o] = 1.0
        if t == 0:
            S[1, 0], S[1, 1], S[1, 2] = -3.0 * h1, 4.0 * h1, -1.0 * h1
            S[2, 0], S[2, 1], S[2, 2], S[2, 3] = 2.0 * h2, -5.0 * h2, 4.0 * h2, -1.0 * h2
        elif t == 1 or not fourth:
            S[1, o - 1], S[1, o + 1] = -h1, h1
            S[2, o - 1], S[2, o], S[2, o + 1] = h2, -2.0 * h2, h2
        else:
            S[1, 0], S[1, 1], S[1, 3], S[1, 4] = f1, -8.0 * f1, 8.0 * f1, -f1
            S[2, 0], S[2, 1], S[2, 2], S[2, 3], S[2, 4] = -f2, 16.0 * f2, -30.0 * f2, 16.0 * f2, -f2
        for a in range(3):
            for b in range(a, 3):
                acc = 0.0
                for r1 in range(5):
                    if S[a, r1] == 0.0:
                        continue
                    for r2 in range(5):
                        if S[b, r2] == 0.0:
                            continue
                        lo, gap = base + min(r1, r2), abs(r1 - r2)  # H²(k, l) = H²(l, k)
                        acc += S[a, r1] * S[b, r2] * (Hb[lo, gap] + lam * Hd[lo, gap])
                G[t, a, b] = acc
                G[t, b, a] = acc
    return G, diag


_selected_kernel = kernels.jit(_selected_loops)


def warm_up() -> None:
    """Compile (or load) this module's kernels (:func:`hns_core.uncertainty.warm_up` calls it, for the service's
    warm-up before /readyz: a small analysis may not reach them, the factor's only where an end block is long
    enough, the autoregressive forms only where a coloured noise is found)."""
    if _selected_kernel is not None:
        _selected_gram(4, 1e6, 32, 16, 0.01, True)
    if _interior_kernel is not None:  # as the noise part calls it: transfers and weights read-only (kept)
        T, T2, w = np.ones((3, 4), complex), np.ones((3, 4), complex), np.ones(4)
        for a in (T, T2, w):
            a.setflags(write=False)
        interior_covariance(T, T, np.ones(4), w)
        interior_covariance(T, T2, np.ones(4), w)
    if _half_line_kernel is not None:
        half_line_rows(4, 1e6, 4, 16)
    if _ar_forms_kernel is not None:
        rows = np.zeros((2, 8))
        _ar_forms_kernel(rows, rows, rows, np.ones(3, dtype=bool), 0.5, 0.0, np.zeros((2, 3, 3)), np.zeros(2))

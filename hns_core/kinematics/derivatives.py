"""θ̇ and θ̈ from the smoothed angles: central differences, Savitzky–Golay, or a cubic smoothing spline.

One stage function per method, ``stage(x, dt, spec) -> Derivatives``; their records (name,
description, the options they read) are in :mod:`.methods`, the derivative methods' registry.

* ``"central"`` (default): 5-point stencils, 4th-order accurate (or 3-point, Winter's classic);
  3-point on the second frames, one-sided second-order formulas on the end frames.
* ``"savgol"``: Savitzky–Golay (scipy's ``savgol_filter``, ``mode="interp"``).
* ``"spline"``: a natural cubic smoothing spline (Reinsch's algorithm, O(n), no Python loop), λ
  given or by GCV; the same fit as :func:`scipy.interpolate.make_smoothing_spline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import linalg, signal

from .. import kernels
from ..errors import ProcessingError
from .auto import CONDITION_MAX, gcv_choose, lambda_grid, spectral_trace, windows

if TYPE_CHECKING:
    from .spec import ProcessingSpec

__all__ = ["Derivatives", "central_stage", "savgol_stage", "spline_stage", "central", "reinsch", "reinsch_gain",
           "spline_lambda_for", "spline_cutoff", "spline_derivatives", "SPLINE_REACH_PERIODS"]

#: How far the smoothing spline's end effects reach into the signal, in periods of its equivalent
#: cutoff (measured in bench/bench_differentiation.py, "edge reach"; docs/processing.md).
SPLINE_REACH_PERIODS = 0.5
_SPLINE_END_FRAMES = 4  # a natural cubic spline's end condition decays by 2 − √3 ≈ 0.27 per frame


@dataclass(frozen=True, eq=False)
class Derivatives:
    smoothed: np.ndarray  # θ as the method sees it (re-smoothed by savgol and spline)
    d1: np.ndarray
    d2: np.ndarray
    info: dict[str, Any]
    stencil: int  # frames at each end where the stencil or window is not centred
    reach_s: float  # how far a smoothing derivative's end effects reach (s)


def central_stage(x: np.ndarray, dt: float, spec: ProcessingSpec) -> Derivatives:
    """Central differences of ``spec.central_accuracy`` (5-point or 3-point stencils)."""
    d1, d2 = central(x, dt, spec.central_accuracy)
    info = {"method": "central", "accuracy": spec.central_accuracy,
            "stencil_frames": spec.central_accuracy + 1,
            "ends": ("3-point stencils on the second and second-to-last frames, " if spec.central_accuracy == 4
                     else "") + "one-sided second-order formulas on the first and last frames"}
    return Derivatives(x, d1, d2, info, spec.central_accuracy // 2, 0.0)


def savgol_stage(x: np.ndarray, dt: float, spec: ProcessingSpec) -> Derivatives:
    """Savitzky–Golay of ``spec.savgol_polyorder`` over ``spec.savgol_window_s`` (an odd number of frames)."""
    n = x.shape[0]
    p = spec.savgol_polyorder
    w = round(spec.savgol_window_s / dt)
    w = max(w + 1 - w % 2, p + 1 + p % 2)  # odd (centred on its frame), longer than the polynomial order
    if w > n:
        raise ProcessingError(f"the Savitzky–Golay window of {w} frames ({w * dt:.3g} s) is longer than the "
                              f"{n} frames of the clip", path=("processing", "savgol_window_s"),
                              expected=f"at most {n * dt:.3g} s")
    sm, d1, d2 = (signal.savgol_filter(x, w, p, deriv=d, delta=dt, axis=0, mode="interp") for d in (0, 1, 2))
    info = {"method": "savgol", "window_frames": w, "window_s": w * dt, "polyorder": p,
            "ends": "a polynomial fitted to the first and last window (scipy mode='interp')"}
    return Derivatives(sm, d1, d2, info, (w - 1) // 2, 0.0)


def central(x: np.ndarray, dt: float, accuracy: int) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
    if _central_kernel is not None and x.ndim == 2 and x.dtype == np.float64 and n >= 4:
        return _central_kernel(x, accuracy == 4 and n >= 5, 2 * dt, dt ** 2, 12 * dt, 12 * dt ** 2)
    d1 = np.empty_like(x)
    d2 = np.empty_like(x)
    d1[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
    d2[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    if accuracy == 4 and n >= 5:
        d1[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * dt)
        d2[2:-2] = (-x[4:] + 16 * x[3:-1] - 30 * x[2:-2] + 16 * x[1:-3] - x[:-4]) / (12 * dt ** 2)
    # one-sided, second-order accurate at the end frames
    d1[0] = (-3 * x[0] + 4 * x[1] - x[2]) / (2 * dt)
    d1[-1] = (3 * x[-1] - 4 * x[-2] + x[-3]) / (2 * dt)
    d2[0] = (2 * x[0] - 5 * x[1] + 4 * x[2] - x[3]) / dt ** 2
    d2[-1] = (2 * x[-1] - 5 * x[-2] + 4 * x[-3] - x[-4]) / dt ** 2
    return d1, d2


def _central_loops(x, five, two_dt, dt2, twelve_dt, twelve_dt2):  # pragma: no cover - compiled by numba
    """:func:`central` in one pass, each formula evaluated as the numpy expressions are (left to
    right, the same constants): the same numbers."""
    n, k = x.shape
    d1 = np.empty_like(x)
    d2 = np.empty_like(x)
    for j in range(k):
        for i in range(1, n - 1):
            if five and 2 <= i < n - 2:
                d1[i, j] = (((-x[i + 2, j]) + 8 * x[i + 1, j]) - 8 * x[i - 1, j] + x[i - 2, j]) / twelve_dt
                d2[i, j] = ((((-x[i + 2, j]) + 16 * x[i + 1, j]) - 30 * x[i, j]) + 16 * x[i - 1, j]
                            - x[i - 2, j]) / twelve_dt2
            else:
                d1[i, j] = (x[i + 1, j] - x[i - 1, j]) / two_dt
                d2[i, j] = ((x[i + 1, j] - 2 * x[i, j]) + x[i - 1, j]) / dt2
        d1[0, j] = ((-3 * x[0, j] + 4 * x[1, j]) - x[2, j]) / two_dt
        d1[n - 1, j] = ((3 * x[n - 1, j] - 4 * x[n - 2, j]) + x[n - 3, j]) / two_dt
        d2[0, j] = (((2 * x[0, j] - 5 * x[1, j]) + 4 * x[2, j]) - x[3, j]) / dt2
        d2[n - 1, j] = (((2 * x[n - 1, j] - 5 * x[n - 2, j]) + 4 * x[n - 3, j]) - x[n - 4, j]) / dt2
    return d1, d2


_central_kernel = kernels.jit(_central_loops)


# --- cubic smoothing spline (Reinsch) -----------------------------------------------------------

def _reinsch_matrix(n: int, h: float, lam: float) -> np.ndarray:
    """R + λ QᵀQ for n uniform knots (interior unknowns γ_1..γ_{n−2}), LAPACK upper banded (3, n−2)."""
    k = n - 2
    ab = np.zeros((3, k))
    # Q: n × (n−2), column i has 1/h, −2/h, 1/h at rows i, i+1, i+2. QᵀQ is pentadiagonal Toeplitz.
    ab[2] = 2 * h / 3 + lam * 6.0 / h ** 2
    ab[1, 1:] = h / 6 + lam * (-4.0) / h ** 2
    ab[0, 2:] = lam * 1.0 / h ** 2
    return ab


def reinsch(y: np.ndarray, h: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Natural cubic smoothing spline at uniform knots (Green & Silverman 1994, §2.3):
    (R + λQᵀQ) γ = Qᵀy, g = y − λQγ. Returns the fitted values g and second derivatives γ
    (zero at the end knots) for each column of y (n, k)."""
    n = y.shape[0]
    qty = (y[2:] - 2 * y[1:-1] + y[:-2]) / h
    gam_i = linalg.solveh_banded(_reinsch_matrix(n, h, lam), qty, check_finite=False)
    gam = np.zeros_like(y)
    gam[1:-1] = gam_i
    qg = np.zeros_like(y)  # Q γ
    qg[:-2] += gam_i / h
    qg[1:-1] -= 2 * gam_i / h
    qg[2:] += gam_i / h
    return y - lam * qg, gam


def reinsch_gain(lam: np.ndarray | float, h: float, omega: np.ndarray) -> np.ndarray:
    """Gain of the cubic smoothing spline at uniform knots away from the ends:
    1 / (1 + λ · 6 (2 sin(ω/2))⁴ / (h³ (4 + 2 cos ω)))."""
    s = (2.0 * np.sin(omega / 2.0)) ** 4 * 6.0 / (h ** 3 * (4.0 + 2.0 * np.cos(omega)))
    return 1.0 / (1.0 + np.multiply.outer(lam, s))


def spline_lambda_for(f_hz: float | np.ndarray, fs: float) -> np.ndarray:
    h = 1.0 / fs
    om = 2 * np.pi * np.asarray(f_hz) / fs
    s = (2.0 * np.sin(om / 2.0)) ** 4 * 6.0 / (h ** 3 * (4.0 + 2.0 * np.cos(om)))
    return (math.sqrt(2.0) - 1.0) / s


def spline_cutoff(lam: float, fs: float) -> float | None:
    """−3 dB frequency of the cubic smoothing spline with this λ (bisection on the monotone gain)."""
    h = 1.0 / fs
    om = np.linspace(0, np.pi, 4097)[1:]
    g = reinsch_gain(lam, h, om)
    below = np.flatnonzero(g <= 1 / math.sqrt(2))
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(om[0] * fs / (2 * np.pi))
    g0, g1 = g[i - 1], g[i]
    w = om[i - 1] + (om[i] - om[i - 1]) * (g0 - 1 / math.sqrt(2)) / (g0 - g1)
    return float(w * fs / (2 * np.pi))


def spline_derivatives(x: np.ndarray, dt: float, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The natural cubic smoothing spline through each column of x (n, k) at its own λ (k,): the
    fitted values, the first derivative (the spline's, at the knots) and the second (γ)."""
    g = np.empty_like(x)
    gam = np.empty_like(x)
    for j in range(x.shape[1]):
        g[:, j:j + 1], gam[:, j:j + 1] = reinsch(x[:, j:j + 1], dt, float(lam[j]))
    d1 = np.empty_like(x)
    d1[:-1] = (g[1:] - g[:-1]) / dt - dt * (2 * gam[:-1] + gam[1:]) / 6
    d1[-1] = (g[-1] - g[-2]) / dt + dt * (gam[-2] + 2 * gam[-1]) / 6
    return g, d1, gam


def spline_stage(x: np.ndarray, dt: float, spec: ProcessingSpec) -> Derivatives:
    """A natural cubic smoothing spline, λ given (``spec.spline_lambda``) or by GCV."""
    n = x.shape[0]
    fs = 1.0 / dt
    info: dict[str, Any] = {"method": "spline", "degree": 3, "kind": "natural cubic smoothing spline (Reinsch), "
                            "knots at every frame; the same fit as scipy.interpolate.make_smoothing_spline",
                            "ends": "natural: θ̈ = 0 at the first and last frame, so θ̈ is pulled toward 0 there"}
    if spec.spline_lambda == "gcv":
        grid = lambda_grid(lambda f: spline_lambda_for(f, fs), fs, CONDITION_MAX * dt ** 3 / 24.0)
        wins = windows(n, spec.auto_max_frames)
        trace = sum(spectral_trace(lambda lam_, om: reinsch_gain(lam_, dt, om), grid, w.stop - w.start)
                    for w in wins)

        def curve(lam_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rss = np.array([sum(((x[w] - reinsch(x[w], dt, v)[0]) ** 2).sum(axis=0) for w in wins) for v in lam_])
            return rss, trace[np.searchsorted(grid, lam_)]

        lam, gcv = gcv_choose(curve, grid, wins, "tr H from the smoother's gain at the DCT frequencies", x.shape[1])
        info["lambda_source"] = "gcv"
        info["gcv"] = gcv
    else:
        lam = np.full(x.shape[1], float(spec.spline_lambda))
        info["lambda_source"] = "given"
    g, d1, gam = spline_derivatives(x, dt, lam)
    fc = [spline_cutoff(float(v), fs) for v in lam]
    fc_min = min((f for f in fc if f is not None), default=fs / 2.0)
    info.update({"lambda": lam.tolist(), "lambda_unit": "s³", "equivalent_cutoff_hz": fc})
    return Derivatives(g, d1, gam, info, _SPLINE_END_FRAMES, SPLINE_REACH_PERIODS / fc_min)

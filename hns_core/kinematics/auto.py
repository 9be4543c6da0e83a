"""What the automatic choices share: the frames they look at, the search range, and the GCV minimiser.

GCV (generalized cross-validation, Craven & Wahba 1979) chooses a smoother's λ by minimising
N·RSS(λ) / (N − tr H(λ))² over a log-spaced grid of λ. The grid spans the λ whose −3 dB point is
at 0.45·fs down to fs/500, and stops where float64 stops being trustworthy (see
:data:`CONDITION_MAX`). Long recordings are looked at in a few evenly spaced windows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.linalg import _umath_linalg

try:  # numpy 2
    from numpy.linalg._linalg import _raise_linalgerror_singular
except ImportError:  # numpy 1.26
    from numpy.linalg.linalg import _raise_linalgerror_singular

from ..errors import ProcessingError

__all__ = ["AUTO_F_MIN", "AUTO_F_MAX", "CONDITION_MAX", "GIVEN_CONDITION_MAX", "GCV_STEP_LOG10", "windows",
           "lambda_grid", "gcv_choose", "spectral_trace", "stacked_solve", "coarse_indices"]

# Search ranges for the automatic choices, as fractions of the sample rate.
AUTO_F_MIN = 1.0 / 500.0
AUTO_F_MAX = 0.45
GCV_STEP_LOG10 = 0.25
#: The systems I + λDᵀD (and R + λQᵀQ) have condition numbers up to about λ·4^m. The GCV search stops
#: at λ·4^m = 1e13: there the Whittaker smoother's θ̈ (solved in the sine basis) is within 2e-5 of
#: exact rational arithmetic on 300 frames, while at λ = 1e15 it is off by 5 % (measured), and the
#: spline's banded solve loses about 1e-17·λ·4^m. This floors the equivalent cutoff the search can
#: reach at about 0.0068·fs for m = 4 (1.6 Hz at 240 fps) and 0.0019·fs for m = 3; "most smoothing"
#: in applied.filter.gcv.at_search_bound says when it was reached.
CONDITION_MAX = 1e13
#: A given λ may go further, up to λ·4^m = 1e16: beyond about 3e16 (order 3) and 6e16 (order 4) the
#: Cholesky factor of I + λDᵀD that the uncertainty's end rows come from loses positive definiteness in
#: float64 (its rows turned NaN, and the noise estimate "zero" on noisy data; a banded solve raised on
#: short clips), as the smoother's own θ̈ is already off by 5 % at λ = 1e15, order 4.
GIVEN_CONDITION_MAX = 1e16
_GCV_COARSE = 4  # the coarse pass of the GCV search takes every 4th λ (1 decade apart)
_AUTO_WINDOWS = 4


def stacked_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for float64 stacks of square matrices ``a`` (..., n, n) and of
    right-hand sides ``b`` (..., n, k): the very same LAPACK gesv call under the same error state
    (a singular matrix raises LinAlgError), without the wrapper's type checks, which cost more
    than the solves themselves at these sizes and run several times per request."""
    with np.errstate(call=_raise_linalgerror_singular, invalid="call", over="ignore", divide="ignore",
                     under="ignore"):
        return _umath_linalg.solve(a, b, signature="dd->d")


def coarse_indices(count: int, step: int) -> np.ndarray:
    """Every ``step``-th index of ``range(count)`` and the last: the coarse pass of a grid search."""
    idx = list(range(0, count, step))
    if idx[-1] != count - 1:
        idx.append(count - 1)
    return np.array(idx)


def windows(n: int, max_frames: int) -> list[slice]:
    """The frames the automatic choices look at: all of them, or evenly spaced windows."""
    if n <= max_frames:
        return [slice(0, n)]
    w = max_frames // _AUTO_WINDOWS
    starts = np.linspace(0, n - w, _AUTO_WINDOWS).astype(int)
    return [slice(int(s), int(s) + w) for s in starts]


def lambda_grid(lam_for: Callable[[float], Any], fs: float, lam_max: float) -> np.ndarray:
    """λ from the one with its −3 dB point at 0.45·fs down to fs/500, and at most lam_max."""
    lo = float(lam_for(AUTO_F_MAX * fs))
    hi = min(float(lam_for(AUTO_F_MIN * fs)), lam_max)
    count = math.ceil((math.log10(hi) - math.log10(lo)) / GCV_STEP_LOG10) + 1
    return np.logspace(math.log10(lo), math.log10(hi), count)


def spectral_trace(gain_fn: Callable[[Any, np.ndarray], np.ndarray], lam_grid: np.ndarray, n: int) -> np.ndarray:
    """tr(H) ≈ Σ_k gain(ω_k), ω_k = πk/n (the DCT frequencies): within about one of the exact
    trace for these smoothers (tested), negligible against n − tr(H)."""
    omega = np.pi * np.arange(n) / n
    return np.array([gain_fn(lam, omega).sum() for lam in lam_grid])


def gcv_choose(curve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], lam_grid: np.ndarray,
               wins: list[slice], trace_note: str, columns: int = 3) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimise GCV(λ) = N·RSS / (N − tr H)² per column over a log-spaced grid, refined by a
    parabola through the three points around the minimum (in log λ).

    ``curve(lam)`` gives RSS (len(lam), k) and tr H (len(lam),) summed over the windows. The
    grid is searched coarse to fine: every ``_GCV_COARSE``-th λ first, then every λ within
    ``_GCV_COARSE`` steps of each column's coarse minimum, so that about a third of the grid
    is evaluated; this finds the same minimum as the full grid wherever GCV(λ) has one basin
    at the coarse spacing (as on every benchmark case)."""
    L = lam_grid.size
    N = sum(w.stop - w.start for w in wins)
    k = columns
    rss = np.full((L, k), np.nan)
    tr = np.full(L, np.nan)

    def evaluate(indices: np.ndarray) -> None:
        todo = indices[np.isnan(tr[indices])]
        if todo.size:
            rss[todo], tr[todo] = curve(lam_grid[todo])

    coarse_at = coarse_indices(L, _GCV_COARSE)
    evaluate(coarse_at)
    coarse = coarse_at.tolist()
    # each column's coarse minimum of RSS/(N − tr H)², in plain floats (the same IEEE operations as
    # numpy's, elementwise; the first of equal values, as argmin)
    r_c, t_c = rss[coarse].tolist(), tr[coarse].tolist()
    den = [max(N - t, 1e-12) for t in t_c]
    fine = set()
    for j in range(k):
        v = [r[j] / (d * d) for r, d in zip(r_c, den)]
        c = coarse[v.index(min(v))] if not any(math.isnan(x) for x in v) else coarse[int(np.argmin(v))]
        fine.update(range(max(c - _GCV_COARSE, 0), min(c + _GCV_COARSE + 1, L)))
    evaluate(np.array(sorted(fine)))
    G = N * rss / np.maximum(N - tr, 1e-12)[:, None] ** 2
    loglam = np.log10(lam_grid)
    chosen = np.empty(k)
    at_bound: list[str | None] = []
    # np.nanargmin per column, for all columns at once (it is argmin with NaN read as +inf)
    best = np.argmin(np.where(np.isnan(G), np.inf, G), axis=0)
    for j in range(k):
        if np.isnan(G[:, j]).all():  # no finite GCV value: the data are not of a size float64 can smooth
            raise ProcessingError(f"the smoothing of column {j + 1} could not be chosen: its values are too large "
                                  "for the search", path=("processing", "filter"), expected="angles of physical size")
        i = int(best[j])
        if 0 < i < L - 1 and not np.isnan(G[i - 1:i + 2, j]).any():
            y0, y1, y2 = np.log(G[i - 1:i + 2, j])
            den = y0 - 2 * y1 + y2
            shift = 0.5 * (y0 - y2) / den if den > 0 else 0.0
            chosen[j] = 10 ** (loglam[i] + float(np.clip(shift, -1, 1)) * (loglam[1] - loglam[0]))
            at_bound.append(None)
        else:
            chosen[j] = lam_grid[i]
            at_bound.append("least smoothing" if i == 0 else "most smoothing")
    info = {"criterion": f"generalized cross-validation, N·RSS/(N − tr H)², {trace_note}",
            "frames_used": int(N), "windows": len(wins),
            "grid": f"{L} values of λ, log-spaced by {GCV_STEP_LOG10} decade, searched coarse to fine "
                    f"({int(np.count_nonzero(~np.isnan(tr)))} evaluated)"}
    info["at_search_bound"] = at_bound
    return chosen, info


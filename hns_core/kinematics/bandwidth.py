"""How much to smooth when the noise may be correlated: block cross-validation beside GCV.

Generalized cross-validation (GCV) chooses the Whittaker smoother's λ as if the noise were
white: each frame is predicted from its neighbours, one frame away. Correlated noise (marker
noise with a correlation time of tens of ms, soft-tissue wobble after a foot strike) is then
predictable from those neighbours, so GCV takes it for motion and keeps it; at motion-capture
rates it picked equivalent cutoffs of 15–40 Hz on such data where 3–6 Hz was right. This is the
known failure of cross-validation under positively correlated errors (Altman 1990, JASA 85:749;
Opsomer, Wang & Yang 2001, Stat. Sci. 16:134).

**Block cross-validation** (Chu & Marron 1991, Ann. Stat. 19:1906, "modified CV"; Burman, Chow &
Nolan 1994, Biometrika 81:351, "h-block CV") predicts each frame from the smoother fitted without
the block of ±h frames around it, so that noise correlated over less than h frames cannot help
the prediction, while the motion, smooth over the block, still can. For a penalised least-squares
smoother the deleted residuals of a block B are exactly (I − H_BB)⁻¹ r_B, r = y − ŷ (a direct
generalisation of the leave-one-out identity), so the prediction error of the middle frame is a
fixed filter of the residuals, c ∗ r, with c the middle row of (I − H_BB)⁻¹ built from the
smoother's impulse response. Away from the ends the criterion is then a weighted sum over the
spectrum of the data,

    V_h(λ) = Σ_k |C_λ(ω_k)|² · |1 − g_λ(ω_k)|² · |Y(ω_k)|²,   g_λ(ω) = 1 / (1 + λ (2 sin(ω/2))^(2m)),

computed from one FFT of the tapered m-th differences of each angle (a Tukey window with 15 %
cosine ramps: the ramps remove the jumps at the ends, whose leakage would otherwise swamp the
spectrum above the motion; the differences remove polynomial trends and flatten the motion's
steep spectrum), for a whole grid of λ at once.

Both criteria err on the side of too little smoothing, for different reasons: GCV when the noise
is correlated (it fits the correlated part), block CV when the motion curves within the block
(the block is bridged less well by a heavily smoothed fit, which makes heavy smoothing look worse
than it is; on short clips at video rates this moved the cutoff up by up to 40 %). So the smoothing
used is the larger λ of the two, per angle: with white noise that is nearly always GCV's (the
video-rate defaults are unchanged), with correlated noise block CV's.

Two diagnostics are reported; neither changes λ. When block CV smooths much more than GCV (a
cutoff lower by more than a factor 1.5, and θ̈ different by more than 10 % RMS), the residuals were
correlated over more than a frame, and a note says what GCV would have chosen. The choice is
repeated with the block doubled; if that moves the cutoff by more than a factor 1.5 and θ̈ by more
than 10 %, the motion and the artifacts are not separated by the block's time scale (the artifacts
stay correlated longer than the block, or the motion changes within it), and a note says that the
data do not let the method tell them apart, with the cutoff chosen. (The doubled block's choice is
not used: a block as long as the motion's period discards the motion, as ±150 ms does to 4 Hz.)

Pure functions of numpy arrays; no loop over frames.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np
from scipy import fft, linalg
from scipy.signal import windows as _sig_windows

from .. import kernels
from .auto import coarse_indices, stacked_solve

__all__ = [
    "TAPER_ALPHA",
    "block_frames",
    "difference_spectrum",
    "spectrum_period",
    "block_cv_curve",
    "minimise_curve",
    "choose",
    "equivalent_cutoff_hz",
]

#: Fraction of each window in the Tukey taper's cosine ramps (half of it at each end).
TAPER_ALPHA = 0.3

#: A window holds at least this many blocks; a longer block is shortened (and said so).
MIN_BLOCKS_PER_WINDOW = 8

#: Cutoff ratios above which the diagnostics speak (informational only; they never change λ) ...
CORRELATED_RATIO = 1.5
UNSTABLE_RATIO = 1.5
#: ... when the two smoothings' θ̈ also differ by more than this (RMS, relative to θ̈): a cutoff
#: that moves where the data hold next to nothing (noise-free clips) changes nothing worth a note.
UNSTABLE_THETA_DDOT = 0.1

_COARSE = 4  # the coarse pass takes every 4th λ of the grid


def equivalent_cutoff_hz(lam: float, fs: float, m: int) -> float | None:
    """−3 dB frequency (Hz) of the order-m Whittaker smoother with this λ away from the ends;
    None when it is above Nyquist."""
    arg = ((math.sqrt(2.0) - 1.0) / lam) ** (1.0 / (2 * m)) / 2.0
    return None if arg >= 1.0 else float(fs / np.pi * math.asin(arg))


def block_frames(block_s: float, fs: float, window_frames: int) -> tuple[int, bool]:
    """Frames h on each side of the predicted frame: the most whole frames within block_s,
    floor(block_s · fs) (with a part per million of slack, so that 0.05 s is 10 frames at 200 Hz
    however it rounds), at least 1, and at most what leaves MIN_BLOCKS_PER_WINDOW blocks in a
    window. Rounding down keeps the block near 0.1 s at video rates too (3 frames at 30 fps) instead
    of 0.17 s, which would hide motion of 3–4 Hz from the prediction. Returns (h, shortened)."""
    if block_s <= 0:
        return 0, False
    h = max(1, math.floor(block_s * fs * (1 + 1e-6)))
    h_max = max(1, (window_frames - 1) // (2 * MIN_BLOCKS_PER_WINDOW))
    return (h, False) if h <= h_max else (h_max, True)


def spectrum_period(window_frames: int, m: int) -> int:
    """nf, the period (frames) of the grid :func:`difference_spectrum` works on for windows of
    ``window_frames`` frames: the first fast FFT length ≥ the window's m-th differences."""
    return fft.next_fast_len(window_frames - m, real=True)


@lru_cache(maxsize=16)
def _taper(L: int) -> np.ndarray:
    w = _sig_windows.tukey(L, TAPER_ALPHA)[:, None]
    w.setflags(write=False)
    return w


def difference_spectrum(x: np.ndarray, m: int, windows: list[slice]) -> tuple[np.ndarray, np.ndarray]:
    """|FFT|² of the Tukey-tapered m-th differences of x (n, k), summed over the windows (all of
    one length L + m): ω_j = 2πj / nf, j = 0..nf//2, nf = the first fast FFT length ≥ L.
    Returns (ω, P) with P (nf//2 + 1, k)."""
    L = windows[0].stop - windows[0].start - m
    nf = spectrum_period(L + m, m)
    taper = _taper(L)
    P = np.zeros((nf // 2 + 1, x.shape[1]))
    for w in windows:
        X = fft.rfft(np.diff(x[w], n=m, axis=0) * taper, n=nf, axis=0)
        P += X.real ** 2 + X.imag ** 2
    return 2.0 * np.pi * np.arange(nf // 2 + 1) / nf, P


class _Spectrum:
    """What :func:`block_cv_curve` needs from ω and P, computed once for every λ and block.
    Blocks up to ``max_h`` frames; short lag ranges use a cosine table (a few matrix products),
    long ones FFTs (the same sums)."""

    _TABLE_MAX_LAGS = 64

    def __init__(self, omega: np.ndarray, P: np.ndarray, m: int, max_h: int) -> None:
        self.P = P
        self.omega = omega
        # what depends only on the frequencies (the FFT length), the order and the block: the same
        # for every request of a length, so it is kept (read-only) between requests
        self.nf, self.s, self.table, table_a = _frequency_tables(omega.tobytes(), m, max_h)
        if self.table is not None:
            self.table_a = table_a

    def theta_ddot_difference(self, lam_a: np.ndarray, lam_b: np.ndarray) -> np.ndarray:
        """RMS of the difference between the second differences of the signal smoothed with λ_a and
        with λ_b, relative to that of λ_a, per column (spectral estimate, away from the ends)."""
        s2 = (2.0 * np.sin(self.omega[1:] / 2.0)) ** 4  # second difference's power gain
        A = self.P[1:] * (s2 / self.s[1:])[:, None]  # spectrum of the second differences of the data
        ga = 1.0 / (1.0 + np.outer(self.s[1:], lam_a))
        gb = 1.0 / (1.0 + np.outer(self.s[1:], lam_b))
        num = ((ga - gb) ** 2 * A).sum(axis=0)
        den = (ga ** 2 * A).sum(axis=0)
        return np.sqrt(num / np.maximum(den, np.finfo(float).tiny))

    def curves(self, lam: np.ndarray, blocks: tuple[int, ...]) -> list[np.ndarray]:
        """V_h(λ) (len(lam), k) for each h of ``blocks``; the gain and its impulse response are shared."""
        lam = np.asarray(lam, dtype=float)
        g = 1.0 / (1.0 + lam[:, None] * self.s)  # (L, K)
        lags = 2 * max(blocks) + 1
        # impulse response h_0..h_2h: the inverse DFT of the gain over the nf-periodic grid
        if self.table is not None:
            impulse = g @ self.table_a[:, :lags]
        else:
            impulse = fft.irfft(g, n=self.nf, axis=1)[:, :lags]
        weight = g * g  # λ² s g², the residual's power gain on the spectrum P of the m-th differences
        weight *= self.s
        weight *= (lam * lam)[:, None]
        out = []
        for h in blocks:
            t = -impulse[:, :2 * h + 1]  # first column of I − H_BB
            t[:, 0] += 1.0
            u = _middle_column(t, h)  # (L, h+1)
            # C(ω) = u_0 + 2 Σ_l u_l cos lω
            u[:, 1:] *= 2.0
            if self.table is not None:
                C = u @ self.table[:, :h + 1].T
            else:
                z = np.zeros((lam.size, self.nf))
                z[:, :h + 1] = u
                C = fft.rfft(z, axis=1).real
            C *= C
            C *= weight
            out.append(C @ self.P)
        return out


@lru_cache(maxsize=64)
def _frequency_tables(omega_bytes: bytes, m: int, max_h: int
                      ) -> tuple[int, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """For :class:`_Spectrum`: the FFT length nf, s(ω) = (2 sin(ω/2))^(2m), and for short lag ranges
    the cosine table cos jω (K, 2 max_h + 1) and the same weighted for the inverse DFT."""
    omega = np.frombuffer(omega_bytes)
    K = omega.size
    nf = 2 * (K - 1) if omega[-1] >= np.pi * (1 - 1e-12) else 2 * K - 1  # the FFT length
    s = (2.0 * np.sin(omega / 2.0)) ** (2 * m)
    table = table_a = None
    if 2 * max_h + 1 <= _Spectrum._TABLE_MAX_LAGS:
        # inverse DFT of a real even sequence from its half spectrum: weights 1, 2, ..., 2 (, 1) / nf
        a = np.full(K, 2.0 / nf)
        a[0] = 1.0 / nf
        if nf % 2 == 0:
            a[-1] = 1.0 / nf
        # cos jω, j = 0..2 max_h, by the recurrence cos jω = 2 cos ω cos (j−1)ω − cos (j−2)ω
        # (a few ulp off over these few lags, and faster than np.cos on the outer product)
        T = np.empty((2 * max_h + 1, K))
        T[0] = 1.0
        if max_h:
            T[1] = np.cos(omega)
            if _cosine_rows is not None:
                _cosine_rows(T)
            else:
                c2 = 2.0 * T[1]
                for j in range(2, 2 * max_h + 1):
                    np.multiply(c2, T[j - 1], out=T[j])
                    T[j] -= T[j - 2]
        table = T.T  # (K, 2 max_h + 1)
        table_a = table * a[:, None]
    for x in (s, table, table_a):
        if x is not None:
            x.setflags(write=False)
    return nf, s, table, table_a


def _cosine_rows_loops(T):  # pragma: no cover - compiled by numba
    """Rows 2.. of the cosine table by the recurrence, each element as numpy computes it:
    (2 cos ω · T[j−1]) − T[j−2]."""
    for j in range(2, T.shape[0]):
        for i in range(T.shape[1]):
            T[j, i] = (2.0 * T[1, i]) * T[j - 1, i] - T[j - 2, i]


_cosine_rows = kernels.jit(_cosine_rows_loops)

_FOLDED_MAX = 32  # up to this many unknowns a batched dense solve is faster than Levinson per λ


@lru_cache(maxsize=64)
def _fold_index(h: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices into a row t_0..t_2h (and a zero at 2h + 1) of the folded matrix's two terms:
    t_|i−l| and, for l > 0, t_(i+l)."""
    i = np.arange(h + 1)
    near = np.abs(i[:, None] - i[None, :])
    far = i[:, None] + i[None, :]
    far[:, 0] = 2 * h + 1
    for a in (near, far):
        a.setflags(write=False)
    return near, far


def _middle_column(t: np.ndarray, h: int) -> np.ndarray:
    """u_l = c_(h+l), l = 0..h, of c = T⁻¹ e_h for each symmetric Toeplitz T of size 2h+1 whose
    first column is a row of t (L, 2h+1). c is symmetric about h, so the system folds into h + 1
    equations, M_il = t_|i−l| + [l > 0] t_(i+l), solved in one batch while small; larger ones by
    Levinson's recursion (scipy.linalg.solve_toeplitz), one λ at a time."""
    if h + 1 <= _FOLDED_MAX:
        near, far = _fold_index(h)
        padded = np.concatenate([t, np.zeros((t.shape[0], 1))], axis=1)  # column 2h+1: a zero
        M = padded[:, near] + padded[:, far]
        rhs = np.zeros((t.shape[0], h + 1, 1))
        rhs[:, 0, 0] = 1.0
        return stacked_solve(M, rhs)[:, :, 0]
    e = np.zeros(2 * h + 1)
    e[h] = 1.0
    return np.stack([linalg.solve_toeplitz(row, e, check_finite=False)[h:] for row in t])


def block_cv_curve(omega: np.ndarray, P: np.ndarray, lam: np.ndarray, m: int, h: int) -> np.ndarray:
    """V_h(λ) (len(lam), k): the mean squared error of predicting each frame from the smoother
    fitted without the ±h frames around it, from the spectrum P of the m-th differences
    (:func:`difference_spectrum`). h = 0 is leave-one-out cross-validation.

    With s(ω) = (2 sin(ω/2))^(2m) the m-th difference's power gain and g = 1/(1 + λs) the
    smoother's gain, the residual's spectrum is (λ s g)² |Y|² = λ² s g² P; the deleted residual
    multiplies it by |C(ω)|², C the transfer function of c = (I − H_BB)⁻¹ e_h. H_BB is the
    (2h+1)² Toeplitz block of the hat matrix, from the impulse response h_j = (1/nf) Σ g(ω_k)
    cos(jω_k) over the whole nf-periodic grid (exact for the periodic smoother, whose impulse
    response has decayed long before nf/2 frames on the λ that matter)."""
    return _Spectrum(omega, P, m, h).curves(lam, (h,))[0]


def _parabola(v0: float, v1: float, v2: float) -> float:
    """The offset (−1..1 steps) of the vertex of the parabola through log v at three equally
    spaced points; 0 where it opens down."""
    y0, y1, y2 = math.log(v0), math.log(v1), math.log(v2)
    den = y0 - 2 * y1 + y2
    return min(max(0.5 * (y0 - y2) / den, -1.0), 1.0) if den > 0 else 0.0


def minimise_curve(curve, grid: np.ndarray, k: int, *,
                   known: tuple[np.ndarray, np.ndarray] | None = None,
                   floor: np.ndarray | None = None) -> tuple[np.ndarray, list[str | None]]:
    """Minimise curve(λ) → (len(λ), k) per column over a log-spaced grid (λ increasing): every 4th
    λ (and the last) first; then, around the vertex of the parabola through each column's coarse
    minimum and its two coarse neighbours (in log λ), the 5 nearest grid points; then a parabola
    through the three points around the minimum. ``known`` = (indices, values) already evaluated.
    A column whose 5 points and the step beyond all lie at or below ``floor`` (per column) is not
    refined: its coarse minimum is returned, since only whether it exceeds the floor matters.
    Returns λ (k,) and, per column, None or the search bound reached ("least smoothing", "most
    smoothing"). (Plain Python on the few values: cheaper than numpy calls on arrays this small.)"""
    L = grid.size
    g = grid.tolist()
    vals: dict[int, list[float]] = {}
    if known is not None:
        vals.update(zip(np.asarray(known[0]).tolist(), np.asarray(known[1]).tolist()))

    def evaluate(idx: list[int]) -> None:
        todo = [i for i in idx if i not in vals]
        if todo:
            vals.update(zip(todo, curve(grid[todo]).tolist()))

    coarse = sorted(set(range(0, L, _COARSE)) | {L - 1})
    evaluate(coarse)
    fine: set[int] = set()
    for col in range(k):
        v = [vals[i][col] for i in coarse]
        ic = min(range(len(v)), key=v.__getitem__)
        centre = float(coarse[ic])
        if 0 < ic < len(v) - 1 and min(v[ic - 1:ic + 2]) > 0:
            centre += _parabola(*v[ic - 1:ic + 2]) * (coarse[ic + 1] - coarse[ic])
        c = int(round(centre))
        if floor is not None and c + 3 < L and g[c + 3] <= floor[col]:
            continue
        fine.update(range(max(c - 2, 0), min(c + 3, L)))
    evaluate(sorted(fine))
    step = math.log10(g[1] / g[0]) if L > 1 else 0.0
    lam = np.empty(k)
    bound: list[str | None] = []
    for col in range(k):
        i = min(vals, key=lambda j: vals[j][col])
        trio = (vals.get(i - 1), vals[i], vals.get(i + 1))
        if 0 < i < L - 1 and trio[0] is not None and trio[2] is not None and min(t[col] for t in trio) > 0:
            lam[col] = 10 ** (math.log10(g[i]) + _parabola(*(t[col] for t in trio)) * step)
            bound.append(None)
        else:
            lam[col] = g[i]
            bound.append(None if 0 < i < L - 1 else ("least smoothing" if i == 0 else "most smoothing"))
    return lam, bound


def choose(x: np.ndarray, fs: float, m: int, grid: np.ndarray, windows: list[slice], block_s: float,
           gcv_lambda: np.ndarray, gcv_bound: list[str | None], *, names: tuple[str, ...] | None = None,
           what: str = "θ") -> tuple[np.ndarray, dict[str, Any], list[str]]:
    """The smoothing per angle: the larger λ of GCV's (given) and block cross-validation's.

    x: (n, k) uniform samples; fs: their rate (Hz); m: the Whittaker order; grid: the λ searched
    (log-spaced, increasing); windows: the frames looked at (equal-length slices); block_s: the
    block's half-width (s); gcv_lambda, gcv_bound: GCV's choice and whether it hit a search bound.
    Returns λ (k,), a JSON-serialisable record of everything chosen, and plain-language notes."""
    k = x.shape[1]
    names = names or tuple(f"angle {j + 1}" for j in range(k))
    window_frames = windows[0].stop - windows[0].start
    h, shortened = block_frames(block_s, fs, window_frames)
    # The curves see the smoother as periodic over nf frames, so a block is shorter than nf:
    # 2h + 1 = nf makes I − H_BB singular (heavy smoothing passes the mean alone, 1/nf in every
    # entry of H_BB) and a longer block wraps round onto itself. Only the doubled block, a
    # diagnostic, reaches that (on clips of 2m + 2 .. 2m + 3 frames): it is kept to ±(nf − 2)/2
    # frames at most (the block itself, at most ±max(1, (window − 1)/16) frames, always is).
    h2 = min(2 * h if h else 1, (spectrum_period(window_frames, m) - 2) // 2)
    spectrum = _Spectrum(*difference_spectrum(x, m, windows), m, h2)
    gcv_lambda = np.asarray(gcv_lambda, dtype=float)
    # Block CV can only add smoothing to GCV's choice, so it is searched from one step below the
    # smallest of GCV's λ up. The coarse pass (every 4th λ, one decade apart, and the last) serves
    # both blocks; the doubled block, a diagnostic, is searched on it alone.
    start = min(max(int(np.searchsorted(grid, gcv_lambda.min())) - 1, 0), max(grid.size - 3, 0))
    sub = grid[start:]
    thin = np.arange(0, sub.size, _COARSE)
    coarse = coarse_indices(sub.size, _COARSE)
    V, V2 = spectrum.curves(sub[coarse], (h, h2))
    lam_b, bound_b = minimise_curve(lambda v: spectrum.curves(v, (h,))[0], sub, k, known=(coarse, V),
                                    floor=gcv_lambda)
    lam_2, _ = minimise_curve(None, sub[thin], k, known=(np.arange(thin.size), V2[:thin.size]))
    if start:  # the lower end of this search is GCV's choice, not a bound of the grid
        bound_b = [None if b == "least smoothing" else b for b in bound_b]
    lam = np.maximum(gcv_lambda, lam_b)
    by_block = lam_b > gcv_lambda
    lam_doubled = np.maximum(gcv_lambda, lam_2)

    def fc(v: np.ndarray) -> list[float | None]:
        return [equivalent_cutoff_hz(float(u), fs, m) for u in v]

    def ratio(a: float | None, b: float | None) -> float:
        a = fs / 2 if a is None else a
        b = fs / 2 if b is None else b
        return max(a, b) / min(a, b)

    fc_final, fc_gcv, fc_block, fc_doubled = fc(lam), fc(gcv_lambda), fc(lam_b), fc(lam_doubled)
    # θ̈ changes, computed only where a cutoff moved enough to ask (most clips: nowhere)
    far_gcv = [bool(by_block[j] and ratio(fc_gcv[j], fc_final[j]) > CORRELATED_RATIO) for j in range(k)]
    far_doubled = [ratio(fc_final[j], fc_doubled[j]) > UNSTABLE_RATIO for j in range(k)]
    kept = spectrum.theta_ddot_difference(lam, gcv_lambda) if any(far_gcv) else np.zeros(k)
    moved = spectrum.theta_ddot_difference(lam, lam_doubled) if any(far_doubled) else np.zeros(k)
    correlated = [bool(far_gcv[j] and kept[j] > UNSTABLE_THETA_DDOT) for j in range(k)]
    unstable = [bool(far_doubled[j] and moved[j] > UNSTABLE_THETA_DDOT) for j in range(k)]
    bound = [bound_b[j] if by_block[j] else gcv_bound[j] for j in range(k)]
    info: dict[str, Any] = {
        "rule": "per angle the larger λ (more smoothing) of GCV and block cross-validation",
        "criterion": "block cross-validation: each frame predicted from the smoother fitted without the "
                     f"±{h} frames around it, deleted residuals (I − H_BB)⁻¹ r_B; mean squared prediction "
                     "error from the spectrum of the Tukey-tapered m-th differences",
        "block_s": block_s, "block_frames_each_side": h, "block_seconds_each_side": h / fs,
        "block_shortened": shortened, "taper": f"Tukey, α = {TAPER_ALPHA:g}",
        "frames_used": int(sum(w.stop - w.start for w in windows)), "windows": len(windows),
        "decided_by": ["block_cv" if b else "gcv" for b in by_block],
        "gcv_lambda": gcv_lambda.tolist(), "gcv_equivalent_cutoff_hz": fc_gcv,
        "gcv_theta_ddot_change": [float(v) if far_gcv[j] else None for j, v in enumerate(kept)],
        "block_cv_lambda": lam_b.tolist(), "block_cv_equivalent_cutoff_hz": fc_block,
        "block_cv_at_search_bound": bound_b,
        "block_cv_searched": f"{sub.size} λ of the grid from {sub[0]:.6g} (one step below GCV's smallest λ: "
                             "block CV can only add smoothing) up, coarse to fine",
        "doubled_block_frames_each_side": h2, "doubled_block_equivalent_cutoff_hz": fc_doubled,
        "doubled_block_theta_ddot_change": [float(v) if far_doubled[j] else None for j, v in enumerate(moved)],
        "correlated_residuals": correlated, "not_separated": unstable,
        "at_search_bound": bound,
    }
    notes: list[str] = []

    def hz(v: float | None) -> str:
        return "above Nyquist" if v is None else f"{v:.3g} Hz"

    if any(correlated):
        which = [j for j in range(k) if correlated[j]]
        notes.append(f"the noise in {what} of {', '.join(names[j] for j in which)} is correlated over more than one "
                     "frame (coloured noise or artifacts such as soft-tissue wobble): GCV, which assumes white "
                     f"noise, would have kept it (equivalent cutoffs {', '.join(hz(fc_gcv[j]) for j in which)}, "
                     f"θ̈ different by {', '.join(f'{100 * kept[j]:.0f} %' for j in which)} RMS); block "
                     f"cross-validation (±{h / fs * 1e3:.3g} ms) chose {', '.join(hz(fc_final[j]) for j in which)}")
    if any(unstable):
        which = [j for j in range(k) if unstable[j]]
        notes.append(f"the data do not let the smoothing tell motion from artifact in {what} of "
                     f"{', '.join(names[j] for j in which)}: doubling the cross-validation block "
                     f"(±{h2 / fs * 1e3:.3g} ms) moves the cutoff from "
                     f"{', '.join(hz(fc_final[j]) for j in which)} (chosen) to "
                     f"{', '.join(hz(fc_doubled[j]) for j in which)}, which changes θ̈ by "
                     f"{', '.join(f'{100 * moved[j]:.0f} %' for j in which)} (RMS); give whittaker_lambda or a "
                     "Butterworth cutoff_hz if the motion's band is known")
    if shortened:
        notes.append(f"the cross-validation block of ±{block_s:g} s was shortened to ±{h} frames: the clip "
                     f"({window_frames} frames per window) is too short for {MIN_BLOCKS_PER_WINDOW} blocks")
    return lam, info, notes

"""The measurement noise of one angle: a spectrum model fitted to the smoother's residual.

What the data show of the noise. The smoother removes what it takes for noise, so the residual
r = y − ŷ at the chosen smoothing is the noise seen through the smoother's complement: away from
the ends its spectrum is |1 − G(ω)|² S(ω), G the smoothing's transfer function and S the noise
spectrum (plus the motion's own leakage, small above the cutoff where the smoothing was chosen to
cut). Above the cutoff the residual shows S nearly as it is; below it |1 − G|² falls as ω^(4m) and
the residual shows next to nothing, while the forces' noise comes mostly from just below and
around the cutoff (θ̈'s noise gain is ω⁴|G|²). So the noise below the cutoff cannot be read off
the residual: it needs a model of how a noise spectrum may continue, fitted where it is seen.

The model. S(ω) = w + v·A(ω): a white part w plus at most one coloured part of variance v whose
shape A is one of

* a first-order autoregressive process, the sampled Ornstein–Uhlenbeck process (exponential
  autocorrelation e^(−|τ|/T)): correlated marker reconstruction noise, tracking that follows a
  marker with a lag;
* a second-order autoregressive process, the sampled damped oscillator driven by white noise
  (autocorrelation a damped cosine): soft-tissue wobble after impacts, camera or mount vibration;

with its corner frequency between the smoothing's cutoff and 0.45·fs (the oscillator's natural
frequency between twice the cutoff and 0.45·fs: a resonance nearer the cutoff sits where the residual
barely shows it) and, for the oscillator, a damping ratio of 0.1 to 0.6. The three kinds of measurement error at
motion-capture and video rates (jitter, correlated marker noise, wobble) are each one of these.
The corner frequency is bounded below by the cutoff on purpose: noise correlated over longer
than the cutoff's period has its spectrum under the motion's and cannot be told from motion by
any analysis of one recording; such noise is the smoothing part's business (the smoothing criteria
then disagree), not the noise part's.

The fit. The residual's periodogram (Tukey-tapered, averaged over the windows the smoothing
looked at) in bins of 1/8 octave from the cutoff to Nyquist, each bin at least 8 ordinates;
the model's expected periodogram |1 − G|²·S in the same bins; Whittle's likelihood (a gamma
deviance with the bins' degrees of freedom) maximised by iteratively reweighted least squares:
first white noise alone, then white plus each candidate shape (all in one batch), and the best
candidate is kept only when it lowers the deviance by more than the BIC penalty for its two
extra parameters. A recording whose band above the cutoff holds fewer than
:data:`MIN_BAND_ORDINATES` ordinates is too short to tell correlation from chance: its noise is
taken as white (with a note).

Pure numpy; one FFT per window (all angles), and a few small matrix operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.signal import windows as _sig_windows

from .. import kernels

__all__ = ["NoiseSpectrum", "fit_residual", "fit_residuals", "white", "MIN_BAND_ORDINATES", "periodograms",
           "TAPER_ALPHA", "unit_shape"]

#: Fewer ordinates above the cutoff than this: the correlation cannot be estimated (white assumed).
MIN_BAND_ORDINATES = 48
#: Bins: 1/8 octave wide, at least this many ordinates.
BIN_OCTAVE = 1.0 / 8.0
BIN_MIN_ORDINATES = 8
#: Tukey taper of the residual windows (the cosine ramps' share of the window).
TAPER_ALPHA = 0.2
#: The candidate shapes: corners (natural frequencies) from the cutoff to this share of fs ...
CORNER_MAX = 0.45
CORNERS = 16
#: ... the oscillators' natural frequencies from this multiple of the cutoff (a resonance nearer the cutoff
#: would sit where the residual barely shows it, and below the cutoff it is taken for motion) ...
OSCILLATOR_MIN = 2.0
#: ... and their damping ratios.
DAMPINGS = (0.1, 0.2, 0.35, 0.6)
_IRLS = 6


@dataclass(frozen=True)
class NoiseSpectrum:
    """S(ω) = white + level·A(ω) (rad² per unit of normalised frequency: the variance is
    white + level), ω in rad per frame; A has unit variance.

    kind: "white", "ar1" (first-order autoregressive, corner ``corner_hz``) or "ar2" (damped
    oscillator of natural frequency ``corner_hz`` and damping ratio ``damping``).
    basis: how it was obtained, for the echo."""

    fs: float
    white: float
    kind: str = "white"
    level: float = 0.0
    corner_hz: float | None = None
    damping: float | None = None
    basis: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def variance(self) -> float:
        return self.white + self.level

    def __call__(self, omega: np.ndarray, shape: np.ndarray | None = None) -> np.ndarray:
        """S(ω); ``shape``: the coloured part's :meth:`unit_shape` at ω where the caller has it already (the
        same numbers: it is the array this would compute)."""
        S = np.full(np.shape(omega), self.white, dtype=float)
        if self.kind != "white" and self.level > 0:
            S += self.level * (self.unit_shape(omega) if shape is None else shape)
        return S

    def unit_shape(self, omega: np.ndarray) -> np.ndarray:
        """The coloured part's unit-variance shape A(ω) (:func:`unit_shape`)."""
        return unit_shape(self.kind, self.corner_hz / self.fs, self.damping, omega)

    @property
    def shape_key(self) -> tuple | None:
        """What A(ω) depends on (None for white noise): spectra with the same key have the same shape."""
        if self.kind == "white" or self.level <= 0:
            return None
        return self.kind, self.corner_hz / self.fs, self.damping

    def ar_coefficients(self) -> tuple[float, float, float]:
        """(a1, a2, σ²) of the coloured part as x_t = a1 x_(t−1) + a2 x_(t−2) + σ η_t, unit variance."""
        w0 = 2.0 * math.pi * self.corner_hz / self.fs
        if self.kind == "ar1":
            phi = math.exp(-w0)
            return phi, 0.0, 1.0 - phi * phi
        a1, a2 = _ar2(w0, float(self.damping))
        return a1, a2, _ar2_innovation(a1, a2)

    def scaled(self, factor: float) -> NoiseSpectrum:
        """The same shape with its variance multiplied by ``factor``."""
        return NoiseSpectrum(self.fs, self.white * factor, self.kind, self.level * factor, self.corner_hz,
                             self.damping, self.basis)

    def describe(self) -> dict[str, Any]:
        """The echo: sd (rad), the white and coloured parts and their shape, and how it was found."""
        d: dict[str, Any] = {"sd_rad": math.sqrt(max(self.variance, 0.0)), "model": self.kind,
                             "white_sd_rad": math.sqrt(max(self.white, 0.0))}
        if self.kind != "white":
            d["coloured_sd_rad"] = math.sqrt(max(self.level, 0.0))
            if self.kind == "ar1":
                d["corner_hz"] = self.corner_hz
                d["correlation_time_s"] = 1.0 / (2.0 * math.pi * self.corner_hz)
            else:
                d["natural_frequency_hz"] = self.corner_hz
                d["damping_ratio"] = self.damping
        return {**d, **self.basis}


def white(sd: float, fs: float, basis: dict[str, Any]) -> NoiseSpectrum:
    """White noise of standard deviation ``sd`` (rad)."""
    return NoiseSpectrum(fs, float(sd) ** 2, basis=basis)


def unit_shape(kind: str, f_rel: float, damping: float | None, omega: np.ndarray) -> np.ndarray:
    """The unit-variance spectrum of an AR(1) of corner f_rel·fs, or of the sampled damped
    oscillator of natural frequency f_rel·fs and damping ratio ``damping`` (AR(2))."""
    w0 = 2.0 * np.pi * f_rel
    c1 = np.cos(omega)
    if kind == "ar1":
        phi = math.exp(-w0)
        return (1.0 - phi * phi) / (1.0 - 2.0 * phi * c1 + phi * phi)
    a1, a2 = _ar2(w0, float(damping))
    c2 = np.cos(2.0 * omega)
    # |1 − a1 e^(−iω) − a2 e^(−2iω)|² = 1 + a1² + a2² − 2a1(1 − a2) cos ω − 2 a2 cos 2ω
    den = 1.0 + a1 * a1 + a2 * a2 - 2.0 * a1 * (1.0 - a2) * c1 - 2.0 * a2 * c2
    return _ar2_innovation(a1, a2) / den


def _ar2(w0: float, zeta: float) -> tuple[float, float]:
    """AR(2) coefficients of the sampled damped oscillator: poles exp(−ζω0 ± iω0√(1 − ζ²))."""
    r = math.exp(-zeta * w0)
    return 2.0 * r * math.cos(w0 * math.sqrt(1.0 - zeta * zeta)), -r * r


def _ar2_innovation(a1: float, a2: float) -> float:
    """The innovation variance that gives the AR(2) process unit variance."""
    return (1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1) / (1.0 - a2)


# --------------------------------------------------------------------------------------------
# The periodogram of the residual

@lru_cache(maxsize=16)
def _taper(L: int) -> tuple[np.ndarray, float, float]:
    w = _sig_windows.tukey(L, TAPER_ALPHA)
    w.setflags(write=False)
    s2 = float((w * w).sum())
    return w, s2, s2 * s2 / (L * float((w ** 4).sum()))


def periodograms(r: np.ndarray, windows: list[slice]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The Tukey-tapered periodograms of the columns of r (n, k) averaged over the windows (all of
    one length L), normalised so that white noise of variance σ² gives σ²; and the real parts of the
    cross-periodograms of the pairs a < b of columns, in the order of :func:`_pairs` (what the coherence
    reads). Returns ω (K,), P (K, k), the window-averaged Re X_a X_b* (pairs, K) and the degrees of
    freedom of each ordinate."""
    L = windows[0].stop - windows[0].start
    taper, s2, eff = _taper(L)
    k = r.shape[1]
    K = L // 2 + 1
    ia, ib = _pairs(k)
    P = np.zeros((K, k))
    C = np.zeros((ia.size, K))
    tapered = np.empty((L, k))
    for w in windows:
        seg = r[w]
        if _taper_kernel is not None and k >= 2 and seg.flags.c_contiguous:
            _taper_kernel(seg, taper, tapered)  # numpy's column means and products, bit for bit, in one pass
        else:
            np.multiply(seg - seg.mean(axis=0), taper[:, None], out=tapered)
        X = np.fft.rfft(tapered, axis=0)
        P += X.real ** 2 + X.imag ** 2
        XT = X.T
        # the pairs' complex products as rows (numpy's complex multiply, the same numbers as in the (K, k, k)
        # outer product this replaced), their real parts summed
        C += (XT[ia] * np.conj(XT[ib])).real
    P /= s2 * len(windows)
    C *= 1.0 / (s2 * len(windows))  # what numpy's complex division by the real s2·windows does to a real part
    return _frequencies(L), P, C, 2.0 * len(windows) * eff


def _taper_loops(seg, taper, out):  # pragma: no cover - compiled by numba
    """(seg − its column means) · taper into out (L, k ≥ 2), as :func:`periodograms`' numpy code makes it: each
    column's sum row by row in order from +0 (numpy's sum over the first axis of a C-ordered array of two or more
    columns; a single column it sums pairwise, so :func:`periodograms` leaves k = 1 to numpy), divided by L, then
    the difference and the product: the same numbers bit for bit (tests/core/test_kernels.py), where numpy's mean
    over the short rows of a (L, 3) array took ~12 µs."""
    L, k = seg.shape
    mean = np.zeros(k)
    for i in range(L):
        for j in range(k):
            mean[j] += seg[i, j]
    for j in range(k):
        mean[j] /= L
    for i in range(L):
        for j in range(k):
            out[i, j] = (seg[i, j] - mean[j]) * taper[i]


_taper_kernel = kernels.jit(_taper_loops)


@lru_cache(maxsize=8)
def _pairs(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The column pairs a < b (row-major: (0, 1), (0, 2), .., (1, 2), ..) as two index arrays (read-only)."""
    ia, ib = np.triu_indices(k, 1)
    ia.setflags(write=False)
    ib.setflags(write=False)
    return ia, ib


@lru_cache(maxsize=16)
def _frequencies(L: int) -> np.ndarray:
    """The periodogram's ω (rad per frame) for windows of L frames, read-only and kept: the smoothers' transfer
    terms on it are then made once per grid (:func:`hns_core.uncertainty.operators._on_grid`), not per angle."""
    omega = 2.0 * np.pi * np.arange(L // 2 + 1) / L
    omega.setflags(write=False)
    return omega


@lru_cache(maxsize=256)
def _bins(k0: int, K: int) -> np.ndarray:
    """Bin edges from ordinate k0 to K (exclusive): 1/8 octave, at least BIN_MIN_ORDINATES each (read-only,
    kept: a recording's angles and its next requests mostly share their bands)."""
    edges = [k0]
    step = 2.0 ** BIN_OCTAVE
    while edges[-1] < K:
        edges.append(min(max(edges[-1] + BIN_MIN_ORDINATES, int(edges[-1] * step)), K))
    if len(edges) > 2 and edges[-1] - edges[-2] < BIN_MIN_ORDINATES // 2:
        edges.pop(-2)
    out = np.asarray(edges)
    out.setflags(write=False)
    return out


def fit_residual(P: np.ndarray, omega: np.ndarray, dof: float, transfer2: np.ndarray, fs: float, f_lo_hz: float,
                 L: int, *, allow_colour: bool = True) -> NoiseSpectrum:
    """Fit S = white (+ one coloured shape) to one column's residual periodogram P (K,) at ω (K,),
    its ordinates' degrees of freedom ``dof``, the residual's power transfer |1 − G|² at ω
    (``transfer2``), over the band from ``f_lo_hz`` (the smoothing's cutoff) to Nyquist. ``L``: the
    windows' length. ``allow_colour``: False fits white noise only."""
    return fit_residuals(P[:, None], omega, dof, transfer2[:, None], fs, np.array([f_lo_hz]), L,
                         allow_colour=allow_colour)[0]


def fit_residuals(P: np.ndarray, omega: np.ndarray, dof: float, transfer2: np.ndarray, fs: float,
                  f_lo_hz: np.ndarray, L: int, *, allow_colour: bool = True) -> list[NoiseSpectrum]:
    """:func:`fit_residual` for the k columns of P (K, k) at once, each with its own transfer (K, k) and
    band (from ``f_lo_hz[j]``). The candidates' expected periodogram in a bin is the bin's mean transfer
    times the shape at the bin's transfer-weighted mean frequency (the shapes vary little over a bin)."""
    K, k = P.shape
    k1 = K - 1 if L % 2 == 0 else K  # the Nyquist ordinate (even L) has half the degrees of freedom: left out
    cols: list[tuple[dict[str, Any], np.ndarray | None]] = []
    for j in range(k):
        k0 = max(1, int(math.ceil(f_lo_hz[j] / fs * L - 1e-9)))
        n_band = max(0, k1 - k0)
        basis: dict[str, Any] = {"band_hz": [k0 * fs / L, (k1 - 1) * fs / L] if n_band else None,
                                 "band_ordinates": int(n_band), "ordinate_dof": dof}
        cols.append((basis, None if n_band < 2 else _bins(k0, k1)))
    # each column's bins (mean periodogram, mean transfer, degrees of freedom, transfer-weighted frequency) in a
    # row of one array, padded (a padded bin has ν = 0) to the most bins of any column
    widths = [0 if edges is None else edges.size - 1 for _, edges in cols]
    bins = np.empty((4, k, max(widths)))
    bins[:] = _BIN_PADS
    if _bins_kernel is not None:
        # every column in one compiled pass (numpy's sums, bit for bit), where numpy made a dozen calls per column
        edges, offsets = _column_edges(tuple(None if e is None else (int(e[0]), int(e[-1])) for _, e in cols))
        counts = _bins_kernel(P, transfer2, omega, edges, offsets, dof, bins).tolist()
    else:
        counts = [0] * k
        for j, (_, edges) in enumerate(cols):
            if edges is None:
                continue
            k0 = int(edges[0])
            cnt = np.diff(edges).astype(float)
            starts = edges[:-1] - k0
            T = transfer2[k0:k1, j]
            Pb = np.add.reduceat(P[k0:k1, j], starts) / cnt
            Tsum = np.add.reduceat(T, starts)
            Tb = Tsum / cnt
            wb = np.add.reduceat(T * omega[k0:k1], starts) / np.maximum(Tsum, np.finfo(float).tiny)
            ok = (Tb > 0) & (Pb > 0)
            m = int(ok.sum())
            bins[0, j, :m], bins[1, j, :m], bins[2, j, :m], bins[3, j, :m] = Pb[ok], Tb[ok], cnt[ok] * dof, wb[ok]
            counts[j] = m
    out: list[NoiseSpectrum | None] = [None] * k
    live = [j for j in range(k) if counts[j]]
    for j in range(k):
        basis, edges = cols[j]
        if edges is None:
            out[j] = NoiseSpectrum(fs, 0.0, basis={**basis, "estimate": "none: no ordinates above the cutoff"})
        elif not counts[j]:
            out[j] = NoiseSpectrum(fs, 0.0, basis={**basis, "estimate": "zero: the residual is zero"})
    if not live:
        return out  # type: ignore[return-value]
    B = max(counts[j] for j in live)
    Pb, Tb, nu, wb = bins if len(live) == k else bins[:, live]  # (live, ≥ B) each; the fits read B bins
    f_lo_rel = np.array([f_lo_hz[j] / fs for j in live])
    if _fit_kernel is not None:
        # the white fit, the candidates' shapes, their IRLS and every deviance in one compiled pass
        f, f2 = _candidate_corners(f_lo_rel)
        C = CORNERS * (1 + len(DAMPINGS))
        s0, d0 = np.empty(len(live)), np.empty(len(live))
        a, b, dev = (np.empty((len(live), C)) for _ in range(3))
        _fit_kernel(Pb, Tb, nu, wb, B, 2.0 * np.pi * f, 2.0 * np.pi * f2, np.asarray(DAMPINGS, dtype=float), _IRLS,
                    s0, d0, a, b, dev)
        names = _CandidateNames(f, f2)
    else:
        Pb, Tb, nu, wb = (np.ascontiguousarray(x[:, :B]) for x in (Pb, Tb, nu, wb))
        # white noise alone: the gamma GLM with identity link, by IRLS (a padded bin has ν = 0)
        s0 = (nu * Pb * Tb).sum(1) / (nu * Tb * Tb).sum(1)
        for _ in range(3):
            wt = nu / (s0[:, None] * Tb) ** 2
            s0 = (wt * Tb * Pb).sum(1) / (wt * Tb * Tb).sum(1)
        d0 = _deviance(Pb, s0[:, None] * Tb, nu)
        # white plus each candidate shape (k, C), all at once
        A, names = _candidate_shapes(f_lo_rel, wb)  # (k, B, C)
        X1 = A * Tb[:, :, None]
        a, b, mu = (_irls_kernel(Pb, Tb, nu, X1, s0, _IRLS) if _irls_kernel is not None else
                    _irls(Pb, Tb, nu, X1, s0))
        dev = _deviance(Pb[:, :, None], mu, nu[:, :, None])
    best = np.argmin(dev, axis=1).tolist()  # each column's best candidate (np.argmin of its row)
    nu_sums = nu[:, :B].sum(axis=1).tolist()  # each row's pairwise sum, as nu[i, :B].sum()
    for i, j in enumerate(live):
        basis = cols[j][0]
        n_band = basis["band_ordinates"]
        basis = {**basis, "bins": counts[j], "white_deviance": float(d0[i])}
        if not allow_colour or n_band < MIN_BAND_ORDINATES:
            why = (f"too short to estimate the correlation: fewer than {MIN_BAND_ORDINATES} periodogram "
                   "ordinates above the cutoff") if allow_colour else "white noise only"
            out[j] = NoiseSpectrum(fs, float(s0[i]), basis={**basis, "estimate": "white", "why": why})
            continue
        c = best[i]
        penalty = 2.0 * math.log(nu_sums[i] / 2.0)  # BIC for the coloured part's variance and shape
        basis.update({"coloured_deviance": float(dev[i, c]), "bic_penalty": penalty})
        if d0[i] - dev[i, c] <= penalty or b[i, c] <= 0:
            out[j] = NoiseSpectrum(fs, float(s0[i]), basis={**basis, "estimate": "white",
                                   "why": "a coloured part did not fit the residual better than white noise by "
                                          "more than the BIC penalty"})
            continue
        kind, f_rel, z = names[c]
        out[j] = NoiseSpectrum(fs, float(a[i, c]), kind, float(b[i, c]), float(f_rel[i]) * fs, z,
                               basis={**basis, "estimate": "white plus " + ("first-order autoregressive noise"
                                                                            if kind == "ar1" else
                                                                            "a damped oscillation")})
    return out  # type: ignore[return-value]


def _pairwise_run_loops(a, b, m):  # pragma: no cover - compiled by numba
    """a[b] + ... + a[b + m − 1] for m ≤ 128 as numpy's pairwise summation adds such a run (the leaves of
    :func:`_pairwise_loops`): −0 plus each in turn below 8 values, else eight partial sums."""
    if m < 8:
        res = -0.0
        for i in range(b, b + m):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[b], a[b + 1], a[b + 2], a[b + 3]
    r4, r5, r6, r7 = a[b + 4], a[b + 5], a[b + 6], a[b + 7]
    i = 8
    while i < m - (m % 8):
        r0 += a[b + i]
        r1 += a[b + i + 1]
        r2 += a[b + i + 2]
        r3 += a[b + i + 3]
        r4 += a[b + i + 4]
        r5 += a[b + i + 5]
        r6 += a[b + i + 6]
        r7 += a[b + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < m:
        res += a[b + i]
        i += 1
    return res


_pairwise_run = kernels.jit(_pairwise_run_loops)


def _pairwise_loops(a, lo, n):  # pragma: no cover - compiled by numba
    """a[lo] + ... + a[lo + n − 1] as numpy's pairwise summation adds a run of values (−0 plus each in turn
    below 8 values, eight partial sums up to 128, beyond that the sum of the two halves' sums, the first half a
    multiple of 8 long), so the same number bit for bit (tests/core/test_kernels.py): np.sum is +0 plus it,
    np.add.reduceat's sum of a segment its first value plus the rest's. A run of up to 128 values (a fit's bins)
    directly (:func:`_pairwise_run_loops`); a longer one's halving by an explicit stack (a recursive kernel
    cannot be cached), made only then."""
    if n <= 128:
        return _pairwise_run(a, lo, n)
    los = np.empty(64, np.int64)
    ns = np.empty(64, np.int64)
    stage = np.zeros(64, np.int64)
    part = np.empty(64)
    sp = 0
    los[0], ns[0] = lo, n
    ret = 0.0
    while sp >= 0:
        b, m = los[sp], ns[sp]
        if m <= 128:
            ret = _pairwise_run(a, b, m)
            sp -= 1
            continue
        half = m // 2
        half -= half % 8
        if stage[sp] == 0:  # first the left half
            stage[sp] = 1
            sp += 1
            los[sp], ns[sp], stage[sp] = b, half, 0
        elif stage[sp] == 1:  # the left half's sum returned: then the right half
            part[sp] = ret
            stage[sp] = 2
            sp += 1
            los[sp], ns[sp], stage[sp] = b + half, m - half, 0
        else:  # both returned
            ret = part[sp] + ret
            sp -= 1
    return ret


_pairwise = kernels.jit(_pairwise_loops)


def coherence_sums(transfer2: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(pairs, 4) for each pair a < b of the k columns of the residuals' periodograms P (K, k) and the real parts
    of their cross periodograms X (pairs, K) (:func:`periodograms`), in the pairs' order: the band's count (both
    residual transfers ``transfer2`` ≥ 0.5, ω = 0 left out), Σ X[pair, ·], Σ P[·, a] and Σ P[·, b] over it. Every
    pair in one compiled pass, where numpy made a dozen calls per pair; without the compiled kernels numpy's
    sums, the same bit for bit."""
    k = P.shape[1]
    sums = np.empty((k * (k - 1) // 2, 4))
    if _coherence_kernel is not None:
        _coherence_kernel(transfer2, P, X, sums)
        return sums
    pair = 0
    for a in range(k):
        for b in range(a + 1, k):
            band = (transfer2[:, a] >= 0.5) & (transfer2[:, b] >= 0.5)
            band[0] = False
            sums[pair] = (band.sum(), X[pair, band].sum(), P[band, a].sum(), P[band, b].sum())
            pair += 1
    return sums


def _coherence_loops(transfer2, P, X, out):  # pragma: no cover - compiled by numba
    """:func:`coherence_sums` (for :func:`hns_core.uncertainty.noise._estimate`'s coherence) for each pair
    a < b of the k columns, in the pairs' order: the band (both residual transfers ≥ 0.5, ω = 0 left out), its
    count, Σ X[pair, ·] (the cross periodogram's real part), Σ P[·, a] and Σ P[·, b] over it, into out (pairs, 4);
    the sums numpy's (:func:`_pairwise_loops` on the band's values in order), bit for bit."""
    K, k = P.shape
    xr = np.empty(K)
    pa = np.empty(K)
    pb = np.empty(K)
    row = 0
    for a in range(k):
        for b in range(a + 1, k):
            m = 0
            for i in range(1, K):
                if transfer2[i, a] >= 0.5 and transfer2[i, b] >= 0.5:
                    xr[m] = X[row, i]
                    pa[m] = P[i, a]
                    pb[m] = P[i, b]
                    m += 1
            out[row, 0] = m
            out[row, 1] = 0.0 + _pairwise(xr, 0, m)  # np.sum: +0 plus the pairwise sum
            out[row, 2] = 0.0 + _pairwise(pa, 0, m)
            out[row, 3] = 0.0 + _pairwise(pb, 0, m)
            row += 1


_coherence_kernel = kernels.jit(_coherence_loops)


#: A padded bin: mean periodogram and transfer 1, no degrees of freedom, frequency π/2 (any finite shape).
_BIN_PADS = np.array([1.0, 1.0, 0.0, np.pi / 2])[:, None, None]


def _bin_loops(P, T, omega, col, edges, dof, out, row):  # pragma: no cover - compiled by numba
    """:func:`fit_residuals`' bins of column ``col`` (numpy's expressions: np.add.reduceat's sums, which are
    the first value plus the pairwise sum of the rest, then the divisions): the mean periodogram, the mean
    transfer, the degrees of freedom and the transfer-weighted mean frequency of each bin between ``edges``
    whose mean periodogram and transfer are positive, into out[0..3, row, :m]; returns m."""
    tiny = np.finfo(np.float64).tiny
    nb = edges.shape[0] - 1
    w = edges[nb] - edges[0]
    p = np.empty(w)
    t = np.empty(w)
    tw = np.empty(w)
    for u in range(w):
        i = edges[0] + u
        p[u] = P[i, col]
        t[u] = T[i, col]
        tw[u] = T[i, col] * omega[i]
    m = 0
    for e in range(nb):
        lo = edges[e] - edges[0]
        n = edges[e + 1] - edges[e]
        c = float(n)
        ps = p[lo] + _pairwise(p, lo + 1, n - 1)
        ts = t[lo] + _pairwise(t, lo + 1, n - 1)
        ws = tw[lo] + _pairwise(tw, lo + 1, n - 1)
        pb = ps / c
        tb = ts / c
        if tb > 0 and pb > 0:
            out[0, row, m] = pb
            out[1, row, m] = tb
            out[2, row, m] = c * dof
            out[3, row, m] = ws / max(ts, tiny)
            m += 1
    return m


_bin_kernel = kernels.jit(_bin_loops)


def _bins_loops(P, T, omega, edges, offsets, dof, out):  # pragma: no cover - compiled by numba
    """:func:`_bin_loops` for every column: column j's bin edges are edges[offsets[j]:offsets[j + 1]] (none when
    fewer than two: no bins), its bins into out[:, j]; returns each column's count of bins (k,)."""
    k = offsets.shape[0] - 1
    counts = np.zeros(k, np.int64)
    for col in range(k):
        lo = offsets[col]
        hi = offsets[col + 1]
        if hi - lo >= 2:
            counts[col] = _bin_kernel(P, T, omega, col, edges[lo:hi], dof, out, col)
    return counts


_bins_kernel = kernels.jit(_bins_loops)


@lru_cache(maxsize=256)
def _column_edges(bands: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Every column's :func:`_bins` edges end to end and where each column's start (k + 1,), for ``bands``: per
    column (first ordinate, end) or None (no bins). Read-only, kept like :func:`_bins`."""
    parts = [np.zeros(0, dtype=np.int64) if b is None else _bins(*b) for b in bands]
    edges = np.concatenate(parts).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum([p.size for p in parts])]).astype(np.int64)
    edges.setflags(write=False)
    offsets.setflags(write=False)
    return edges, offsets


#: The candidates' corners' steps from f_lo to CORNER_MAX, in shares of the log range (read-only).
_CORNER_STEPS = np.linspace(0.0, 1.0, CORNERS)
_CORNER_STEPS.setflags(write=False)


def _candidate_corners(f_lo_rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, CORNERS) the AR(1) candidates' corners, geometric from each column's f_lo to CORNER_MAX, and the
    oscillators' natural frequencies, from OSCILLATOR_MIN·f_lo (shares of fs)."""
    u = _CORNER_STEPS
    lo = np.minimum(np.maximum(f_lo_rel, 1e-6), CORNER_MAX)
    f = lo[:, None] * (CORNER_MAX / lo[:, None]) ** u[None, :]  # (k, C1) geometric from f_lo to CORNER_MAX
    lo2 = np.minimum(OSCILLATOR_MIN * lo, CORNER_MAX)
    f2 = lo2[:, None] * (CORNER_MAX / lo2[:, None]) ** u[None, :]  # the oscillators' natural frequencies
    return f, f2


class _CandidateNames:
    """:func:`_candidate_names`' entries made only when asked for (a fit reads one per column, of 80)."""

    def __init__(self, f: np.ndarray, f2: np.ndarray) -> None:
        self.f, self.f2 = f, f2

    def __getitem__(self, c: int) -> tuple:
        if c < CORNERS:
            return "ar1", self.f[:, c], None
        return "ar2", self.f2[:, c % CORNERS], DAMPINGS[c // CORNERS - 1]


def _candidate_names(f: np.ndarray, f2: np.ndarray) -> list:
    """The candidates' (kind, corner (k,), damping), in the order of :func:`_candidate_shapes`' last axis."""
    names: list = [("ar1", f[:, i], None) for i in range(CORNERS)]
    for z in DAMPINGS:
        names += [("ar2", f2[:, i], z) for i in range(CORNERS)]
    return names


def _candidate_shapes(f_lo_rel: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, list]:
    """The candidates' unit-variance spectra at ω (k, B): (k, B, C), C = CORNERS·(1 + len(DAMPINGS)),
    corners from each column's f_lo to CORNER_MAX (shares of fs); and their (kind, corner (k,), damping)."""
    f, f2 = _candidate_corners(f_lo_rel)
    w0 = 2.0 * np.pi * f
    w2 = 2.0 * np.pi * f2
    c1 = np.cos(omega)[:, :, None]  # (k, B, 1)
    c2 = np.cos(2.0 * omega)[:, :, None]
    phi = np.exp(-w0)[:, None, :]
    shapes = [(1.0 - phi * phi) / (1.0 - 2.0 * phi * c1 + phi * phi)]
    names: list = [("ar1", f[:, i], None) for i in range(CORNERS)]
    for z in DAMPINGS:
        r = np.exp(-z * w2)
        a1 = (2.0 * r * np.cos(w2 * math.sqrt(1.0 - z * z)))[:, None, :]
        a2 = (-r * r)[:, None, :]
        den = 1.0 + a1 * a1 + a2 * a2 - 2.0 * a1 * (1.0 - a2) * c1 - 2.0 * a2 * c2
        shapes.append((1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1) / (1.0 - a2) / den)
        names += [("ar2", f2[:, i], z) for i in range(CORNERS)]
    return np.concatenate(shapes, axis=2), names


def _deviance(P: np.ndarray, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Whittle's deviance of binned periodogram values P against their expectations mu, summed over the
    bins (axis 1): a bin of ν degrees of freedom is μ·χ²_ν/ν, so −2 log-likelihood is
    Σ ν (P/μ − log(P/μ) − 1) + const."""
    x = P / mu
    return (nu * (x - np.log(x) - 1.0)).sum(axis=1)


def _irls(Pb: np.ndarray, Tb: np.ndarray, nu: np.ndarray, X1: np.ndarray, s0: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """White plus each candidate shape, all at once: the white (a) and coloured (b) parts (k, C) of the
    gamma GLM with identity link by _IRLS steps from the white fit s0, and the fitted means (k, B, C)."""
    a = np.repeat(s0[:, None], X1.shape[2], axis=1)  # white part
    b = np.zeros_like(a)  # coloured part
    mu = a[:, None, :] * Tb[:, :, None]
    for _ in range(_IRLS):
        wt = nu[:, :, None] / (mu * mu)
        g00 = (wt * Tb[:, :, None] ** 2).sum(1)
        g01 = (wt * Tb[:, :, None] * X1).sum(1)
        g11 = (wt * X1 * X1).sum(1)
        h0 = (wt * Tb[:, :, None] * Pb[:, :, None]).sum(1)
        h1 = (wt * X1 * Pb[:, :, None]).sum(1)
        det = g00 * g11 - g01 * g01
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(det > 0, (g11 * h0 - g01 * h1) / det, h0 / g00)
            b = np.where(det > 0, (g00 * h1 - g01 * h0) / det, 0.0)
        # a negative part is refitted as the other part alone
        neg_b = ~(b > 0)
        a = np.where(neg_b, h0 / g00, a)
        b = np.where(neg_b, 0.0, b)
        neg_a = a < 0
        a = np.where(neg_a, 0.0, a)
        b = np.where(neg_a, np.maximum(h1 / np.maximum(g11, np.finfo(float).tiny), 0.0), b)
        mu = np.maximum(a[:, None, :] * Tb[:, :, None] + b[:, None, :] * X1, np.finfo(float).tiny)
    return a, b, mu


def _irls_steps_loops(P, T, nu, X, mu, ai, steps, tiny):  # pragma: no cover - compiled by numba
    """One column's IRLS (:func:`_irls`'s expressions, each sum over the bins in their order) from the white
    part ``ai``: the white and coloured parts, the fitted means left in ``mu`` (B,). P, T, nu, X: the bins'
    power, transfer, degrees of freedom and candidate shape (B,). Shared by :func:`_irls_loops` and
    :func:`_fit_loops`."""
    B = T.shape[0]
    bi = 0.0
    for j in range(B):
        mu[j] = ai * T[j]
    for _ in range(steps):
        g00 = g01 = g11 = h0 = h1 = 0.0
        for j in range(B):
            wt = nu[j] / (mu[j] * mu[j])
            t = T[j]
            x = X[j]
            g00 += wt * (t * t)
            g01 += wt * t * x
            g11 += wt * x * x
            h0 += wt * t * P[j]
            h1 += wt * x * P[j]
        det = g00 * g11 - g01 * g01
        if det > 0:
            ai = (g11 * h0 - g01 * h1) / det
            bi = (g00 * h1 - g01 * h0) / det
        else:
            ai = h0 / g00
            bi = 0.0
        if not (bi > 0):
            ai = h0 / g00
            bi = 0.0
        if ai < 0:
            ai = 0.0
            bi = max(h1 / max(g11, tiny), 0.0)
        for j in range(B):
            mu[j] = max(ai * T[j] + bi * X[j], tiny)
    return ai, bi


_irls_steps = kernels.jit(_irls_steps_loops)


def _irls_loops(Pb, Tb, nu, X1, s0, steps):  # pragma: no cover - compiled by numba
    """:func:`_irls`'s arithmetic, candidate by candidate: the same expressions in numpy's order (each sum
    over the bins in their order, as numpy reduces a middle axis), so the same numbers bit for bit
    (tests/core/test_kernels.py). The deviance stays numpy's: its vectorised log may round a last bit
    otherwise."""
    k, B, C = X1.shape
    tiny = np.finfo(np.float64).tiny
    a = np.empty((k, C))
    b = np.empty((k, C))
    mu = np.empty((k, B, C))
    for i in range(k):
        for c in range(C):
            a[i, c], b[i, c] = _irls_steps(Pb[i], Tb[i], nu[i], X1[i, :, c], mu[i, :, c], s0[i], steps, tiny)
    return a, b, mu


_irls_kernel = kernels.jit(_irls_loops)


def _fit_loops(Pb, Tb, nu, wb, B, w0, w2, dampings, steps, s0, d0, a, b, dev):  # pragma: no cover - numba
    """:func:`fit_residuals`' arithmetic from the bins on, per column and candidate: the white fit (its IRLS
    and deviance), each candidate's unit-variance shape at the bins' frequencies (:func:`_candidate_shapes`'
    formulas: AR(1) of corner w0, the damped oscillators of natural frequency w2 and each damping), its IRLS
    (:func:`_irls_steps_loops`' steps and expressions) and deviance; into s0, d0 (k,) and a, b, dev (k, C).
    The candidates run side by side (the innermost loop is over them, which the compiler vectorises: the IRLS
    is mostly one division per bin and candidate; the refit's choices are selects, so that loop vectorises
    too), each one's sums still over the bins in their order, so each candidate's numbers are
    :func:`_irls_steps_loops`' bit for bit (tests/core/test_kernels.py). What is the same for every candidate
    is made once: the first step's weights (every candidate starts from the white fit's means), and the
    logarithms of a column of fitted means that an earlier candidate has already (the candidates refitted as
    white noise alone mostly end with the same means; the same numbers, so the same deviance). Each step's
    means are made where its sums read them. The transcendental functions are the compiler's, which may round
    a last bit otherwise than numpy's vectorised ones (≤ 1e-15 relative, tests/core/test_kernels.py).
    Pb, Tb, nu, wb (k, ≥ B): the first B bins are read."""
    k = Pb.shape[0]
    C1 = w0.shape[1]
    nd = dampings.shape[0]
    C = C1 * (1 + nd)
    tiny = np.finfo(np.float64).tiny
    X = np.empty((B, C))
    mu = np.empty((B, C))
    lg = np.zeros((B, C))
    dup = np.empty(C, np.bool_)
    c1 = np.empty(B)
    c2 = np.empty(B)
    ai = np.empty(C)
    bi = np.empty(C)
    g00 = np.empty(C)
    g01 = np.empty(C)
    g11 = np.empty(C)
    h0 = np.empty(C)
    h1 = np.empty(C)
    dv = np.empty(C)
    for i in range(k):
        n0 = 0.0
        d = 0.0
        for j in range(B):
            n0 += nu[i, j] * Pb[i, j] * Tb[i, j]
            d += nu[i, j] * Tb[i, j] * Tb[i, j]
        s = n0 / d
        for _ in range(3):
            n0 = 0.0
            d = 0.0
            for j in range(B):
                m = s * Tb[i, j]
                wt = nu[i, j] / (m * m)
                n0 += wt * Tb[i, j] * Pb[i, j]
                d += wt * Tb[i, j] * Tb[i, j]
            s = n0 / d
        s0[i] = s
        dv0 = 0.0
        for j in range(B):
            x = Pb[i, j] / (s * Tb[i, j])
            dv0 += nu[i, j] * (x - np.log(x) - 1.0)
        d0[i] = dv0
        for j in range(B):
            c1[j] = np.cos(wb[i, j])
            c2[j] = np.cos(2.0 * wb[i, j])
        # every candidate's shape times the transfer, X[j, c]
        for c in range(C):
            if c < C1:
                phi = np.exp(-w0[i, c])
                for j in range(B):
                    X[j, c] = (1.0 - phi * phi) / (1.0 - 2.0 * phi * c1[j] + phi * phi) * Tb[i, j]
            else:
                z = dampings[c // C1 - 1]
                w = w2[i, c % C1]
                r = np.exp(-z * w)
                a1 = 2.0 * r * np.cos(w * np.sqrt(1.0 - z * z))
                a2 = -r * r
                g = (1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1) / (1.0 - a2)
                for j in range(B):
                    den = 1.0 + a1 * a1 + a2 * a2 - 2.0 * a1 * (1.0 - a2) * c1[j] - 2.0 * a2 * c2[j]
                    X[j, c] = g / den * Tb[i, j]
        # the IRLS of every candidate from the white fit (_irls_steps_loops, candidate by candidate)
        for c in range(C):
            ai[c] = s
            bi[c] = 0.0
        for step in range(steps):
            if step == 0:
                # from the white fit: every candidate's mean s·T, its weights, g00 and h0 the same for all
                q00 = 0.0
                r0 = 0.0
                for c in range(C):
                    g01[c] = 0.0
                    g11[c] = 0.0
                    h1[c] = 0.0
                for j in range(B):
                    t = Tb[i, j]
                    p = Pb[i, j]
                    m = s * t
                    wt = nu[i, j] / (m * m)
                    q00 += wt * (t * t)
                    r0 += wt * t * p
                    wtt = wt * t
                    for c in range(C):
                        x = X[j, c]
                        wx = wt * x
                        g01[c] += wtt * x
                        g11[c] += wx * x
                        h1[c] += wx * p
                for c in range(C):
                    g00[c] = q00
                    h0[c] = r0
            else:
                for c in range(C):
                    g00[c] = 0.0
                    g01[c] = 0.0
                    g11[c] = 0.0
                    h0[c] = 0.0
                    h1[c] = 0.0
                for j in range(B):
                    t = Tb[i, j]
                    p = Pb[i, j]
                    n = nu[i, j]
                    tt = t * t
                    for c in range(C):
                        x = X[j, c]
                        v = ai[c] * t + bi[c] * x
                        m = tiny if tiny > v else v
                        wt = n / (m * m)
                        g00[c] += wt * tt
                        g01[c] += wt * t * x
                        g11[c] += wt * x * x
                        h0[c] += wt * t * p
                        h1[c] += wt * x * p
            for c in range(C):
                q00 = g00[c]
                q01 = g01[c]
                q11 = g11[c]
                r0 = h0[c]
                r1 = h1[c]
                det = q00 * q11 - q01 * q01
                pos = det > 0
                aw = r0 / q00
                aa = (q11 * r0 - q01 * r1) / det
                bb = (q00 * r1 - q01 * r0) / det
                aa = aa if pos else aw
                bb = bb if pos else 0.0
                white = not (bb > 0)
                aa = aw if white else aa
                bb = 0.0 if white else bb
                gm = tiny if tiny > q11 else q11
                bn = r1 / gm
                bn = 0.0 if 0.0 > bn else bn
                neg = aa < 0
                ai[c] = 0.0 if neg else aa
                bi[c] = bn if neg else bb
        for j in range(B):
            t = Tb[i, j]
            if steps == 0:
                for c in range(C):
                    mu[j, c] = s * t
            else:
                for c in range(C):
                    v = ai[c] * t + bi[c] * X[j, c]
                    mu[j, c] = tiny if tiny > v else v
        # each candidate's deviance, its sum over the bins in their order; the candidates refitted as white noise
        # alone mostly end with the same means: a candidate whose means are the first such one's (rep) takes that
        # one's logarithms (the same numbers), so each distinct column's logarithms are taken once
        rep = -1
        for c in range(C):
            dup[c] = False
            if bi[c] == 0.0:
                if rep < 0:
                    rep = c
                else:
                    same = True
                    for j in range(B):
                        if not (mu[j, c] == mu[j, rep]):
                            same = False
                            break
                    dup[c] = same
        for j in range(B):  # mu becomes P / mu, the ratio x
            p = Pb[i, j]
            for c in range(C):
                mu[j, c] = p / mu[j, c]
        for c in range(C):
            if not dup[c]:
                for j in range(B):
                    lg[j, c] = np.log(mu[j, c])
        for c in range(C):
            dv[c] = 0.0
        for j in range(B):
            n = nu[i, j]
            for c in range(C):
                dv[c] += n * (mu[j, c] - lg[j, c] - 1.0)
        for c in range(C):
            if dup[c]:
                dv[c] = dv[rep]
        for c in range(C):
            a[i, c] = ai[c]
            b[i, c] = bi[c]
            dev[i, c] = dv[c]


_fit_kernel = kernels.jit(_fit_loops)


def warm_up() -> None:
    """Compile (or load) the coherence's, bins' and fits' kernels (:func:`hns_core.uncertainty.warm_up` calls it)."""
    if _coherence_kernel is not None:
        _coherence_kernel(np.ones((4, 3)), np.ones((4, 3)), np.ones((3, 4)), np.empty((3, 4)))
    if _taper_kernel is not None:
        seg = np.ones((6, 3))
        _taper_kernel(seg[1:5], _taper(4)[0], np.empty((4, 3)))
        _taper_kernel(np.ones((4, 2))[0:4], _taper(4)[0], np.empty((4, 2)))
    if _bins_kernel is not None:
        edges, offsets = _column_edges(((1, 5), None, (1, 3)))
        _bins_kernel(np.ones((6, 3)), np.ones((6, 3)), _frequencies(10), edges, offsets, 2.0, np.empty((4, 3, 2)))
    if _fit_kernel is not None:
        P = np.ones((1, 4))
        w = np.full((1, 4), 1.0)
        C = CORNERS * (1 + len(DAMPINGS))
        _fit_kernel(P, P, P, w, 4, np.ones((1, CORNERS)), np.ones((1, CORNERS)), np.asarray(DAMPINGS, dtype=float),
                    _IRLS, np.empty(1), np.empty(1), np.empty((1, C)), np.empty((1, C)), np.empty((1, C)))

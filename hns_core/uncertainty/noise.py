"""The noise part: the measurement noise of θ (and of the base) through the processing and the dynamics.

Each error source is one channel's measurement noise (an angle, a given derivative, a coordinate
of the base) with its spectrum (:mod:`.spectra`, estimated from the smoother's residual or stated in
the request) and the processing's linear map of it (:mod:`.operators`). Per frame, the errors of the
state z = (θ1..3, θ̇1..3, θ̈1..3, b̈x, b̈y) have a covariance Σ(t): constant away from the ends, the
operators' exact rows within their reach of an end, scaled by the noise's local level
(:func:`local_level`). The forces' error is dF = C(t) dz with C(t) = [∂F/∂θ, ∂F/∂θ̇, M(θ), ∂F/∂a]
(:func:`hns_core.equations.linearisation_from`), so Var(F_i(t)) = C_i(t) Σ(t) C_i(t)ᵀ, and the joint
moments' the same with the rows of T⁻ᵀC.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import fft, signal

from .. import kernels
from ..kinematics.auto import windows as auto_windows
from ..kinematics.timebase import ANGLE_NAMES
from .operators import (
    ChannelOperator,
    base_operator,
    derivative_operator,
    end_block,
    end_covariance,
    end_residual_variance,
    identity_operator,
    integration_grid,
    interior_covariance,
    residual_profile,
    theta_operator,
)
from .spectra import NoiseSpectrum, coherence_sums, fit_residuals, periodograms, white

__all__ = ["Source", "NoisePart", "STATE", "noise_sources", "local_level", "with_moment_rows"]

#: The state whose errors the noise part propagates, in the order of the columns of C(t).
STATE = tuple([f"theta{j}" for j in (1, 2, 3)] + [f"theta{j}_dot" for j in (1, 2, 3)]
              + [f"theta{j}_ddot" for j in (1, 2, 3)] + ["base_x_ddot", "base_y_ddot"])
BASE_NAMES = ("base x", "base y")
#: The local level's pre-test: the share of the residual power's variation that a stationary noise would
#: not explain, below which the level is constant and above which it is used in full.
LEVEL_TEST = (0.4, 0.7)
#: The local level (a multiple of the mean) is at most this: a burst of wobble reaches about 10.
LEVEL_MAX = 50.0
#: Longer recordings test whether the level varies on this many of their frames (evenly spaced windows).
LEVEL_TEST_FRAMES = 100_000
#: Frames whose residual variance is below this share of the interior's do not show the level.
LEVEL_VISIBLE = 0.5
#: The local level's batch convolves an expected profile's end deviations in its FFT (one more transform row)
#: when their direct convolution would take more than this many multiply-adds per transform frame.
PROFILE_FFT_WORK = 16
#: Coherence between two angles' residuals below this many standard errors is taken as none.
COHERENCE_Z = 2.5


def _state_index(channel: int, output: int) -> int | None:
    if channel < 3:
        return (channel, 3 + channel, 6 + channel)[output]
    return 9 + channel - 3 if output == 2 else None


@dataclass(eq=False)
class Source:
    """One error source: a channel's noise of the given spectrum through the operator ``op``.

    level: (n,) multiplier of its variance per frame (the noise's local level), or None (1).
    residual: the smoother's residual it was estimated from, for the cross-angle coherence."""

    name: str
    channel: int
    op: ChannelOperator
    spectrum: NoiseSpectrum
    level: np.ndarray | None = None
    echo: dict[str, Any] = field(default_factory=dict)

    @property
    def silent(self) -> bool:
        return self.spectrum.variance <= 0


def _cutoffs(T0: np.ndarray, omega: np.ndarray, fs: float) -> np.ndarray:
    """(k,) the −3 dB frequencies (Hz) of the smoothing transfers T0 (len(ω), k) on ω, one per column; Nyquist
    where a transfer never falls there."""
    g = np.abs(T0)
    below = g <= 1.0 / math.sqrt(2.0)
    first = below.argmax(axis=0) if below.shape[0] else np.zeros(T0.shape[1], dtype=int)
    fc = np.empty(T0.shape[1])
    for j in range(T0.shape[1]):
        i = int(first[j])
        if not below.shape[0] or not below[i, j]:
            fc[j] = fs / 2.0
            continue
        if i == 0:
            fc[j] = 0.0
            continue
        g0, g1 = g[i - 1, j], g[i, j]
        w = omega[i - 1] + (omega[i] - omega[i - 1]) * (g0 - 1.0 / math.sqrt(2.0)) / (g0 - g1)
        fc[j] = w * fs / (2.0 * math.pi)
    return fc


@dataclass
class _Estimate:
    spectrum: NoiseSpectrum
    residual: np.ndarray
    transfer2: np.ndarray  # |1 − T0|² on the periodogram grid
    cutoff_hz: float


def _estimate(raw: np.ndarray, smoothed: np.ndarray, ops: list[ChannelOperator], fs: float, auto_max_frames: int,
              names: tuple[str, ...]) -> tuple[list[_Estimate], np.ndarray, dict[str, Any]]:
    """Fit each column's noise spectrum to its residual raw − smoothed; the cross-angle coherence."""
    n, k = raw.shape
    r = raw - smoothed
    wins = auto_windows(n, auto_max_frames)
    # near the ends the smoother follows the data more closely and the residual is smaller than in the
    # interior: it is divided by its relative sd there, so that the periodogram sees a stationary residual
    scaled = r / np.sqrt(np.stack([residual_profile(op, n) if op.smoothing_transfer is not None or
                                   not op.identity else np.ones(n) for op in ops], axis=1))
    omega, P, X, dof = periodograms(scaled, wins)
    L = wins[0].stop - wins[0].start
    T0 = np.empty((omega.size, k))
    transfer2 = np.empty((omega.size, k))
    for j, op in enumerate(ops):
        if op.smoothing_transfer is not None:
            T0[:, j] = op.smoothing_transfer(omega)
            transfer2[:, j] = np.abs(1.0 - T0[:, j]) ** 2
        else:
            grid, _, n_grid = integration_grid(ops)
            T = op.transfers(grid, n_grid)[0]
            T0[:, j] = np.interp(omega, grid, np.abs(T))  # the gain, for the cutoff
            # the residual's power transfer |1 − T|² from the transfer itself, its sign kept: a Savitzky–Golay
            # stencil's gain is negative in parts of its stopband (−0.37 at Nyquist for 5 frames, cubic), where
            # |1 − |T||² under-stated the residual's power there and over-stated the noise fitted to it
            Tj = np.interp(omega, grid, T.real) + 1j * np.interp(omega, grid, T.imag)
            transfer2[:, j] = np.abs(1.0 - Tj) ** 2
    fc = _cutoffs(T0, omega, fs)
    spectra = fit_residuals(P, omega, dof, transfer2, fs, fc, L)
    out = []
    frames = int(sum(w.stop - w.start for w in wins))
    for j in range(k):
        sp = spectra[j]
        sp = NoiseSpectrum(sp.fs, sp.white, sp.kind, sp.level, sp.corner_hz, sp.damping,
                           {**sp.basis, "source": "estimated from the smoother's residual", "smoothing_cutoff_hz":
                            float(fc[j]), "frames": frames, "windows": len(wins)})
        out.append(_Estimate(sp, r[:, j], transfer2[:, j], float(fc[j])))
    rho = np.eye(k)
    info: dict[str, Any] = {}
    sums = coherence_sums(transfer2, P, X)  # per pair: the band's count, Σ Re X, Σ P_a, Σ P_b
    pair = -1
    for a in range(k):
        for b in range(a + 1, k):
            pair += 1
            m = int(sums[pair, 0])
            if m < 8:
                continue
            num = float(sums[pair, 1])
            den = math.sqrt(float(sums[pair, 2] * sums[pair, 3]))
            c = num / den if den > 0 else 0.0
            se = 1.0 / math.sqrt(m * dof / 2.0)
            if abs(c) > COHERENCE_Z * se:
                rho[a, b] = rho[b, a] = c
            info[f"{names[a]} / {names[b]}"] = {"coherence": c, "standard_error": se, "used": bool(rho[a, b])}
    if not any(v["used"] for v in info.values()):
        return out, rho, info  # the identity: positive definite as it is
    # a coherence matrix must be positive semi-definite
    w, V = np.linalg.eigh(rho)
    if w.min() < 0:
        w = np.maximum(w, 0.0)
        rho = (V * w) @ V.T
        d = np.sqrt(np.diag(rho))
        rho = rho / np.outer(d, d)
    return out, rho, info


def local_level(residual: np.ndarray, kernel: np.ndarray, expected_white: np.ndarray,
                expected_coloured: np.ndarray | None, autocov: np.ndarray, visible: np.ndarray | None = None,
                power: np.ndarray | None = None, autocorrelation: np.ndarray | None = None,
                smoothed: tuple[np.ndarray | None, np.ndarray | None] | None = None
                ) -> tuple[np.ndarray | None, dict[str, Any]]:
    """The local level of the noise per frame, from the residual's local power.

    A noise is white jitter of constant level, plus (when the data show one) a coloured part whose
    power may come and go over the recording (wobble after each foot strike, a stretch of poor
    tracking). ``expected_white`` and ``expected_coloured`` are the residual's variance per frame
    that each part gives at its fitted level (the operators' rows near the ends included),
    ``kernel`` the weights with which the force at a frame sees the noise around it (the squared
    θ̈ kernel, normalised), ``autocov`` the residual's autocovariance at lags 0.. under the model.

    p̂ = kernel ∗ r² is the residual's power around each frame and u = p̂ / (kernel ∗ (E_white + E_coloured))
    its ratio to a stationary noise's: 1 on average, with a relative sampling variance
    V₀ = 2 Σ_τ (q⋆q)(τ) c_r(τ)² / E² (Isserlis), the same at any power. The dispersion D = Var(u) / V₀
    tests whether the level varies: about 1 for a stationary noise, large for one that comes and goes.
    The level is used when 1 − 1/D (the share of the variation a stationary noise would not explain)
    exceeds LEVEL_TEST[1], not at all below LEVEL_TEST[0], and blended linearly between: a pre-test,
    not a shrinkage, since shrinking a bursty level toward its mean leaks the bursts' power into the
    quiet stretches between them. The coloured part's level is what is left of the local power once
    the white part's is taken out, v = (p̂ − kernel ∗ E_white) / (kernel ∗ E_coloured) ≥ 0 (for white
    noise alone, u); where the residual cannot show the level (``visible`` false: the first and last
    frames, where the smoother follows the data) the nearest visible level is used; v is a modulation
    of mean 1 (the spectrum keeps its level).
    ``power`` (kernel ∗ r², n frames, centred) and ``autocorrelation`` (the kernel's, at lags 0 ..
    len(kernel) − 1), when given, are those convolutions already made (:func:`_levels` makes them for
    every source of a recording in one FFT); by default they are computed here. ``smoothed``: for the
    white and the coloured expected profile, kernel ∗ (profile − its interior constant) ("same", n frames)
    made in that FFT too, or None where the profile's ends are short enough to convolve directly here.
    Returns v for the coloured part (the white part's, for white noise alone), None when constant."""
    n = residual.shape[0]
    L = kernel.shape[0] // 2
    lags = min(autocov.size, kernel.size)
    inner = slice(min(L, n // 4), max(n - L, n - n // 4))
    if inner.stop <= inner.start:
        inner = slice(0, n)
    p_hat = None
    compiled = _level_test_kernel is not None and power is not None and autocorrelation is not None
    if compiled:
        # the test in one compiled pass: the kernel's mass, the smoothed profiles, V0 and the observed variance
        mass, e_w, e_c, e_all = np.empty((4, n))  # its outputs: rows of one array (each C-contiguous)
        conv_w, conv_c = (_NONE if x is None else x for x in (smoothed or (None, None)))
        V0, V_obs = _level_test_kernel(kernel, expected_white, _NONE if expected_coloured is None else
                                       expected_coloured, autocov, autocorrelation, power, lags, inner.start,
                                       inner.stop, mass, e_w, e_c, e_all, conv_w, conv_c)
    else:
        cs = np.concatenate([[0.0], np.cumsum(kernel)])
        t = np.arange(n)
        mass = np.maximum(cs[np.minimum(2 * L, n - 1 - t + L) + 1] - cs[np.maximum(0, L - t)], 1e-12)
        conv_w, conv_c = smoothed or (None, None)
        e_w = _smooth_profile(expected_white, kernel, mass, conv_w)
        e_c = np.zeros(n) if expected_coloured is None else _smooth_profile(expected_coloured, kernel, mass, conv_c)
        e_all = np.maximum(e_w + e_c, np.finfo(float).tiny)
        aq = (np.correlate(kernel, kernel, mode="full")[kernel.size - 1:kernel.size - 1 + lags]
              if autocorrelation is None else autocorrelation[:lags])
        c = np.full(lags, 2.0)
        c[0] = 1.0
        e_in = float(e_all[(inner.start + inner.stop) // 2])  # the profiles are constant away from the ends
        # u's relative sampling variance under a stationary noise (Isserlis), and its observed variance: over
        # the whole recording, or for a long one over LEVEL_TEST_FRAMES of it in evenly spaced windows
        V0 = 2.0 * float((c * aq * autocov[:lags] ** 2).sum()) / (e_in * e_in)
    if compiled:
        pass  # V_obs made above
    elif power is not None:
        p_hat = power / mass
        V_obs = float(((np.maximum(p_hat[inner] / e_all[inner], 1e-6) - 1.0) ** 2).mean())
    elif n <= LEVEL_TEST_FRAMES:
        p_hat = signal.oaconvolve(residual * residual, kernel, mode="same") / mass
        V_obs = float(((np.maximum(p_hat[inner] / e_all[inner], 1e-6) - 1.0) ** 2).mean())
    else:
        dev = []
        for w in auto_windows(n, LEVEL_TEST_FRAMES):
            lo, hi = max(w.start, inner.start), min(w.stop, inner.stop)
            if hi - lo <= 2 * L:
                continue
            r = residual[lo:hi]
            p = signal.oaconvolve(r * r, kernel, mode="valid")  # frames lo + L .. hi − L − 1, the whole kernel
            dev.append((np.maximum(p / e_all[lo + L:hi - L], 1e-6) - 1.0) ** 2)
        V_obs = float(np.concatenate(dev).mean()) if dev else 0.0
    dispersion = V_obs / V0 if V0 > 0 else math.inf
    weight = min(1.0, max(0.0, (1.0 - 1.0 / dispersion - LEVEL_TEST[0]) / (LEVEL_TEST[1] - LEVEL_TEST[0])))
    part = "white" if expected_coloured is None else "coloured"
    info = {"level_of": f"the {part} part", "local_power_variance": V_obs, "expected_if_stationary": V0,
            "dispersion": dispersion, "level_weight": weight}
    if weight <= 0:
        return None, {**info, "level": "constant (the residual's local power does not vary clearly more than a "
                                       "stationary noise's would)"}
    if p_hat is None:
        p_hat = (signal.oaconvolve(residual * residual, kernel, mode="same") if power is None else power) / mass
    v_hat = (np.maximum(p_hat / e_all, 1e-6) if expected_coloured is None else
             (p_hat - e_w) / np.maximum(e_c, np.finfo(float).tiny))
    v = 1.0 + weight * (v_hat - 1.0)
    np.maximum(v, 0.0, out=v)
    if visible is not None and visible.any() and not visible.all():
        # where the smoother follows the data (the first and last frames) the residual cannot show the
        # noise's level: the nearest level that can be seen is used
        idx = np.flatnonzero(visible)
        v[:idx[0]] = v[idx[0]]
        v[idx[-1] + 1:] = v[idx[-1]]
    np.minimum(v, LEVEL_MAX, out=v)
    mean_v = float(v[inner].mean())
    if mean_v > 0:
        v /= mean_v  # a modulation: the mean level is the spectrum's
    return v, {**info, "level": f"the {part} part's level varies over the recording (the residual's local power "
                                "over what a stationary noise would give; mean 1)",
               "level_range": [float(v.min()), float(v.max())]}


def _level_test_loops(kernel, e_w_in, e_c_in, autocov, aq, power, lags, i0, i1, mass, e_w, e_c, e_all, conv_w,
                      conv_c):
    # pragma: no cover - compiled by numba
    """:func:`local_level`'s test from the convolutions made (power = kernel ∗ r², aq the kernel's
    autocorrelation): the kernel's mass within the recording per frame, the expected profiles smoothed by
    the kernel (:func:`_smooth_profile`: the constant plus the ends' deviations convolved, by the batch's FFT
    when conv_w / conv_c hold n frames, else directly here), their sum, u's variance V0 under a stationary
    noise and its observed variance over frames i0 .. i1 − 1, in one pass each where numpy made about forty
    calls. Returns (V0, V_obs)."""
    n = e_w_in.shape[0]
    L = kernel.shape[0] // 2
    cs = np.empty(kernel.shape[0] + 1)
    cs[0] = 0.0
    for i in range(kernel.shape[0]):
        cs[i + 1] = cs[i] + kernel[i]
    for t in range(n):
        hi = min(2 * L, n - 1 - t + L) + 1
        lo = max(0, L - t)
        mass[t] = max(cs[hi] - cs[lo], 1e-12)
    for q in range(2):
        src = e_w_in if q == 0 else e_c_in
        out = e_w if q == 0 else e_c
        if src.shape[0] == 0:
            out[:] = 0.0
            continue
        c = src[n // 2]
        conv = conv_w if q == 0 else conv_c
        if conv.shape[0] == n:  # the deviations' convolution made by the batch's FFT
            for t in range(n):
                out[t] = c + conv[t] / mass[t]
            continue
        acc = np.zeros(n)
        touched = np.zeros(n, dtype=np.bool_)
        for s in range(n):
            d = src[s] - c
            if d == 0.0:
                continue
            for t in range(max(0, s - L), min(n, s + L + 1)):
                acc[t] += d * kernel[t - s + L]
                touched[t] = True
        for t in range(n):
            out[t] = c + acc[t] / mass[t] if touched[t] else c
    tiny = np.finfo(np.float64).tiny
    for t in range(n):
        e_all[t] = max(e_w[t] + e_c[t], tiny)
    e_in = e_all[(i0 + i1) // 2]
    v0 = 0.0
    for k in range(lags):
        v0 += (1.0 if k == 0 else 2.0) * aq[k] * autocov[k] ** 2
    V0 = 2.0 * v0 / (e_in * e_in)
    acc2 = 0.0
    for t in range(i0, i1):
        u = max(power[t] / mass[t] / e_all[t], 1e-6) - 1.0
        acc2 += u * u
    return V0, acc2 / (i1 - i0)


_level_test_kernel = kernels.jit(_level_test_loops)
#: The level test's "none" for an absent profile or convolution: an empty array (nothing is ever written into it;
#: writeable, as the compiled test's one signature takes it).
_NONE = np.zeros(0)


def _smooth_profile(e: np.ndarray, kernel: np.ndarray, mass: np.ndarray, conv: np.ndarray | None = None
                    ) -> np.ndarray:
    """kernel ∗ e / mass for a profile e that is constant but within its first and last frames (the
    ends' own values): the constant, plus the short convolutions of the ends' deviations (``conv``: that
    convolution, "same", already made)."""
    n = e.shape[0]
    L = kernel.shape[0] // 2
    c = float(e[n // 2])  # the constant (the ends' values are within their first and last frames)
    if conv is not None:
        return c + conv / mass
    d = e - c
    nz = np.flatnonzero(d)
    if nz.size == 0:
        return np.full(n, c)
    K = max(int(nz[nz < n // 2].max(initial=-1)) + 1, n - int(nz[nz >= n // 2].min(initial=n)))
    if 2 * (K + L) >= n:
        return c + signal.oaconvolve(d, kernel, mode="same") / mass
    out = np.full(n, c)
    head = np.convolve(d[:K], kernel)[L:L + K + L]
    tail = np.convolve(d[n - K:], kernel)[L - L:K + L]
    out[:K + L] += head / mass[:K + L]
    out[n - K - L:] += tail[-(K + L):] / mass[n - K - L:]
    return out


@dataclass(eq=False)
class _Block:
    """One source's share of Σ(t): its state indices, interior covariance, the end rows' own
    (the first frames; mirrored at the end, θ̇'s sign flipped) and its level."""

    source: Source
    idx: list[int]
    outputs: list[int]
    transfer: np.ndarray  # (3, K) on the integration grid
    interior: np.ndarray  # (d, d)
    ends: np.ndarray  # (K_end, d, d)
    flip: np.ndarray  # (d,)

    @property
    def level(self) -> np.ndarray | None:
        return self.source.level

    def sigma_at(self, t: np.ndarray, at_end: np.ndarray) -> np.ndarray:
        """(len(t), d, d) for frames t from their nearest end (at_end: the last frames)."""
        K = self.ends.shape[0]
        out = np.broadcast_to(self.interior, (t.size,) + self.interior.shape).copy()
        inside = t < K
        out[inside] = self.ends[t[inside]]
        flip = inside & at_end
        if flip.any():
            out[flip] *= np.outer(self.flip, self.flip)
        return out


@functools.lru_cache(maxsize=64)
def _layout(channel: int, reaches: tuple[bool, bool, bool]) -> tuple[tuple[int, ...], tuple[int, ...], np.ndarray]:
    """A channel's block layout (a constant of the channel and what its error reaches): the outputs (x, ẋ, ẍ) it
    has in the state, their state indices and the signs of their rows mirrored at the last end (θ̇'s flips;
    read-only, shared by every block of that layout)."""
    outs = tuple(a for a in range(3) if reaches[a] and _state_index(channel, a) is not None)
    flip = np.array([(1.0, -1.0, 1.0)[a] for a in outs])
    flip.setflags(write=False)
    return outs, tuple(_state_index(channel, a) for a in outs), flip  # type: ignore[misc]


def _index(idx: list[int]) -> tuple[Any, Any]:
    """A block's state indices as (rows, columns) of Σ, ``S[rows, columns]`` the block: slices where they are evenly
    spaced (an angle's θ, θ̇, θ̈ are 3 apart; a basic index costs a third of a fancy one), else index arrays. Each
    index appears once, so ``+=`` adds the same terms onto the same entries either way."""
    step = idx[1] - idx[0] if len(idx) > 1 else 1
    if idx and step > 0 and all(q - p == step for p, q in zip(idx, idx[1:])):
        sl = slice(idx[0], idx[-1] + 1, step)
        return sl, sl
    ix = np.array(idx)
    return ix[:, None], ix


class NoisePart:
    """Σ(t) for every frame as a sum of the sources' blocks, each with its level, and the cross blocks
    of angles whose noise is correlated.

    :meth:`variances` takes C (m, p, 11) for frames ``start .. start + m`` and returns the variances
    of the p outputs there."""

    def __init__(self, sources: list[Source], n: int, rho: np.ndarray | dict[str, np.ndarray] | None = None) -> None:
        self.n = n
        self.sources = [s for s in sources if not s.silent]
        ops = [s.op for s in self.sources]
        grid, weights, n_grid = integration_grid(ops) if ops else (np.zeros(2), np.zeros(2), 2)
        self.blocks: list[_Block] = []
        on_grid: dict[int, np.ndarray] = {}  # each source's spectrum on the grid, made once (the cross blocks too)
        for s in self.sources:
            outs, idx, flip = _layout(s.channel, tuple(s.op.reaches))
            T = s.op.transfers(grid, n_grid)
            on_grid[id(s)] = _spectrum_on(s.op, s.spectrum, grid)
            full = interior_covariance(T, T, on_grid[id(s)], weights)
            ends = end_covariance(s.op, n, s.spectrum)
            if len(outs) < 3:  # (fresh arrays either way: interior_covariance and end_covariance make them)
                sel = np.ix_(list(outs), list(outs))
                full, ends = full[sel], ends[(slice(None),) + sel]
            self.blocks.append(_Block(s, list(idx), list(outs), T, full, ends, flip))
        # angles whose noises are correlated (a constant coherence ρ: S_jk = ρ √(S_j S_k)), per group of
        # sources: the estimated noises' white parts with each other and their coloured parts likewise, or
        # each kind of stated noise (θ, θ̇, θ̈) with its own kind
        groups = rho if isinstance(rho, dict) else ({} if rho is None else {"white": rho, "coloured": rho})
        self.cross: list[tuple[_Block, _Block, np.ndarray]] = []
        for group, R in groups.items():
            if R is None:
                continue
            members = [b for b in self.blocks if b.source.channel < 3 and b.source.echo.get("part") == group]
            for p, bj in enumerate(members):
                for bk in members[p + 1:]:
                    r = float(R[bj.source.channel, bk.source.channel])
                    if r == 0.0:
                        continue
                    Sjk = r * np.sqrt(on_grid[id(bj.source)] * on_grid[id(bk.source)])
                    X = interior_covariance(bj.transfer, bk.transfer, Sjk, weights)
                    self.cross.append((bj, bk, X[np.ix_(bj.outputs, bk.outputs)]))
        self.reach = max((b.ends.shape[0] for b in self.blocks), default=0)

    def _stationary_factor(self) -> np.ndarray:
        """F (11, r) with F Fᵀ the interior Σ of the blocks and cross blocks without a level."""
        D = len(STATE)
        S = np.zeros((D, D))
        for b in self.blocks:
            if b.level is None:
                rows, cols = _index(b.idx)
                S[rows, cols] += b.interior
        for bj, bk, X in self.cross:
            if bj.level is None and bk.level is None:
                (rj, cj), (rk, ck) = _index(bj.idx), _index(bk.idx)
                S[rj, ck] += X
                S[rk, cj] += X.T
        w, V = np.linalg.eigh(S)
        keep = w > max(float(w.max()), 0.0) * 1e-13 if w.size else np.zeros(0, dtype=bool)
        return np.ascontiguousarray(V[:, keep] * np.sqrt(w[keep]))

    def variances(self, C: np.ndarray, start: int) -> np.ndarray:
        """Var of the outputs C (m, p, 11) @ dz at frames start .. start + m: the level-free blocks by one
        product with their interior factor, the others block by block; the frames within reach of an end
        from their own rows' covariance."""
        m, p, D = C.shape
        Z = C.reshape(m * p, D) @ self.factor
        var = np.einsum("ij,ij->i", Z, Z).reshape(m, p)
        if self._levelled:
            var += self._level_terms(C, start)
        near, t, at_end = self._near(start, m)
        if near.size:
            var[near] += self._end_terms(C[near], t, at_end, start + near)
        return np.maximum(var, 0.0)

    def variances_with_moments(self, C: np.ndarray, start: int) -> np.ndarray:
        """(m, 6): the variances of F1..F3 (C (m, 3, 11), F's rows) and of the joint moments, whose rows
        are sums of F's (τ = T⁻ᵀF): the stationary part's products summed after the one product with the
        factor, the moments' rows of C made only where the levels or the ends need them."""
        m, _, D = C.shape  # D < 11: no base, whose columns of C and rows of the factor are zero
        f = self.factor[:D]
        Z = np.matmul(C.reshape(m * 3, D), f, out=self._work("Z", (m * 3, f.shape[1]))).reshape(m, 3, -1)
        var = _norms_with_moments(Z, out=self._work("var", (m, 6)))
        if self._levelled:
            var += self._level_terms(with_moment_rows(C, out=self._work("rows", (m, 6, D))), start)
        near, t, at_end = self._near(start, m)
        if near.size:
            var[near] += self._end_terms(with_moment_rows(C[near]), t, at_end, start + near)
        return np.maximum(var, 0.0, out=var)

    def _work(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A work array of the first chunk's size, reused by the next chunks (a chunk's fresh arrays of a
        few MB each are pages the kernel must map and zero: at 1M frames that was a third of the cost)."""
        work = self.__dict__.setdefault("_work_arrays", {})
        size = math.prod(shape)
        buf = work.get(name)
        if buf is None or buf.size < size:
            buf = work[name] = np.empty(size)
        return buf[:size].reshape(shape)

    @property
    def factor(self) -> np.ndarray:
        if "_factor" not in self.__dict__:
            self._factor = self._stationary_factor()
        return self._factor

    @property
    def _levelled(self) -> bool:
        return any(b.level is not None for b in self.blocks) or any(
            bj.level is not None or bk.level is not None for bj, bk, _ in self.cross)

    def _near(self, start: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The chunk's frames within reach of an end (indices in the chunk), their distance to it and
        whether it is the last end."""
        frames = np.arange(start, start + m)
        t = np.minimum(frames, self.n - 1 - frames)
        near = np.flatnonzero(t < self.reach)
        return near, t[near], ((self.n - 1 - frames) < frames)[near]

    def _level_terms(self, C: np.ndarray, start: int) -> np.ndarray:
        """The blocks and cross blocks with a local level, at their interior covariance."""
        m, p, _ = C.shape
        var = np.zeros((m, p))
        for b in self.blocks:
            if b.level is not None:
                q = _quadratic(C[:, :, b.idx], b.interior)
                q *= b.level[start:start + m, None]
                var += q
        for bj, bk, X in self.cross:
            lj, lk = bj.level, bk.level
            if lj is not None or lk is not None:
                q = np.einsum("mpa,ab,mpb->mp", C[:, :, bj.idx], X, C[:, :, bk.idx])
                q *= np.sqrt((1.0 if lj is None else lj[start:start + m]) *
                             (1.0 if lk is None else lk[start:start + m]))[:, None]
                var += 2.0 * q
        return var

    def _end_packed(self) -> tuple[np.ndarray, ...]:
        """The blocks and cross blocks as padded arrays for :data:`.frames.chunk_kernel` (made once)."""
        if "_packed" not in self.__dict__:
            blocks = self.blocks
            nb = len(blocks)
            kmax = max((b.ends.shape[0] for b in blocks), default=1)
            dims_, K_ = [len(b.idx) for b in blocks], [b.ends.shape[0] for b in blocks]
            # the small per-block rows as one array each, from lists (zero / one padded)
            idx = np.array([b.idx + [0] * (3 - d) for b, d in zip(blocks, dims_)], dtype=np.int64).reshape(nb, 3)
            dims = np.array(dims_, dtype=np.int64)
            K = np.array(K_, dtype=np.int64)
            flip = np.array([b.flip.tolist() + [1.0] * (3 - d) for b, d in zip(blocks, dims_)]).reshape(nb, 3)
            ends = np.zeros((nb, max(kmax, 1), 3, 3))
            if all(d == 3 for d in dims_):
                interior = np.array([b.interior for b in blocks]).reshape(nb, 3, 3)
                for i, b in enumerate(blocks):
                    ends[i, :K_[i]] = b.ends
            else:
                interior = np.zeros((nb, 3, 3))
                for i, b in enumerate(blocks):
                    d = dims_[i]
                    interior[i, :d, :d] = b.interior
                    ends[i, :K_[i], :d, :d] = b.ends
            where = {id(b): i for i, b in enumerate(blocks)}
            pairs = np.array([(where[id(bj)], where[id(bk)]) for bj, bk, _ in self.cross],
                             dtype=np.int64).reshape(-1, 2)
            X = np.zeros((len(self.cross), 3, 3))
            for c, (bj, bk, Xc) in enumerate(self.cross):
                X[c, :len(bj.idx), :len(bk.idx)] = Xc
            self._packed = (idx, dims, interior, ends, K, flip, pairs, X)
        return self._packed

    def kernel_arrays(self, D: int) -> tuple[Any, ...]:
        """What :data:`hns_core.uncertainty.frames.chunk_kernel` takes of the noise part (made once per
        estimate): the stationary factor's first D rows (:meth:`_compact_factor`), whether any block or cross
        block has a level, the blocks packed (:meth:`_end_packed`) with which of them have a level, the cross
        blocks' pairs with which of them have one, and the reach of the end rows."""
        if "_kernel_arrays" not in self.__dict__:
            idx, dims, interior, ends, K, flip, pairs, X = self._end_packed()
            lev = np.array([b.level is not None for b in self.blocks], dtype=np.bool_)
            cross_lev = np.array([bj.level is not None or bk.level is not None for bj, bk, _ in self.cross],
                                 dtype=np.bool_)
            self._kernel_arrays = (bool(self._levelled), idx, dims, interior, lev, pairs, X, cross_lev, ends, K,
                                   flip, int(self.reach))
        return self._compact_factor(D) + self._kernel_arrays

    def _compact_factor(self, D: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stationary factor's first D rows by columns, each column's nonzero entries first: values and row
        indices (r, D) (in row order, then the zeros) and the nonzero counts (r,). A product with it is the dense
        product's sum without its zero terms (independent angles leave a third to two thirds of the factor zero)."""
        key = f"_compact_{D}"
        if key not in self.__dict__:
            f = self.factor[:D]
            nz = f != 0.0
            order = np.argsort(~nz, axis=0, kind="stable")  # each column's nonzero rows first, in order
            self.__dict__[key] = (np.ascontiguousarray(np.take_along_axis(f, order, 0).T),
                                  np.ascontiguousarray(order.T, dtype=np.int64), nz.sum(axis=0).astype(np.int64))
        return self.__dict__[key]

    def chunk_levels(self, start: int, m: int) -> np.ndarray:
        """(blocks, m) each block's level at frames start .. start + m (1 where it has none; a work array)."""
        levels = self._work("levels", (len(self.blocks), m))
        for i, b in enumerate(self.blocks):
            if b.level is None:
                levels[i] = 1.0
            else:
                levels[i] = b.level[start:start + m]
        return levels

    def _end_terms(self, Cn: np.ndarray, t: np.ndarray, at_end: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """What the end rows' own covariance adds to the interior's at frames ``frames`` (C's rows Cn there,
        t their distance to the nearest end)."""
        var = np.zeros(Cn.shape[:2])
        ratios: dict[int, np.ndarray] = {}
        for b in self.blocks:
            S = b.sigma_at(t, at_end)
            Zn = Cn[:, :, b.idx]
            q_end = np.einsum("mpa,mab,mpb->mp", Zn, S, Zn) - _quadratic(Zn, b.interior)
            if b.level is not None:
                q_end *= b.level[frames, None]
            var += q_end
            d0 = np.sqrt(np.maximum(np.diag(b.interior), 1e-300))
            ratios[id(b)] = np.sqrt(np.maximum(np.diagonal(S, axis1=1, axis2=2), 0.0)) / d0
        for bj, bk, X in self.cross:
            # the cross covariance near an end: the interior's correlation at the rows' own sds
            lj, lk = bj.level, bk.level
            rj = ratios.get(id(bj), np.ones((t.size, len(bj.idx))))
            rk = ratios.get(id(bk), np.ones((t.size, len(bk.idx))))
            Xe = X[None] * (rj[:, :, None] * rk[:, None, :] - 1.0)
            q = np.einsum("mpa,mab,mpb->mp", Cn[:, :, bj.idx], Xe, Cn[:, :, bk.idx])
            if lj is not None or lk is not None:
                q *= np.sqrt((1.0 if lj is None else lj[frames]) * (1.0 if lk is None else lk[frames]))[:, None]
            var += 2.0 * q
        return var


def with_moment_rows(C: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(m, 6, ...) from F's rows (m, 3, ...): then the lumbosacral, cervicothoracic and craniocervical
    moments' rows, τ = T⁻ᵀF (F1 + F2 + F3, F2 + F3, F3); written into ``out`` when given."""
    if out is None:
        out = np.empty((C.shape[0], 6) + C.shape[2:])
    out[:, :3] = C
    out[:, 5] = C[:, 2]
    np.add(C[:, 1], C[:, 2], out=out[:, 4])
    np.add(C[:, 0], out[:, 4], out=out[:, 3])
    return out


def _norms_with_moments(Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(m, 6) the squared norms of F's rows Z (m, 3, r) and of the moments' rows (their sums), from the
    rows' inner products: |z2 + z3|² = |z2|² + |z3|² + 2 z2·z3, and likewise for the three; written
    into ``out`` when given."""
    m = Z.shape[0]
    var = np.empty((m, 6)) if out is None else out
    if _norms_kernel is not None and Z.flags.c_contiguous and var.flags.c_contiguous:
        _norms_kernel(Z, var)
        return var
    np.einsum("mpr,mpr->mp", Z, Z, out=var[:, :3])
    z0, z1, z2 = Z[:, 0], Z[:, 1], Z[:, 2]
    d12 = np.einsum("mr,mr->m", z1, z2)
    var[:, 5] = var[:, 2]
    var[:, 4] = var[:, 1] + var[:, 2] + 2.0 * d12
    var[:, 3] = var[:, 4] + var[:, 0] + 2.0 * (np.einsum("mr,mr->m", z0, z1) + np.einsum("mr,mr->m", z0, z2))
    return var


def _norms_loops(Z, var):  # pragma: no cover - compiled by numba
    """:func:`_norms_with_moments` frame by frame, the six inner products in one read of Z (numpy's
    einsums read it four times) and the moments' sums in its order; the inner products' own summation
    order is a plain loop's, which numpy's vectorised einsum may round otherwise (≤ 1e-15 relative,
    tests/core/test_kernels.py)."""
    m, _, r = Z.shape
    for i in range(m):
        v0 = v1 = v2 = d01 = d02 = d12 = 0.0
        for q in range(r):
            a, b, c = Z[i, 0, q], Z[i, 1, q], Z[i, 2, q]
            v0 += a * a
            v1 += b * b
            v2 += c * c
            d01 += a * b
            d02 += a * c
            d12 += b * c
        var[i, 0] = v0
        var[i, 1] = v1
        var[i, 2] = v2
        var[i, 5] = v2
        var[i, 4] = v1 + v2 + 2.0 * d12
        var[i, 3] = var[i, 4] + v0 + 2.0 * (d01 + d02)


_norms_kernel = kernels.jit(_norms_loops)


def _quadratic(Z: np.ndarray, S: np.ndarray) -> np.ndarray:
    """zᵀ S z for every (m, p) vector of Z (m, p, d)."""
    m, p, d = Z.shape
    Zf = Z.reshape(m * p, d)
    return np.einsum("ij,ij->i", Zf @ S, Zf).reshape(m, p)


# --------------------------------------------------------------------------------------------
# The sources of a processed recording

def noise_sources(kin: Any, *, theta_sd: np.ndarray | None = None, theta_dot_sd: np.ndarray | None = None,
                  theta_ddot_sd: np.ndarray | None = None, correlation: np.ndarray | None = None
                  ) -> tuple[list[Source], dict[str, np.ndarray], dict[str, Any], list[str]]:
    """The error sources of a :class:`~hns_core.kinematics.Kinematics`: for each angle its measurement
    noise (estimated from the smoother's residual, or ``theta_sd`` rad: the level given, the
    correlation still estimated where the data show one), the given derivatives' noise when their sd
    is given (rad/s, rad/s²), and the base's measured positions. ``correlation``: the correlation of
    the stated sds between the angles (relative angles given: θ = T⁻¹φ makes them correlated), which
    then replaces the estimated coherence. Returns the sources, the angles' correlation per group of
    sources, the echo and notes."""
    applied = kin.applied
    fs = kin.sample_rate_hz
    n = kin.n_frames
    given = applied["given"]
    spec = applied["spec"]
    amf = int(spec.get("auto_max_frames", 20000))
    sources: list[Source] = []
    notes: list[str] = []
    echo: dict[str, Any] = {}
    rho = None
    names = ANGLE_NAMES
    if given["theta_dot"] and given["theta_ddot"]:
        return _given_sources(fs, theta_sd, theta_dot_sd, theta_ddot_sd, correlation)
    through = not given["theta_dot"]
    ops = [theta_operator(j, names[j], applied, fs, through_derivatives=through) for j in range(3)]
    est, rho, coh = _estimate(np.asarray(kin.theta_raw), np.asarray(kin.theta), ops, fs, amf, names)
    angle_echo = []
    spectra, scales = [], []
    for j in range(3):
        e = est[j]
        spectrum = e.spectrum
        if theta_sd is not None:
            sd = float(theta_sd[j])
            v = spectrum.variance
            spectrum = (spectrum.scaled(sd * sd / v) if v > 0 else white(sd, fs, {}))
            spectrum = NoiseSpectrum(spectrum.fs, spectrum.white, spectrum.kind, spectrum.level, spectrum.corner_hz,
                                     spectrum.damping, {"source": "theta_sd given: its level, with the correlation "
                                                                  "estimated from the residual",
                                                        "estimated_sd_rad": math.sqrt(max(v, 0.0)),
                                                        **{k: val for k, val in e.spectrum.basis.items()
                                                           if k != "source"}})
        spectra.append(spectrum)
        scales.append(1.0 if theta_sd is None or e.spectrum.variance <= 0 else spectrum.variance / e.spectrum.variance)
    parts = [_estimated_parts(spectra[j], scales[j], est[j].spectrum) for j in range(3)]
    levels = _levels([(ops[j], *parts[j], est[j].residual) for j in range(3)], n)
    for j in range(3):
        e, spectrum = est[j], spectra[j]
        sources += _parts(f"measurement noise of {names[j]}", j, ops[j], spectrum, e, fs, n, scale=scales[j],
                          level=levels[j], split=parts[j] if scales[j] == 1.0 else None)
        level_info = sources[-1].echo.get("level_info", {})
        angle_echo.append({"angle": names[j], **spectrum.describe(), **level_info})
        if spectrum.basis.get("why", "").startswith("too short"):
            notes.append(f"the recording is too short to estimate the correlation of the noise in {names[j]}: the "
                         f"band assumes white noise there ({spectrum.basis['band_ordinates']} periodogram "
                         f"ordinates above the {e.cutoff_hz:.3g} Hz cutoff, {spectrum.basis['ordinate_dof']:.3g} "
                         "degrees of freedom each)")
    unseen = [j for j in range(3) if theta_sd is None and est[j].spectrum.basis.get("estimate", "").startswith("none")]
    if unseen:
        notes.append(_unseen_note(", ".join(names[j] for j in unseen), [est[j].cutoff_hz for j in unseen], fs,
                                  "the band has no noise part there (give theta_sd to state the noise, or smooth)"))
    echo["angles"] = angle_echo
    if coh:
        echo["coherence"] = coh
    if given["theta_dot"]:
        for j in range(3):
            if theta_dot_sd is None:
                continue
            op = derivative_operator(j, names[j], applied, fs)
            sources.append(Source(f"noise of the given θ̇ of {names[j]}", j, op,
                                  white(float(theta_dot_sd[j]), fs, {"source": "theta_dot_sd given"}),
                                  echo={"given": True, "part": "theta_dot"}))
        if theta_dot_sd is None:
            notes.append("θ̇ was given without theta_dot_sd: the band has no noise part from θ̇ or from θ̈, its "
                         "derivative")
    if kin.base_raw is not None and "base" in applied and applied["base"].get("given") == "positions":
        echo["base"] = _base_sources(kin, fs, amf, sources)
        unseen_base = [b for b in echo["base"] if str(b.get("estimate", "")).startswith("none")]
        if unseen_base:
            notes.append(_unseen_note("the " + " and ".join(b["coordinate"] for b in unseen_base),
                                      [b["smoothing_cutoff_hz"] for b in unseen_base], fs,
                                      "the band has no noise part from the base's positions (smooth them to have one)"))
    elif kin.base_ddot is not None:
        notes.append("the base's accelerations were given: the band has no noise part from them")
    groups = {"white": rho, "coloured": rho}
    if correlation is not None and theta_sd is not None:
        groups = {"white": correlation, "coloured": correlation}
        echo["correlation"] = {"basis": "the stated theta_sd's, between the absolute angles",
                               "matrix": np.asarray(correlation).tolist()}
    if correlation is not None and theta_dot_sd is not None:
        groups["theta_dot"] = correlation
    return sources, groups, echo, notes


def _unseen_note(where: str, cutoffs: list[float], fs: float, remedy: str) -> str:
    """The note for channels whose noise no residual shows (their smoothing's cutoff at or above Nyquist)."""
    return (f"the noise in {where} cannot be estimated from the data: the smoothing's cutoff "
            f"({', '.join(f'{c:.3g} Hz' for c in cutoffs)}) leaves no periodogram ordinate below the Nyquist "
            f"frequency ({fs / 2:.3g} Hz), so no residual shows it; {remedy}")


def _given_sources(fs: float, theta_sd: np.ndarray | None, theta_dot_sd: np.ndarray | None,
                   theta_ddot_sd: np.ndarray | None, correlation: np.ndarray | None
                   ) -> tuple[list[Source], dict[str, np.ndarray], dict[str, Any], list[str]]:
    """:func:`noise_sources` when θ, θ̇ and θ̈ were all given: each one's noise is the sd given with it
    (white, through the identity), none where no sd was given."""
    names = ANGLE_NAMES
    sources: list[Source] = []
    notes: list[str] = []
    for j in range(3):
        for out, sds, what, _unit in ((0, theta_sd, "theta", "rad"), (1, theta_dot_sd, "theta_dot", "rad/s"),
                                     (2, theta_ddot_sd, "theta_ddot", "rad/s²")):
            if sds is None:
                continue
            op = identity_operator(names[j], fs, out)
            sources.append(Source(f"{what} of {names[j]}", j, op,
                                  white(float(sds[j]), fs, {"source": f"{what}_sd given"}),
                                  echo={"given": True, "part": what}))
    echo: dict[str, Any] = {"angles": {"basis": "θ, θ̇ and θ̈ were given: their noise is the sd given with them "
                                                "(white), none where no sd was given"}}
    if theta_sd is None and theta_dot_sd is None and theta_ddot_sd is None:
        notes.append("θ, θ̇ and θ̈ were given without theta_sd, theta_dot_sd or theta_ddot_sd: the band has no "
                     "noise part")
    groups = {} if correlation is None else {k: correlation for k in ("theta", "theta_dot", "theta_ddot")}
    return sources, groups, echo, notes


def _base_sources(kin: Any, fs: float, amf: int, sources: list[Source]) -> list[dict[str, Any]]:
    """The measurement noise of the base's given positions, estimated from their smoother's residual like
    the angles': its sources appended to ``sources``; returns their echo."""
    applied, n = kin.applied, kin.n_frames
    bops = [base_operator(j, BASE_NAMES[j], applied, fs) for j in range(2)]
    best, _, _ = _estimate(np.asarray(kin.base_raw), np.asarray(kin.base), bops, fs, amf, BASE_NAMES)
    base_echo = []
    for j in range(2):
        sources += _parts(f"measurement noise of the {BASE_NAMES[j]}", 3 + j, bops[j], best[j].spectrum,
                          best[j], fs, n)
        level_info = sources[-1].echo.get("level_info", {})
        d = best[j].spectrum.describe()
        base_echo.append({"coordinate": BASE_NAMES[j], **{k.replace("_rad", "_m"): v for k, v in d.items()},
                          **level_info})
    return base_echo


def _split(spectrum: NoiseSpectrum) -> tuple[NoiseSpectrum, NoiseSpectrum | None]:
    white_part = NoiseSpectrum(spectrum.fs, spectrum.white, basis=spectrum.basis)
    if spectrum.kind == "white" or spectrum.level <= 0:
        return white_part, None
    return white_part, NoiseSpectrum(spectrum.fs, 0.0, spectrum.kind, spectrum.level, spectrum.corner_hz,
                                     spectrum.damping, spectrum.basis)


def _estimated_parts(spectrum: NoiseSpectrum, scale: float, estimated: NoiseSpectrum
                     ) -> tuple[NoiseSpectrum, NoiseSpectrum | None]:
    """The white and coloured parts of the noise as estimated, from which its level is found: the stated
    ``spectrum`` with its ``scale`` (its variance over the estimate's) undone, or, where the scale cannot be
    undone (a stated sd of 0, or one whose square is 0 or subnormal in float64), the ``estimated`` spectrum
    itself."""
    if scale == 1.0:
        return _split(spectrum)
    inverse = 1.0 / scale if scale > 0.0 else math.inf
    return _split(spectrum.scaled(inverse)) if math.isfinite(inverse) else _split(estimated)


def _parts(name: str, channel: int, op: ChannelOperator, spectrum: NoiseSpectrum, e: _Estimate, fs: float, n: int,
           scale: float = 1.0, level: tuple[np.ndarray | None, dict[str, Any]] | None = None,
           split: tuple[NoiseSpectrum, NoiseSpectrum | None] | None = None) -> list[Source]:
    """A noise as its sources: the white part (constant level) and the coloured part (its level from
    the residual's local power), or the white noise alone (its level likewise). The level comes from
    the estimate (``scale``: the stated spectrum's variance over the estimate's), as a modulation of
    mean 1. ``split``: :func:`_split` of ``spectrum`` where the caller made it already."""
    white_part, coloured = _split(spectrum) if split is None else split
    if level is None:
        level = _levels([(op, *_estimated_parts(spectrum, scale, e.spectrum), e.residual)], n)[0]
    level, info = level
    if coloured is None:
        return [Source(name, channel, op, white_part, level, echo={"estimated": True, "part": "white",
                                                                    "level_info": info})]
    return [Source(name + " (white part)", channel, op, white_part, None, echo={"estimated": True, "part": "white"}),
            Source(name + " (coloured part)", channel, op, coloured, level,
                   echo={"estimated": True, "part": "coloured", "level_info": info})]


def _level(op: ChannelOperator, white_part: NoiseSpectrum, coloured: NoiseSpectrum | None, residual: np.ndarray,
           n: int) -> tuple[np.ndarray | None, dict[str, Any]]:
    """The local level of an estimated noise (see :func:`local_level`)."""
    return _levels([(op, white_part, coloured, residual)], n)[0]


def _levels(items: list[tuple[ChannelOperator, NoiseSpectrum, NoiseSpectrum | None, np.ndarray]], n: int
            ) -> list[tuple[np.ndarray | None, dict[str, Any]]]:
    """The local levels of a recording's estimated noises, each (operator, white part, coloured part or None,
    residual) (see :func:`local_level`). The transforms that make each one's kernel and autocovariance, and
    for recordings up to LEVEL_TEST_FRAMES frames the convolutions of the squared residuals with the kernels
    (and the kernels' autocorrelations), are made for all of them at once: one FFT each, where each noise
    made a handful of calls of its own (at 1000 frames those calls, not their arithmetic, were the cost)."""
    out: list[tuple[np.ndarray | None, dict[str, Any]] | None] = [None] * len(items)
    prepared = []
    by_grid: dict[int, tuple[tuple[np.ndarray, np.ndarray, int], list[int]]] = {}
    for i, (op, white_part, coloured, _) in enumerate(items):
        if white_part.variance + (0.0 if coloured is None else coloured.variance) <= 0 or n < 16:
            out[i] = (None, {"level": "constant"})
            continue
        on = integration_grid([op])
        by_grid.setdefault(on[2], (on, []))[1].append(i)
    kernels_of: dict[int, tuple] = {}
    for (grid, weights, n_grid), members in by_grid.values():
        R = []
        m = len(members)
        # the autocovariances (rows 0 .. m − 1) and the θ̈ kernels (rows m ..), in one transform
        spectra = np.empty((2 * m, grid.size), dtype=complex)
        for row, i in enumerate(members):
            op, white_part, coloured, _ = items[i]
            res = op.residual_power(grid, n_grid)
            Rw = res * (white_part.white if white_part.kind == "white" else white_part(grid))  # at every ω
            Rc = None if coloured is None else res * _spectrum_on(op, coloured, grid)
            R.append((Rw, Rc))
            spectra[row] = Rw if Rc is None else Rw + Rc
            spectra[m + row] = op.transfers(grid, n_grid)[2]
        both = fft.irfft(spectra, n=n_grid, axis=1)
        autocov, k2 = both[:m], both[m:]
        for row, i in enumerate(members):
            op = items[i][0]
            Lk = min(op.kernel_frames(), n_grid // 2 - 1, (n - 1) // 2)
            kern = np.concatenate([k2[row, n_grid - Lk:], k2[row, :Lk + 1]]) ** 2
            mass = kern.sum()
            if mass <= 0:
                out[i] = (None, {"level": "constant"})
                continue
            kern /= mass
            kernels_of[i] = (kern, autocov[row, :Lk + 1], R[row], weights)
            prepared.append(i)
    expected = {}
    for i in prepared:
        op, white_part, coloured, _ = items[i]
        _, _, (Rw, Rc), weights = kernels_of[i]
        expected[i] = (_expected(op, n, white_part, Rw, weights),
                       None if coloured is None else _expected(op, n, coloured, Rc, weights))
    power = corr = None
    smoothed: dict[int, list[np.ndarray | None]] = {i: [None, None] for i in prepared}
    if prepared and n <= LEVEL_TEST_FRAMES:
        # kernel ∗ r² ("same") and the kernels' autocorrelations, every noise in one transform: the kernels
        # centred in a common length 2Lmax + 1, the transform long enough for both without wrapping. The
        # expected profiles' deviations from their interior constant go into the same transform where the
        # ends' reach makes their direct convolution longer than a transform row (a heavy smoothing's end
        # block spans most of a short recording: 2K·(2L + 1) was ~10⁶ multiply-adds for one angle)
        Lmax = max(kernels_of[i][0].size // 2 for i in prepared)
        nf = fft.next_fast_len(n + 2 * Lmax, real=True)
        extra = []
        for row, i in enumerate(prepared):
            L = kernels_of[i][0].size // 2
            K = end_block(items[i][0], n).K
            if min(n, 2 * K) * (2 * L + 1) > PROFILE_FFT_WORK * nf:
                extra += [(row, i, q) for q in range(2) if expected[i][q] is not None]
        P = len(prepared)
        # one forward transform: the kernels (rows 0 .. P − 1, each centred in 2Lmax + 1 ≤ n frames), the squared
        # residuals (P ..) and the profiles' deviations (2P ..); each row's transform is the one it would have
        # alone (zero-padded to nf either way; pocketfft transforms the rows of an axis independently)
        x = np.zeros((2 * P + len(extra), n))
        for row, i in enumerate(prepared):
            kern = kernels_of[i][0]
            L = kern.size // 2
            x[row, Lmax - L:Lmax + L + 1] = kern
            np.multiply(items[i][3], items[i][3], out=x[P + row])
        for e, (_, i, q) in enumerate(extra):
            prof = expected[i][q]
            np.subtract(prof, prof[n // 2], out=x[2 * P + e])
        spec = fft.rfft(x, nf, axis=1)
        kf = spec[:P]
        spec[P:2 * P] *= kf
        if extra:
            spec[2 * P:] *= kf[[row for row, _, _ in extra]]
        # one inverse transform: the kernels' autocorrelations (|kf|², in kf's rows) and the convolutions
        spec[:P] = kf.real ** 2 + kf.imag ** 2
        back = fft.irfft(spec, nf, axis=1)
        corr = back[:P, :2 * Lmax + 1]
        conv = back[P:, Lmax:Lmax + n]
        power = conv[:P]
        for e, (_, i, q) in enumerate(extra):
            smoothed[i][q] = conv[P + e]
    for row, i in enumerate(prepared):
        op, white_part, coloured, residual = items[i]
        kern, ac, _, _ = kernels_of[i]
        e_w, e_c = expected[i]
        out[i] = local_level(residual, kern, e_w, e_c, ac, residual_profile(op, n) >= LEVEL_VISIBLE,
                             power=None if power is None else power[row],
                             autocorrelation=None if corr is None else corr[row],
                             smoothed=None if power is None else tuple(smoothed[i]))
    return out  # type: ignore[return-value]


def _spectrum_on(op: ChannelOperator, S: NoiseSpectrum, grid: np.ndarray) -> np.ndarray:
    """S on an integration grid, its coloured part's unit shape kept on the operator: the levels and the noise
    part's blocks evaluate the same shape (a noise's estimated and stated parts differ in their levels only) on
    the same grid, and an estimate's operators are its own, so the shape is made once per estimate (each cos
    over the grid was ~20 µs). The same expressions, so the same numbers."""
    key = S.shape_key
    if key is None or grid.flags.writeable:
        return S(grid)
    cache = op.__dict__.setdefault("_shapes", {})
    entry = cache.get((id(grid),) + key)
    if entry is None or entry[0] is not grid:
        shape = S.unit_shape(grid)
        shape.setflags(write=False)
        entry = cache[(id(grid),) + key] = (grid, shape)
    return S(grid, shape=entry[1])


def _expected(op: ChannelOperator, n: int, S: NoiseSpectrum, R: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(n,) the smoother's residual's variance per frame under the noise S (R its residual spectrum on the
    integration grid): the interior's, and the rows' own near the ends."""
    K = end_block(op, n).K
    e = np.full(n, float((R * weights).sum()))
    ends = end_residual_variance(op, n, S)
    e[:K] = ends
    e[n - K:] = ends[::-1]
    return e


def warm_up() -> None:
    """Compile (or load) the local level's test (:func:`hns_core.uncertainty.warm_up` calls it)."""
    if _level_test_kernel is not None:
        e = np.ones(8)
        _level_test_kernel(np.full(3, 1.0 / 3.0), e, np.zeros(0), e, e, e, 3, 2, 6, *(np.empty(8) for _ in range(4)),
                           e, np.zeros(0))

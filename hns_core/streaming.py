"""Fixed-lag processing of a live stream: frames in one at a time, θ, θ̇, θ̈ and the forces out ``lag`` later.

The offline default (:mod:`hns_core.kinematics`) smooths each angle with a Whittaker smoother whose λ
is chosen from the data (the larger of GCV's and block cross-validation's), then takes 5-point
central differences. Away from the ends of a recording that is a fixed, symmetric linear filter of
the samples: its impulse response ``h`` (the inverse transform of the gain 1/(1 + λ(2 sin(ω/2))^(2m)))
convolved with the difference stencils gives three filters ``o_d`` (θ, θ̇, θ̈) that reach ``R``
frames to either side. A stream must answer for frame ``t = k − L`` when frame ``k`` arrives, before
the ``R − L`` samples after ``k`` that the offline filter would also use exist.

**The estimator.** Those unseen samples are replaced by their forecast from the samples seen, by an
autoregressive model of the angle's own first differences, learnt from the stream (Burg's method,
order = :data:`FORECAST_SPAN_S` of frames): ``ẑ_t = Σ_{j ≤ L} o_j y_{t+j} + Σ_{j > L} o_j ŷ_{t+j}``.
This is the Wiener–Kolmogorov construction: under a stationary Gaussian model of the samples (motion
and noise alike, whatever the noise's colour) the forecast is the conditional mean of the future
samples, so ``ẑ_t`` is the conditional mean of what the offline smoother will output once the
future is known; as ``L`` grows to ``R`` it becomes the offline filter exactly. The forecast is
linear in the past samples, so the whole estimator is one FIR filter per channel and output,
``ẑ = G · y[k − W + 1 .. k]``, whose taps :func:`fixed_lag_gains` computes once per model by the
adjoint of the forecast recursion (O((R + p)·p)); each frame then costs a (3 × W) product per
channel. Forecasting the differences (not the values) keeps the filter exact on constants: an angle
held still at any posture is returned unchanged, and a new posture is not pulled back toward an old
mean. The Whittaker smoother of order m is the maximum a posteriori estimate of an m-fold
integrated random walk in white noise, so the plain alternative, the smoother run over the samples
seen so far, forecasts the future as the polynomial its natural end extrapolates; the learnt model
forecasts the motion's own oscillations (docs/streaming.md, and ``bench/bench_stream.py``, which
measures both).

**Learning.** The first :data:`WARMUP_S` of a stream are kept; then λ is chosen per channel by the
offline default's own selection (:func:`hns_core.kinematics.whittaker.whittaker_stage`) on them, the
forecast model is fitted, and the frames so far are answered at once. λ and the model are learnt
again after a further half of the segment's length so far (at least :data:`RELEARN_MIN_S`, at most
:data:`RELEARN_EVERY_S`: at 3, 4.5, 6.75, 10.1 s ..., then every 10 s), on the
last :data:`LEARN_WINDOW_S` (at most ``auto_max_frames``); each new λ is reported.

**Time base, frame by frame.** Frames lie on the grid t₀ + k/fs (within ``snap_tolerance_s``).
A gap of up to ``max_gap_s`` is filled by a cubic through the three frames before it and the one
after, and flagged ``interpolated``; a longer gap, a time off the grid or a time going back ends the
segment (its last frames answered with end-of-record processing: the offline smoother's natural
end, flagged ``edge``) and starts a new one, said in a notice. An exact repeat of the last frame is
dropped, said in a notice. Nothing is dropped silently.

Forces per frame come from the closed forms of :mod:`hns_core.equations` (the same M(θ), h(θ, θ̇),
G, S and the base terms as the RNEA of :mod:`hns_core.dynamics`, tested against it): no Pinocchio
call per frame.

Memory per stream is bounded: the window of W frames, the learning window, and at most
:data:`MAX_RECORDED_EVENTS` gaps and restarts remembered for the summary.

Everything here is numpy and scipy, no web notions; :mod:`service.routes.stream` is the WebSocket.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import fft, signal

from .analysis import AnalysisOptions
from .chain import absolute_from_relative
from .dynamics import MODELS, horizontal_cos
from .equations import mass_matrix_upright, mass_moments
from .equations import pair_trig as eq_pair_trig
from .errors import ProcessingError
from .kinematics import MAX_ABS_VALUES, ProcessingSpec
from .kinematics.names import ANGLE_NAMES
from .kinematics.spec import MAX_SAMPLE_RATE_HZ, MIN_SAMPLE_RATE_HZ
from .kinematics.whittaker import REACH_PERIODS, Whittaker, equivalent_cutoff, whittaker_stage
from .results import COLUMNS, ResultColumn

__all__ = ["StreamConfig", "StreamProcessor", "StreamModel", "ChannelModel", "Frames", "Notice", "Refusal",
           "LearnJob", "learn", "record_layout", "BandModel", "band_model", "BAND_PARTS",
           "BAND_INCLUDES", "BAND_EXCLUDES", "BAND_SUBJECT", "fixed_lag_gains", "burg", "smoother_impulse",
           "output_filters",
           "forecast", "backcast", "FrameDynamics", "DYNAMICS_COLUMNS",
           "DEFAULT_LAG_S", "WARMUP_S", "FORECAST_SPAN_S", "LEARN_WINDOW_S", "MAX_LEARN_FRAMES", "MIN_LAG_FRAMES",
           "MAX_LAG_S",
           "HONOURED_PROCESSING", "BASE_MOTIONS"]

DEFAULT_LAG_S = 0.1
#: The 5-point central difference at frame t needs frames t + 1 and t + 2.
MIN_LAG_FRAMES = 2
#: Longer lags gain nothing once the offline filter's reach is covered (about 1 s at the lowest cutoffs).
MAX_LAG_S = 5.0
#: Seconds of a stream kept before the first λ is chosen (the benchmark scores after this warm-up).
WARMUP_S = 2.0
MAX_WARMUP_S = 60.0
#: The forecast model's order, in seconds of frames: the span of the motion it sees. Measured on the
#: benchmark (docs/streaming.md): 0.6 s passed the targets, 1.0 s did better at every lag.
FORECAST_SPAN_S = 1.0
#: The model sees at most a quarter of its data as order (Burg's estimate degrades beyond), at most
#: this many frames (0.5 s at 1000 Hz: the fit's cost grows as order × frames), from the last
#: FORECAST_FIT_S of the learning window.
_ORDER_SHARE = 4
MAX_FORECAST_ORDER = 500
FORECAST_FIT_S = 10.0
#: Relearning: after a further RELEARN_SHARE of the segment's length, at least RELEARN_MIN_S, at most
#: RELEARN_EVERY_S. Early estimates of λ from a few seconds are the least sure (marker noise: 2 s of data
#: chose 4.9 Hz where 10 s chose 1.9 Hz), so the first relearns come soon; each costs about 20 ms at
#: 200 Hz (bench/bench_stream.py, cost), which the doubling keeps to a few per stream.
RELEARN_SHARE = 0.5
RELEARN_MIN_S = 1.0
RELEARN_EVERY_S = 10.0
LEARN_WINDOW_S = 20.0
#: ... and at most this many frames (20 s up to 6.5 kHz): the ring holds two learning windows of every channel, so
#: its memory is bounded per stream whatever the rate and warm-up (100 kHz with warmup_s 60 was 384 MB a stream,
#: times HNS_MAX_STREAMS = 64; now at most 12.6 MB), and a learning step's work with it.
MAX_LEARN_FRAMES = 1 << 17
#: Gaps and restarts remembered for the summary (each is also said when it happens).
MAX_RECORDED_EVENTS = 100
#: Frames processed per call of the vectorised path (a long message is taken in pieces of this size).
_CHUNK = 4096
_TIME_TOL_SHARE = 0.4  # "auto" snap tolerance: 0.4 frame, the offline default's cap
_IMPULSE_TOL = 1e-9
_MIN_SEGMENT = 2 * 4 + 2  # the order-4 smoother needs this many frames
#: Times are refused beyond this many frames from 0 (|t| · sample_rate_hz): there a float64 time still resolves
#: 1/512 frame, so the grid t₀ + k / rate is exact within any tolerance; far beyond it (t = 1e307 s) the grid
#: index overflowed and the stream failed. Wall-clock (Unix) times pass up to 5 kHz.
MAX_TIME_FRAMES = 2.0 ** 43
#: What one message (one :meth:`StreamProcessor.push`) may make of the time base's events: gaps, repeats dropped and
#: refused frames (each its own notice or error to send), and restarts. From the frame that would make one more on,
#: the message's frames are refused, with one error. A frame on the grid costs about 5 µs; a gap about 100 µs and a
#: message of its own; a restart ends a segment by the finite smoother and, with a learning step pending, runs it in
#: place (2 to 50 ms), all while the worker's event loop waits. A 1 MiB message whose times jumped every 10 frames
#: held the loop 4.5 s; one with every other frame missing 5 s, and its 16,000 notices then closed the stream 1013
#: as if the client did not read. A 1 MiB message of frames on the grid takes about 0.2 s: these bounds cost at most
#: about that much again. A live client sending its frames as they come never meets them.
MAX_EVENTS_PER_MESSAGE = 256
MAX_RESTARTS_PER_MESSAGE = 8


class _Cut(Exception):
    """A frame would make an event beyond the message's budget (raised before anything was changed)."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what
BASE_MOTIONS = ("fixed", "channels")

#: The processing fields a stream honours (the others must keep their defaults: see :func:`check_spec`).
HONOURED_PROCESSING = ("snap_tolerance_s", "max_gap_s", "whittaker_order", "whittaker_lambda", "cv_block_s",
                       "central_accuracy", "edge_s", "auto_max_frames", "interpolation")
_REFUSED_WHY = {
    "sample_rate_hz": "give the stream's rate as sample_rate_hz in the start message; a stream is not resampled",
    "resample": "a stream is not resampled: frames must lie on the grid of sample_rate_hz",
    "filter": "a stream is smoothed by the fixed-lag Whittaker estimator only",
    "cutoff_hz": "Butterworth options do not apply to a stream",
    "filter_order": "Butterworth options do not apply to a stream",
    "winter_correction": "Butterworth options do not apply to a stream",
    "pad_s": "Butterworth options do not apply to a stream",
    "derivative": "a stream differentiates by central differences only",
    "savgol_window_s": "Savitzky–Golay options do not apply to a stream",
    "savgol_polyorder": "Savitzky–Golay options do not apply to a stream",
    "spline_lambda": "spline options do not apply to a stream",
}


# =============================================================================================
# The estimator's numerics

def burg(x: np.ndarray, order: int) -> tuple[np.ndarray, float]:
    """Burg's estimate of the AR(p) model x_k = Σ_{i=1..p} a_i x_{k−i} + e_k: returns (a, var e).
    Every reflection coefficient is below 1 in magnitude, so the model is stable."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if not 1 <= order < n:
        raise ValueError(f"order {order} for {n} samples")
    f = x.copy()
    b = x.copy()
    a = np.zeros(0)
    var = float(x @ x) / n
    for k in range(order):
        ff = f[k + 1:]
        bb = b[k:n - 1]
        den = float(ff @ ff + bb @ bb)
        kk = -2.0 * float(ff @ bb) / den if den > 0 else 0.0
        f_new = ff + kk * bb
        b[k + 1:] = bb + kk * ff
        f[k + 1:] = f_new
        a = np.concatenate([a + kk * a[::-1], [kk]])
        var *= 1.0 - kk * kk
    return -a, var


def smoother_impulse(lam: float, m: int) -> np.ndarray:
    """The order-m Whittaker smoother's response away from the ends, h_j for j = −R..R (symmetric,
    summing to 1): the inverse DFT of 1/(1 + λ(2 sin(ω/2))^(2m)), cut where |h_j| < 1e-9·h_0 (it decays
    as exp(−sin(π/2m)·ω_c·j): about 900 frames at 2 Hz and 200 Hz)."""
    n = 1 << 12
    while True:
        omega = 2.0 * np.pi * np.arange(n // 2 + 1) / n
        h = fft.irfft(1.0 / (1.0 + lam * (2.0 * np.sin(omega / 2.0)) ** (2 * m)), n=n)
        big = np.flatnonzero(np.abs(h[:n // 2]) > _IMPULSE_TOL * abs(h[0]))
        R = int(big[-1]) if big.size else 0
        if R < n // 4 or n >= 1 << 22:
            return np.concatenate([h[R:0:-1], h[:R + 1]])
        n *= 4


def _stencils(accuracy: int) -> tuple[np.ndarray, np.ndarray]:
    """The central differences of :func:`hns_core.kinematics.derivatives.central` on frames t−2..t+2."""
    if accuracy == 4:
        return np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0, np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0
    return np.array([0.0, -0.5, 0.0, 0.5, 0.0]), np.array([0.0, 1.0, -2.0, 1.0, 0.0])


def output_filters(h: np.ndarray, fs: float, accuracy: int = 4) -> np.ndarray:
    """(3, 2R + 5): the weights of θ, θ̇ and θ̈ at frame t on the samples y_{t+j}, j = −R−2..R+2."""
    d1, d2 = _stencils(accuracy)
    return np.stack([np.concatenate([[0.0, 0.0], h, [0.0, 0.0]]), np.convolve(h, d1) * fs,
                     np.convolve(h, d2) * fs * fs])


def fixed_lag_gains(o: np.ndarray, lag: int, ar: np.ndarray | None) -> np.ndarray:
    """The taps G (3, W) of the fixed-lag estimate at t = k − lag from the samples y_{k−W+1..k}:
    the output filters ``o`` (3, 2R+1, on y_{t+j}, j = −R..R), the samples after k replaced by the
    forecast of the AR model ``ar`` of the first differences (None: no forecast, the filter cut at k
    and renormalised: only for tests of the idea it replaces)."""
    R = (o.shape[1] - 1) // 2
    js = np.arange(-R, R + 1)
    fut = js > lag
    p = 0 if ar is None else ar.shape[0]
    W = max(R + lag + 1, p + 2)
    G = np.zeros((3, W))
    past = ~fut
    G[:, W - 1 - lag + js[past]] += o[:, past]
    F = int(fut.sum())
    if not F:
        return G
    if ar is None:
        raise ValueError("the lag is shorter than the filter's reach: a forecast model is needed")
    of = o[:, fut]  # the weights on ŷ_{k+1..k+F}
    # ŷ_{k+h} = y_k + Σ_{i ≤ h} x̂_{k+i}, x = Δy: the weight of x̂_{k+i} is Σ_{h ≥ i} of_h
    G[:, W - 1] += of.sum(axis=1)
    ox = np.cumsum(of[:, ::-1], axis=1)[:, ::-1]
    # the adjoint of x̂_{k+h} = Σ_i a_i x̂_{k+h−i}: μ_h = ox_h + Σ_i a_i μ_{h+i}, run backwards
    mu = signal.lfilter([1.0], np.concatenate([[1.0], -ar]), ox[:, ::-1], axis=1)[:, ::-1]
    # the weight of x_{k−s} (s = 0..p−1): Σ_{h = 1..min(F, p−s)} a_{h+s} μ_h, a correlation of a with μ
    top = min(F, p)
    gx = np.stack([signal.correlate(ar, mu[d, :top], mode="full")[top - 1:top - 1 + p] for d in range(3)])
    # x_{k−s} = y_{k−s} − y_{k−s−1}
    G[:, W - 1 - np.arange(p)] += gx
    G[:, W - 2 - np.arange(p)] -= gx
    return G


def forecast(y: np.ndarray, ar: np.ndarray, steps: int) -> np.ndarray:
    """The model's forecast of the ``steps`` samples after y (n,), from its first differences: the
    zero-input response of the AR recursion started from the last p differences."""
    p = ar.shape[0]
    x = np.diff(y[-(p + 1):])
    if x.shape[0] < p:
        x = np.concatenate([np.zeros(p - x.shape[0]), x])
    den = np.concatenate([[1.0], -ar])
    zi = signal.lfiltic([1.0], den, x[::-1])
    xf, _ = signal.lfilter([1.0], den, np.zeros(steps), zi=zi)
    return y[-1] + np.cumsum(xf)


def backcast(y: np.ndarray, ar: np.ndarray, steps: int) -> np.ndarray:
    """The ``steps`` samples before y, by the same model run backwards (a stationary AR model's
    autocovariance is symmetric, so the backward predictor has the forward one's coefficients)."""
    return forecast(y[::-1], ar, steps)[::-1]


# =============================================================================================
# What is learnt

@dataclass(frozen=True, eq=False)
class ChannelModel:
    """One channel's smoothing and forecast model, and the fixed-lag taps they make."""

    name: str
    lam: float
    order: int
    cutoff_hz: float | None
    ar: np.ndarray
    gains: np.ndarray  # (3, W)
    reach: int  # frames the smoother's end effects reach (the offline edge rule)
    span: int  # frames the smoother's response reaches to either side (to 1e-9 of its peak)

    @property
    def window(self) -> int:
        return int(self.gains.shape[1])


@dataclass(frozen=True, eq=False)
class StreamModel:
    """λ and the forecast model of every channel, learnt at ``frame`` (of the stream) from ``frames_used``."""

    channels: tuple[ChannelModel, ...]
    frame: int
    frames_used: int
    lambda_source: str
    notes: tuple[str, ...]
    filter_info: dict[str, Any]
    band: BandModel | None = None

    @property
    def window(self) -> int:
        return max(c.window for c in self.channels)

    @property
    def stacked(self) -> np.ndarray:
        """(C, 3, W): every channel's taps, zero-padded at the old end to the longest window."""
        cached = self.__dict__.get("_stacked")
        if cached is None:
            W = self.window
            cached = np.zeros((len(self.channels), 3, W))
            for j, c in enumerate(self.channels):
                cached[j, :, W - c.window:] = c.gains
            cached.setflags(write=False)
            self.__dict__["_stacked"] = cached
        return cached

    def describe(self) -> dict[str, Any]:
        """What was learnt, JSON-serialisable."""
        return {"frame": self.frame, "frames_used": self.frames_used, "lambda_source": self.lambda_source,
                "lambda": [c.lam for c in self.channels], "order": [c.order for c in self.channels],
                "equivalent_cutoff_hz": [c.cutoff_hz for c in self.channels],
                "forecast_order": [int(c.ar.shape[0]) for c in self.channels],
                "window_frames": self.window, "channels": [c.name for c in self.channels],
                **({"uncertainty": self.band.echo} if self.band is not None else {})}


def learn(y: np.ndarray, fs: float, spec: ProcessingSpec, lag: int, names: tuple[str, ...], frame: int,
          span_s: float = FORECAST_SPAN_S, band: bool = True) -> StreamModel:
    """λ per channel of y (n, C) by the offline default's selection (or as given in ``spec``), the
    forecast model of each channel's first differences, and the fixed-lag taps for ``lag`` frames;
    with ``band``, the covariance of the estimate's errors (:func:`band_model`)."""
    notes: list[str] = []
    quiet = replace(spec, edge_s="auto")
    smoothed, info, _ = whittaker_stage(y, fs, quiet, notes, "the stream", names)
    lam = [float(v) for v in info["lambda"]]
    order = [int(v) for v in info["order"]]
    channels = []
    filters = []
    innovations = []
    fit = y[-max(int(round(FORECAST_FIT_S * fs)), 2 * MAX_FORECAST_ORDER):]
    for j, name in enumerate(names):
        x = np.diff(fit[:, j])
        p = int(max(2, min(round(span_s * fs), x.shape[0] // _ORDER_SHARE, MAX_FORECAST_ORDER)))
        ar, var = burg(x, p) if float(x @ x) > 0 else (np.zeros(p), 0.0)
        # Burg's innovation variance is the fit's own (in-sample) residual, low by the p coefficients fitted: the
        # unbiased N/(N − p) (measured: Akaike's final prediction error, (N + p + 1)/(N − p − 1), made the band
        # too wide at 100 Hz, where a 2 s window has N = 200, p = 50: coverage 0.983 at 0.05 s on brisk/white)
        innovations.append(var * x.shape[0] / max(x.shape[0] - p, 1))
        h = smoother_impulse(lam[j], order[j])
        o = output_filters(h, fs, spec.central_accuracy)
        fc = equivalent_cutoff(lam[j], fs, order[j])
        reach = max(order[j], math.ceil(REACH_PERIODS * fs / (fs / 2.0 if fc is None else fc) - 1e-9))
        G = fixed_lag_gains(o, lag, ar)
        G.setflags(write=False)
        ar.setflags(write=False)
        filters.append(o)
        channels.append(ChannelModel(name, lam[j], order[j], fc, ar, G, reach, (h.shape[0] - 1) // 2))
    model = StreamModel(tuple(channels), frame, int(y.shape[0]), str(info["lambda_source"]), tuple(notes), info)
    if band:
        model = replace(model, band=band_model(model, y, smoothed, fs, spec, lag, filters, innovations))
    return model


def _finite(y: np.ndarray, ch: ChannelModel, fs: float, accuracy: int, rows: np.ndarray, extend: bool) -> np.ndarray:
    """(3, len(rows)): θ, θ̇, θ̈ at ``rows`` of the segment y (n ≥ 2m + 2) by the finite smoother at the
    channel's λ: its natural start, and at the end either the forecast (``extend``) or the natural end."""
    from .kinematics.derivatives import central

    ext = np.concatenate([y, forecast(y, ch.ar, ch.span + 2)]) if extend else y
    z = Whittaker(ext[:, None], ch.order).smooth(ch.lam)
    d1, d2 = central(z, 1.0 / fs, accuracy)
    return np.stack([z[rows, 0], d1[rows, 0], d2[rows, 0]])


# =============================================================================================
# The band: the covariance of the estimate's errors, once per learnt model

#: The state whose errors reach F, in the order of hns_core.uncertainty.noise.STATE: θ1..3, θ̇1..3, θ̈1..3, then
#: the base's accelerations.
_STATE_ANGLES = 9
#: The band's parts, and what it holds and what it does not (the echo and the notes say them).
BAND_PARTS = ("noise", "lag")
BAND_INCLUDES = (
    "the measurement noise of the angles (and of the base's positions): its level and correlation estimated at each "
    "learning step from the learning window's smoothing residual by the offline band's own estimator (white noise "
    "plus a first-order autoregressive or damped-oscillator part, Whittle's likelihood, BIC), with the coherence "
    "between the angles, propagated exactly through the fixed-lag taps (the smoother, the stencils and the "
    "forecast) and the dynamics linearised per frame",
    "the lag's cost: the motion's forecast error through the taps on the samples not yet seen (the forecast "
    "model's h-step errors, less the noise's share of them), zero once the lag covers the smoother's reach")
#: The subject part, as the offline band's (included when the subject has a spread).
BAND_SUBJECT = ("the subject's values: the spread of measured values (subject.sd) and the between-person spread of "
                "the defaults, through the joint-torque regressor per frame, as the offline band's subject part")
BAND_EXCLUDES = (
    "the smoothing choice where the cross-validation criteria disagree (the offline band's smoothing part)",
    "the model's own error (a rigid trunk, a planar chain, joints fixed in the segments)",
    "errors that are not noise (markers on the wrong landmarks, soft tissue moving with the motion) and noise "
    "correlated over longer than the smoothing's cutoff period",
    "a local level: the noise and the motion's unpredictability are taken as stationary over the learning window")


@dataclass(frozen=True, eq=False)
class BandModel:
    """The covariance of the fixed-lag estimate's errors in the state of :data:`hns_core.uncertainty.noise.STATE`
    (9 angle entries, then the base's two accelerations with base channels), stationary for one learnt model:
    ``noise`` (the measurement noise through the taps) and ``lag`` (the motion's forecast error through the
    taps' future part). ``factor`` (D, r): a square root of their sum (factor @ factor.T), what each frame
    uses; ``noise_factor`` the noise part's alone; ``echo`` how each part was obtained."""

    noise: np.ndarray
    lag: np.ndarray
    factor: np.ndarray
    noise_factor: np.ndarray
    echo: dict[str, Any]


def _state_rows(channel: int) -> list[tuple[int, int]]:
    """(output d, state index) of a channel's estimate that reach F: θ, θ̇, θ̈ of an angle; b̈ of the base."""
    if channel < 3:
        return [(0, channel), (1, 3 + channel), (2, 6 + channel)]
    return [(2, _STATE_ANGLES + channel - 3)]


def _root(S: np.ndarray) -> np.ndarray:
    """A square root of a symmetric positive semi-definite S: R with R Rᵀ = S (its negative eigenvalues, of
    rounding, dropped)."""
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    keep = w > max(float(w.max(initial=0.0)), 0.0) * 1e-13
    return np.ascontiguousarray(V[:, keep] * np.sqrt(w[keep]))


def _psd(S: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    return (V * np.maximum(w, 0.0)) @ V.T


def band_model(model: StreamModel, y: np.ndarray, smoothed: np.ndarray, fs: float, spec: ProcessingSpec, lag: int,
               filters: list[np.ndarray], innovations: list[float]) -> BandModel:
    """The covariance of the fixed-lag estimate's errors for ``model``, learnt from y (n, C) whose smoothing
    at the model's λ is ``smoothed``; ``filters`` the channels' output filters (3, 2R+5) on y_{t+j},
    ``innovations`` their forecast models' one-step error variances (of the first differences).

    **The noise part.** Each channel's noise spectrum S_j is fitted to its residual y − smoothed by the offline
    band's estimator (:mod:`hns_core.uncertainty.spectra` through :mod:`hns_core.uncertainty.noise`: white plus
    an AR(1) or damped-oscillator part, Whittle's likelihood, BIC; the coherence ρ between the channels). The
    estimate is ẑ = G·y over the window, so its noise error is G·e and Cov = (1/π)∫ Re(Ĝ_a Ĝ_b*) ρ_ab
    √(S_a S_b) dω: a quadratic form of the taps, evaluated on a DFT grid of the taps (exact for white noise).

    **The lag's cost.** The taps on the R − L samples after the newest multiply their forecast. The forecast
    model (an AR(p) of the first differences, innovation variance σ²) gives the future samples' errors as
    y_{k+h} − ŷ_{k+h} = Σ_{m ≤ h} Ψ_{h−m} η_{k+m} (Ψ the cumulative sum of the model's impulse response), so the
    estimate's error from the forecast is Σ_m c_m η_{k+m}, c_{d,m} = Σ_{h ≥ m} o_{d,h} Ψ_{h−m}, of covariance
    σ² c cᵀ. That is the forecast error of the samples, motion and noise together; the noise's own share
    (its forecast through the taps less its future values through the future taps, a quadratic form like the
    noise part's) is taken out, leaving the motion's: zero once the lag covers the filter's reach."""
    from .uncertainty.noise import _estimate
    from .uncertainty.operators import theta_operator

    C = len(model.channels)
    D = _STATE_ANGLES + (2 if C == 5 else 0)
    names = tuple(c.name for c in model.channels)
    finfo = {"type": "whittaker", "order": [c.order for c in model.channels],
             "lambda": [c.lam for c in model.channels]}
    applied = {"derivative": {"method": "central", "accuracy": int(spec.central_accuracy)}}
    ops = [theta_operator(j, names[j], applied, fs, filter_info=finfo) for j in range(C)]
    est, rho, coherence = _estimate(y, smoothed, ops, fs, int(spec.auto_max_frames), names)
    G = model.stacked  # (C, 3, W), aligned on the newest sample
    W = G.shape[2]
    futures = [max(0, (o.shape[1] - 1) // 2 - lag) for o in filters]
    n_fft = int(fft.next_fast_len(max(8 * (W + max(futures)), 4096), real=True))
    n_fft += n_fft % 2
    K = n_fft // 2 + 1
    omega = 2.0 * np.pi * np.arange(K) / n_fft
    weights = np.full(K, 2.0 / n_fft)
    weights[0] = weights[-1] = 1.0 / n_fft
    Gf = fft.rfft(G, n=n_fft, axis=2)  # (C, 3, K)
    spectra = [e.spectrum for e in est]
    S = np.stack([np.maximum(sp(omega), 0.0) for sp in spectra])  # (C, K)
    noise = np.zeros((D, D))
    for a in range(C):
        for b in range(a, C):
            if a != b and rho[a, b] == 0.0:
                continue
            Sab = S[a] if a == b else rho[a, b] * np.sqrt(S[a] * S[b])
            X = np.einsum("dk,ek->de", Gf[a] * (Sab * weights), np.conj(Gf[b])).real  # (3, 3)
            for d, ia in _state_rows(a):
                for e_, ib in _state_rows(b):
                    noise[ia, ib] = X[d, e_]
                    noise[ib, ia] = X[d, e_]
    lag_cov = np.zeros((D, D))
    lag_echo = []
    for j, (ch, o, Fn) in enumerate(zip(model.channels, filters, futures)):
        if Fn == 0:
            lag_echo.append({"channel": ch.name, "future_frames": 0, "basis": "none: the lag covers the "
                             "smoother's reach, the estimate needs no forecast"})
            continue
        R = (o.shape[1] - 1) // 2
        js = np.arange(-R, R + 1)
        fut = js > lag
        of = o[:, fut]  # (3, F) weights on y_{k+1..k+F}
        ar = ch.ar
        impulse = np.zeros(Fn)
        impulse[0] = 1.0
        psi = signal.lfilter([1.0], np.concatenate([[1.0], -ar]), impulse)
        Psi = np.cumsum(psi)
        c = np.stack([signal.correlate(of[d], Psi, mode="full", method="auto")[Fn - 1:2 * Fn - 1] for d in range(3)])
        total = innovations[j] * (c @ c.T)
        # the noise's share: its forecast through the taps (G less the taps' direct part) less its future values
        direct = np.zeros((3, W))
        direct[:, W - 1 - lag + js[~fut]] = o[:, ~fut]
        v = np.concatenate([G[j] - direct, -of], axis=1)
        Vf = fft.rfft(v, n=n_fft, axis=1)
        share = np.einsum("dk,ek->de", Vf * (S[j] * weights), np.conj(Vf)).real
        part = _psd(total - share)
        for d, ia in _state_rows(j):
            for e_, ib in _state_rows(j):
                lag_cov[ia, ib] = part[d, e_]
        lag_echo.append({"channel": ch.name, "future_frames": Fn, "forecast_innovation_sd": math.sqrt(innovations[j]),
                         "theta_ddot_sd": [math.sqrt(max(total[2, 2], 0.0)), math.sqrt(max(share[2, 2], 0.0)),
                                           math.sqrt(max(part[2, 2], 0.0))],
                         "theta_ddot_sd_is": "[the samples' forecast error through the taps, the noise's share, the "
                                             "motion's (the lag part)]"})
    scale = [("rad", "rad/s", "rad/s²")] * 3 + [("m", "m/s", "m/s²")] * 2
    sds = []
    for j, ch in enumerate(model.channels):
        rows = _state_rows(j)
        sds.append({"channel": ch.name, **{f"{('theta', 'theta_dot', 'theta_ddot')[d]}_sd_{scale[j][d]}":
                                           [math.sqrt(max(noise[i, i], 0.0)), math.sqrt(max(lag_cov[i, i], 0.0))]
                                           for d, i in rows}})
    noise_echo = []
    for j, e in enumerate(est):
        desc = e.spectrum.describe()
        if j >= 3:
            desc = {k.replace("_rad", "_m"): v for k, v in desc.items()}
        noise_echo.append({"channel": names[j], **desc})
    echo = {"parts": list(BAND_PARTS), "combined": "root-sum-square of the parts (independent: the noise and the "
            "motion's forecast error are)", "includes": list(BAND_INCLUDES), "excludes": list(BAND_EXCLUDES),
            "noise": {"channels": noise_echo, **({"coherence": coherence} if coherence else {}),
                      "propagation": "a quadratic form of the fixed-lag taps with the noise's autocovariance, "
                      "once per learnt model; per frame through dF = M(θ) dθ̈ + ∂F/∂θ dθ + ∂F/∂θ̇ dθ̇ (+ ∂F/∂a da)",
                      "learnt_from_frames": int(y.shape[0])},
            "lag": {"channels": lag_echo, "basis": "the forecast model's h-step errors of the samples (its impulse "
                    "response and innovation variance, Burg's scaled by N/(N − p) for the p coefficients fitted) "
                    "through the taps on the samples not yet seen, less the noise's share"},
            "state_sd": sds, "state_sd_is": "[noise part, lag part] of each estimate, in its unit",
            "units": "N·m"}
    return BandModel(noise, lag_cov, _root(noise + lag_cov), _root(noise), echo)


# =============================================================================================
# Forces, one frame or many, in closed form

class FrameDynamics:
    """Per frame, in the order of :data:`DYNAMICS_COLUMNS`: F, the joint moments, the five parts, the CG
    forces (NaN where a segment they depend on is within ``cg_margin_deg`` of horizontal), M and the
    force at the base, from absolute θ, θ̇, θ̈ (rad) and the base's acceleration (m/s², or zero). The
    closed forms of :mod:`hns_core.equations` (``"nonlinear"``: M(θ)θ̈ + h(θ, θ̇) + G(θ) + S(θ) + B) or
    the corrected small-angle model (``"linear"``), as :meth:`hns_core.dynamics.Chain.inverse_dynamics`
    gives them (tested against it): :meth:`one` for one frame in plain floats (a few µs), :meth:`many`
    for frames in numpy."""

    def __init__(self, options: AnalysisOptions) -> None:
        from .equations import gravity_stiffness, spring_stiffness

        sub = options.subject
        self.linear = options.model == "linear"
        M0 = mass_matrix_upright(sub)
        self.M0 = M0
        self.m = (float(M0[0, 0]), float(M0[1, 1]), float(M0[2, 2]), float(M0[0, 1]), float(M0[0, 2]),
                  float(M0[1, 2]))
        self.gamma = tuple(float(v) for v in mass_moments(sub))
        self.g = float(sub.gravity)
        self.mass = float(sum(seg.mass for seg in sub.segments))
        self.L = tuple(float(seg.length) for seg in sub.segments)
        self.a = tuple(float(seg.com) for seg in sub.segments)
        self.k = tuple(float(v) for v in sub.stiffness)
        self.springs = any(self.k)
        self.K_s = tuple(tuple(float(v) for v in row) for row in spring_stiffness(sub))
        self.K_g = tuple(float(gravity_stiffness(sub)[i, i]) for i in range(3))
        self.margin = horizontal_cos(options.cg_margin_deg)  # as the offline answer's
        self.subject = sub
        self._subject_part(options.subject.sd)
        ell = np.array([[self.a[0], 0.0, 0.0], [self.L[0], self.a[1], 0.0], [self.L[0], self.L[1], self.a[2]]])
        self._spring_A = ell.T @ (np.array(self.k)[:, None] * ell)  # Lᵀ diag(k) L, L = Jx(0)

    def one(self, q: Any, w: Any, acc: Any, ax: float = 0.0, ay: float = 0.0) -> list[float]:
        """One frame: q, w, acc the three θ, θ̇, θ̈; ax, ay the base's acceleration."""
        q1, q2, q3 = q
        w1, w2, w3 = w
        a1, a2, a3 = acc
        m11, m22, m33, m12, m13, m23 = self.m
        g1, g2, g3 = self.gamma
        L1, L2, _ = self.L
        b1, b2, b3 = self.a
        if self.linear:
            s1, s2, s3 = q1, q2, q3  # the small-angle model: sin θ → θ in G, S and B; cos θ → 1
            c1 = c2 = c3 = 1.0
            c12 = c13 = c23 = 1.0
            i1 = m11 * a1 + m12 * a2 + m13 * a3
            i2 = m12 * a1 + m22 * a2 + m23 * a3
            i3 = m13 * a1 + m23 * a2 + m33 * a3
            k1, k2, k3 = self.K_g
            gr1, gr2, gr3 = k1 * q1, k2 * q2, k3 * q3
            co1 = co2 = co3 = 0.0
            (s11, s12_, s13_), (s21, s22, s23_), (s31, s32, s33) = self.K_s
            sp1 = s11 * q1 + s12_ * q2 + s13_ * q3
            sp2 = s21 * q1 + s22 * q2 + s23_ * q3
            sp3 = s31 * q1 + s32 * q2 + s33 * q3
            ba1, ba2, ba3 = g1 * (ax - ay * q1), g2 * (ax - ay * q2), g3 * (ax - ay * q3)
            fx = self.mass * ax + g1 * a1 + g2 * a2 + g3 * a3
            fy = self.mass * (self.g + ay)
        else:
            s1, s2, s3 = math.sin(q1), math.sin(q2), math.sin(q3)
            c1, c2, c3 = math.cos(q1), math.cos(q2), math.cos(q3)
            c12, c13, c23 = c1 * c2 + s1 * s2, c1 * c3 + s1 * s3, c2 * c3 + s2 * s3
            n12, n13, n23 = s1 * c2 - c1 * s2, s1 * c3 - c1 * s3, s2 * c3 - c2 * s3
            i1 = m11 * a1 + m12 * c12 * a2 + m13 * c13 * a3
            i2 = m12 * c12 * a1 + m22 * a2 + m23 * c23 * a3
            i3 = m13 * c13 * a1 + m23 * c23 * a2 + m33 * a3
            v1, v2, v3 = w1 * w1, w2 * w2, w3 * w3
            co1 = m12 * n12 * v2 + m13 * n13 * v3
            co2 = -m12 * n12 * v1 + m23 * n23 * v3
            co3 = -m13 * n13 * v1 - m23 * n23 * v2
            g = self.g
            gr1, gr2, gr3 = -g * g1 * s1, -g * g2 * s2, -g * g3 * s3
            if self.springs:
                k1, k2, k3 = self.k
                x1 = b1 * s1
                x2 = L1 * s1 + b2 * s2
                x3 = L1 * s1 + L2 * s2 + b3 * s3
                sp1 = 2 * c1 * (k1 * b1 * x1 + L1 * (k2 * x2 + k3 * x3))
                sp2 = 2 * c2 * (k2 * b2 * x2 + k3 * L2 * x3)
                sp3 = 2 * c3 * (k3 * b3 * x3)
            else:
                sp1 = sp2 = sp3 = 0.0
            ba1, ba2, ba3 = g1 * (c1 * ax - s1 * ay), g2 * (c2 * ax - s2 * ay), g3 * (c3 * ax - s3 * ay)
            fx = g1 * (c1 * a1 - s1 * v1) + g2 * (c2 * a2 - s2 * v2) + g3 * (c3 * a3 - s3 * v3) + self.mass * ax
            fy = self.mass * (g + ay) - (g1 * (s1 * a1 + c1 * v1) + g2 * (s2 * a2 + c2 * v2) + g3 * (s3 * a3 + c3 * v3))
        F1 = i1 + co1 + gr1 + ba1 + sp1
        F2 = i2 + co2 + gr2 + ba2 + sp2
        F3 = i3 + co3 + gr3 + ba3 + sp3
        nan = math.nan
        lim = self.margin
        bad1, bad2, bad3 = abs(c1) < lim or c1 == 0, abs(c2) < lim or c2 == 0, abs(c3) < lim or c3 == 0
        f3 = nan if bad3 else F3 / (b3 * c3)
        f2 = nan if (bad2 or bad3) else (F2 / c2 - L2 * f3) / b2
        f1 = nan if (bad1 or bad2 or bad3) else (F1 / c1 - L1 * (f2 + f3)) / b1
        M12, M13, M23 = m12 * c12, m13 * c13, m23 * c23
        return [F1, F2, F3, F1 + F2 + F3, F2 + F3, F3, i1, i2, i3, co1, co2, co3, gr1, gr2, gr3, sp1, sp2, sp3,
                ba1, ba2, ba3, f1, f2, f3, m11, M12, M13, M12, m22, M23, M13, M23, m33, fx, fy]

    def rows_one(self, q: Any, w: Any, acc: Any, ax: float = 0.0, ay: float = 0.0, base: bool = False) -> list[float]:
        """F's linearisation at one frame in plain floats, row by row (F1, F2, F3), its columns the state of
        :data:`hns_core.uncertainty.noise.STATE` (∂F/∂θ, ∂F/∂θ̇, M(θ), then ∂F/∂a with ``base``): the entries
        of :func:`hns_core.equations.linearisation_from` and :func:`~hns_core.equations.mass_matrix_from`."""
        q1, q2, q3 = q
        m11, m22, m33, m12, m13, m23 = self.m
        g1, g2, g3 = self.gamma
        if self.linear:
            (s11, s12, s13), (s21, s22, s23), (s31, s32, s33) = self.K_s
            k1, k2, k3 = self.K_g
            r1 = [k1 + s11 - g1 * ay, s12, s13, 0.0, 0.0, 0.0, m11, m12, m13]
            r2 = [s21, k2 + s22 - g2 * ay, s23, 0.0, 0.0, 0.0, m12, m22, m23]
            r3 = [s31, s32, k3 + s33 - g3 * ay, 0.0, 0.0, 0.0, m13, m23, m33]
            if base:
                r1 += [g1, -g1 * q1]
                r2 += [g2, -g2 * q2]
                r3 += [g3, -g3 * q3]
            return r1 + r2 + r3
        w1, w2, w3 = w
        a1, a2, a3 = acc
        s1, s2, s3 = math.sin(q1), math.sin(q2), math.sin(q3)
        c1, c2, c3 = math.cos(q1), math.cos(q2), math.cos(q3)
        c12, c13, c23 = c1 * c2 + s1 * s2, c1 * c3 + s1 * s3, c2 * c3 + s2 * s3
        n12, n13, n23 = s1 * c2 - c1 * s2, s1 * c3 - c1 * s3, s2 * c3 - c2 * s3
        # the pairs' terms: P_ij = μ(cos Δ θ̇_j² − sin Δ θ̈_j) (∂/∂θ_i of F_i's), P_ji = μ(cos Δ θ̇_i² + sin Δ θ̈_i)
        p12, p21 = m12 * (c12 * w2 * w2 - n12 * a2), m12 * (c12 * w1 * w1 + n12 * a1)
        p13, p31 = m13 * (c13 * w3 * w3 - n13 * a3), m13 * (c13 * w1 * w1 + n13 * a1)
        p23, p32 = m23 * (c23 * w3 * w3 - n23 * a3), m23 * (c23 * w2 * w2 + n23 * a2)
        gy = self.g + ay
        t11 = p12 + p13 - g1 * (gy * c1 + ax * s1)
        t22 = p21 + p23 - g2 * (gy * c2 + ax * s2)
        t33 = p31 + p32 - g3 * (gy * c3 + ax * s3)
        t12, t13, t21, t23, t31, t32 = -p12, -p13, -p21, -p23, -p31, -p32
        if self.springs:
            (A11, A12, A13), (_, A22, A23), (_, _, A33), (qq1, qq2, qq3) = self._spring_terms(s1, s2, s3)
            t11 += 2 * (c1 * A11 * c1 - s1 * qq1)
            t22 += 2 * (c2 * A22 * c2 - s2 * qq2)
            t33 += 2 * (c3 * A33 * c3 - s3 * qq3)
            t12 += 2 * c1 * A12 * c2
            t21 += 2 * c2 * A12 * c1
            t13 += 2 * c1 * A13 * c3
            t31 += 2 * c3 * A13 * c1
            t23 += 2 * c2 * A23 * c3
            t32 += 2 * c3 * A23 * c2
        M12, M13, M23 = m12 * c12, m13 * c13, m23 * c23
        r1 = [t11, t12, t13, 0.0, 2 * m12 * n12 * w2, 2 * m13 * n13 * w3, m11, M12, M13]
        r2 = [t21, t22, t23, -2 * m12 * n12 * w1, 0.0, 2 * m23 * n23 * w3, M12, m22, M23]
        r3 = [t31, t32, t33, -2 * m13 * n13 * w1, -2 * m23 * n23 * w2, 0.0, M13, M23, m33]
        if base:
            r1 += [g1 * c1, -g1 * s1]
            r2 += [g2 * c2, -g2 * s2]
            r3 += [g3 * c3, -g3 * s3]
        return r1 + r2 + r3

    def _spring_terms(self, s1: float, s2: float, s3: float) -> tuple:
        """A = Lᵀ diag(k) L (its rows) and q = Lᵀ diag(k) L s, L = Jx(0) (spring_jacobian_from's)."""
        A = self._spring_A
        q = A @ np.array([s1, s2, s3])
        return tuple(A.tolist()) + (tuple(q.tolist()),)

    # --- the band's subject part and the per-frame variances ------------------------------------------

    def _subject_part(self, sd: Any) -> None:
        """The subject part of the band, as the offline band has it (:mod:`hns_core.uncertainty.subject_part`): F is
        linear in the lumped inertial parameters, F = Y(θ, θ̇, θ̈) π, so dF = Y · (∂π/∂p) dp over the subject's
        primaries p (their spread: a measured value's sd, a default's between-person spread). ``subject_factor``
        (9, r): ∂π/∂p times the primaries' covariance factor; ``subject_slow``: the springs or gravity are
        spread too (or there are springs, whose term depends on the lengths), whose columns the offline code
        adds per frame in numpy, so frames are then taken by the vectorised path."""
        from .equations import lumped_jacobian
        from .uncertainty.subject_part import subject_spread

        sub = self.subject
        spread = subject_spread(sub, sd)
        self.subject_sd = sd  # the band's echo is made from these each time (subject_echo), not kept
        self.subject_slow = False
        self.subject_factor: np.ndarray | None = None
        self._spread_G: np.ndarray | None = None
        if spread.empty:
            return
        G = spread.gradient_factor()
        self._spread_springs = bool(any(sub.stiffness) or np.any(G[12:15]))
        self._spread_gravity = bool(np.any(G[15]))
        LJG = lumped_jacobian(sub) @ G[:12]
        if self._spread_springs or self._spread_gravity:
            self.subject_slow = True
            self._spread_G = G
        else:
            w, V = np.linalg.eigh(LJG @ LJG.T)
            keep = w > max(float(w.max()), 0.0) * 1e-14
            LJG = np.ascontiguousarray(V[:, keep] * np.sqrt(w[keep]))
        self.subject_factor = LJG

    def regressor_one(self, q: Any, w: Any, acc: Any, ax: float = 0.0, ay: float = 0.0,
                      base: bool = False) -> list[float]:
        """The joint-torque regressor Y (3 × 9, row by row) of one frame in plain floats: F = Y π, π the lumped
        parameters (M11, M22, M33, μ12, μ13, μ23, γ1, γ2, γ3): :func:`hns_core.equations.regressor_from`'s
        entries (:func:`~hns_core.equations.linear_regressor_from`'s for the linear model)."""
        q1, q2, q3 = q
        a1, a2, a3 = acc
        g = self.g
        gy = g + ay
        if self.linear:
            y1, y2, y3 = (ax - gy * q1, ax - gy * q2, ax - gy * q3) if base else (-g * q1, -g * q2, -g * q3)
            return [a1, 0.0, 0.0, a2, a3, 0.0, y1, 0.0, 0.0,
                    0.0, a2, 0.0, a1, 0.0, a3, 0.0, y2, 0.0,
                    0.0, 0.0, a3, 0.0, a1, a2, 0.0, 0.0, y3]
        w1, w2, w3 = w
        s1, s2, s3 = math.sin(q1), math.sin(q2), math.sin(q3)
        c1, c2, c3 = math.cos(q1), math.cos(q2), math.cos(q3)
        c12, c13, c23 = c1 * c2 + s1 * s2, c1 * c3 + s1 * s3, c2 * c3 + s2 * s3
        n12, n13, n23 = s1 * c2 - c1 * s2, s1 * c3 - c1 * s3, s2 * c3 - c2 * s3
        v1, v2, v3 = w1 * w1, w2 * w2, w3 * w3
        if base:
            y1, y2, y3 = ax * c1 - gy * s1, ax * c2 - gy * s2, ax * c3 - gy * s3
        else:
            y1, y2, y3 = -g * s1, -g * s2, -g * s3
        return [a1, 0.0, 0.0, c12 * a2 + n12 * v2, c13 * a3 + n13 * v3, 0.0, y1, 0.0, 0.0,
                0.0, a2, 0.0, c12 * a1 - n12 * v1, 0.0, c23 * a3 + n23 * v3, 0.0, y2, 0.0,
                0.0, 0.0, a3, 0.0, c13 * a1 - n13 * v1, c23 * a2 - n23 * v2, 0.0, 0.0, y3]

    def frame_map(self, factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, S) for one frame: with x F's three rows (:meth:`rows_one`) then, with a subject part on the fast
        path, the regressor's (:meth:`regressor_one`), flattened, the six variances (F1–F3, then the lumbosacral,
        cervicothoracic and craniocervical moments, τ = T⁻ᵀF) are S·(B x)²: B stacks (row k of T⁻ᵀ) ⊗ factorᵀ
        (and ⊗ the subject factor's transpose), S sums each block. Two products per frame instead of a dozen
        numpy calls; made once per learnt model."""
        T = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0],
                      [0.0, 0.0, 1.0]])
        sub = None if self.subject_slow else self.subject_factor
        D = factor.shape[0]
        r = factor.shape[1] + (0 if sub is None else sub.shape[1])
        B = np.zeros((6 * r, 3 * D + (0 if sub is None else 27)))
        for k in range(6):
            B[k * r:k * r + factor.shape[1], :3 * D] = np.kron(T[k][None, :], factor.T)
            if sub is not None:
                B[k * r + factor.shape[1]:(k + 1) * r, 3 * D:] = np.kron(T[k][None, :], sub.T)
        return np.ascontiguousarray(B), np.kron(np.eye(6), np.ones(r))

    @staticmethod
    def sd_one(x: list[float], fmap: tuple[np.ndarray, np.ndarray]) -> list[float]:
        """The standard uncertainties of F1–F3 and of the three joint moments of one frame from its rows (and
        regressor) ``x`` and :meth:`frame_map`."""
        B, S = fmap
        Y = B.dot(x)
        return [math.sqrt(v) for v in S.dot(Y * Y).tolist()]

    def subject_variances(self, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray,
                          acc: np.ndarray | None) -> np.ndarray | None:
        """(n, 6): the subject part's variances of F and of the joint moments, by the offline band's own code
        (:func:`hns_core.uncertainty.estimate`'s); None when the subject has no spread."""
        from . import equations as eq
        from .uncertainty.noise import _norms_with_moments
        from .uncertainty.subject_part import resolved_gradients

        LJG = self.subject_factor
        if LJG is None:
            return None
        n = th.shape[0]
        s, c = np.sin(th), np.cos(th)
        Y = (eq.linear_regressor_from(th, thdd, self.g, acc) if self.linear else
             eq.regressor_from(s, c, thd, thdd, self.g, acc))
        Dm = (Y.reshape(n * 3, -1) @ LJG).reshape(n, 3, -1)
        if self.subject_slow:
            Dm += resolved_gradients(self.subject, s, c, np.zeros_like(Y), self.linear, th,
                                     springs=self._spread_springs, gravity=self._spread_gravity) @ self._spread_G
        return _norms_with_moments(Dm)

    def sd_many(self, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray, acc: np.ndarray | None,
                factor: np.ndarray) -> np.ndarray:
        """(n, 6): :meth:`sd_one` for every frame, in numpy (the rows by the offline band's own code)."""
        from .uncertainty import _coefficients
        from .uncertainty.noise import _norms_with_moments

        n = th.shape[0]
        s, c = np.sin(th), np.cos(th)
        Cbuf = np.zeros((n, 3, _STATE_ANGLES + (0 if acc is None else 2)))
        Cm = _coefficients(self.subject, th, thd, thdd, acc, self.linear, self.M0, s, c, Cbuf,
                           None if self.linear else eq_pair_trig(s, c))
        var = _norms_with_moments(Cm @ factor)
        sub = self.subject_variances(th, thd, thdd, acc)
        if sub is not None:
            var += sub
        return np.sqrt(np.maximum(var, 0.0))

    def many(self, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray, acc: np.ndarray | None) -> np.ndarray:
        """(n, 35): :meth:`one` for every frame, in numpy."""
        n = th.shape[0]
        out = np.empty((n, len(DYNAMICS_COLUMNS)))
        m11, m22, m33, m12, m13, m23 = self.m
        gam = np.array(self.gamma)
        ax = np.zeros(n) if acc is None else acc[:, 0]
        ay = np.zeros(n) if acc is None else acc[:, 1]
        if self.linear:
            s, c = th, np.ones_like(th)
            cc = np.ones((n, 3))
            inertial = thdd @ self.M0.T
            cor = np.zeros((n, 3))
            grav = th * np.array(self.K_g)
            spring = th @ np.array(self.K_s).T
            base = gam * (ax[:, None] - ay[:, None] * th)
            fx = self.mass * ax + thdd @ gam
            fy = self.mass * (self.g + ay)
        else:
            s, c = np.sin(th), np.cos(th)
            cc = np.stack([c[:, 0] * c[:, 1] + s[:, 0] * s[:, 1], c[:, 0] * c[:, 2] + s[:, 0] * s[:, 2],
                           c[:, 1] * c[:, 2] + s[:, 1] * s[:, 2]], axis=1)
            nn = np.stack([s[:, 0] * c[:, 1] - c[:, 0] * s[:, 1], s[:, 0] * c[:, 2] - c[:, 0] * s[:, 2],
                           s[:, 1] * c[:, 2] - c[:, 1] * s[:, 2]], axis=1)
            a1, a2, a3 = thdd.T
            inertial = np.stack([m11 * a1 + m12 * cc[:, 0] * a2 + m13 * cc[:, 1] * a3,
                                 m12 * cc[:, 0] * a1 + m22 * a2 + m23 * cc[:, 2] * a3,
                                 m13 * cc[:, 1] * a1 + m23 * cc[:, 2] * a2 + m33 * a3], axis=1)
            v = thd * thd
            cor = np.stack([m12 * nn[:, 0] * v[:, 1] + m13 * nn[:, 1] * v[:, 2],
                            -m12 * nn[:, 0] * v[:, 0] + m23 * nn[:, 2] * v[:, 2],
                            -m13 * nn[:, 1] * v[:, 0] - m23 * nn[:, 2] * v[:, 1]], axis=1)
            grav = -self.g * gam * s
            spring = np.zeros((n, 3))
            if self.springs:
                k1, k2, k3 = self.k
                (L1, L2, _), (b1, b2, b3) = self.L, self.a
                x1 = b1 * s[:, 0]
                x2 = L1 * s[:, 0] + b2 * s[:, 1]
                x3 = L1 * s[:, 0] + L2 * s[:, 1] + b3 * s[:, 2]
                spring[:, 0] = 2 * c[:, 0] * (k1 * b1 * x1 + L1 * (k2 * x2 + k3 * x3))
                spring[:, 1] = 2 * c[:, 1] * (k2 * b2 * x2 + k3 * L2 * x3)
                spring[:, 2] = 2 * c[:, 2] * (k3 * b3 * x3)
            base = gam * (c * ax[:, None] - s * ay[:, None])
            fx = ((c * thdd - s * v) * gam).sum(axis=1) + self.mass * ax
            fy = self.mass * (self.g + ay) - ((s * thdd + c * v) * gam).sum(axis=1)
        F = inertial + cor + grav + base + spring
        out[:, 0:3] = F
        out[:, 3] = F.sum(axis=1)
        out[:, 4] = F[:, 1] + F[:, 2]
        out[:, 5] = F[:, 2]
        for i, part in enumerate((inertial, cor, grav, spring, base)):
            out[:, 6 + 3 * i:9 + 3 * i] = part
        (L1, L2, _), (b1, b2, b3) = self.L, self.a
        bad = (np.abs(c) < self.margin) | (c == 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f3 = F[:, 2] / (b3 * c[:, 2])
            f2 = (F[:, 1] / c[:, 1] - L2 * f3) / b2
            f1 = (F[:, 0] / c[:, 0] - L1 * (f2 + f3)) / b1
        f3[bad[:, 2]] = np.nan
        f2[bad[:, 1] | bad[:, 2]] = np.nan
        f1[bad.any(axis=1)] = np.nan
        out[:, 21], out[:, 22], out[:, 23] = f1, f2, f3
        out[:, 24], out[:, 28], out[:, 32] = m11, m22, m33
        out[:, 25] = out[:, 27] = m12 * cc[:, 0]
        out[:, 26] = out[:, 30] = m13 * cc[:, 1]
        out[:, 29] = out[:, 31] = m23 * cc[:, 2]
        out[:, 33], out[:, 34] = fx, fy
        return out


def _record_columns(base: bool, band: bool = False) -> tuple[ResultColumn, ...]:
    """The result columns of a stream's full record, in the tables' order (results.COLUMNS): with ``band``
    the standard uncertainties of F and of the joint moments (their totals; the parts are in the echo, not
    per frame), never strength_pct (not computed frame by frame)."""
    def wanted(c: ResultColumn) -> bool:
        if c.key[0] == "strength_pct":
            return False
        if c.group == "uncertainty":
            return band and (c.key[0] in ("F1_sd", "F2_sd", "F3_sd") or c.key[0] == "joint_moments_sd")
        return True

    cols = sorted((c for c in COLUMNS if wanted(c)), key=lambda c: c.order)
    return tuple(c for c in cols if base or not c.key[-1].startswith("base_") or len(c.key) == 1)


def record_layout(columns: tuple[ResultColumn, ...], options: AnalysisOptions) -> tuple[np.ndarray, list[str]]:
    """The columns of a full record a client gets (indices, names): the tables' rule for ``omit``
    (the edge and interpolated flags stay whatever is omitted) and M only with include_mass_matrix."""
    omit = set(options.omit)
    keep = [i for i, c in enumerate(columns) if (c.table_group is None or c.table_group not in omit)
            and (c.key[0] != "M" or options.include_mass_matrix)]
    return np.array(keep), [columns[i].name for i in keep]


#: The result keys FrameDynamics writes, in its order (the tables' order of results.COLUMNS).
DYNAMICS_COLUMNS: tuple[tuple[str, ...], ...] = tuple(
    c.key for c in _record_columns(False) if c.key[0] not in ("time", "kinematics"))


# =============================================================================================
# Events

@dataclass(frozen=True, eq=False)
class Frames:
    """Final answers for consecutive frames: ``record`` (n, len(columns)), one row per frame, its columns
    the result columns ``columns`` (the tables' order of :mod:`hns_core.results`: time, kinematics, F,
    joint moments, parts, CG forces, M, force at the base, the edge and interpolated flags as 0/1).
    :meth:`get` reads a column by its result key."""

    record: np.ndarray
    columns: tuple[ResultColumn, ...]
    position: dict[tuple[str, ...], int]

    @property
    def n(self) -> int:
        return int(self.record.shape[0])

    def get(self, *key: str) -> np.ndarray:
        return self.record[:, self.position[key]]

    def block(self, *keys: tuple[str, ...]) -> np.ndarray:
        return self.record[:, [self.position[k] for k in keys]]

    @property
    def time(self) -> np.ndarray:
        return self.get("time")

    def kinematics(self, name: str) -> np.ndarray:
        """(n, 3) θ, θ̇, θ̈ or θ_raw: ``name`` "theta", "theta_dot", "theta_ddot" or "theta_raw"."""
        suffix = name[len("theta"):]
        return self.block(*(("kinematics", f"theta{j}{suffix}") for j in (1, 2, 3)))

    @property
    def F(self) -> np.ndarray:
        return self.block(("F1",), ("F2",), ("F3",))


@dataclass(frozen=True)
class Notice:
    """Something the client must be told: ``kind`` one of "smoothing" (λ learnt or changed), "gap"
    (frames interpolated), "restart" (the filter started again), "duplicate" (a repeated frame dropped)."""

    kind: str
    message: str
    frame: int | None = None
    time: float | None = None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Refusal:
    """A frame that was not used, and why: its stream frame number and the field (a core path) at fault."""

    frame: int
    path: tuple[Any, ...]
    detail: str


Event = Frames | Notice | Refusal


# =============================================================================================
# The processor

@dataclass(frozen=True)
class StreamConfig:
    """What a stream was started with. Build it with :meth:`create` (every fault with its path)."""

    sample_rate_hz: float
    lag_s: float
    warmup_s: float
    options: AnalysisOptions
    base: bool

    @property
    def lag_frames(self) -> int:
        return int(round(self.lag_s * self.sample_rate_hz))

    @property
    def channels(self) -> int:
        return 5 if self.base else 3

    @property
    def spec(self) -> ProcessingSpec:
        return self.options.processing

    @classmethod
    def create(cls, *, sample_rate_hz: Any, lag_s: Any = DEFAULT_LAG_S, warmup_s: Any = WARMUP_S,
               base_motion: Any = "fixed", options: AnalysisOptions) -> StreamConfig:
        fs = _number(sample_rate_hz, ("sample_rate_hz",), MIN_SAMPLE_RATE_HZ, MAX_SAMPLE_RATE_HZ, "Hz")
        lag = _number(lag_s, ("lag_s",), 0.0, MAX_LAG_S, "s")
        if round(lag * fs) < MIN_LAG_FRAMES:
            raise ProcessingError(f"lag_s = {lag:g} s is {round(lag * fs)} frame(s) at {fs:g} Hz; the central "
                                  f"differences need at least {MIN_LAG_FRAMES} frames after the one answered",
                                  path=("lag_s",), expected=f"at least {MIN_LAG_FRAMES / fs:.4g} s")
        warm = _number(warmup_s, ("warmup_s",), 0.0, MAX_WARMUP_S, "s")
        if base_motion not in BASE_MOTIONS:
            raise ProcessingError(f"base_motion must be one of {', '.join(BASE_MOTIONS)}, got {base_motion!r}",
                                  path=("base_motion",), expected=" or ".join(f'"{b}"' for b in BASE_MOTIONS))
        check_spec(options.processing)
        if options.normalise != "none":
            raise ProcessingError(f"normalise = {options.normalise!r} is not available for a stream: its records are "
                                  "in N·m and N (divide by the subject's mass, or m·g·h, on your side)",
                                  path=("normalise",), expected='"none"')
        if options.model not in MODELS:
            raise ProcessingError(f"unknown model {options.model!r}", path=("model",))
        return cls(fs, lag, warm, options, base_motion == "channels")


def _number(value: Any, path: tuple[str, ...], lo: float, hi: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ProcessingError(f"{path[0]} must be a finite number ({unit}), got {value!r}", path=path,
                              expected=f"a number from {lo:g} to {hi:g} {unit}")
    v = float(value)
    if not lo <= v <= hi or (lo == 0 and path[0] == "sample_rate_hz" and v <= 0):
        raise ProcessingError(f"{path[0]} = {v:g} {unit} is outside {lo:g}–{hi:g} {unit}", path=path,
                              expected=f"a number from {lo:g} to {hi:g} {unit}")
    return v


def check_spec(spec: ProcessingSpec) -> None:
    """Refuse processing choices a stream cannot honour (each with its field and why)."""
    default = ProcessingSpec()
    for name in spec.changed():
        if name in HONOURED_PROCESSING:
            continue
        raise ProcessingError(f"processing.{name} = {getattr(spec, name)!r} cannot be honoured by a stream: "
                              f"{_REFUSED_WHY.get(name, 'not applicable')}", path=("processing", name),
                              expected=f"{getattr(default, name)!r} (the default) or leave it out")


@dataclass
class LearnJob:
    """A learning step to run (off the caller's loop, if it likes): ``run()`` is pure."""

    y: np.ndarray
    fs: float
    spec: ProcessingSpec
    lag: int
    names: tuple[str, ...]
    frame: int
    segment: int
    band: bool = True

    def run(self) -> StreamModel:
        return learn(self.y, self.fs, self.spec, self.lag, self.names, self.frame, band=self.band)


class _Ring:
    """The last ``cap`` frames of R rows (channel values, then flags), each row's frames contiguous and
    oldest first, without growing: ``buf[:, end − n:end]``."""

    def __init__(self, cap: int, rows: int) -> None:
        self.cap = cap
        self.buf = np.empty((rows, 2 * cap))
        self.end = 0
        self.n = 0

    def extend(self, cols: np.ndarray) -> None:
        """Append frames: ``cols`` (rows, k)."""
        k = cols.shape[1]
        if k >= self.cap:
            self.buf[:, :self.cap] = cols[:, -self.cap:]
            self.end = self.n = self.cap
            return
        if self.end + k > self.buf.shape[1]:
            keep = min(self.n, self.cap - k)
            self.buf[:, :keep] = self.buf[:, self.end - keep:self.end]
            self.end = self.n = keep
        self.buf[:, self.end:self.end + k] = cols
        self.end += k
        self.n = min(self.n + k, self.cap)

    def last(self, k: int | None = None) -> np.ndarray:
        """The last k frames (rows, k), a view."""
        k = self.n if k is None else min(k, self.n)
        return self.buf[:, self.end - k:self.end]


class StreamProcessor:
    """One stream's state. ``push(t, values)`` with frames of (n,) times and (n, C) values in the
    options' unit and convention (C = 3 angles, or 5 with the base's x, y in m) returns the events
    that became due: final frames (:class:`Frames`), :class:`Notice` and :class:`Refusal`. ``stop()``
    answers the last frames with end-of-record processing.

    Learning runs inline unless ``learn_inline`` is False: then :attr:`pending` holds a
    :class:`LearnJob` for the caller to run (say on a thread) and hand to :meth:`adopt`; frames go on
    arriving meanwhile (before the first model they are kept, after it the old model answers them)."""

    def __init__(self, config: StreamConfig, *, learn_inline: bool = True) -> None:
        self.config = config
        self.fs = config.sample_rate_hz
        self.dt = 1.0 / self.fs
        self.lag = config.lag_frames
        self.C = config.channels
        #: each channel's largest value of a human movement (MAX_ABS_VALUES): beyond it a frame is refused
        self._limits = np.array([MAX_ABS_VALUES["theta"]] * 3 + [MAX_ABS_VALUES["base"]] * (self.C - 3))
        self.names = ANGLE_NAMES + (("base x", "base y") if config.base else ())
        spec = config.spec
        self.spec = spec
        self.tol = (_TIME_TOL_SHARE * self.dt if spec.snap_tolerance_s == "auto"
                    else min(float(spec.snap_tolerance_s), 0.5 * self.dt))
        self.max_gap = int(math.floor(float(spec.max_gap_s) * self.fs + 1e-9))
        warmup = max(int(round(config.warmup_s * self.fs)), 4 * max(8, self.lag))
        self.learn_cap = int(min(spec.auto_max_frames, MAX_LEARN_FRAMES, max(round(LEARN_WINDOW_S * self.fs), warmup)))
        # the warm-up's frames wait in the ring until the first model answers them: no more of them than it holds
        # before a model (a longer warm-up, 20 s at 1 kHz or 1 s of lag at 10 kHz, lost its first frames, said
        # "unanswered"); the learning step sees at most learn_cap frames whatever the warm-up
        self.warmup = min(warmup, max(self.learn_cap, self.lag + 8))
        self.learn_inline = learn_inline
        self.max_t = MAX_TIME_FRAMES / self.fs
        self.to_rad = math.pi / 180.0 if config.options.array_unit == "deg" else 1.0
        self.relative = config.options.convention == "relative"
        self.dynamics = FrameDynamics(config.options)
        #: the band (F_sd, joint_moments_sd) unless omit holds "uncertainty"
        self.band = "uncertainty" not in config.options.omit
        self.columns = _record_columns(config.base, self.band)
        #: frames one at a time in plain floats, unless the band's subject part needs the vectorised path
        self.one_path = not (self.band and self.dynamics.subject_slow)
        self._fmap: tuple[np.ndarray, np.ndarray] | None = None
        self.position = {c.key: i for i, c in enumerate(self.columns)}
        self.accuracy = int(spec.central_accuracy)
        self.model: StreamModel | None = None
        self.pending: LearnJob | None = None
        self.history: list[dict[str, Any]] = []  # every smoothing learnt (bounded)
        self.frames_in = 0  # frames received (the stream's frame numbers)
        self.frames_out = 0
        self.refused = 0
        self.duplicates = 0
        self.interpolated_frames = 0
        self.gaps: list[dict[str, Any]] = []
        self.gap_count = 0
        self.restarts: list[dict[str, Any]] = []
        self.restart_count = 0
        self.segment = 0
        self.notes: list[str] = []
        self.max_deviation = 0.0
        self.unanswered = 0
        self._events_left = MAX_EVENTS_PER_MESSAGE  # of the message being pushed
        self._restarts_left = MAX_RESTARTS_PER_MESSAGE
        self._new_segment()

    # --- segments -------------------------------------------------------------------------------

    def _new_segment(self) -> None:
        self.t0: float | None = None
        self.k_last = -1  # grid index of the segment's last frame (its first is 0)
        self.seg_frames = 0  # frames on the segment's grid so far, filled ones included
        self.emitted = 0  # segment frames answered
        self.next_learn = self.warmup
        self.pad = 0  # frames before the segment's first, backcast by the model, that the ring holds
        self.ring = _Ring(max(self.learn_cap, self._window_need()), self.C + 1)  # values, then interpolated

    def _window_need(self) -> int:
        return (self.model.window if self.model is not None else 0) + self.lag + 8

    # --- input ----------------------------------------------------------------------------------

    def push(self, t: Any, values: Any) -> list[Event]:
        """Frames of (n,) times (s) and (n, C) values; returns the events they made due."""
        t = np.asarray(t, dtype=float).reshape(-1)
        v = np.asarray(values, dtype=float)
        if v.ndim == 1:
            v = v.reshape(1, -1)
        if v.shape != (t.shape[0], self.C):
            raise ValueError(f"values of shape {v.shape} for {t.shape[0]} times and {self.C} channels")
        events: list[Event] = []
        self._events_left, self._restarts_left = MAX_EVENTS_PER_MESSAGE, MAX_RESTARTS_PER_MESSAGE
        if t.shape[0] == 1:
            if self.model is None and self.pending is not None:
                self._room(1, events)
            self._push_one(float(t[0]), v[0], events)
            return events
        start, n = 0, t.shape[0]
        while start < n:  # in pieces the ring can hold until they are answered
            size = self._room(min(_CHUNK, n - start), events)
            used, unused, what = self._push(t[start:start + size], v[start:start + size], events, start)
            if what:  # the message made its events: the rest of it is refused, in one error
                first = self.frames_in - size + used
                self.frames_in += n - start - size  # the pieces not taken were received all the same
                self.refused += unused + n - start - size
                events.append(Refusal(first, ("t", start + used), (
                    f"frames {first} to {self.frames_in - 1} (the message's from t[{start + used}] on) were not used: "
                    f"the message would make more than {what} (each costs a notice or error and far more work than a "
                    "frame); send these frames in messages of their own, or check their times and values")))
                break
            start += size
        return events

    def _room(self, want: int, events: list[Event]) -> int:
        """How many of ``want`` frames to take next so that the ring never drops a frame not yet answered (a
        message longer than the ring, or frames arriving faster than a learning step on a thread): before the
        first model, up to the warm-up's learning step first; then no more than the ring holds beside the
        unanswered frames and the model's window. With no room and the first model still being learnt on a
        thread, that step is run here (the thread's result is then not adopted again: :meth:`adopt`)."""
        if self.model is None and self.seg_frames < self.next_learn:
            want = min(want, self.next_learn - self.seg_frames)

        def room() -> int:
            return self.ring.cap - (self.seg_frames - self.emitted) - (self.model.window if self.model else 0)

        if (self.model is None and room() < 1 and self.pending is not None
                and self.pending.segment == self.segment):
            job, self.pending = self.pending, None
            self._adopt(job, job.run(), events)
            self._answer(events)
        return max(1, min(want, room()))

    def _push_one(self, t: float, v: np.ndarray, events: list[Event]) -> None:
        """One frame: the path of a live stream, in plain floats where numpy would cost more."""
        frame = self.frames_in
        self.frames_in += 1
        x = self._convert(v[None])[0]
        good = abs(t) <= self.max_t  # (False for NaN)
        for value, limit in zip(x.tolist(), self._limits.tolist()):
            if not (math.isfinite(value) and abs(value) <= limit):
                good = False
        if not good:
            self._valid(np.array([t]), x[None], frame, events)
            self._after_input(events)
            return
        if self.t0 is not None:
            k = round((t - self.t0) * self.fs)
            dev = abs(t - self.t0 - k * self.dt)
            if k == self.k_last + 1 and dev <= self.tol:
                if dev > self.max_deviation:
                    self.max_deviation = dev
                ring = self.ring
                if ring.end + 1 > ring.buf.shape[1]:
                    ring.extend(np.concatenate([x, [0.0]])[:, None])
                else:
                    ring.buf[:self.C, ring.end] = x
                    ring.buf[self.C, ring.end] = 0.0
                    ring.end += 1
                    if ring.n < ring.cap:
                        ring.n += 1
                self.seg_frames += 1
                self.k_last = k
                # the one frame due, in plain floats, unless a learning step is due now (one already pending
                # counts as started: else, once a step outlasts the next one's due time, every frame took the
                # numpy path, several times dearer, until it ended)
                if (self.model is not None and (self.seg_frames < self.next_learn or self.pending is not None)
                        and self.one_path
                        and self.seg_frames - self.lag - self.emitted == 1
                        and self.emitted + self.lag - self.model.window + 1 >= self.seg_frames - ring.n):
                    self._emit_one(events)
                    return
                self._after_input(events)
                return
        self._one(t, x, frame, events)
        self._after_input(events)

    def _push(self, t: np.ndarray, v: np.ndarray, events: list[Event], row: int = 0) -> tuple[int, int, str]:
        """Frames of a piece of a message whose first is the message's row ``row`` (for the refusals' paths). Returns
        how many of them were taken (all, unless the message made its events), how many of those not taken were not
        refused already, and which budget stopped it ("" if none)."""
        n = t.shape[0]
        first = self.frames_in
        self.frames_in += n
        x = self._convert(v)
        ok = self._usable(t, x)
        bad = np.flatnonzero(~ok)
        if bad.size > self._events_left:  # refusals beyond the budget: the frames from the first of them on
            cut = int(bad[self._events_left])
            self._valid(t[:cut], x[:cut], first, events, row, ok[:cut])
            for i in range(cut):
                if ok[i]:
                    try:
                        self._one(float(t[i]), x[i], first + i, events)
                    except _Cut as c:
                        self._after_input(events)
                        return i, int(ok[i:cut].sum()) + n - cut, c.what
            self._after_input(events)
            return cut, n - cut, f"{MAX_EVENTS_PER_MESSAGE} gaps, repeats and refused frames"
        self._valid(t, x, first, events, row, ok)
        if ok.all() and self.t0 is not None:
            k = np.rint((t - self.t0) * self.fs)
            dev = np.abs(t - self.t0 - k * self.dt)
            if k[0] == self.k_last + 1 and (np.diff(k) == 1).all() and dev.max() <= self.tol:
                self.max_deviation = max(self.max_deviation, float(dev.max()))
                self._append(x, np.zeros(n, dtype=bool))
                self.k_last += n
                self._after_input(events)
                return n, 0, ""
        for i in range(n):  # the careful path, frame by frame
            if ok[i]:
                try:
                    self._one(float(t[i]), x[i], first + i, events)
                except _Cut as c:
                    self._after_input(events)
                    return i, int(ok[i:].sum()), c.what
        self._after_input(events)
        return n, 0, ""

    def _convert(self, v: np.ndarray) -> np.ndarray:
        x = v.copy()
        if self.to_rad != 1.0:
            x[:, :3] *= self.to_rad
        if self.relative:
            x[:, :3] = absolute_from_relative(x[:, :3])
        return x

    def _usable(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Which frames can be used (the others are refused by :meth:`_valid`)."""
        with np.errstate(invalid="ignore"):  # (False for a NaN)
            return (np.abs(t) <= self.max_t) & (np.abs(x) <= self._limits).all(axis=1)

    def _valid(self, t: np.ndarray, x: np.ndarray, first: int, events: list[Event], row: int = 0,
               ok: np.ndarray | None = None) -> np.ndarray:
        """Which frames can be used (``ok``: :meth:`_usable`'s mask, when the caller made it); the others become
        refusals (their field and why: ``row`` is the message's row of the first frame)."""
        ok = self._usable(t, x) if ok is None else ok
        if ok.all():
            return ok
        for i in np.flatnonzero(~ok):
            frame = first + int(i)
            if not math.isfinite(t[i]):
                events.append(self._refuse(frame, ("t", row + int(i)), f"t is {float(t[i])!r} at frame {frame}: a "
                                           "finite time in s is required"))
                continue
            if abs(t[i]) > self.max_t:
                events.append(self._refuse(frame, ("t", row + int(i)), f"t = {float(t[i]):.6g} s at frame {frame} is "
                                           f"beyond ±{self.max_t:.4g} s (2^43 frames at {self.fs:g} Hz), where a "
                                           "time no longer resolves a frame; are the times in s?"))
                continue
            bad = np.flatnonzero(~np.isfinite(x[i]))
            j = int(bad[0]) if bad.size else int(np.flatnonzero(np.abs(x[i]) > self._limits)[0])
            what, col = ("theta", j) if j < 3 else ("base", j - 3)
            if bad.size:
                why = (f"{self.names[j]} is {float(x[i, j])!r} at frame {frame}: every value of a frame is required "
                       "(send no frame for a missing sample: a short gap is interpolated)")
            else:
                why = f"{self.names[j]} = {x[i, j]:.6g} at frame {frame} is not of a human movement; is the unit right?"
            events.append(self._refuse(frame, (what, row + int(i), col), why))
        return ok

    def _refuse(self, frame: int, path: tuple[Any, ...], detail: str) -> Refusal:
        self.refused += 1
        self._events_left -= 1
        return Refusal(frame, path, detail)

    def _spend(self, restart: bool = False) -> None:
        """One event of the message's budget (:data:`MAX_EVENTS_PER_MESSAGE`), before anything is changed."""
        if restart and self._restarts_left <= 0:
            raise _Cut(f"{MAX_RESTARTS_PER_MESSAGE} restarts")
        if self._events_left <= 0:
            raise _Cut(f"{MAX_EVENTS_PER_MESSAGE} gaps, repeats, refused frames and restarts")
        self._events_left -= 1
        self._restarts_left -= restart

    def _one(self, t: float, x: np.ndarray, frame: int, events: list[Event]) -> None:
        if self.t0 is None:
            self.t0 = t
            self.k_last = -1
        k = round((t - self.t0) * self.fs)
        dev = abs(t - self.t0 - k * self.dt)
        step = k - self.k_last
        if dev > self.tol:
            self._restart(t, x, frame, events, f"t = {t:.9g} s lies {dev * self.fs:.3g} frame from the grid "
                          f"t₀ + k/{self.fs:g} Hz (tolerance {self.tol * self.fs:.2g} frame)")
            return
        if step == 1:
            self.max_deviation = max(self.max_deviation, dev)
            self._append(x[None], np.zeros(1, dtype=bool))
            self.k_last = k
            return
        if step <= 0:
            if step == 0 and self.seg_frames and np.array_equal(self.ring.last(1)[:self.C, 0], x):
                self._spend()
                self.duplicates += 1
                events.append(Notice("duplicate", f"frame {frame} repeats the previous frame (t = {t:.9g} s, same "
                                     "values): dropped", frame, t))
                return
            self._restart(t, x, frame, events, f"t = {t:.9g} s is not after the previous frame's "
                          f"{self.t0 + self.k_last * self.dt:.9g} s")
            return
        missing = step - 1
        if missing > self.max_gap:
            self._restart(t, x, frame, events, f"{missing} frames ({missing / self.fs:.3g} s) are missing before "
                          f"t = {t:.9g} s, more than max_gap_s = {float(self.spec.max_gap_s):g} s")
            return
        self._spend()
        fill = self._fill(x, missing)
        flags = np.ones(missing + 1, dtype=bool)
        flags[-1] = False
        self._append(np.vstack([fill, x[None]]), flags)
        self.k_last = k
        self.gap_count += 1
        self.interpolated_frames += missing
        t_from = self.t0 + (k - missing) * self.dt
        gap = {"frame": frame, "from_s": t_from, "to_s": t - self.dt, "frames": missing}
        if len(self.gaps) < MAX_RECORDED_EVENTS:
            self.gaps.append(gap)
        how = ("linearly" if self.spec.interpolation == "linear"
               else "by a cubic through the 3 frames before and 1 after")
        events.append(Notice("gap", f"{missing} frame(s) missing before frame {frame} (t = {t_from:.9g} to "
                             f"{t - self.dt:.9g} s): interpolated {how} and flagged", frame, t, gap))

    def _fill(self, x: np.ndarray, missing: int) -> np.ndarray:
        """Values for the ``missing`` frames before x: a cubic through the last three frames and x
        (linear with fewer frames, or with interpolation = "linear")."""
        prev = self.ring.last(3)[:self.C].T
        q = prev.shape[0]
        at = np.arange(1, missing + 1, dtype=float)  # positions after the last frame
        if q < 3 or self.spec.interpolation == "linear":
            last = prev[-1]
            return last + np.outer(at / (missing + 1), x - last)
        nodes = np.array([-2.0, -1.0, 0.0, missing + 1.0])
        pts = np.vstack([prev, x[None]])
        out = np.zeros((missing, self.C))
        for a in range(4):  # Lagrange basis
            w = np.ones(missing)
            for b in range(4):
                if b != a:
                    w *= (at - nodes[b]) / (nodes[a] - nodes[b])
            out += np.outer(w, pts[a])
        return out

    def _restart(self, t: float, x: np.ndarray, frame: int, events: list[Event], why: str) -> None:
        """End the segment (its pending frames answered as at a stop), then start a new one at this frame."""
        self._spend(restart=True)
        self._flush(events)
        self.restart_count += 1
        info = {"frame": frame, "t": t, "reason": why}
        if len(self.restarts) < MAX_RECORDED_EVENTS:
            self.restarts.append(info)
        resume = self._window_need() if self.model is not None else self.warmup
        events.append(Notice("restart", f"the filter restarts at frame {frame}: {why}; the frames before were answered "
                             "with end-of-record processing (flagged edge), and answers resume after "
                             f"{resume} frames ({resume / self.fs:.3g} s) of the new segment", frame, t, info))
        self.segment += 1
        self._new_segment()
        self._one(t, x, frame, events)

    def _append(self, x: np.ndarray, interp: np.ndarray) -> None:
        self.ring.extend(np.vstack([x.T, interp[None].astype(float)]))
        self.seg_frames += x.shape[0]

    # --- learning and answers -------------------------------------------------------------------

    def _after_input(self, events: list[Event]) -> None:
        if self.seg_frames >= self.next_learn and self.pending is None:
            y = self.ring.last(min(self.learn_cap, self.seg_frames))[:self.C].T.copy()
            job = LearnJob(y, self.fs, self.spec, self.lag, self.names, self.frames_in - 1, self.segment, self.band)
            elapsed = self.seg_frames / self.fs
            step = min(max(RELEARN_SHARE * elapsed, RELEARN_MIN_S), RELEARN_EVERY_S)
            self.next_learn = self.seg_frames + max(1, int(round(step * self.fs)))
            if self.learn_inline:
                self._adopt(job, job.run(), events)
            else:
                self.pending = job
        self._answer(events)

    def adopt(self, job: LearnJob, model: StreamModel) -> list[Event]:
        """Install what ``job`` learnt (from :attr:`pending`); returns the events that became due."""
        events: list[Event] = []
        if self.pending is not job:  # already run here (at a stop, or for frames that could not wait)
            return events
        self.pending = None
        if job.segment == self.segment:
            self._adopt(job, model, events)
        self._answer(events)
        return events

    def _adopt(self, job: LearnJob, model: StreamModel, events: list[Event]) -> None:
        old = self.model
        self.model = model
        if model.band is not None:
            self._fmap = self.dynamics.frame_map(model.band.factor)
        self._reach = self._start_reach()
        need = self._window_need()
        ring = self.ring
        if self.pad == 0 and ring.n == self.seg_frames and self.seg_frames > model.window // 8:
            # the segment's start: the frames before it backcast by the model, so that the taps apply to its
            # first frames too (flagged edge, as the offline smoother's first frames are)
            self.pad = model.window + 8
            kept = ring.last()
            grown = _Ring(max(ring.cap, need) + self.pad, ring.buf.shape[0])
            pad = np.ones((ring.buf.shape[0], self.pad))
            for j, ch in enumerate(model.channels):
                pad[j] = backcast(kept[j], ch.ar, self.pad)
            grown.extend(pad)
            grown.extend(kept)
            self.ring = grown
        elif need > ring.cap:  # a wider window than the ring holds: grow it, keeping what is there
            grown = _Ring(need, ring.buf.shape[0])
            grown.extend(ring.last())
            self.ring = grown
        desc = model.describe()
        changed = old is None or any(abs(a.lam - b.lam) > 1e-9 * b.lam or a.order != b.order
                                     for a, b in zip(model.channels, old.channels))
        if len(self.history) < MAX_RECORDED_EVENTS:
            self.history.append(desc)
        if changed:
            fc = ", ".join(f"{c.name} {'above Nyquist' if c.cutoff_hz is None else f'{c.cutoff_hz:.3g} Hz'}"
                           for c in model.channels)
            what = "learnt" if old is None else "updated"
            events.append(Notice("smoothing", f"smoothing {what} from {model.frames_used} frames "
                                 f"({model.frames_used / self.fs:.3g} s; λ by {model.lambda_source}): equivalent "
                                 f"cutoffs {fc}", job.frame, None, desc))

    def _answer(self, events: list[Event]) -> None:
        """Answer every segment frame that has become final (k − lag) and can be computed."""
        if self.model is None:
            return
        final = self.seg_frames - self.lag  # segment frames 0 .. final − 1 are due
        todo = final - self.emitted
        if todo <= 0:
            return
        # the window of the oldest frame due starts at segment frame emitted + lag − W + 1
        start = self.emitted + self.lag - self.model.window + 1
        if start < self.seg_frames - self.ring.n:
            # the window reaches before the frames kept (a model with a longer window than the backcast, or a
            # backlog older than the ring): the finite smoother over the segment kept, its future forecast
            self._emit_finite(self.emitted, final, events, extend=True)
            return
        self._emit_fir(todo, events)

    def _emit_one(self, events: list[Event]) -> None:
        """The one frame due, in plain floats: the taps, the closed-form dynamics, the record."""
        model = self.model
        assert model is not None and self.t0 is not None
        G = model.stacked
        W = G.shape[2]
        ring = self.ring
        C = self.C
        est = np.matmul(G, ring.buf[:C, ring.end - W:ring.end, None])[:, :, 0].T.tolist()  # (3, C)
        col = ring.end - 1 - self.lag
        raw = ring.buf[:C, col].tolist()
        interp = ring.buf[C, col]
        th, thd, thdd = est
        seg_index = self.emitted
        edge = 1.0 if seg_index < self._reach else 0.0
        fd = self.dynamics
        if C == 5:
            ax, ay = thdd[3], thdd[4]
            dyn = fd.one(th[:3], thd[:3], thdd[:3], ax, ay)
            kin = th[:3] + thd[:3] + thdd[:3] + raw[:3] + [th[3], th[4], thd[3], thd[4], thdd[3], thdd[4], raw[3],
                                                          raw[4]]
        else:
            ax = ay = 0.0
            dyn = fd.one(th, thd, thdd)
            kin = th + thd + thdd + raw
        time = self.t0 + (self.k_last - self.lag) * self.dt
        if self.band and model.band is not None:
            x = fd.rows_one(th[:3], thd[:3], thdd[:3], ax, ay, C == 5)
            if fd.subject_factor is not None:  # the fast path (subject_slow frames go the vectorised way)
                x += fd.regressor_one(th[:3], thd[:3], thdd[:3], ax, ay, C == 5)
            sd = fd.sd_one(x, self._fmap)
            rec = np.array([[time, *kin, *dyn[:3], *sd[:3], *dyn[3:6], *sd[3:], *dyn[6:], edge, interp]])
        else:
            rec = np.array([[time, *kin, *dyn, edge, interp]])
        self.emitted += 1
        self.frames_out += 1
        events.append(Frames(rec, self.columns, self.position))

    def _emit_fir(self, count: int, events: list[Event]) -> None:
        """The fixed-lag taps on the window ending at each of the last ``count`` frames."""
        model = self.model
        assert model is not None
        W = model.window
        hist = self.ring.last(W + count - 1)
        win = np.lib.stride_tricks.sliding_window_view(hist[:self.C], W, axis=1)  # (C, count, W)
        est = np.einsum("cdw,cnw->dnc", model.stacked, win)  # (3, count, C)
        tail = self.ring.last(self.lag + count)[:, :count]
        first = self.emitted
        edge = np.arange(first, first + count) < self._start_reach()
        self._emit(first, est, tail[:self.C].T, tail[self.C] > 0, edge, events)

    def _start_reach(self) -> int:
        """Frames at a segment's start (and a stop's end) flagged edge: the offline rule, or edge_s."""
        if self.model is None:
            return 0
        if self.spec.edge_s != "auto":
            return max(self.accuracy // 2, math.ceil(float(self.spec.edge_s) * self.fs - 1e-9))
        return max(max(c.reach for c in self.model.channels), self.accuracy // 2)

    def _emit_finite(self, first: int, last: int, events: list[Event], *, extend: bool) -> None:
        """Frames ``first .. last − 1`` of the segment from the finite smoother over the segment kept."""
        model = self.model
        assert model is not None
        n_seg = self.seg_frames
        real = min(self.ring.n, n_seg)  # the segment's own frames kept (not the backcast before it)
        offset = n_seg - real  # segment index of the first of them
        if first < offset:  # no longer kept (push() takes frames in pieces the ring holds: not expected)
            lost = offset - first
            self.unanswered += lost
            events.append(Notice("unanswered", f"{lost} frame(s) of segment {self.segment} (its frames {first} to "
                                 f"{offset - 1}) were no longer kept when they could be answered, and were not "
                                 "answered", self.frames_in, None, {"frames": lost}))
            first = offset
            self.emitted = max(self.emitted, offset)
        if last <= first:
            self.emitted = max(self.emitted, last)
            return
        kept = self.ring.last(real)
        y = kept[:self.C].T
        rows = np.arange(first, last) - offset
        est = np.empty((3, rows.shape[0], self.C))
        for j, ch in enumerate(model.channels):
            est[:, :, j] = _finite(y[:, j], ch, self.fs, self.accuracy, rows, extend)
        reach = self._start_reach()
        seg_idx = np.arange(first, last)
        edge = seg_idx < reach
        if not extend:
            edge |= seg_idx >= n_seg - reach
        self._emit(first, est, y[rows], kept[self.C, rows] > 0, edge, events)

    def _emit(self, first: int, est: np.ndarray, raw: np.ndarray, interp: np.ndarray, edge: np.ndarray,
              events: list[Event]) -> None:
        count = est.shape[1]
        assert self.t0 is not None
        time = self.t0 + np.arange(first, first + count) * self.dt
        th, thd, thdd = (np.ascontiguousarray(est[d, :, :3]) for d in range(3))
        parts = [time[:, None], th, thd, thdd, raw[:, :3]]
        acc = None
        if self.C == 5:
            b = est[:, :, 3:]
            acc = np.ascontiguousarray(b[2])
            parts += [b[0], b[1], acc, raw[:, 3:]]
        dyn = self.dynamics.many(th, thd, thdd, acc)
        model = self.model
        if self.band and model is not None and model.band is not None:
            sd = self.dynamics.sd_many(th, thd, thdd, acc, model.band.factor)
            parts += [dyn[:, :3], sd[:, :3], dyn[:, 3:6], sd[:, 3:], dyn[:, 6:]]
        else:
            parts.append(dyn)
        parts += [edge[:, None].astype(float), interp[:, None].astype(float)]
        rec = np.concatenate(parts, axis=1)
        self.emitted = first + count
        self.frames_out += count
        events.append(Frames(rec, self.columns, self.position))

    def _flush(self, events: list[Event]) -> None:
        """The segment's frames not yet answered, by the finite smoother with its natural end."""
        left = self.seg_frames - self.emitted
        if left <= 0:
            return
        if self.pending is not None and self.pending.segment == self.segment:
            job, self.pending = self.pending, None
            self._adopt(job, job.run(), events)
        if self.seg_frames < _MIN_SEGMENT:
            self.unanswered += left
            events.append(Notice("unanswered", f"the last {left} frame(s) before frame {self.frames_in} (segment "
                                 f"{self.segment}) are too few to smooth (fewer than {_MIN_SEGMENT}) and were not "
                                 "answered", self.frames_in, None, {"frames": left}))
            self.emitted = self.seg_frames
            return
        if self.model is None:  # a segment shorter than the warm-up: learnt from what it has
            job = LearnJob(self.ring.last(self.seg_frames)[:self.C].T.copy(), self.fs, self.spec, self.lag, self.names,
                           self.frames_in - 1, self.segment, self.band)
            self._adopt(job, job.run(), events)
        self._emit_finite(self.emitted, self.seg_frames, events, extend=False)

    def stop(self) -> list[Event]:
        """End of the stream: every frame not yet answered, with end-of-record processing."""
        events: list[Event] = []
        if self.pending is not None and self.pending.segment == self.segment:  # learn what was asked, now
            job, self.pending = self.pending, None
            self._adopt(job, job.run(), events)
        self._answer(events)
        self._flush(events)
        return events

    # --- echo -----------------------------------------------------------------------------------

    def applied(self) -> dict[str, Any]:
        """What was applied, JSON-serialisable."""
        model = self.model
        return {
            "estimator": "fixed-lag Whittaker: the offline default's smoother and central differences, the samples "
                         "after the newest replaced by the forecast of an autoregressive model of each channel's "
                         "first differences (Burg), learnt from the stream",
            "sample_rate_hz": self.fs, "lag_s": self.lag / self.fs, "lag_frames": self.lag,
            "lag_s_given": self.config.lag_s, "warmup_s": self.warmup / self.fs, "warmup_frames": self.warmup,
            "warmup_s_given": self.config.warmup_s,
            "forecast_span_s": FORECAST_SPAN_S, "learn_window_frames": self.learn_cap,
            "relearn": f"after a further {RELEARN_SHARE:g} of the segment's length so far (at least "
                       f"{RELEARN_MIN_S:g} s, at most {RELEARN_EVERY_S:g} s), on its last {self.learn_cap} frames",
            "time": {"grid": "t₀ + k / sample_rate_hz per segment", "tolerance_s": self.tol,
                     "max_deviation_s": self.max_deviation, "max_gap_s": float(self.spec.max_gap_s),
                     "max_gap_frames": self.max_gap, "interpolation": self.spec.interpolation
                     if self.spec.interpolation == "linear" else "cubic through 3 frames before the gap and 1 after"},
            "smoothing": None if model is None else model.describe(),
            "smoothing_history": self.history,
            "filter": None if model is None else model.filter_info,
            "edge": {"frames_at_start": self._start_reach(), "rule": "the offline rule (one period of the lowest "
                     "equivalent cutoff, at least the stencil) at the start of each segment and at its end"},
            "uncertainty": self._band_echo(),
            "spec": self.spec.as_dict(), "changed": self.spec.changed(),
            "units": {"time": "s", "theta": "rad", "theta_dot": "rad/s", "theta_ddot": "rad/s²"},
        }

    def _band_echo(self) -> dict[str, Any] | None:
        """What the band (F_sd, joint_moments_sd) includes and how each part was obtained; None when omitted."""
        if not self.band:
            return None
        model = self.model
        fd = self.dynamics
        spread = fd.subject_factor is not None
        from .uncertainty.subject_part import subject_echo

        return {"columns": ["F1_sd_Nm", "F2_sd_Nm", "F3_sd_Nm"] + [f"moment_{j}_sd_Nm" for j in
                                                                  ("lumbosacral", "cervicothoracic", "craniocervical")],
                "parts": list(BAND_PARTS) + (["subject"] if spread else []),
                "combined": "root-sum-square of the parts, taken as independent",
                "band": "F ± 1.96 sd holds the true F in about 95 % of frames if the parts are right and the model is",
                "includes": list(BAND_INCLUDES) + ([BAND_SUBJECT] if spread else []),
                "excludes": list(BAND_EXCLUDES) + ([] if spread else [
                    "the subject's values: none have a spread here (every value was given, with sd 0)"]),
                "subject": subject_echo(fd.subject, fd.subject_sd) if spread else None,
                "learnt": "with the smoothing, at every learning step (the smoothing messages carry each one)",
                "current": None if model is None or model.band is None else model.band.echo}

    def summary(self) -> dict[str, Any]:
        return {"frames_in": self.frames_in, "frames_out": self.frames_out, "refused": self.refused,
                "duplicates_dropped": self.duplicates, "gaps": self.gap_count, "gap_list": self.gaps,
                "interpolated_frames": self.interpolated_frames, "restarts": self.restart_count,
                "restart_list": self.restarts, "segments": self.segment + 1,
                "unanswered": self.unanswered}

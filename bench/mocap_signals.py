"""Motion-capture-like test signals for the smoothing defaults, and how they are scored.

The angles are analytic (two sines per angle), so θ, θ̇ and θ̈ are exact and the true forces
come from the project's own ``Chain(Subject.default())``. Three noise models are added to the
absolute angles, as described in the issue "defaults that hold at every rate":

* ``white``: 0.3° RMS white noise;
* ``wobble``: soft-tissue wobble after each foot strike: every 0.55 s from t = 0.2 s, on each
  angle, the impulse response of a damped oscillator, A·sin(2πf(t − t₀))·exp(−(t − t₀)/60 ms),
  f uniform in 12–25 Hz, A uniform in 0.5–1.2° with a random sign; plus 0.1° white noise;
* ``marker``: coloured marker noise: 0.1° white plus an AR(1) process of 0.4° RMS with a 25 ms
  correlation time (x_k = φ x_{k−1} + e_k, φ = exp(−Δt/25 ms), started in its stationary state).

Scoring (:func:`score`): the RMS error of each force F1–F3 over the interior (1 s dropped at
each end), as % of that force's peak |true F| over the interior; the worst of the three.
:func:`run_matrix` gives the mean of that over seeds for the default, the 6 Hz Butterworth and
the best fixed Butterworth cutoff of ``FIXED_CUTOFFS_HZ`` (picked knowing the truth).

``bench/bench_mocap.py`` runs the whole matrix; tests/core/test_mocap_defaults.py imports this
module so that tests and benchmark share one definition.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hns_core.dynamics import Chain
from hns_core.kinematics import ProcessingSpec, process
from hns_core.subject import Subject

DEG = np.pi / 180.0
DURATION_S = 10.0
INTERIOR_MARGIN_S = 1.0

#: Two sines per angle: ((amplitude °, frequency Hz), (amplitude °, frequency Hz)) for θ1, θ2, θ3.
MOTIONS: dict[str, tuple[tuple[tuple[float, float], tuple[float, float]], ...]] = {
    "brisk": (((10.0, 0.4), (5.0, 1.2)), ((20.0, 0.7), (8.0, 1.6)), ((30.0, 0.9), (10.0, 2.0))),
    "fast": (((20.0, 0.8), (10.0, 2.1)), ((30.0, 1.5), (10.0, 3.3)), ((40.0, 1.1), (15.0, 4.0))),
}

NOISES = ("white", "wobble", "marker")
RATES_HZ: dict[str, tuple[float, ...]] = {"white": (100.0, 200.0, 500.0), "wobble": (100.0, 200.0, 500.0),
                                          "marker": (100.0, 200.0)}
#: The matrix of the issue: (motion, noise, rate).
MATRIX: tuple[tuple[str, str, float], ...] = tuple(
    (motion, noise, fs) for motion in MOTIONS for noise in NOISES for fs in RATES_HZ[noise])

#: The fixed Butterworth cutoffs the "best fixed cutoff" is chosen from (the issue: 2–12 Hz).
FIXED_CUTOFFS_HZ = (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0)

# The noise models' parameters (the issue's description).
WHITE_DEG = 0.3
WOBBLE_PERIOD_S, WOBBLE_START_S = 0.55, 0.2
WOBBLE_FREQ_HZ, WOBBLE_AMP_DEG, WOBBLE_DECAY_S, WOBBLE_WHITE_DEG = (12.0, 25.0), (0.5, 1.2), 0.060, 0.1
MARKER_WHITE_DEG, MARKER_AR_DEG, MARKER_TAU_S = 0.1, 0.4, 0.025


@dataclass(frozen=True)
class Motion:
    """θ_j(t) = Σ_k A_jk sin(2π f_jk t + φ_jk) (rad), with exact derivatives."""

    amplitudes: np.ndarray  # (3, 2) rad
    freqs_hz: np.ndarray  # (3, 2)
    phases: np.ndarray  # (3, 2) rad

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2 * np.pi * self.freqs_hz[None]
        arg = w * np.asarray(t, dtype=float)[:, None, None] + self.phases[None]
        a = self.amplitudes[None]
        return (a * np.sin(arg)).sum(-1), (a * w * np.cos(arg)).sum(-1), -(a * w ** 2 * np.sin(arg)).sum(-1)


def motion(name: str, seed: int) -> Motion:
    """One of MOTIONS with random phases (from ``seed``)."""
    spec = np.array(MOTIONS[name], dtype=float)  # (3, 2, 2): angle, component, (amplitude, frequency)
    phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, (3, 2))
    return Motion(spec[..., 0] * DEG, spec[..., 1], phases)


def wobble_deg(t: np.ndarray, rng: np.random.Generator, freq_hz: tuple[float, float] = WOBBLE_FREQ_HZ,
               decay_s: float = WOBBLE_DECAY_S) -> np.ndarray:
    """(n, 3) wobble in degrees: every WOBBLE_PERIOD_S from WOBBLE_START_S, on each angle, the impulse
    response A·sin(2πf(t − t₀))·exp(−(t − t₀)/decay_s) of a damped oscillator, f uniform in freq_hz
    (a single value when both ends are equal), A uniform in WOBBLE_AMP_DEG with a random sign."""
    out = np.zeros((t.shape[0], 3))
    for t0 in np.arange(WOBBLE_START_S, t[-1], WOBBLE_PERIOD_S):
        f = rng.uniform(*freq_hz, 3)
        a = rng.uniform(*WOBBLE_AMP_DEG, 3) * rng.choice([-1.0, 1.0], 3)
        s = t - t0
        on = s >= 0
        out[on] += a * np.sin(2 * np.pi * f * s[on, None]) * np.exp(-s[on, None] / decay_s)
    return out


def ar1_deg(t: np.ndarray, rng: np.random.Generator, rms_deg: float, tau_s: float) -> np.ndarray:
    """(n, 3) AR(1) noise in degrees, x_k = φ x_(k−1) + e_k, φ = exp(−Δt/τ), RMS rms_deg, started in
    its stationary state."""
    dt = float(t[1] - t[0])
    phi = np.exp(-dt / tau_s)
    e = rng.normal(0.0, rms_deg * np.sqrt(1 - phi ** 2), (t.shape[0], 3))
    e[0] = rng.normal(0.0, rms_deg, 3)
    return signal.lfilter([1.0], [1.0, -phi], e, axis=0)


def noise(kind: str, t: np.ndarray, seed: int) -> np.ndarray:
    """(n, 3) noise in rad for the sample times t (uniform): one of NOISES, or of EXTRA_NOISES."""
    rng = np.random.default_rng(1_000 + seed)
    n = t.shape[0]
    if kind == "white":
        return rng.normal(0.0, WHITE_DEG, (n, 3)) * DEG
    if kind == "wobble":
        return (rng.normal(0.0, WOBBLE_WHITE_DEG, (n, 3)) + wobble_deg(t, rng)) * DEG
    if kind == "marker":
        return (ar1_deg(t, rng, MARKER_AR_DEG, MARKER_TAU_S) + rng.normal(0.0, MARKER_WHITE_DEG, (n, 3))) * DEG
    if kind in EXTRA_NOISES:
        return EXTRA_NOISES[kind](t, rng) * DEG
    raise ValueError(f"unknown noise {kind!r}")


#: Noise models outside the issue's matrix, to check that the default is right for the reason and
#: not for these three signals: a wobble of one fixed frequency (as a given soft-tissue mass has)
#: decaying twice as slowly, and AR(1) noise of longer and shorter correlation time (100 ms: longer
#: than the block of the block cross-validation, where the method is expected to struggle).
EXTRA_NOISES = {
    "wobble 15 Hz, 120 ms": lambda t, rng: rng.normal(0.0, WOBBLE_WHITE_DEG, (t.shape[0], 3))
    + wobble_deg(t, rng, (15.0, 15.0), 0.120),
    "AR(1) 0.4° 50 ms": lambda t, rng: rng.normal(0.0, MARKER_WHITE_DEG, (t.shape[0], 3))
    + ar1_deg(t, rng, 0.4, 0.050),
    "AR(1) 0.3° 10 ms": lambda t, rng: rng.normal(0.0, MARKER_WHITE_DEG, (t.shape[0], 3))
    + ar1_deg(t, rng, 0.3, 0.010),
    "AR(1) 0.4° 100 ms": lambda t, rng: rng.normal(0.0, MARKER_WHITE_DEG, (t.shape[0], 3))
    + ar1_deg(t, rng, 0.4, 0.100),
}


def recording(motion_name: str, noise_kind: str, fs: float, seed: int
              ) -> tuple[Motion, np.ndarray, np.ndarray]:
    """Exact times (s), noisy angles (rad) and the motion that made them."""
    mv = motion(motion_name, seed)
    t = np.arange(round(DURATION_S * fs) + 1) / fs
    return mv, t, mv(t)[0] + noise(noise_kind, t, seed)


_CHAIN: Chain | None = None


def forces(theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> np.ndarray:
    global _CHAIN
    if _CHAIN is None:
        _CHAIN = Chain(Subject.default())
    return _CHAIN.inverse_dynamics(theta, theta_dot, theta_ddot, mass_matrix=False).F


def interior(t: np.ndarray) -> np.ndarray:
    return (t >= t[0] + INTERIOR_MARGIN_S - 1e-9) & (t <= t[-1] - INTERIOR_MARGIN_S + 1e-9)


def score(mv: Motion, t: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray) -> float:
    """Interior RMS error of the worst force F1–F3, % of that force's interior peak |true F|."""
    m = interior(t)
    F_true = forces(*mv(t[m]))
    F = forces(theta[m], theta_dot[m], theta_ddot[m])
    return float(np.max(100 * np.sqrt(((F - F_true) ** 2).mean(0)) / np.abs(F_true).max(0)))


def run(spec: ProcessingSpec, motion_name: str, noise_kind: str, fs: float, seed: int):
    """(score, Kinematics) of ``spec`` on one recording."""
    mv, t, th = recording(motion_name, noise_kind, fs, seed)
    k = process(t, th, spec)
    return score(mv, k.time, k.theta, k.theta_dot, k.theta_ddot), k


def butterworth(cutoff_hz: float) -> ProcessingSpec:
    """The fixed zero-lag Butterworth of the comparison: order 2, two passes, Winter-corrected, central-4."""
    return ProcessingSpec(filter="butterworth", cutoff_hz=cutoff_hz)


def mean_score(spec: ProcessingSpec, motion_name: str, noise_kind: str, fs: float, seeds) -> float:
    return float(np.mean([run(spec, motion_name, noise_kind, fs, s)[0] for s in seeds]))


def best_fixed(motion_name: str, noise_kind: str, fs: float, seeds,
               cutoffs: tuple[float, ...] = FIXED_CUTOFFS_HZ) -> tuple[float, float, dict[float, float]]:
    """The fixed Butterworth cutoff with the lowest mean score, picked knowing the truth:
    (cutoff, its score, every cutoff's score)."""
    all_ = {c: mean_score(butterworth(c), motion_name, noise_kind, fs, seeds) for c in cutoffs}
    c = min(all_, key=all_.get)
    return c, all_[c], all_


def within_target(default: float, best: float) -> bool:
    """The issue's target: within 1.5× (+ 0.5 percentage point) of the best fixed cutoff."""
    return default <= 1.5 * best + 0.5

"""Per-frame standard uncertainty of F and of the joint moments: noise, smoothing and subject parts.

:func:`estimate` takes what :func:`hns_core.kinematics.process` produced and the subject, and
returns :class:`Uncertainty`: for every frame the standard uncertainty of F1–F3 and of the three
joint moments, split into

* ``noise`` (:mod:`.noise`): the measurement noise of θ (and of the base), its level and correlation
  estimated from the data (:mod:`.spectra`) or stated, propagated exactly through the smoother at
  the λ it chose, the derivative stencils (:mod:`.operators`) and the linearised dynamics;
* ``smoothing`` (:mod:`.smoothing`): how much F depends on the smoothing choice where the data do not
  settle it;
* ``subject`` (:mod:`.subject_part`): the subject's values' spread (measured values' sds, or the
  between-person spread of the defaults' sources, :mod:`.population`), exact to first order;

and their root-sum-square, the parts being independent (docs/processing.md says why that is fair and
where it is not). What the band does not include: the model's own error (a rigid trunk, a planar
chain, joints fixed in the segments), errors that are not noise (a marker placed on the wrong
landmark, soft tissue moving with the motion), and noise correlated over longer than the smoothing's
cutoff period, which no analysis of one recording can tell from motion.

Everything is vectorised over frames, in chunks (memory linear in frames, bounded per chunk).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import equations as eq
from ..subject import Subject
from . import frames, noise, operators, spectra
from .noise import STATE, NoisePart, _norms_with_moments, noise_sources
from .smoothing import UNIFORM_FACTOR, smoothing_alternatives, smoothing_differences
from .subject_part import check_sd, resolved_gradients, subject_echo, subject_spread

__all__ = ["Uncertainty", "estimate", "PARTS", "INCLUDES", "EXCLUDES", "check_sd", "warm_up"]

PARTS = ("noise", "smoothing", "subject")
#: What the band holds and what it does not, in words (the notes and the echo say them).
INCLUDES = ("the measurement noise of the angles (and of the base's positions), its level and correlation "
            "estimated from the residual of the smoothing or as stated (theta_sd), propagated through the "
            "smoother, the derivatives and the linearised dynamics",
            "the smoothing choice where the cross-validation criteria disagree",
            "the subject's values: the spread of measured values (subject.sd) and the between-person spread of "
            "the defaults")
EXCLUDES = ("the model's own error (a rigid trunk, a planar chain, joints fixed in the segments)",
            "errors that are not noise: markers on the wrong landmarks, soft tissue moving with the motion, a wrong "
            "angle convention",
            "noise correlated over longer than the smoothing's cutoff period, which one recording cannot tell from "
            "motion")
_CHUNK = 8192


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Standard uncertainties per frame (N·m), (n, 3) each.

    F, joint_moments: the totals (root-sum-square of the parts).
    parts: ``{"noise" | "smoothing" | "subject": {"F": ..., "joint_moments": ...}}``.
    applied: how each part was obtained (the echo).
    notes: plain-language notes.
    divided: for a normalised answer whose divisor D is uncertain (``estimate``'s ``divisor``), the subject
        part and the total of F/D and τ/D times D, N·m: ``{"subject" | "total": {"F": ..., "joint_moments":
        ...}}``, what becomes the normalised series' subject part and total when divided by D as every
        normalised column is (:func:`hns_core.results.present_columns`); None otherwise (then F's own, divided
        by D, are right: D is exact)."""

    F: np.ndarray
    joint_moments: np.ndarray
    parts: dict[str, dict[str, np.ndarray]]
    applied: dict[str, Any]
    notes: tuple[str, ...] = field(default=())
    divided: dict[str, dict[str, np.ndarray]] | None = None


def _coefficients(subject: Subject, th: np.ndarray, thd: np.ndarray, thdd: np.ndarray, a: np.ndarray | None,
                  linear: bool, M0: np.ndarray, s: np.ndarray, c: np.ndarray, C: np.ndarray,
                  trig: tuple | None = None) -> np.ndarray:
    """C (m, 3, 11), F's rows, columns the state of :data:`STATE`, written into C (zero where the state
    does not reach F; the same entries are written for every chunk)."""
    if linear:
        gamma = eq.mass_moments(subject)
        C[:, :, 6:9] = M0
        C[:, :, 0:3] = eq.gravity_stiffness(subject) + eq.spring_stiffness(subject)
        if a is not None:
            for i in range(3):
                C[:, i, i] -= gamma[i] * a[:, 1]
            C[:, :, 9] = gamma
            C[:, :, 10] = -gamma * th
    else:
        eq.mass_matrix_from(M0, s, c, out=C[:, :, 6:9])
        eq.linearisation_from(subject, s, c, thd, thdd, a, trig=trig,
                              out=(C[:, :, 0:3], C[:, :, 3:6], None if a is None else C[:, :, 9:11]))
    return C


@functools.lru_cache(maxsize=64)
def _constants(subject: Subject) -> tuple[np.ndarray, ...]:
    """The subject's constants of the per-frame pass, kept per subject value (shared: never written; writeable,
    as the compiled kernel's one signature has them): M0, γ, L = Jx(0), k, A = Lᵀ diag(k) L (as
    equations.spring_jacobian_from makes it) and the small-angle model's K_g + K_s."""
    ell = eq._ell(subject)
    k = np.asarray(subject.stiffness, dtype=float)
    return (eq.mass_matrix_upright(subject), eq.mass_moments(subject), ell, k, ell.T @ (k[:, None] * ell),
            eq.gravity_stiffness(subject) + eq.spring_stiffness(subject))


def _numpy_chunks(kin: Any, subject: Subject, noise: NoisePart, linear: bool, M0: np.ndarray, springs: bool,
                  gravity: bool, delta: np.ndarray | None, LJG: np.ndarray | None, G: np.ndarray,
                  out: dict[str, np.ndarray], total: np.ndarray, chunk: int) -> None:
    """:func:`estimate`'s chunk loop in numpy (what runs with ``HNS_NUMBA=0``; :func:`_compiled_chunks` is its
    compiled twin): per chunk C(t) (m, 3, 11), the noise part's variances, the smoothing part's C δ, the
    subject part's Y LJG and their norms, written into ``out`` and ``total``."""
    n = kin.n_frames
    th_all, thd_all, thdd_all = np.asarray(kin.theta), np.asarray(kin.theta_dot), np.asarray(kin.theta_ddot)
    a_all = None if kin.base_ddot is None else np.asarray(kin.base_ddot)
    # reused: chunks write the same entries; without a base its two columns (zero) are left out
    mc = min(chunk, n)
    Cbuf = np.zeros((mc, 3, len(STATE) if a_all is not None else len(STATE) - 2))
    # the chunks' work arrays, made once: fresh arrays of a few MB per chunk are pages the kernel maps and
    # zeroes every time (at 1M frames that was as much system time as the arithmetic's)
    sbuf, cbuf, sq = np.empty((mc, 3)), np.empty((mc, 3)), np.empty((mc, 6))
    Ybuf = np.empty((mc, 3, 9)) if LJG is not None else None
    Dbuf = np.empty((mc * 3, LJG.shape[1])) if LJG is not None else None
    vbuf = np.empty((mc, 6))
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        th, thd, thdd = th_all[sl], thd_all[sl], thdd_all[sl]
        a = None if a_all is None else a_all[sl]
        m = th.shape[0]
        s, c = np.sin(th, out=sbuf[:m]), np.cos(th, out=cbuf[:m])
        trig = None if linear else eq.pair_trig(s, c)
        C = _coefficients(subject, th, thd, thdd, a, linear, M0, s, c, Cbuf[:m], trig)
        v_noise = noise.variances_with_moments(C, start)
        dF = v_subject = None
        if delta is not None:
            dF = _with_moments(np.einsum("mpi,mi->mp", C, delta[sl, :C.shape[2]]))
        if LJG is not None:
            Y = (eq.linear_regressor_from(th, thdd, subject.gravity, a, out=Ybuf[:m]) if linear else
                 eq.regressor_from(s, c, thd, thdd, subject.gravity, a, trig=trig, out=Ybuf[:m]))
            # one product, not m small ones
            Dm = np.matmul(Y.reshape(m * 3, -1), LJG, out=Dbuf[:m * 3]).reshape(m, 3, -1)
            if springs or gravity:
                Dm += resolved_gradients(subject, s, c, np.zeros_like(Y), linear, th, springs=springs,
                                         gravity=gravity) @ G
            v_subject = _norms_with_moments(Dm, out=vbuf[:m])
        np.sqrt(v_noise, out=out["noise"][sl])
        if dF is not None:
            np.multiply(np.abs(dF), UNIFORM_FACTOR, out=out["smoothing"][sl])
        if v_subject is not None:
            np.sqrt(v_subject, out=out["subject"][sl])
        tot = total[sl]
        np.multiply(out["noise"][sl], out["noise"][sl], out=tot)
        for part, present in (("smoothing", dF is not None), ("subject", v_subject is not None)):
            if present:  # an absent part is zero: its pages are not even touched
                tot += np.multiply(out[part][sl], out[part][sl], out=sq[:m])
        np.sqrt(tot, out=tot)


def _compiled_chunks(kin: Any, subject: Subject, noise: NoisePart, linear: bool, M0: np.ndarray, springs: bool,
                     gravity: bool, delta: np.ndarray | None, LJG: np.ndarray | None, G: np.ndarray,
                     out: dict[str, np.ndarray], total: np.ndarray, chunk: int) -> None:
    """:func:`estimate`'s chunk loop through :data:`frames.chunk_kernel`, everything per frame in the kernel
    (sin θ and cos θ included), written into ``out`` and ``total``.
    Every argument has one type whatever the request (the kernel compiles once, at the warm-up)."""
    n = kin.n_frames
    # read-only views whether the kinematics' arrays are (processed) or not (posted derivatives, a base made
    # here): numba types a read-only array apart, and each of the kernel's signatures costs ~15 s to compile
    th_all = _read_only(kin.theta)
    thd_all = _read_only(kin.theta_dot)
    thdd_all = _read_only(kin.theta_ddot)
    has_base = kin.base_ddot is not None
    a_all = _read_only(kin.base_ddot) if has_base else _NO_BASE
    D = len(STATE) if has_base else len(STATE) - 2
    M0, gamma, ell, k, A, Kc = _constants(subject)
    noise_arrays = noise.kernel_arrays(D)  # the factor (3 arrays), the blocks (5), then levels, the rest
    smoothing, subj = delta is not None, LJG is not None
    resolved = subj and (springs or gravity)
    no_delta = np.zeros((0, 11))
    LJG = LJG if subj else np.zeros((9, 0))
    G = np.ascontiguousarray(G) if resolved else np.zeros((16, LJG.shape[1]))
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        th = th_all[sl]
        m = th.shape[0]
        frames.chunk_kernel(th, thd_all[sl], thdd_all[sl], a_all[sl] if has_base else a_all, has_base, linear,
                            M0, gamma, float(subject.gravity), Kc, ell, k, A, bool(any(subject.stiffness)),
                            *noise_arrays[:8], noise.chunk_levels(start, m), *noise_arrays[8:], start, n,
                            delta[sl] if smoothing else no_delta, smoothing, UNIFORM_FACTOR, LJG, subj, resolved, G,
                            springs, gravity, out["noise"][sl], out["smoothing"][sl], out["subject"][sl], total[sl])


def _read_only(x: Any) -> np.ndarray:
    """x as a C-contiguous float array (no copy when it is one already), through a read-only view (x itself
    when it is one: the processed kinematics' arrays are)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous and not x.flags.writeable:
        return x
    v = np.ascontiguousarray(x, dtype=float).view()
    v.flags.writeable = False
    return v


#: The kernel's base accelerations when there is no base: none, read-only like the base's own would be.
_NO_BASE = _read_only(np.zeros((0, 2)))


def _with_moments(dF: np.ndarray) -> np.ndarray:
    """(m, 6) F's values (m, 3) then the joint moments' (τ = T⁻ᵀF)."""
    out = np.empty((dF.shape[0], 6))
    out[:, :3] = dF
    out[:, 5] = dF[:, 2]
    np.add(dF[:, 1], dF[:, 2], out=out[:, 4])
    np.add(dF[:, 0], out[:, 4], out=out[:, 3])
    return out


#: A grid this many times denser than the samples it was interpolated from (frames out over samples in) gets
#: the note of :func:`_interpolation`: below it (a few filled gaps, times resampled at their own rate) the
#: frames are nearly all measured ones.
DENSER_NOTED = 1.25


def _interpolation(kin: Any) -> tuple[dict[str, Any], str | None]:
    """What the time base did to the samples, for the noise part's echo, and the note when it made many more
    frames than it was given: the noise part models each frame's error as a measured sample's, with noise of
    its own, but a frame the time base interpolated carries its neighbours' noise, band-limited below the
    samples' own Nyquist frequency (upsampled 2×, the noise part is about 0.7× the Monte Carlo spread of F:
    tests/core/test_uncertainty.py)."""
    time = kin.applied.get("time", {})
    trimmed = time.get("trimmed") or {}
    samples = int(time.get("input_frames", kin.n_frames)) - len(time.get("duplicates_dropped") or ()) \
        - int(trimmed.get("start_frames", 0)) - int(trimmed.get("end_frames", 0))
    filled = int(time.get("interpolated_frames") or 0)
    ratio = kin.n_frames / max(samples, 1)
    echo = {"samples": samples, "frames": int(kin.n_frames), "interpolated_frames": filled,
            "frames_per_sample": round(ratio, 4)}
    if ratio <= DENSER_NOTED or not filled:
        return echo, None
    rate = kin.sample_rate_hz / ratio
    return echo, (f"the noise part is too narrow here: the time base interpolated the angles onto a grid {ratio:.3g}× "
                  f"denser than they were sampled ({samples} samples onto {kin.n_frames} frames at "
                  f"{kin.sample_rate_hz:.6g} Hz), and the noise part treats every frame as a measured one with "
                  "noise of its own, where an interpolated frame carries its neighbours' (upsampled 2×, the band is "
                  f"about 0.7× the spread of F over noise realisations); sample_rate_hz at the recording's own rate "
                  f"(about {rate:.3g} Hz) gives a calibrated band")


def _divisor_covariance(kin: Any, subject: Subject, spread: Any, exponents: Mapping[str, float], linear: bool,
                        chunk: int) -> tuple[np.ndarray, float] | None:
    """Cov(y, ln D) per frame (n, 6) for y = F1..F3 and the joint moments, and Var(ln D), over the subject's
    primaries, for a divisor D = Π p^e (``exponents``: {primary: e}); None when no primary of D has a spread.

    With h = ∂ln D/∂p (e / p) and Σ the primaries' covariance, Cov(y, ln D) = ∂y/∂p Σ h: the derivative of F in
    the direction w = J Σ h of the resolved values (J their Jacobian in the primaries), F being linear in the
    lumped parameters (the regressor's columns, plus the springs' and gravity's: ``resolved_gradients``)."""
    names = spread.names
    value = {"mass": subject.mass, "height": subject.height, "gravity": subject.gravity}
    h = np.array([exponents.get(n, 0.0) / value[n] if n in value else 0.0 for n in names])
    if not h.any():
        return None
    Sh = spread.factor @ (spread.factor.T @ h)
    w = spread.jacobian @ Sh  # (16,)
    n = kin.n_frames
    cov = np.empty((n, 6))
    th_all, thd_all, thdd_all = np.asarray(kin.theta), np.asarray(kin.theta_dot), np.asarray(kin.theta_ddot)
    a_all = None if kin.base_ddot is None else np.asarray(kin.base_ddot)
    for start in range(0, n, chunk):
        sl = slice(start, min(n, start + chunk))
        th, thd, thdd = th_all[sl], thd_all[sl], thdd_all[sl]
        a = None if a_all is None else a_all[sl]
        s, c = np.sin(th), np.cos(th)
        Y = (eq.linear_regressor_from(th, thdd, subject.gravity, a) if linear else
             eq.regressor_from(s, c, thd, thdd, subject.gravity, a))
        cov[sl] = _with_moments(resolved_gradients(subject, s, c, Y, linear, th) @ w)
    return cov, float(h @ Sh)


def _divided(out: dict[str, np.ndarray], cov: np.ndarray, var: float, values: np.ndarray
             ) -> dict[str, dict[str, np.ndarray]]:
    """The subject part and total of y/D times D (N·m) from y's subject part σ, Cov(y, ln D) and Var(ln D): to first
    order ∂(y/D)/∂p = (∂y/∂p − y ∂ln D/∂p)/D, so D² Var(y/D) = σ² − 2 y Cov(y, ln D) + y² Var(ln D) (never below 0:
    rounding where y/D does not move). The noise and smoothing parts do not reach D: the total is theirs and
    this subject part's root-sum-square."""
    sub = out["subject"]
    v = sub * sub - 2.0 * values * cov + values * values * var
    subject = np.sqrt(np.maximum(v, 0.0))
    total = np.sqrt(out["noise"] ** 2 + out["smoothing"] ** 2 + subject * subject)
    return {"subject": {"F": subject[:, :3], "joint_moments": subject[:, 3:]},
            "total": {"F": total[:, :3], "joint_moments": total[:, 3:]}}


def estimate(kin: Any, subject: Subject, *, model: str = "nonlinear", theta_sd: np.ndarray | None = None,
             theta_dot_sd: np.ndarray | None = None, theta_ddot_sd: np.ndarray | None = None,
             subject_sd: Mapping[str, Any] | None = None, correlation: np.ndarray | None = None,
             divisor: Mapping[str, float] | None = None, values: np.ndarray | None = None,
             chunk: int = _CHUNK) -> Uncertainty:
    """The per-frame standard uncertainties of the forces computed from ``kin`` for ``subject``.

    theta_sd, theta_dot_sd, theta_ddot_sd: (3,) stated noise sds (rad, rad/s, rad/s²): θ's replaces
    the estimated level; the derivatives' give their noise when they were given with θ.
    subject_sd: shaped like the subject (see :func:`check_sd`), default ``subject.sd``; a given value is
    measured (sd 0) unless it says otherwise, a default carries its source's between-person spread.
    correlation: (3, 3) the correlation of the stated sds between the absolute angles (they are
    correlated when relative joint angles were given).
    divisor, values: for an answer normalised by D (:attr:`hns_core.normalisation.Normalisation.exponents`:
    D = Π primary^exponent) with ``values`` (n, 6) its F1..F3 and joint moments (N·m): ``Uncertainty.divided``
    then holds the subject part and total of F/D and τ/D (times D), D's own uncertainty included."""
    n = kin.n_frames
    fs = kin.sample_rate_hz
    linear = model == "linear"
    notes: list[str] = []
    sources, rho, noise_echo, noise_notes = noise_sources(kin, theta_sd=theta_sd, theta_dot_sd=theta_dot_sd,
                                                          theta_ddot_sd=theta_ddot_sd, correlation=correlation)
    notes += noise_notes
    time_echo, denser = _interpolation(kin)
    if denser is not None:
        notes.append(denser)
    noise = NoisePart(sources, n, rho)
    alts, smooth_echo = smoothing_alternatives(kin.applied, fs)
    delta = smoothing_differences(kin, alts)
    sd = subject.sd if subject_sd is None else subject_sd
    spread = subject_spread(subject, sd)
    # the subject part's gradient factor through the lumped parameters (the regressor's columns), plus the
    # springs' and gravity's columns when a spread reaches them (made once per spread)
    G, LJG, springs, gravity = spread.frame_factors(subject)
    M0 = _constants(subject)[0]
    out = {p: np.zeros((n, 6)) for p in PARTS}
    total = np.empty((n, 6))
    # the per-frame pass: one compiled kernel (frames.py, the same formulas), or numpy's chunk by chunk
    (_numpy_chunks if frames.chunk_kernel is None else _compiled_chunks)(
        kin, subject, noise, linear, M0, springs, gravity, delta, LJG, G, out, total, chunk)
    parts = {p: {"F": out[p][:, :3], "joint_moments": out[p][:, 3:]} for p in PARTS}
    divided = None
    if divisor is not None and not spread.empty:
        assert values is not None and values.shape == (n, 6), "a divisor needs the values it divides"
        moved = _divisor_covariance(kin, subject, spread, divisor, linear, chunk)
        if moved is not None:
            divided = _divided(out, moved[0], moved[1], np.asarray(values, dtype=float))
    applied = {
        "parts": list(PARTS),
        "combined": "root-sum-square of the parts, taken as independent",
        "band": "F ± 1.96 sd holds the true F in about 95 % of frames if the parts are right and the model is",
        "includes": list(INCLUDES),
        "excludes": list(EXCLUDES),
        "noise": {**noise_echo, "propagation": "exact through the time base where it passes samples unchanged "
                  "(snapped to the grid; a frame it interpolated is taken as measured: time_base), the smoother at "
                  "its λ and the derivative stencils (the operators' own rows within their reach of either end), "
                  "then the dynamics linearised per frame: dF = M(θ) dθ̈ + ∂F/∂θ dθ + ∂F/∂θ̇ dθ̇ (+ ∂F/∂a da)",
                  "time_base": {**time_echo, "calibrated": denser is None},
                  "end_frames": int(noise.reach)},
        "smoothing": smooth_echo,
        "subject": subject_echo(subject, sd),
        "units": "N·m",
    }
    notes.append("each force's standard uncertainty per frame (F1_sd..F3_sd, joint_moments_sd) is the root-sum-"
                 "square of its noise, smoothing and subject parts; it does not include the model's own error "
                 "(a rigid trunk, a planar chain)")
    return Uncertainty(total[:, :3], total[:, 3:], parts, applied, tuple(notes), divided)


def warm_up() -> None:
    """Compile (or load) the kernels of the uncertainty's modules that a small analysis may not reach (the
    service's warm-up calls it before /readyz)."""
    operators.warm_up()
    spectra.warm_up()
    noise.warm_up()
    frames.warm_up()

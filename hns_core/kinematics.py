"""Time base, filtering and differentiation: measured angles in, θ, θ̇, θ̈ on a uniform grid out.

:func:`process` takes sample times and the three absolute segment angles (rad; NaN where a
marker was not tracked) and a :class:`ProcessingSpec`, and returns :class:`Kinematics`:
the angles, their first and second derivatives on a uniform time base, flags for the
frames that were interpolated or sit at the ends, and ``applied``, a JSON-serialisable
record of everything that was done (the spec as given and every value resolved from the
data). Three stages, each a plain function of arrays:

1. **Time base.** Duplicate rows are dropped (identical values) or refused (different
   values); decreasing times are refused. The sample rate is detected from the times. Times
   that lie on a uniform grid within their rounding (Kinovea writes integer milliseconds, so
   30 fps steps alternate 33/34 ms) are *snapped* to that grid: the values were sampled on
   the grid and only the time stamps were rounded, so moving the values would add error.
   Other times are *resampled* by interpolation. Missing time stamps (dropped frames) and
   NaN values are gaps: short gaps are interpolated, long ones refused.
2. **Filter.** ``"none"``, a zero-lag ``"butterworth"`` (Winter's two-pass correction;
   cutoff given or chosen by residual analysis), or the default ``"whittaker"`` smoother:
   a penalised least-squares fit with natural ends, the discrete counterpart of a smoothing
   spline (Woltring's GCVSPL; order 4 by default, a septic spline, which beat the quintic in
   the benchmark), its smoothing chosen per angle as the larger of what generalized
   cross-validation (GCV) and block cross-validation choose (:mod:`hns_core.bandwidth`; block CV
   is not fooled by noise correlated over tens of ms, as motion-capture artifacts are).
3. **Derivatives.** ``"central"`` differences (default: 5-point, 4th-order accurate),
   ``"savgol"`` (Savitzky–Golay), or ``"spline"`` (a natural cubic smoothing spline,
   Reinsch's algorithm, GCV or a given λ; the same fit as
   :func:`scipy.interpolate.make_smoothing_spline`, in O(n) without Python loops).
   Derivatives given by the caller are used as given.

The defaults, the benchmark that chose them and the edge-flag rule are in docs/processing.md.
Everything here is numpy and scipy; no Python loop runs over frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from scipy import interpolate, linalg, signal

from . import bandwidth
from .errors import Fault, ProcessingError, TrajectoryError
from .whittaker import Whittaker

__all__ = [
    "ProcessingSpec",
    "Kinematics",
    "process",
    "winter_correction_factor",
    "ANGLE_NAMES",
]

#: The three angles, for messages.
ANGLE_NAMES: tuple[str, str, str] = ("θ1 (trunk)", "θ2 (neck)", "θ3 (head)")

_FILTERS = ("none", "butterworth", "whittaker")
_DERIVATIVES = ("central", "savgol", "spline")
_RESAMPLE = ("auto", "never", "always")
_INTERPOLATIONS = ("cubic", "linear", "pchip")
_TIME_SLACK_S = 1e-9  # float noise allowed on top of any tolerance on times
_SIG_DIGITS_REL = 5e-7  # half a unit in the 7th significant digit, relative
_MIN_FRAMES = 6

# Edge rule: a smoother's end effects reach about this many periods of its −3 dB cutoff into the
# signal (measured in bench/bench_differentiation.py, "edge reach"; docs/processing.md); the
# Whittaker smoother's reach at least its order in frames.
EDGE_PERIODS = {"butterworth": 2.0, "whittaker": 1.0, "spline": 0.5}
_SPLINE_END_FRAMES = 4  # a natural cubic spline's end condition decays by 2 − √3 ≈ 0.27 per frame

# Search ranges for the automatic choices, as fractions of the sample rate.
_AUTO_F_MIN = 1.0 / 500.0
_AUTO_F_MAX = 0.45
_GCV_STEP_LOG10 = 0.25
# The systems I + λDᵀD (and R + λQᵀQ) have condition numbers up to about λ·4^m. The GCV search stops
# at λ·4^m = 1e13: there the Whittaker smoother's θ̈ (solved in the sine basis) is within 2e-5 of
# exact rational arithmetic on 300 frames, while at λ = 1e15 it is off by 5 % (measured), and the
# spline's banded solve loses about 1e-17·λ·4^m. This floors the equivalent cutoff the search can
# reach at about 0.0068·fs for m = 4 (1.6 Hz at 240 fps) and 0.0019·fs for m = 3; "most smoothing"
# in applied.filter.gcv.at_search_bound says when it was reached.
_CONDITION_MAX = 1e13
_GCV_COARSE = 4  # the coarse pass of the GCV search takes every 4th λ (1 decade apart)
_RESIDUAL_POINTS = 64
_RESIDUAL_TAIL = (0.5, 0.9)  # the residual curve's noise tail, as fractions of Nyquist
_AUTO_WINDOWS = 4


def winter_correction_factor(passes: int = 2, order: int = 2) -> float:
    """Winter's correction for running a Butterworth low-pass filter ``passes`` times.

    Each pass multiplies the amplitude response, so the −3 dB point moves down. Designing
    each pass at ``f_c / C`` with ``C = (2**(1/passes) − 1) ** (1 / (2·order))`` puts the
    −3 dB point of the whole cascade back at ``f_c`` (Winter, *Biomechanics and Motor
    Control of Human Movement*, 4th ed., pp. 68–69). For the usual two passes of a
    2nd-order filter, C = 0.802.
    """
    return float((2.0 ** (1.0 / passes) - 1.0) ** (1.0 / (2.0 * order)))


# --------------------------------------------------------------------------------------------
# The spec
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProcessingSpec:
    """Every processing choice, with its default. Parameters are stored as given; what is
    resolved from the data (sample rate, cutoffs chosen by "auto", λ chosen by GCV, edge
    frames) is reported in :attr:`Kinematics.applied`, never written back here.

    Time base
    ---------
    sample_rate_hz: ``"auto"`` (default): detected from the times (least squares over all
        frames). A number: the rate of the output grid; the times are still checked against it.
    snap_tolerance_s: how far (s) a time may be from a uniform grid and still be snapped onto
        it. ``"auto"`` (default): 1.2 × half the resolution the times are written with (0.6 ms
        for Kinovea's integer milliseconds; at least half a unit in the 7th significant digit),
        at most 0.4 frame. 0 snaps only times already uniform to 1 ns.
    resample: ``"auto"`` (default): snap times consistent with a uniform grid, resample others
        onto a uniform grid. ``"never"``: refuse times that are not uniform within the
        tolerance (gaps are still filled). ``"always"``: treat the times as exact and
        interpolate onto the grid even when they could be snapped.
    interpolation: how gaps are filled and non-uniform times resampled: ``"cubic"`` (default;
        cubic spline through the valid samples, not-a-knot ends), ``"pchip"`` or ``"linear"``.
    max_gap_s: the longest stretch of missing samples (s) that is interpolated; longer gaps are
        refused with their location. Default 0.1 s (3 frames at 30 fps, 6 at 60 fps).

    Filter
    ------
    filter: ``"whittaker"`` (default), ``"butterworth"`` or ``"none"``.
    cutoff_hz: Butterworth −3 dB cutoff of the whole zero-lag filter (Hz), or ``"auto"``
        (default): chosen per angle by Winter's residual analysis. Must be below Nyquist.
    filter_order: Butterworth order of each pass (default 2; run forward and backward, so the
        overall order is twice this).
    winter_correction: design each pass so that the two passes together have their −3 dB
        point at ``cutoff_hz`` (default True).
    pad_s: length (s) of the odd reflection added at each end before Butterworth filtering;
        ``"auto"`` (default): two periods of the cutoff, at most the clip's length.
    whittaker_order: the difference penalised by the Whittaker smoother, m (default 4). The smoother
        is the discrete counterpart of a smoothing spline of degree 2m − 1: 2 cubic, 3 quintic
        (Woltring's choice for accelerations), 4 septic (best in the benchmark).
    whittaker_lambda: the smoother's λ (dimensionless, per frame, > 0), or chosen per angle from
        the data: ``"block_cv"`` (default): the larger λ (more smoothing) of generalized
        cross-validation's and block cross-validation's (:mod:`hns_core.bandwidth`), robust to
        noise correlated over less than ``cv_block_s``; ``"gcv"``: generalized cross-validation
        alone, which assumes white noise (the default before block CV; right for video tracking
        noise, fooled by correlated motion-capture artifacts at 100 Hz and above).
    cv_block_s: half-width of the block of frames that block cross-validation leaves out around
        each predicted frame, in s, ≥ 0 (default 0.05: longer than the correlation time of
        marker noise and soft-tissue wobble, short against the period of voluntary motion).
        Rounded down to whole frames, at least 1 (1 at 30 fps, 10 at 200 Hz); 0: leave-one-out.
        Used only with ``whittaker_lambda = "block_cv"``.

    Derivatives
    -----------
    derivative: ``"central"`` (default), ``"savgol"`` or ``"spline"``.
    central_accuracy: 4 (default; 5-point stencils) or 2 (3-point, Winter's classic).
    savgol_window_s: Savitzky–Golay window (s), rounded to an odd number of frames (default 0.6).
    savgol_polyorder: Savitzky–Golay polynomial order (default 6).
    spline_lambda: the cubic smoothing spline's λ (s³, as scipy's ``make_smoothing_spline``),
        or ``"gcv"`` (default).

    Edges and automatic choices
    ---------------------------
    edge_s: frames within this many seconds of either end are flagged ``edge``; ``"auto"``
        (default): the reach of the smoother's and the stencil's end effects (see
        docs/processing.md).
    auto_max_frames: GCV, block cross-validation and residual analysis look at most at this many
        frames, taken in 4 evenly spaced windows, so long recordings stay fast (default 20000).
    """

    sample_rate_hz: float | str = "auto"
    snap_tolerance_s: float | str = "auto"
    resample: str = "auto"
    interpolation: str = "cubic"
    max_gap_s: float = 0.1
    filter: str = "whittaker"
    cutoff_hz: float | str = "auto"
    filter_order: int = 2
    winter_correction: bool = True
    pad_s: float | str = "auto"
    whittaker_order: int = 4
    whittaker_lambda: float | str = "block_cv"
    cv_block_s: float = bandwidth.BLOCK_S
    derivative: str = "central"
    central_accuracy: int = 4
    savgol_window_s: float = 0.6
    savgol_polyorder: int = 6
    spline_lambda: float | str = "gcv"
    edge_s: float | str = "auto"
    auto_max_frames: int = 20000

    def __post_init__(self) -> None:
        faults: list[Fault] = []

        def bad(name: str, detail: str, expected: str) -> None:
            faults.append(Fault(detail, pointer=f"/processing/{name}", expected=expected))

        def choice(name: str, options: tuple[str, ...]) -> None:
            v = getattr(self, name)
            if not (isinstance(v, str) and v in options):
                bad(name, f"must be one of {', '.join(map(repr, options))}, got {v!r}",
                    " or ".join(f'"{o}"' for o in options))

        def number(name: str, *, auto: str | tuple[str, ...] | None = None, positive: bool = True,
                   allow_zero: bool = False) -> None:
            v = getattr(self, name)
            words = (auto,) if isinstance(auto, str) else (auto or ())
            if isinstance(v, str) and v in words:
                return
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v > 0 or (allow_zero and v == 0) or not positive)
            if not ok:
                need = "a non-negative number" if allow_zero else "a positive number"
                bad(name, f"must be {need}{''.join(f' or {w!r}' for w in words)}, got {v!r}",
                    need + "".join(f' or "{w}"' for w in words))

        def integer(name: str, allowed: tuple[int, ...] | None = None, minimum: int = 1) -> None:
            v = getattr(self, name)
            ok = isinstance(v, int) and not isinstance(v, bool) and v >= minimum
            if ok and allowed is not None:
                ok = v in allowed
            if not ok:
                want = (" or ".join(map(str, allowed))) if allowed else f"an integer ≥ {minimum}"
                bad(name, f"must be {want}, got {v!r}", want)

        number("sample_rate_hz", auto="auto")
        number("snap_tolerance_s", auto="auto", allow_zero=True)
        choice("resample", _RESAMPLE)
        choice("interpolation", _INTERPOLATIONS)
        number("max_gap_s", allow_zero=True)
        choice("filter", _FILTERS)
        number("cutoff_hz", auto="auto")
        integer("filter_order", minimum=1)
        if not isinstance(self.winter_correction, bool):
            bad("winter_correction", f"must be true or false, got {self.winter_correction!r}", "a boolean")
        number("pad_s", auto="auto", allow_zero=True)
        integer("whittaker_order", allowed=(2, 3, 4))
        number("whittaker_lambda", auto=("block_cv", "gcv"))
        number("cv_block_s", allow_zero=True)
        choice("derivative", _DERIVATIVES)
        integer("central_accuracy", allowed=(2, 4))
        number("savgol_window_s")
        integer("savgol_polyorder", minimum=2)
        number("spline_lambda", auto="gcv")
        number("edge_s", auto="auto", allow_zero=True)
        integer("auto_max_frames", minimum=100)
        if faults:
            summary = faults[0].detail if len(faults) == 1 else f"{len(faults)} impossible processing choices"
            raise ProcessingError(summary, faults=faults)

    def as_dict(self) -> dict[str, Any]:
        """Every field as given, JSON-serialisable; ``ProcessingSpec(**spec.as_dict()) == spec``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def changed(self) -> list[str]:
        """The fields set to something other than their default (what the caller chose)."""
        default = ProcessingSpec()
        return [f.name for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)]


# --------------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Kinematics:
    """Angles and their derivatives on a uniform time base, for n frames.

    time:         ``(n,)`` s, uniform: ``applied["time"]["origin_s"] + k / sample_rate_hz``.
    theta:        ``(n, 3)`` rad, the (smoothed) absolute angles θ1..θ3 used for dynamics.
    theta_raw:    ``(n, 3)`` rad, the input on the output time base, before smoothing
                  (gaps filled, resampled values where the times were resampled).
    theta_dot:    ``(n, 3)`` rad/s.
    theta_ddot:   ``(n, 3)`` rad/s².
    edge:         ``(n,)`` True where the derivative estimate is unreliable because a frame
                  is close to an end (``applied["edge"]`` says how many and why).
    interpolated: ``(n,)`` True where at least one angle was not measured at that time: a gap
                  filled, a dropped frame, or a resampled time.
    applied:      JSON-serialisable record of what was done: ``spec`` (as given), ``changed``
                  (the fields the caller set), ``time``, ``filter``, ``derivative``, ``edge``.
    notes:        plain-language notes and warnings.
    """

    time: np.ndarray
    theta: np.ndarray
    theta_raw: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    edge: np.ndarray
    interpolated: np.ndarray
    applied: dict[str, Any]
    notes: tuple[str, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def sample_rate_hz(self) -> float:
        return float(self.applied["time"]["sample_rate_hz"])


# --------------------------------------------------------------------------------------------
# The pipeline
# --------------------------------------------------------------------------------------------

def process(
    time: np.ndarray,
    theta: np.ndarray,
    spec: ProcessingSpec = ProcessingSpec(),
    *,
    theta_dot: np.ndarray | None = None,
    theta_ddot: np.ndarray | None = None,
) -> Kinematics:
    """Angles on any time base in, θ, θ̇, θ̈ on a uniform time base out.

    Parameters
    ----------
    time:
        ``(n,)`` sample times (s), non-decreasing; may start negative, be non-uniform, carry
        rounding jitter, miss frames, or repeat a row exactly.
    theta:
        ``(n, 3)`` absolute segment angles θ1..θ3 (rad); NaN where an angle was not measured.
    spec:
        The processing choices (see :class:`ProcessingSpec`; every default is echoed).
    theta_dot, theta_ddot:
        Optional ``(n, 3)`` angular velocities (rad/s) and accelerations (rad/s²) measured by
        the caller, on the same rows as ``theta``. When both are given, θ, θ̇ and θ̈ are all
        used as given (put on the output time base; nothing smoothed or differentiated). When
        only ``theta_dot`` is given it is used as given and θ̈ is its derivative, with the
        spec's filter and derivative method applied to θ̇, and θ is smoothed by the filter.
        ``theta_ddot`` alone is refused.

    Raises
    ------
    TrajectoryError
        Arrays of the wrong shape, non-finite times or infinite angles, decreasing times,
        two rows at the same time with different values, an angle with no values.
    ProcessingError
        A choice that cannot be applied to these data: a cutoff at or above Nyquist, a gap
        longer than ``max_gap_s``, non-uniform times with ``resample="never"``, a clip too
        short for the method.
    """
    notes: list[str] = []
    t, th, given = _check_input(time, theta, theta_dot, theta_ddot)
    ignored = _ignored_fields(spec, given)
    for name in ignored:
        notes.append(f"{name} = {getattr(spec, name)!r} has no effect with filter {spec.filter!r} "
                     f"and derivative {spec.derivative!r}")

    # 1. time base ------------------------------------------------------------------------
    base = _time_base(t, th, spec, notes)
    grid, values, interp = base.time, base.values, base.interpolated
    n = grid.shape[0]
    fs = base.fs
    dt = 1.0 / fs
    raw = values[0]

    # 2. filter -----------------------------------------------------------------------------
    if given["theta_dot"] and given["theta_ddot"]:
        # A caller who measured θ, θ̇ and θ̈ (motion capture, sensors) gets all three used as given:
        # smoothing θ alone would make it disagree with the derivatives it came with.
        theta_f, reach_s = raw, 0.0
        filt_info: dict[str, Any] = {"type": "none", "reason": "θ̇ and θ̈ were given: θ is used as given too"}
    else:
        theta_f, filt_info, reach_s = _filter(raw, fs, spec, notes, what="θ")

    # 3. derivatives ------------------------------------------------------------------------
    if given["theta_dot"] and given["theta_ddot"]:
        theta_out, thd, thdd = theta_f, values[1], values[2]
        deriv_info: dict[str, Any] = {"method": "given", "source": "theta_dot and theta_ddot given by the caller, "
                                      "used as given on the output time base; nothing differentiated"}
        notes.append("θ, θ̇ and θ̈ were given: used as given, nothing smoothed or differentiated")
        stencil, reach_s = 0, 0.0
    elif given["theta_dot"]:
        theta_out, thd = theta_f, values[1]
        thd_f, thd_filt, thd_reach = _filter(thd, fs, spec, notes, what="θ̇")
        d = _differentiate(thd_f, dt, spec)
        thdd, deriv_info, stencil = d.d1, d.info, d.stencil
        reach_s = max(reach_s, thd_reach, d.reach_s)
        deriv_info["source"] = ("theta_dot given by the caller and used as given; theta_ddot is its derivative, "
                                "after the same filter applied to theta_dot")
        deriv_info["theta_dot_filter"] = thd_filt
        notes.append("θ̇ was given: used as given; θ̈ is its derivative (θ̇ filtered as the spec says first)")
    else:
        d = _differentiate(theta_f, dt, spec)
        theta_out, thd, thdd, deriv_info, stencil = d.smoothed, d.d1, d.d2, d.info, d.stencil
        reach_s = max(reach_s, d.reach_s)
        deriv_info["source"] = "computed"

    # 4. edges ------------------------------------------------------------------------------
    edge, edge_info = _edges(n, fs, spec, stencil, reach_s, given, deriv_info["method"])
    if edge_info["frames_each_end"]:
        notes.append(f"the first and last {edge_info['frames_each_end']} frame(s) "
                     f"({edge_info['seconds_each_end']:.3g} s) are flagged as edge frames: {edge_info['why']}")

    applied = {
        "spec": spec.as_dict(),
        "changed": spec.changed(),
        "ignored": ignored,
        "given": {"theta_dot": given["theta_dot"], "theta_ddot": given["theta_ddot"]},
        "time": base.info,
        "filter": filt_info,
        "derivative": deriv_info,
        "edge": edge_info,
        "units": {"time": "s", "theta": "rad", "theta_dot": "rad/s", "theta_ddot": "rad/s²"},
    }
    out = (grid, theta_out, raw, thd, thdd)
    for a in out:
        a.setflags(write=False)
    edge.setflags(write=False)
    interp.setflags(write=False)
    return Kinematics(time=grid, theta=theta_out, theta_raw=raw, theta_dot=thd, theta_ddot=thdd,
                      edge=edge, interpolated=interp, applied=_jsonable(applied), notes=tuple(notes))


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------

def _check_input(time: Any, theta: Any, theta_dot: Any, theta_ddot: Any
                 ) -> tuple[np.ndarray, list[np.ndarray | None], dict[str, bool]]:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.shape[0] < 1:
        raise TrajectoryError(f"time must be a 1-D array, got shape {t.shape}", pointer="/time")
    n = t.shape[0]
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        i = int(bad_t[0])
        raise TrajectoryError(f"time[{i}] is {float(t[i])}", pointer=f"/time/{i}", expected="a finite time in s")
    arrays: list[np.ndarray | None] = []
    for name, x in (("theta", theta), ("theta_dot", theta_dot), ("theta_ddot", theta_ddot)):
        if x is None:
            arrays.append(None)
            continue
        a = np.asarray(x, dtype=float)
        if a.shape != (n, 3):
            raise TrajectoryError(f"{name} must have shape ({n}, 3) to match time, got {a.shape}",
                                  pointer=f"/{name}", expected=f"an array of shape ({n}, 3)")
        inf = np.argwhere(np.isinf(a))
        if inf.size:
            i, j = (int(v) for v in inf[0])
            raise TrajectoryError(f"{name}[{i}, {j}] is infinite", pointer=f"/{name}/{i}/{j}",
                                  expected="a finite number, or NaN for a missing value")
        arrays.append(a)
    if arrays[2] is not None and arrays[1] is None:
        raise ProcessingError("theta_ddot was given without theta_dot; give both, or theta_dot alone, or neither",
                              pointer="/theta_dot", expected="theta_dot as well")
    for j in range(3):
        if np.isnan(arrays[0][:, j]).all():
            raise TrajectoryError(f"{ANGLE_NAMES[j]} has no values", pointer=f"/theta/0/{j}",
                                  expected="at least some measured values")
    given = {"theta_dot": arrays[1] is not None, "theta_ddot": arrays[2] is not None}
    return t, arrays, given


def _ignored_fields(spec: ProcessingSpec, given: dict[str, bool]) -> list[str]:
    """Fields the caller changed that have no effect with the chosen methods."""
    relevant = {"butterworth": {"cutoff_hz", "filter_order", "winter_correction", "pad_s"},
                "whittaker": {"whittaker_order", "whittaker_lambda", "cv_block_s"}, "none": set()}
    dependent = {"central": {"central_accuracy"}, "savgol": {"savgol_window_s", "savgol_polyorder"},
                 "spline": {"spline_lambda"}}
    method_fields = set().union(*relevant.values(), *dependent.values())
    used = relevant[spec.filter] | (set() if given["theta_ddot"] else dependent[spec.derivative])
    if spec.whittaker_lambda != "block_cv":
        used = used - {"cv_block_s"}
    return [name for name in spec.changed() if name in method_fields and name not in used]


# --------------------------------------------------------------------------------------------
# 1. Time base
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _TimeBase:
    time: np.ndarray
    values: list[np.ndarray | None]  # theta, theta_dot, theta_ddot on the grid (gaps filled)
    interpolated: np.ndarray
    fs: float
    info: dict[str, Any]


def _time_base(t: np.ndarray, arrays: list[np.ndarray | None], spec: ProcessingSpec,
               notes: list[str]) -> _TimeBase:
    n_input = t.shape[0]
    rows = np.arange(n_input)  # input row of every kept sample, for error pointers
    info: dict[str, Any] = {"input_frames": int(n_input)}

    # Order and duplicates.
    d = np.diff(t)
    dec = np.flatnonzero(d < 0)
    if dec.size:
        i = int(dec[0]) + 1
        raise TrajectoryError(f"time decreases at row {i}: {float(t[i - 1]):.9g} s then {float(t[i]):.9g} s",
                              pointer=f"/time/{i}", expected="non-decreasing time")
    dup = np.flatnonzero(d == 0) + 1
    if dup.size:
        present = [a for a in arrays if a is not None]
        for a in present:
            same = (a[dup] == a[dup - 1]) | (np.isnan(a[dup]) & np.isnan(a[dup - 1]))
            differ = np.flatnonzero(~same.all(axis=1))
            if differ.size:
                i = int(dup[differ[0]])
                raise TrajectoryError(
                    f"rows {i - 1} and {i} have the same time ({float(t[i]):.9g} s) but different values",
                    pointer=f"/time/{i}", expected="one row per time (identical repeated rows are dropped)")
        keep = np.ones(n_input, dtype=bool)
        keep[dup] = False
        t = t[keep]
        rows = rows[keep]
        arrays = [None if a is None else a[keep] for a in arrays]
        notes.append(f"{dup.size} duplicate row(s) (same time, same values) dropped: rows "
                     f"{_list_rows(dup)}")
    info["duplicates_dropped"] = [int(i) for i in dup]

    # Leading and trailing rows where some angle is missing cannot be interpolated: trim them.
    th = arrays[0]
    complete = ~np.isnan(th).any(axis=1)
    for a in arrays[1:]:
        if a is not None:
            complete &= ~np.isnan(a).any(axis=1)
    ok = np.flatnonzero(complete)
    if ok.size == 0:
        raise TrajectoryError("no row has all three angles; the angles never overlap in time",
                              pointer="/theta", expected="rows where θ1, θ2 and θ3 are all measured")
    first, last = int(ok[0]), int(ok[-1])
    trimmed = {"start_frames": first, "end_frames": int(t.shape[0] - 1 - last)}
    if first or last < t.shape[0] - 1:
        notes.append(f"{first} row(s) at the start and {t.shape[0] - 1 - last} at the end dropped: "
                     f"some angle is missing there and cannot be interpolated beyond the data "
                     f"(kept {t[first]:.6g} s to {t[last]:.6g} s)")
        t = t[first:last + 1]
        rows = rows[first:last + 1]
        arrays = [None if a is None else a[first:last + 1] for a in arrays]
    info["trimmed"] = trimmed
    if t.shape[0] < _MIN_FRAMES:
        raise TrajectoryError(f"{t.shape[0]} usable frame(s); at least {_MIN_FRAMES} are needed",
                              pointer="/time", expected=f"at least {_MIN_FRAMES} frames")

    # The grid: frame numbers k from the local steps, then t ≈ origin + k·dt by least squares.
    span = float(t[-1] - t[0])
    steps = np.diff(t)
    med = float(np.median(steps))
    if spec.sample_rate_hz != "auto":
        dt0 = 1.0 / float(spec.sample_rate_hz)
    else:
        normal = steps[(steps > 0.5 * med) & (steps < 1.5 * med)]
        dt0 = float(normal.mean()) if normal.size else med
    k = np.concatenate([[0], np.cumsum(np.maximum(np.rint(steps / dt0), 1))]).astype(np.int64)
    if spec.sample_rate_hz != "auto":
        dt = dt0
        origin = float(np.mean(t - dt * k))
        rate_source = "given"
    else:
        kc = k - k.mean()
        dt = float(np.dot(kc, t - t.mean()) / np.dot(kc, kc))
        origin = float(t.mean() - dt * k.mean())
        rate_source = f"detected: least-squares fit of the times to a uniform grid ({t.shape[0]} frames)"
    resolution = _time_resolution(t)
    if spec.snap_tolerance_s == "auto":
        # Rounding moves a time by at most half the resolution from the true grid; the fitted grid
        # is itself off by a little, hence the 20 % margin.
        tol = 1.2 * max(resolution / 2.0, _SIG_DIGITS_REL * float(np.max(np.abs(t))))
        tol = min(tol, 0.4 * dt)
        tol_source = ("auto: 1.2 × half the time resolution" + (f" ({resolution * 1e3:g} ms)" if resolution else "")
                      + " or of the 7th significant digit, at most 0.4 frame")
    else:
        tol = float(spec.snap_tolerance_s)
        tol_source = "given"
    dev = t - (origin + dt * k)
    max_dev = float(np.max(np.abs(dev)))
    on_grid = max_dev <= tol + _TIME_SLACK_S

    fs = 1.0 / dt
    info.update({
        "sample_rate_hz": fs, "dt_s": dt, "sample_rate_source": rate_source,
        "time_resolution_s": resolution or None, "snap_tolerance_s": tol, "snap_tolerance_source": tol_source,
        "max_deviation_from_grid_s": max_dev, "interpolation": spec.interpolation, "max_gap_s": spec.max_gap_s,
    })

    if on_grid and spec.resample != "always":
        method = "uniform" if max_dev <= _TIME_SLACK_S else "snapped"
        _refuse_long_steps(t, rows, np.diff(k) - 1, dt, spec.max_gap_s)  # before allocating the grid
        n_grid = int(k[-1]) + 1
        grid = origin + dt * np.arange(n_grid)
        filled: list[np.ndarray | None] = []
        holes = np.zeros(n_grid, dtype=bool)
        missing_time = np.ones(n_grid, dtype=bool)
        missing_time[k] = False
        gaps: list[dict[str, Any]] = []
        for ai, a in enumerate(arrays):
            if a is None:
                filled.append(None)
                continue
            g = np.full((n_grid, 3), np.nan)
            g[k] = a
            for j in range(3):
                miss = np.isnan(g[:, j])
                if miss.any():
                    gaps += _check_gaps(miss, missing_time, dt, spec.max_gap_s, j, ai, k, rows, grid)
                    g[miss, j] = _interpolate(np.flatnonzero(~miss) * 1.0, g[~miss, j],
                                              np.flatnonzero(miss) * 1.0, spec.interpolation)
                    holes |= miss
            filled.append(g)
        gaps = _dedupe_dropped(gaps)
        n_dropped = int(missing_time.sum())
        if method == "snapped":
            notes.append(f"times recognised as a uniform {fs:.6g} Hz grid within their rounding "
                         f"(largest shift {max_dev * 1e3:.3g} ms, tolerance {tol * 1e3:.3g} ms) and snapped to it; "
                         "no value was moved")
        info.update({"method": method, "origin_s": float(grid[0]), "output_frames": n_grid,
                     "dropped_frames": n_dropped, "gaps": gaps,
                     "interpolated_frames": int(holes.sum()), "resampled": False})
        _note_gaps(gaps, spec.interpolation, notes)
        return _TimeBase(grid, filled, holes, fs, info)

    if spec.resample == "never":
        i = int(np.argmax(np.abs(dev)))
        raise ProcessingError(
            f"the times are not uniform: row {int(rows[i])} is {dev[i] * 1e3:+.3g} ms off the {fs:.6g} Hz grid "
            f"(tolerance {tol * 1e3:.3g} ms); set resample to \"auto\" to resample onto a uniform grid",
            pointer=f"/time/{int(rows[i])}", expected="times on a uniform grid within snap_tolerance_s")

    # Resample onto t[0] + k·dt spanning the data. Jittered steps make the frame numbers above
    # unreliable: here a step counts as one frame unless it exceeds 1.75 median steps (a dropped
    # frame), and dt is the span over the frames counted.
    if spec.sample_rate_hz == "auto":
        frames = np.maximum(1, np.floor(steps / med + 0.25))
        dt = span / float(frames.sum())
        fs = 1.0 / dt
        info["sample_rate_source"] = ("detected: the span over the number of frame steps (a step longer than "
                                      "1.75 median steps counts as several)")
    info.update({"sample_rate_hz": fs, "dt_s": dt})
    gaps = []
    for ai, a in enumerate(arrays):
        if a is not None:
            for j in range(3):
                gaps += _check_gaps_times(t, ~np.isnan(a[:, j]), dt, spec.max_gap_s, j, ai, rows)
    n_grid = math.floor((span + tol) / dt + 1e-9) + 1  # the last point at most tol beyond the data
    grid = t[0] + dt * np.arange(n_grid)
    filled = []
    for a in arrays:
        if a is None:
            filled.append(None)
            continue
        g = np.empty((n_grid, 3))
        for j in range(3):
            ok_j = ~np.isnan(a[:, j])
            g[:, j] = _interpolate(t[ok_j], a[ok_j, j], grid, spec.interpolation)
        filled.append(g)
    # A grid value is measured only where an input time with all values coincides with it (to 1 ns);
    # everywhere else it comes from the interpolant.
    all_ok = np.ones(t.shape[0], dtype=bool)
    for a in arrays:
        if a is not None:
            all_ok &= ~np.isnan(a).any(axis=1)
    tm = t[all_ok]
    pos = np.clip(np.searchsorted(tm, grid), 1, tm.shape[0] - 1)
    nearest = np.minimum(np.abs(grid - tm[pos - 1]), np.abs(grid - tm[pos]))
    interp = nearest > _TIME_SLACK_S
    reason = ("resample = \"always\": the times were treated as exact" if spec.resample == "always"
              else f"the times are not on a uniform grid within {tol * 1e3:.3g} ms (largest deviation "
                   f"{max_dev * 1e3:.3g} ms)")
    notes.append(f"{reason}; resampled onto a uniform {fs:.6g} Hz grid by {spec.interpolation} interpolation "
                 f"({int(interp.sum())} of {n_grid} frames interpolated)")
    info.update({"method": "resampled", "origin_s": float(grid[0]), "output_frames": n_grid,
                 "dropped_frames": None, "gaps": gaps,
                 "interpolated_frames": int(interp.sum()), "resampled": True, "resample_reason": reason})
    _note_gaps(gaps, spec.interpolation, notes)
    return _TimeBase(grid, filled, interp, fs, info)


def _time_resolution(t: np.ndarray) -> float:
    """The coarsest of 1 ms, 0.1 ms, ... 1 µs of which every time is a multiple; 0 if none."""
    for q in (1e-3, 1e-4, 1e-5, 1e-6):
        x = t / q
        if np.all(np.abs(x - np.rint(x)) <= 1e-6):
            return q
    return 0.0


_ARRAY_NAMES = ("theta", "theta_dot", "theta_ddot")


def _refuse_long_steps(t: np.ndarray, rows: np.ndarray, missing: np.ndarray, dt: float, max_gap_s: float) -> None:
    """Refuse a run of dropped frames (missing time stamps) longer than max_gap_s."""
    long_ = np.flatnonzero(missing * dt > max_gap_s * (1 + 1e-9) + _TIME_SLACK_S)
    if long_.size:
        i = int(long_[0])
        r = int(rows[i + 1])
        raise ProcessingError(
            f"no time stamp (dropped frames) for {int(missing[i])} frame(s) ({missing[i] * dt:.3g} s) between "
            f"{t[i]:.6g} s and {t[i + 1]:.6g} s (before input row {r}), longer than max_gap_s = {max_gap_s:g} s; "
            "raise max_gap_s or cut the recording there", pointer=f"/time/{r}",
            expected=f"gaps of at most {max_gap_s:g} s")


def _check_gaps(miss: np.ndarray, missing_time: np.ndarray, dt: float, max_gap_s: float, j: int, ai: int,
                k: np.ndarray, rows: np.ndarray, grid: np.ndarray) -> list[dict[str, Any]]:
    """Runs of missing grid frames in one column; refuse any longer than max_gap_s.

    A run made only of missing time stamps is "dropped frames"; otherwise "missing values"."""
    edges = np.diff(np.concatenate([[0], miss.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # [start, end)
    lengths = ends - starts
    too_long = np.flatnonzero(lengths * dt > max_gap_s * (1 + 1e-9) + _TIME_SLACK_S)
    if too_long.size:
        s, e = int(starts[too_long[0]]), int(ends[too_long[0]])
        # The first input row inside the gap (a NaN value), else the row after it (dropped frames).
        inside = np.flatnonzero((k >= s) & (k < e))
        if inside.size:
            r = int(rows[inside[0]])
            pointer, row = f"/{_ARRAY_NAMES[ai]}/{r}/{j}", f"from input row {r}"
            what = f"{_ARRAY_NAMES[ai]}: {ANGLE_NAMES[j]} is missing"
        else:
            r = int(rows[np.searchsorted(k, e)])
            pointer, row = f"/time/{r}", f"before input row {r}"
            what = "no time stamp (dropped frames)"
        raise ProcessingError(
            f"{what} for {e - s} frame(s) ({(e - s) * dt:.3g} s) from {grid[s]:.6g} s to {grid[e - 1]:.6g} s "
            f"({row}), longer than max_gap_s = {max_gap_s:g} s; raise max_gap_s or cut the recording there",
            pointer=pointer, expected=f"gaps of at most {max_gap_s:g} s")
    out = []
    for s, e in zip(starts.tolist(), ends.tolist()):
        dropped = bool(missing_time[s:e].all())
        out.append({"kind": "dropped frames" if dropped else "missing values",
                    "array": None if dropped else _ARRAY_NAMES[ai], "angle": None if dropped else j + 1,
                    "start_s": float(grid[s]), "end_s": float(grid[e - 1]), "frames": int(e - s)})
    return out


def _dedupe_dropped(gaps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A run of dropped frames shows up in every column: keep it once."""
    seen: set[tuple[float, float]] = set()
    out = []
    for g in gaps:
        if g["kind"] == "dropped frames":
            key = (g["start_s"], g["end_s"])
            if key in seen:
                continue
            seen.add(key)
        out.append(g)
    return out


def _check_gaps_times(t: np.ndarray, ok: np.ndarray, dt: float, max_gap_s: float, j: int, ai: int,
                      rows: np.ndarray) -> list[dict[str, Any]]:
    """Gaps between valid samples at arbitrary times: the missing stretch is the interval minus a frame."""
    tv = t[ok]
    iv = np.flatnonzero(ok)
    missing = np.diff(tv) - dt
    long_ = np.flatnonzero(missing > max_gap_s * (1 + 1e-9) + _TIME_SLACK_S)
    if long_.size:
        g = int(long_[0])
        r = int(rows[iv[g] + 1])
        raise ProcessingError(
            f"{_ARRAY_NAMES[ai]}: {ANGLE_NAMES[j]} has no sample for {tv[g + 1] - tv[g]:.3g} s between "
            f"{tv[g]:.6g} s and {tv[g + 1]:.6g} s (input row {r}), a gap longer than max_gap_s = {max_gap_s:g} s; "
            "raise max_gap_s or cut the recording there", pointer=f"/time/{r}",
            expected=f"gaps of at most {max_gap_s:g} s")
    big = np.flatnonzero(missing > 0.5 * dt)
    return [{"kind": "missing samples", "array": _ARRAY_NAMES[ai], "angle": j + 1, "start_s": float(tv[g] + dt),
             "end_s": float(tv[g + 1] - dt), "frames": round(missing[g] / dt)} for g in big]


def _note_gaps(gaps: list[dict[str, Any]], method: str, notes: list[str]) -> None:
    dropped = [g for g in gaps if g["kind"] == "dropped frames"]
    if dropped:
        where = ", ".join(f"{g['start_s']:.6g} s" for g in dropped[:5]) + (" ..." if len(dropped) > 5 else "")
        notes.append(f"{sum(g['frames'] for g in dropped)} dropped frame(s) (missing time stamps, at {where}) "
                     f"filled by {method} interpolation")
    other = [g for g in gaps if g["kind"] != "dropped frames" and g["frames"] > 0]
    for g in other[:10]:
        notes.append(f"{g['array']}: {ANGLE_NAMES[g['angle'] - 1]} missing for {g['frames']} frame(s) at "
                     f"{g['start_s']:.6g}–{g['end_s']:.6g} s, filled by {method} interpolation")
    if len(other) > 10:
        notes.append(f"... and {len(other) - 10} more gap(s), listed in applied.time.gaps")


def _interpolate(x: np.ndarray, y: np.ndarray, xi: np.ndarray, method: str) -> np.ndarray:
    if method == "linear" or x.shape[0] < 4:
        return np.interp(xi, x, y)
    if method == "pchip":
        return interpolate.PchipInterpolator(x, y, extrapolate=True)(xi)
    return interpolate.CubicSpline(x, y, bc_type="not-a-knot", extrapolate=True)(xi)


def _list_rows(idx: np.ndarray, limit: int = 10) -> str:
    s = ", ".join(str(int(i)) for i in idx[:limit])
    return s + (f" and {idx.size - limit} more" if idx.size > limit else "")


# --------------------------------------------------------------------------------------------
# 2. Filters
# --------------------------------------------------------------------------------------------

def _filter(x: np.ndarray, fs: float, spec: ProcessingSpec, notes: list[str], *, what: str
            ) -> tuple[np.ndarray, dict[str, Any], float]:
    """Apply the spec's filter to the (n, 3) array x. Returns the result, what was applied, and
    how far (s) the filter's end effects reach into the signal (for the edge flags)."""
    if spec.filter == "none":
        return x.copy(), {"type": "none"}, 0.0
    if spec.filter == "butterworth":
        return _butterworth_stage(x, fs, spec, notes, what)
    return _whittaker_stage(x, fs, spec, notes, what)


def _butterworth_stage(x: np.ndarray, fs: float, spec: ProcessingSpec, notes: list[str], what: str
                       ) -> tuple[np.ndarray, dict[str, Any], float]:
    nyq = fs / 2.0
    info: dict[str, Any] = {"type": "butterworth", "order_per_pass": spec.filter_order, "passes": 2,
                            "overall_order": 2 * spec.filter_order, "zero_lag": True}
    if spec.cutoff_hz == "auto":
        fc, ra = _residual_cutoffs(x, fs, spec)
        info["cutoff_source"] = "residual analysis (Winter): " + ra.pop("how")
        info["residual_analysis"] = ra
        notes.append(f"Butterworth cutoffs for {what} by residual analysis: "
                     + ", ".join(f"{ANGLE_NAMES[j]} {fc[j]:.3g} Hz" for j in range(3)))
    else:
        c = float(spec.cutoff_hz)
        if c >= nyq:
            raise ProcessingError(
                f"cutoff_hz = {c:g} Hz is at or above the Nyquist frequency {nyq:.6g} Hz of these data "
                f"({fs:.6g} Hz sampling); choose a cutoff below {nyq:.6g} Hz", pointer="/processing/cutoff_hz",
                expected=f"a cutoff below {nyq:.6g} Hz")
        fc = np.full(3, c)
        info["cutoff_source"] = "given"
    design, C = _design_cutoffs(fc, fs, spec)
    pad_frames = _pad_frames(x.shape[0], fs, float(fc.min()), spec)
    y = np.empty_like(x)
    for j in range(3):
        sos = signal.butter(spec.filter_order, design[j], fs=fs, output="sos")
        y[:, j] = _butterworth(x[:, j], sos, pad_frames)
    info.update({"cutoff_hz": fc.tolist(), "winter_correction": spec.winter_correction,
                 "winter_correction_factor": C, "design_cutoff_hz": design.tolist(),
                 "design_note": ("each pass designed so that the two passes are −3 dB at cutoff_hz: "
                                 "tan(π f_design/fs) = tan(π f_c/fs) / C (bilinear-transform prewarping; "
                                 "f_design ≈ f_c / C well below Nyquist)") if spec.winter_correction else
                                "each pass designed at cutoff_hz (the two passes are −6 dB there)",
                 "pad": "straight line through the end frames removed, then an odd reflection about each "
                        "end point; the line is added back", "pad_frames": pad_frames,
                 "pad_s": pad_frames / fs})
    return y, info, EDGE_PERIODS["butterworth"] / float(fc.min())


def _butterworth(x: np.ndarray, sos: np.ndarray, pad: int) -> np.ndarray:
    """Zero-lag filtering of x (n,) or (n, k) along axis 0. The straight line through the first and
    last frames is taken out first (and put back), so lines pass exactly and the odd reflection
    starts from zero; the filter's start-up transient dies out in the pad."""
    n = x.shape[0]
    s = np.linspace(0.0, 1.0, n).reshape((n,) + (1,) * (x.ndim - 1))
    line = x[:1] + (x[-1:] - x[:1]) * s
    y = signal.sosfiltfilt(sos, x - line, axis=0, padtype="odd" if pad else None, padlen=pad if pad else None)
    return y + line


def _design_cutoffs(fc: np.ndarray, fs: float, spec: ProcessingSpec) -> tuple[np.ndarray, float]:
    if not spec.winter_correction:
        return fc.copy(), 1.0
    C = winter_correction_factor(2, spec.filter_order)
    design = fs / np.pi * np.arctan(np.tan(np.pi * fc / fs) / C)
    return design, C


def _pad_frames(n: int, fs: float, fc: float, spec: ProcessingSpec) -> int:
    want = 2.0 * fs / fc if spec.pad_s == "auto" else float(spec.pad_s) * fs
    return int(min(n - 1, math.ceil(want - 1e-9)))


def _windows(n: int, max_frames: int) -> list[slice]:
    """The frames the automatic choices look at: all of them, or evenly spaced windows."""
    if n <= max_frames:
        return [slice(0, n)]
    w = max_frames // _AUTO_WINDOWS
    starts = np.linspace(0, n - w, _AUTO_WINDOWS).astype(int)
    return [slice(int(s), int(s) + w) for s in starts]


def _residual_cutoffs(x: np.ndarray, fs: float, spec: ProcessingSpec) -> tuple[np.ndarray, dict[str, Any]]:
    """Winter's residual analysis per column: RMS(x − filtered) against cutoff, a straight line
    through the noise tail, and the cutoff where the residual falls to the line's intercept."""
    nyq = fs / 2.0
    wins = _windows(x.shape[0], spec.auto_max_frames)
    f_lo = max(_AUTO_F_MIN * fs, 0.1)
    freqs = np.geomspace(f_lo, _AUTO_F_MAX * fs, _RESIDUAL_POINTS)
    sq = np.zeros((freqs.size, 3))
    count = 0
    for w in wins:
        seg = x[w]
        pad = _pad_frames(seg.shape[0], fs, f_lo, spec)
        design, _ = _design_cutoffs(freqs, fs, spec)
        for i, fd in enumerate(design):
            sos = signal.butter(spec.filter_order, fd, fs=fs, output="sos")
            y = _butterworth(seg, sos, pad)
            sq[i] += ((seg - y) ** 2).sum(axis=0)
        count += seg.shape[0]
    R = np.sqrt(sq / count)
    tail = (freqs >= _RESIDUAL_TAIL[0] * nyq) & (freqs <= _RESIDUAL_TAIL[1] * nyq)
    fc = np.empty(3)
    intercepts = []
    fallback = []
    for j in range(3):
        _slope, a = np.polyfit(freqs[tail], R[tail, j], 1)
        intercepts.append(float(a))
        below = np.flatnonzero(R[:, j] <= a)
        if a <= 0 or below.size == 0 or below[0] == 0:
            fc[j] = freqs[-1] if (a <= 0 or below.size == 0) else freqs[0]
            fallback.append(j + 1)
            continue
        i = int(below[0])
        # linear interpolation of the crossing between freqs[i-1] (above) and freqs[i] (below)
        r0, r1 = R[i - 1, j] - a, R[i, j] - a
        fc[j] = freqs[i - 1] + (freqs[i] - freqs[i - 1]) * r0 / (r0 - r1)
    how = (f"RMS residual at {_RESIDUAL_POINTS} cutoffs from {f_lo:.3g} to {freqs[-1]:.3g} Hz, a straight line "
           f"through {_RESIDUAL_TAIL[0]:g}–{_RESIDUAL_TAIL[1]:g} × Nyquist, cutoff where the residual falls to "
           "the line's intercept")
    info = {"how": how, "noise_rms_rad": intercepts, "tail_hz": [float(freqs[tail][0]), float(freqs[tail][-1])],
            "frames_used": int(count), "windows": len(wins)}
    if fallback:
        info["no_crossing"] = fallback
    return fc, info


# --- Whittaker smoother ------------------------------------------------------------------------

def _whittaker_gain(lam: np.ndarray | float, m: int, omega: np.ndarray) -> np.ndarray:
    """The smoother's gain at ω (rad/frame) away from the ends: 1 / (1 + λ (2 sin(ω/2))^(2m))."""
    return 1.0 / (1.0 + np.multiply.outer(lam, (2.0 * np.sin(omega / 2.0)) ** (2 * m)))


def _whittaker_lambda_for(f_hz: float | np.ndarray, fs: float, m: int) -> np.ndarray:
    """λ whose −3 dB point (gain 1/√2) is at f_hz."""
    s = (2.0 * np.sin(np.pi * np.asarray(f_hz) / fs)) ** (2 * m)
    return (math.sqrt(2.0) - 1.0) / s


def _whittaker_cutoff(lam: float, fs: float, m: int) -> float | None:
    """The −3 dB frequency (Hz) of the smoother with this λ; None when it is above Nyquist."""
    arg = ((math.sqrt(2.0) - 1.0) / lam) ** (1.0 / (2 * m)) / 2.0
    return None if arg >= 1.0 else float(fs / np.pi * math.asin(arg))


def _spectral_trace(gain_fn, lam_grid: np.ndarray, n: int) -> np.ndarray:
    """tr(H) ≈ Σ_k gain(ω_k), ω_k = πk/n (the DCT frequencies): within about one of the exact
    trace for these smoothers (tested), negligible against n − tr(H)."""
    omega = np.pi * np.arange(n) / n
    return np.array([gain_fn(lam, omega).sum() for lam in lam_grid])


def _gcv_choose(curve, lam_grid: np.ndarray, wins: list[slice], trace_note: str
                ) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimise GCV(λ) = N·RSS / (N − tr H)² per column over a log-spaced grid, refined by a
    parabola through the three points around the minimum (in log λ).

    ``curve(lam)`` gives RSS (len(lam), 3) and tr H (len(lam),) summed over the windows. The
    grid is searched coarse to fine: every ``_GCV_COARSE``-th λ first, then every λ within
    ``_GCV_COARSE`` steps of each column's coarse minimum, so that about a third of the grid
    is evaluated; this finds the same minimum as the full grid wherever GCV(λ) has one basin
    at the coarse spacing (as on every benchmark case)."""
    L = lam_grid.size
    N = sum(w.stop - w.start for w in wins)
    rss = np.full((L, 3), np.nan)
    tr = np.full(L, np.nan)

    def evaluate(indices: np.ndarray) -> None:
        todo = indices[np.isnan(tr[indices])]
        if todo.size:
            rss[todo], tr[todo] = curve(lam_grid[todo])

    coarse = np.unique(np.r_[np.arange(0, L, _GCV_COARSE), L - 1])
    evaluate(coarse)
    fine = set()
    for j in range(3):
        c = coarse[int(np.argmin(rss[coarse, j] / np.maximum(N - tr[coarse], 1e-12) ** 2))]
        fine.update(range(max(c - _GCV_COARSE, 0), min(c + _GCV_COARSE + 1, L)))
    evaluate(np.array(sorted(fine)))
    G = N * rss / np.maximum(N - tr, 1e-12)[:, None] ** 2
    loglam = np.log10(lam_grid)
    chosen = np.empty(3)
    at_bound: list[str | None] = []
    for j in range(3):
        i = int(np.nanargmin(G[:, j]))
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
            "grid": f"{L} values of λ, log-spaced by {_GCV_STEP_LOG10} decade, searched coarse to fine "
                    f"({int(np.count_nonzero(~np.isnan(tr)))} evaluated)"}
    info["at_search_bound"] = at_bound
    return chosen, info


def _auto_lambda_grid(lam_for, fs: float, lam_max: float) -> np.ndarray:
    """λ from the one with its −3 dB point at 0.45·fs down to fs/500, and at most lam_max."""
    lo = float(lam_for(_AUTO_F_MAX * fs))
    hi = min(float(lam_for(_AUTO_F_MIN * fs)), lam_max)
    count = math.ceil((math.log10(hi) - math.log10(lo)) / _GCV_STEP_LOG10) + 1
    return np.logspace(math.log10(lo), math.log10(hi), count)


def _whittaker_stage(x: np.ndarray, fs: float, spec: ProcessingSpec, notes: list[str], what: str
                     ) -> tuple[np.ndarray, dict[str, Any], float]:
    n = x.shape[0]
    m = spec.whittaker_order
    if n < 2 * m + 2:
        raise ProcessingError(f"the Whittaker smoother of order {m} needs at least {2 * m + 2} frames, got {n}",
                              pointer="/processing/whittaker_order", expected="a longer clip or a lower order")
    info: dict[str, Any] = {"type": "whittaker", "order": m,
                            "penalty": f"λ·Σ(Δ^{m} θ)², the discrete counterpart of a degree-{2 * m - 1} "
                                       "smoothing spline with natural ends", "zero_lag": True}
    wins = _windows(n, spec.auto_max_frames)
    parts = [Whittaker(x[w], m) for w in wins]
    if spec.whittaker_lambda in ("gcv", "block_cv"):
        grid = _auto_lambda_grid(lambda f: _whittaker_lambda_for(f, fs, m), fs, _CONDITION_MAX / 4.0 ** m)

        def curve(lam_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rss, tr = parts[0].gcv(lam_)
            for part in parts[1:]:
                r, t = part.gcv(lam_)
                rss, tr = rss + r, tr + t
            return rss, tr

        lam, gcv = _gcv_choose(curve, grid, wins, "RSS and tr H exact (solved in the sine basis, "
                                                  "hns_core/whittaker.py)")
        info["lambda_source"] = spec.whittaker_lambda
        info["gcv"] = gcv
        bound = gcv["at_search_bound"]
        who = ["GCV"] * 3
        if spec.whittaker_lambda == "block_cv":
            lam, sel, sel_notes = bandwidth.choose(x, fs, m, grid, wins, float(spec.cv_block_s), lam, bound,
                                                   names=ANGLE_NAMES, what=what)
            info["block_cv"] = sel
            notes.extend(sel_notes)
            bound = sel["at_search_bound"]
            who = ["block cross-validation" if d == "block_cv" else "GCV" for d in sel["decided_by"]]
        for kind, say in (("least smoothing", "found no noise to remove in"),
                          ("most smoothing", "wanted more smoothing of")):
            for crit in dict.fromkeys(who):
                hit = [ANGLE_NAMES[j] for j, b in enumerate(bound) if b == kind and who[j] == crit]
                if not hit:
                    continue
                if kind == "least smoothing":
                    notes.append(f"{crit} {say} {what} of {', '.join(hit)}: smoothed only above "
                                 f"{_AUTO_F_MAX:g} × the sample rate")
                else:
                    floor = _whittaker_cutoff(float(grid[-1]), fs, m)
                    notes.append(f"{crit} {say} {what} in {', '.join(hit)} than the search allows at "
                                 f"{fs:.6g} Hz (equivalent cutoff floor {floor:.3g} Hz, set by float64 accuracy); "
                                 "whittaker_order = 3 reaches lower, or give whittaker_lambda")
    else:
        lam = np.full(3, float(spec.whittaker_lambda))
        info["lambda_source"] = "given"
    y = (parts[0] if len(wins) == 1 else Whittaker(x, m)).smooth(lam)
    fc = [_whittaker_cutoff(float(v), fs, m) for v in lam]
    fc_min = min((f for f in fc if f is not None), default=fs / 2.0)
    info.update({"lambda": lam.tolist(), "equivalent_cutoff_hz": fc,
                 "equivalent_cutoff_note": "−3 dB point of the smoother's gain 1/(1 + λ(2 sin(πf/fs))^(2m)) "
                                           "away from the ends; null when above Nyquist"})
    notes.append(f"{what} smoothed by a Whittaker smoother (order {m}, λ by {info['lambda_source']}); "
                 "equivalent cutoffs " + ", ".join(
                     f"{ANGLE_NAMES[j]} {'above Nyquist' if fc[j] is None else f'{fc[j]:.3g} Hz'}"
                     for j in range(3)))
    return y, info, max(EDGE_PERIODS["whittaker"] / fc_min, m / fs)


# --------------------------------------------------------------------------------------------
# 3. Derivatives
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Derivatives:
    smoothed: np.ndarray  # θ as the method sees it (re-smoothed by savgol and spline)
    d1: np.ndarray
    d2: np.ndarray
    info: dict[str, Any]
    stencil: int  # frames at each end where the stencil or window is not centred
    reach_s: float  # how far a smoothing derivative's end effects reach (s)


def _differentiate(x: np.ndarray, dt: float, spec: ProcessingSpec) -> _Derivatives:
    n = x.shape[0]
    if spec.derivative == "central":
        d1, d2 = _central(x, dt, spec.central_accuracy)
        info = {"method": "central", "accuracy": spec.central_accuracy,
                "stencil_frames": spec.central_accuracy + 1,
                "ends": ("3-point stencils on the second and second-to-last frames, " if spec.central_accuracy == 4
                         else "") + "one-sided second-order formulas on the first and last frames"}
        return _Derivatives(x, d1, d2, info, spec.central_accuracy // 2, 0.0)
    if spec.derivative == "savgol":
        p = spec.savgol_polyorder
        w = round(spec.savgol_window_s / dt)
        w = max(w + 1 - w % 2, p + 1 + (p % 2 == 0))  # odd, longer than the polynomial order
        if w > n:
            raise ProcessingError(f"the Savitzky–Golay window of {w} frames ({w * dt:.3g} s) is longer than the "
                                  f"{n} frames of the clip", pointer="/processing/savgol_window_s",
                                  expected=f"at most {n * dt:.3g} s")
        sm, d1, d2 = (signal.savgol_filter(x, w, p, deriv=d, delta=dt, axis=0, mode="interp") for d in (0, 1, 2))
        info = {"method": "savgol", "window_frames": w, "window_s": w * dt, "polyorder": p,
                "ends": "a polynomial fitted to the first and last window (scipy mode='interp')"}
        return _Derivatives(sm, d1, d2, info, (w - 1) // 2, 0.0)
    return _spline_stage(x, dt, spec)


def _central(x: np.ndarray, dt: float, accuracy: int) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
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


def _reinsch(y: np.ndarray, h: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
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


def _reinsch_gain(lam: np.ndarray | float, h: float, omega: np.ndarray) -> np.ndarray:
    """Gain of the cubic smoothing spline at uniform knots away from the ends:
    1 / (1 + λ · 6 (2 sin(ω/2))⁴ / (h³ (4 + 2 cos ω)))."""
    s = (2.0 * np.sin(omega / 2.0)) ** 4 * 6.0 / (h ** 3 * (4.0 + 2.0 * np.cos(omega)))
    return 1.0 / (1.0 + np.multiply.outer(lam, s))


def _spline_lambda_for(f_hz: float | np.ndarray, fs: float) -> np.ndarray:
    h = 1.0 / fs
    om = 2 * np.pi * np.asarray(f_hz) / fs
    s = (2.0 * np.sin(om / 2.0)) ** 4 * 6.0 / (h ** 3 * (4.0 + 2.0 * np.cos(om)))
    return (math.sqrt(2.0) - 1.0) / s


def _spline_cutoff(lam: float, fs: float) -> float | None:
    """−3 dB frequency of the cubic smoothing spline with this λ (bisection on the monotone gain)."""
    h = 1.0 / fs
    om = np.linspace(0, np.pi, 4097)[1:]
    g = _reinsch_gain(lam, h, om)
    below = np.flatnonzero(g <= 1 / math.sqrt(2))
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(om[0] * fs / (2 * np.pi))
    g0, g1 = g[i - 1], g[i]
    w = om[i - 1] + (om[i] - om[i - 1]) * (g0 - 1 / math.sqrt(2)) / (g0 - g1)
    return float(w * fs / (2 * np.pi))


def _spline_stage(x: np.ndarray, dt: float, spec: ProcessingSpec) -> _Derivatives:
    n = x.shape[0]
    fs = 1.0 / dt
    info: dict[str, Any] = {"method": "spline", "degree": 3, "kind": "natural cubic smoothing spline (Reinsch), "
                            "knots at every frame; the same fit as scipy.interpolate.make_smoothing_spline",
                            "ends": "natural: θ̈ = 0 at the first and last frame, so θ̈ is pulled toward 0 there"}
    if spec.spline_lambda == "gcv":
        grid = _auto_lambda_grid(lambda f: _spline_lambda_for(f, fs), fs, _CONDITION_MAX * dt ** 3 / 24.0)
        wins = _windows(n, spec.auto_max_frames)
        trace = sum(_spectral_trace(lambda lam_, om: _reinsch_gain(lam_, dt, om), grid, w.stop - w.start)
                    for w in wins)

        def curve(lam_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rss = np.array([sum(((x[w] - _reinsch(x[w], dt, v)[0]) ** 2).sum(axis=0) for w in wins) for v in lam_])
            return rss, trace[np.searchsorted(grid, lam_)]

        lam, gcv = _gcv_choose(curve, grid, wins, "tr H from the smoother's gain at the DCT frequencies")
        info["lambda_source"] = "gcv"
        info["gcv"] = gcv
    else:
        lam = np.full(3, float(spec.spline_lambda))
        info["lambda_source"] = "given"
    g = np.empty_like(x)
    gam = np.empty_like(x)
    for j in range(3):
        g[:, j:j + 1], gam[:, j:j + 1] = _reinsch(x[:, j:j + 1], dt, float(lam[j]))
    d1 = np.empty_like(x)
    d1[:-1] = (g[1:] - g[:-1]) / dt - dt * (2 * gam[:-1] + gam[1:]) / 6
    d1[-1] = (g[-1] - g[-2]) / dt + dt * (gam[-2] + 2 * gam[-1]) / 6
    fc = [_spline_cutoff(float(v), fs) for v in lam]
    fc_min = min((f for f in fc if f is not None), default=fs / 2.0)
    info.update({"lambda": lam.tolist(), "lambda_unit": "s³", "equivalent_cutoff_hz": fc})
    return _Derivatives(g, d1, gam, info, _SPLINE_END_FRAMES, EDGE_PERIODS["spline"] / fc_min)


# --------------------------------------------------------------------------------------------
# 4. Edges
# --------------------------------------------------------------------------------------------

def _edges(n: int, fs: float, spec: ProcessingSpec, stencil: int, reach_s: float, given: dict[str, bool],
           method: str) -> tuple[np.ndarray, dict[str, Any]]:
    """Flag the frames within reach of either end: max(stencil, ceil(reach_s · fs)) frames."""
    smooth = math.ceil(reach_s * fs - 1e-9)
    if spec.edge_s != "auto":
        k = max(stencil, math.ceil(float(spec.edge_s) * fs - 1e-9))
        why = f"edge_s = {spec.edge_s:g} s given" + (f" (at least the {stencil}-frame stencil)" if stencil else "")
        rule = "given"
    elif given["theta_dot"] and given["theta_ddot"]:
        k, why, rule = 0, "derivatives given by the caller: none flagged", "auto"
    else:
        k = max(stencil, smooth)
        parts = []
        if smooth:
            parts.append(f"the smoothing's end effects reach about {reach_s:.3g} s ({smooth} frames)")
        if stencil:
            parts.append(f"the {method} derivative is not centred within {stencil} frame(s) of an end")
        why = "; ".join(parts) if parts else "nothing smoothed and no stencil"
        rule = "auto"
    k = min(k, (n + 1) // 2)
    edge = np.zeros(n, dtype=bool)
    if k:
        edge[:k] = True
        edge[n - k:] = True
    return edge, {"frames_each_end": int(k), "count": int(edge.sum()), "seconds_each_end": k / fs,
                  "rule": rule, "why": why, "smoothing_reach_s": reach_s, "stencil_frames_each_end": stencil,
                  "edge_periods": EDGE_PERIODS}


# --------------------------------------------------------------------------------------------

def _jsonable(x: Any) -> Any:
    """Plain Python types all the way down (numpy scalars and arrays converted)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x

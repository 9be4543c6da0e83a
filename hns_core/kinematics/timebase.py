"""The time base: samples at any times in, samples on a uniform grid out.

Steps, in order:

1. **Order and repeats.** Decreasing times are refused. Rows at the same time are one sample:
   they are merged when their values agree wherever both have one (exact repeats, and Kinovea
   0.8's repeated timecodes, whose rows differ only by which tracks are missing); rows that
   disagree are refused at the value that disagrees.
2. **Ends.** Leading and trailing rows where some angle is missing are dropped (nothing to
   interpolate from).
3. **The grid.** Frame numbers k from the local steps, then t ≈ origin + k·dt by least squares.
   The rate is quoted to the precision the times allow: the simplest rate (an integer, an NTSC
   rate N/1.001, then more decimals) whose grid fits the times as well as their rounding permits,
   so a 60 fps Kinovea export, written in whole milliseconds, is 60 Hz, not 60.0001 Hz.
   :func:`estimate_rate` is the same estimator, for inspecting a file before processing it.
4. **Snap or resample.** Times within their rounding of the grid are *snapped* to it (the values
   were sampled on the grid; only the stamps were rounded, so moving the values would add error);
   others are *resampled* by interpolation. Missing time stamps (dropped frames) and missing values
   are gaps: short ones are interpolated, long ones refused with their location.

Every size is checked before the grid is allocated: the number of output frames against the
caller's ``max_frames`` budget, the rate against :data:`~hns_core.kinematics.spec.MAX_SAMPLE_RATE_HZ`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import interpolate

from ..errors import LimitError, ProcessingError, TrajectoryError
from .names import ANGLE_NAMES, ARRAY_NAMES, COLUMN_NAMES
from .spec import MAX_SAMPLE_RATE_HZ, MIN_SAMPLE_RATE_HZ, ProcessingSpec

__all__ = ["TimeBase", "RateEstimate", "time_base", "estimate_rate", "frames_estimate", "ANGLE_NAMES", "ARRAY_NAMES",
           "COLUMN_NAMES", "MIN_FRAMES", "MIN_SAMPLE_RATE_HZ", "MAX_ABS_TIME_S"]

MIN_FRAMES = 6
#: Times beyond ±this many seconds (about 3 years) are refused as a unit error.
MAX_ABS_TIME_S = 1e8
_TIME_SLACK_S = 1e-9  # float noise allowed on top of any tolerance on times
_SIG_DIGITS_REL = 5e-7  # half a unit in the 7th significant digit, relative


@dataclass(frozen=True, eq=False)
class TimeBase:
    """The uniform grid and the arrays on it.

    time:         ``(n,)`` s, uniform.
    values:       the arrays of :data:`ARRAY_NAMES` on the grid (gaps filled), or None.
    interpolated: ``(n,)`` True where some value was not measured at that grid time.
    fs:           the grid's rate, Hz.
    info:         JSON-serialisable record of what was done (``applied["time"]``).
    """

    time: np.ndarray
    values: list[np.ndarray | None]
    interpolated: np.ndarray
    fs: float
    info: dict[str, Any]


@dataclass(frozen=True)
class RateEstimate:
    """The sample rate of a column of times, as :func:`time_base` would use it.

    sample_rate_hz: the rate, quoted to the precision the times allow.
    fitted_hz:      the least-squares rate before quoting.
    source:         how it was found, in words.
    on_grid:        whether the times lie on that grid within their rounding (they would be snapped).
    max_deviation_s: the largest distance of a time from the grid.
    resolution_s:   the resolution the times are written with (1 ms for Kinovea), or None.
    """

    sample_rate_hz: float
    fitted_hz: float
    source: str
    on_grid: bool
    max_deviation_s: float
    resolution_s: float | None


def frames_estimate(time: Sequence[float] | np.ndarray, spec: ProcessingSpec, cap: int) -> int:
    """A cheap upper estimate of the frames :func:`time_base` will compute on (no grid is fitted), at
    most ``cap``: the span of the finite times at the output rate (the spec's ``sample_rate_hz``, or with
    ``"auto"`` the rate of the median step, gaps being filled), and at least the samples. Times the time
    base refuses (beyond :data:`MAX_ABS_TIME_S`) count as their samples only. For budgets checked before
    the work (the service's frames in flight)."""
    t = np.asarray(time, dtype=float)
    t = t[np.isfinite(t)]
    n = int(t.size)
    if n < 2 or n >= cap:
        return min(n, cap)
    low, high = float(t.min()), float(t.max())
    if max(abs(low), abs(high)) > MAX_ABS_TIME_S:
        return n
    if spec.sample_rate_hz != "auto":
        rate = float(spec.sample_rate_hz)
    else:
        steps = np.diff(np.sort(t))
        steps = steps[steps > 0]
        if not steps.size:
            return n
        rate = 1.0 / float(np.median(steps))
    return max(n, int(min((high - low) * rate + 1.5, float(cap))))  # the span's frames, rounded, and the first


def estimate_rate(time: np.ndarray) -> RateEstimate | None:
    """The rate :func:`time_base` detects from these times (finite ones; repeats counted once);
    None when fewer than two distinct times remain."""
    t = np.asarray(time, dtype=float)
    t = t[np.isfinite(t)]
    if t.size < 2:
        return None
    t = np.sort(t)
    t = t[np.concatenate([[True], np.diff(t) > 0])]
    if t.size < 2 or float(np.max(np.abs(t))) > MAX_ABS_TIME_S:
        return None
    grid = _fit_grid(t, "auto", "auto")
    return RateEstimate(1.0 / grid.dt, 1.0 / grid.dt_fitted, grid.source, grid.max_dev <= grid.tol + _TIME_SLACK_S,
                        grid.max_dev, grid.resolution or None)


def time_base(t: np.ndarray, arrays: list[np.ndarray | None], spec: ProcessingSpec, notes: list[str],
              max_frames: int | None = None) -> TimeBase:
    """Put ``arrays`` (those of :data:`ARRAY_NAMES`, ``(n, k)`` or None) sampled at times ``t`` ``(n,)``
    on a uniform grid. Faults point at input samples: ``("time", i)``, ``("theta", i, j)``."""
    n_input = t.shape[0]
    rows = np.arange(n_input)  # input row of every kept sample, for fault locations
    info: dict[str, Any] = {"input_frames": int(n_input)}
    _refuse_far_times(t)
    t, rows, arrays = _order_and_repeats(t, rows, arrays, notes, info)
    t, rows, arrays = _trim_ends(t, rows, arrays, notes, info)

    # 3. The grid.
    grid_fit = _fit_grid(t, spec.sample_rate_hz, spec.snap_tolerance_s)
    fs = 1.0 / grid_fit.dt
    _check_rate(fs, grid_fit.source)
    info.update({
        "sample_rate_hz": fs, "dt_s": grid_fit.dt, "sample_rate_source": grid_fit.source,
        "time_resolution_s": grid_fit.resolution or None, "snap_tolerance_s": grid_fit.tol,
        "snap_tolerance_source": grid_fit.tol_source, "max_deviation_from_grid_s": grid_fit.max_dev,
        "interpolation": spec.interpolation, "max_gap_s": spec.max_gap_s,
    })
    # 4. Snap or resample.
    if grid_fit.max_dev <= grid_fit.tol + _TIME_SLACK_S and spec.resample != "always":
        return _snap(t, rows, arrays, grid_fit, spec, notes, info, max_frames)
    if spec.resample == "never":
        _refuse_off_grid(t, rows, grid_fit)
    return _resample(t, rows, arrays, grid_fit, spec, notes, info, max_frames)


def _refuse_far_times(t: np.ndarray) -> None:
    big = np.flatnonzero(np.abs(t) > MAX_ABS_TIME_S)
    if big.size:
        i = int(big[0])
        raise TrajectoryError(f"time {float(t[i]):.6g} s is not a time of a recording (beyond ±{MAX_ABS_TIME_S:g} s); "
                              "are the times in the stated unit?", path=("time", i),
                              expected=f"times within ±{MAX_ABS_TIME_S:g} s")


_Rows = tuple[np.ndarray, np.ndarray, list[np.ndarray | None]]  # times, their input rows, the arrays


def _order_and_repeats(t: np.ndarray, rows: np.ndarray, arrays: list[np.ndarray | None], notes: list[str],
                       info: dict[str, Any]) -> _Rows:
    """Step 1: decreasing times refused; rows at the same time merged (:func:`_merge_repeats`)."""
    d = np.diff(t)
    dec = np.flatnonzero(d < 0)
    if dec.size:
        i = int(dec[0]) + 1
        raise TrajectoryError(f"time decreases at sample {i}: {float(t[i - 1]):.9g} s then {float(t[i]):.9g} s",
                              path=("time", i), expected="non-decreasing time")
    info["duplicates_dropped"] = []
    if (d == 0).any():
        t, rows, arrays, merged = _merge_repeats(t, arrays, notes)
        info["duplicates_dropped"] = merged
    return t, rows, arrays


def _trim_ends(t: np.ndarray, rows: np.ndarray, arrays: list[np.ndarray | None], notes: list[str],
               info: dict[str, Any]) -> _Rows:
    """Step 2: leading and trailing rows where some angle is missing cannot be interpolated: trimmed."""
    complete = np.ones(t.shape[0], dtype=bool)
    for a in arrays:
        if a is not None:
            complete &= ~np.isnan(a).any(axis=1)
    ok = np.flatnonzero(complete)
    if ok.size == 0:
        raise TrajectoryError("no row has all three angles; the angles never overlap in time",
                              path=("theta",), expected="rows where θ1, θ2 and θ3 are all measured")
    first, last = int(ok[0]), int(ok[-1])
    info["trimmed"] = {"start_frames": first, "end_frames": int(t.shape[0] - 1 - last)}
    if first or last < t.shape[0] - 1:
        notes.append(f"{first} row(s) at the start and {t.shape[0] - 1 - last} at the end dropped: "
                     f"some angle is missing there and cannot be interpolated beyond the data "
                     f"(kept {t[first]:.6g} s to {t[last]:.6g} s)")
        t = t[first:last + 1]
        rows = rows[first:last + 1]
        arrays = [None if a is None else a[first:last + 1] for a in arrays]
    if t.shape[0] < MIN_FRAMES:
        raise TrajectoryError(f"{t.shape[0]} usable frame(s); at least {MIN_FRAMES} are needed",
                              path=("time",), expected=f"at least {MIN_FRAMES} frames")
    return t, rows, arrays


def _snap(t: np.ndarray, rows: np.ndarray, arrays: list[np.ndarray | None], grid_fit: _Grid, spec: ProcessingSpec,
          notes: list[str], info: dict[str, Any], max_frames: int | None) -> TimeBase:
    """Step 4, times on the grid within their rounding: each sample at its frame, the missing frames and
    values interpolated (gaps longer than ``max_gap_s`` refused)."""
    k, dt, tol, max_dev = grid_fit.k, grid_fit.dt, grid_fit.tol, grid_fit.max_dev
    fs = 1.0 / dt
    method = "uniform" if max_dev <= _TIME_SLACK_S else "snapped"
    _refuse_long_steps(t, rows, np.diff(k) - 1, dt, spec.max_gap_s)
    n_grid = int(k[-1]) + 1
    _check_budget(n_grid, max_frames, fs, t.shape[0])
    grid = _exact_grid(grid_fit.origin, dt, n_grid, grid_fit.resolution)
    filled: list[np.ndarray | None] = []
    holes = np.zeros(n_grid, dtype=bool)
    missing_time = np.ones(n_grid, dtype=bool)
    missing_time[k] = False
    gaps: list[dict[str, Any]] = []
    for ai, a in enumerate(arrays):
        if a is None:
            filled.append(None)
            continue
        g = np.full((n_grid, a.shape[1]), np.nan)
        g[k] = a
        for j in range(a.shape[1]):
            miss = np.isnan(g[:, j])
            if miss.any():
                gaps += _check_gaps(miss, missing_time, dt, spec.max_gap_s, j, ai, k, rows, grid)
                g[miss, j] = _interpolate(np.flatnonzero(~miss) * 1.0, g[~miss, j],
                                          np.flatnonzero(miss) * 1.0, spec.interpolation)
                holes |= miss
        filled.append(g)
    gaps = _dedupe_dropped(gaps)
    if method == "snapped":
        notes.append(f"times recognised as a uniform {fs:.6g} Hz grid within their rounding "
                     f"(largest shift {max_dev * 1e3:.3g} ms, tolerance {tol * 1e3:.3g} ms) and snapped to it; "
                     "no value was moved")
    info.update({"method": method, "origin_s": float(grid[0]), "output_frames": n_grid,
                 "dropped_frames": int(missing_time.sum()), "gaps": gaps,
                 "interpolated_frames": int(holes.sum()), "resampled": False})
    _note_gaps(gaps, spec.interpolation, notes)
    return TimeBase(grid, filled, holes, fs, info)


def _refuse_off_grid(t: np.ndarray, rows: np.ndarray, grid_fit: _Grid) -> None:
    """``resample = "never"`` with times off the grid: refused at the sample farthest from it."""
    dev = t - (grid_fit.origin + grid_fit.dt * grid_fit.k)
    i = int(np.argmax(np.abs(dev)))
    raise ProcessingError(
        f"the times are not uniform: sample {int(rows[i])} is {dev[i] * 1e3:+.3g} ms off the "
        f"{1.0 / grid_fit.dt:.6g} Hz grid (tolerance {grid_fit.tol * 1e3:.3g} ms); set resample to \"auto\" to "
        "resample onto a uniform grid", path=("time", int(rows[i])),
        expected="times on a uniform grid within snap_tolerance_s")


def _resample(t: np.ndarray, rows: np.ndarray, arrays: list[np.ndarray | None], grid_fit: _Grid,
              spec: ProcessingSpec, notes: list[str], info: dict[str, Any], max_frames: int | None) -> TimeBase:
    """Step 4, times off the grid (or ``resample = "always"``): every array interpolated onto
    t[0] + k·dt spanning the data."""
    dt, tol, max_dev = grid_fit.dt, grid_fit.tol, grid_fit.max_dev
    fs = 1.0 / dt
    # Jittered steps make the grid's frame numbers unreliable: here a step counts as one frame unless
    # it exceeds 1.75 median steps (a dropped frame), and dt is the span over the frames counted.
    span = float(t[-1] - t[0])
    if spec.sample_rate_hz == "auto":
        steps = np.diff(t)
        frames = np.maximum(1, np.floor(steps / float(np.median(steps)) + 0.25))
        dt = span / float(frames.sum())
        fs = 1.0 / dt
        _check_rate(fs, "detected")
        info["sample_rate_source"] = ("detected: the span over the number of frame steps (a step longer than "
                                      "1.75 median steps counts as several)")
    info.update({"sample_rate_hz": fs, "dt_s": dt})
    n_grid = math.floor((span + tol) / dt + 1e-9) + 1  # the last point at most tol beyond the data
    if n_grid < MIN_FRAMES:  # a given rate far below the data's: the recording's span holds few of its frames
        given = spec.sample_rate_hz != "auto"
        raise ProcessingError(
            f"the uniform {fs:.6g} Hz grid over these {span:.6g} s has {n_grid} frame(s); at least {MIN_FRAMES} "
            "are needed", path=("processing", "sample_rate_hz") if given else ("time",),
            expected=f"a sample rate of at least {(MIN_FRAMES - 1) / span:.6g} Hz for this recording" if given
            else f"at least {MIN_FRAMES} frames")
    _check_budget(n_grid, max_frames, fs, t.shape[0])
    gaps: list[dict[str, Any]] = []
    for ai, a in enumerate(arrays):
        if a is not None:
            for j in range(a.shape[1]):
                gaps += _check_gaps_times(t, ~np.isnan(a[:, j]), dt, spec.max_gap_s, j, ai, rows)
    grid = _exact_grid(float(t[0]), dt, n_grid, _time_resolution(t))
    filled: list[np.ndarray | None] = []
    for a in arrays:
        if a is None:
            filled.append(None)
            continue
        g = np.empty((n_grid, a.shape[1]))
        for j in range(a.shape[1]):
            ok_j = ~np.isnan(a[:, j])
            g[:, j] = _interpolate(t[ok_j], a[ok_j, j], grid, spec.interpolation)
        filled.append(g)
    interp = _not_measured(t, arrays, grid)
    reason = ("resample = \"always\": the times were treated as exact" if spec.resample == "always"
              else f"the times are not on a uniform grid within {tol * 1e3:.3g} ms (largest deviation "
                   f"{max_dev * 1e3:.3g} ms)")
    notes.append(f"{reason}; resampled onto a uniform {fs:.6g} Hz grid by {spec.interpolation} interpolation "
                 f"({int(interp.sum())} of {n_grid} frames interpolated)")
    info.update({"method": "resampled", "origin_s": float(grid[0]), "output_frames": n_grid,
                 "dropped_frames": None, "gaps": gaps,
                 "interpolated_frames": int(interp.sum()), "resampled": True, "resample_reason": reason})
    _note_gaps(gaps, spec.interpolation, notes)
    return TimeBase(grid, filled, interp, fs, info)


def _not_measured(t: np.ndarray, arrays: list[np.ndarray | None], grid: np.ndarray) -> np.ndarray:
    """``(n_grid,)`` True where a resampled value comes from the interpolant: a grid value is measured
    only where an input time with all values coincides with it (to 1 ns)."""
    all_ok = np.ones(t.shape[0], dtype=bool)
    for a in arrays:
        if a is not None:
            all_ok &= ~np.isnan(a).any(axis=1)
    tm = t[all_ok]
    pos = np.clip(np.searchsorted(tm, grid), 1, tm.shape[0] - 1)
    nearest = np.minimum(np.abs(grid - tm[pos - 1]), np.abs(grid - tm[pos]))
    return nearest > _TIME_SLACK_S


# --------------------------------------------------------------------------------------------
# repeats


def _merge_repeats(t: np.ndarray, arrays: list[np.ndarray | None], notes: list[str]
                   ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray | None], list[int]]:
    """One row per time: rows at the same time merged where their values agree wherever both are
    present (each value the group's one measurement, NaN where none has it); a disagreement is
    refused at the sample that disagrees. O(n), no loop over rows."""
    n = t.shape[0]
    start = np.concatenate([[True], np.diff(t) != 0])
    starts = np.flatnonzero(start)
    group = np.cumsum(start) - 1
    idx = np.arange(n)
    merged_arrays: list[np.ndarray | None] = []
    for ai, a in enumerate(arrays):
        if a is None:
            merged_arrays.append(None)
            continue
        present = ~np.isnan(a)
        first = np.minimum.reduceat(np.where(present, idx[:, None], n), starts, axis=0)  # (groups, k)
        firstval = np.where(first < n, a[np.minimum(first, n - 1), np.arange(a.shape[1])], np.nan)
        clash = present & (a != firstval[group])
        if clash.any():
            i, j = (int(v) for v in np.argwhere(clash)[0])
            r0 = int(first[group[i], j])
            raise TrajectoryError(
                f"samples {r0} and {i} have the same time ({float(t[i]):.9g} s) but different values of "
                f"{ARRAY_NAMES[ai]} {COLUMN_NAMES[ARRAY_NAMES[ai]][j]} "
                f"({float(a[r0, j]):.9g} and {float(a[i, j]):.9g})",
                path=(ARRAY_NAMES[ai], i, j),
                expected="one value per time (rows at the same time are merged where they agree)")
        merged_arrays.append(firstval)
    repeats = np.flatnonzero(~start)
    exact = True
    for a in arrays:
        if a is not None:
            same = (a[repeats] == a[repeats - 1]) | (np.isnan(a[repeats]) & np.isnan(a[repeats - 1]))
            exact &= bool(same.all())
    if exact:
        notes.append(f"{repeats.size} duplicate row(s) (same time, same values) dropped: samples "
                     f"{_list_rows(repeats)}")
    else:
        notes.append(f"{repeats.size} row(s) repeat the time of the row before (samples {_list_rows(repeats)}) and "
                     "agree with it wherever both have a value: merged into one sample per time")
    return t[starts], starts, merged_arrays, [int(i) for i in repeats]


# --------------------------------------------------------------------------------------------
# the grid


@dataclass(frozen=True)
class _Grid:
    k: np.ndarray
    dt: float
    dt_fitted: float
    origin: float
    source: str
    resolution: float
    tol: float
    tol_source: str
    max_dev: float


def _fit_grid(t: np.ndarray, rate: float | str, snap_tolerance: float | str) -> _Grid:
    steps = np.diff(t)
    med = float(np.median(steps))
    if rate != "auto":
        dt0 = 1.0 / float(rate)
    else:
        normal = steps[(steps > 0.5 * med) & (steps < 1.5 * med)]
        dt0 = float(normal.mean()) if normal.size else med
    with np.errstate(over="ignore", invalid="ignore"):
        k = np.concatenate([[0], np.cumsum(np.maximum(np.rint(steps / dt0), 1))])
    if not np.isfinite(k[-1]) or k[-1] > 2**53:
        raise TrajectoryError(f"the times span {k[-1]:.3g} frames of {dt0:.3g} s: not a recording", path=("time",),
                              expected="times of a recording, in seconds")
    k = k.astype(np.int64)
    resolution = _time_resolution(t)
    if rate != "auto":
        dt = dt_fitted = dt0
        origin = float(np.mean(t - dt * k))
        source = "given"
    else:
        kc = k - k.mean()
        dt_fitted = float(np.dot(kc, t - t.mean()) / np.dot(kc, kc))
        origin = float(t.mean() - dt_fitted * k.mean())
        dt = dt_fitted
        source = f"detected: least-squares fit of the times to a uniform grid ({t.shape[0]} frames)"
        if not (dt_fitted > 0 and math.isfinite(1.0 / dt_fitted)):
            # steps of a few subnormal seconds fit a dt of 0, or one whose inverse is infinite (quoting it,
            # round(fs), raised OverflowError): no rate, and no recording's times
            raise TrajectoryError(f"the times step by {float(np.median(steps)):.3g} s: not a recording", path=("time",),
                                  expected="times of a recording, in seconds")
    if snap_tolerance == "auto":
        # Rounding moves a time by at most half the resolution from the true grid; the fitted grid
        # is itself off by a little, hence the 20 % margin.
        tol = 1.2 * max(resolution / 2.0, _SIG_DIGITS_REL * float(np.max(np.abs(t))))
        tol = min(tol, 0.4 * dt)
        tol_source = ("auto: 1.2 × half the time resolution" + (f" ({resolution * 1e3:g} ms)" if resolution else "")
                      + " or of the 7th significant digit, at most 0.4 frame")
    else:
        tol = float(snap_tolerance)
        tol_source = "given"
    max_dev = float(np.max(np.abs(t - (origin + dt * k))))
    if rate == "auto" and max_dev <= tol + _TIME_SLACK_S:
        quoted = _quoted_rate(t, k, dt_fitted, max(max_dev, resolution / 2.0))
        if quoted is not None:
            dt, origin, max_dev, how = quoted
            source += f", quoted as {how} (the simplest rate whose grid fits the times within their rounding)"
    return _Grid(k, dt, dt_fitted, origin, source, resolution, tol, tol_source, max_dev)


def _quoted_rate(t: np.ndarray, k: np.ndarray, dt: float, allowed: float
                 ) -> tuple[float, float, float, str] | None:
    """The simplest rate whose grid puts every time within ``allowed`` (+1 ns) of a grid point:
    an integer, then an NTSC rate N/1.001, then one, two, ... nine decimals. Returns
    (dt, origin, largest deviation, how) or None when only the fitted rate fits."""
    fs = 1.0 / dt
    candidates: list[tuple[float, str]] = [(float(round(fs)), "an integer rate")]
    ntsc = round(fs * 1.001) / 1.001
    candidates.append((ntsc, f"the NTSC rate {round(fs * 1.001)}/1.001"))
    candidates += [(round(fs, d), f"{d} decimal(s)") for d in range(1, 10)]
    for rate, how in candidates:
        if not rate > 0 or abs(rate - fs) > 1e-3 * fs:
            continue
        step = 1.0 / rate
        r = t - step * k
        origin = 0.5 * (float(r.max()) + float(r.min()))  # the origin that minimises the largest deviation
        dev = float(np.max(np.abs(r - origin)))
        if dev <= allowed + _TIME_SLACK_S:
            return step, origin, dev, how
    return None


def _check_rate(fs: float, source: str) -> None:
    if not (MIN_SAMPLE_RATE_HZ <= fs <= MAX_SAMPLE_RATE_HZ):
        raise TrajectoryError(
            f"the times give a sample rate of {fs:.6g} Hz ({source}), outside {MIN_SAMPLE_RATE_HZ:g}–"
            f"{MAX_SAMPLE_RATE_HZ:g} Hz: are the times in seconds?", path=("time",),
            expected=f"a sample rate from {MIN_SAMPLE_RATE_HZ:g} to {MAX_SAMPLE_RATE_HZ:g} Hz")


def _check_budget(n_grid: int, max_frames: int | None, fs: float, n_input: int) -> None:
    if max_frames is not None and n_grid > max_frames:
        raise LimitError(f"the uniform {fs:.6g} Hz grid of these {n_input} samples has {n_grid} frames, more than the "
                         f"limit of {max_frames}", path=("time",), limit=max_frames, requested=n_grid,
                         expected=f"at most {max_frames} frames after resampling and gap filling")


def _exact_grid(origin: float, dt: float, n: int, resolution: float) -> np.ndarray:
    """``origin + k·dt`` for k < n, each time the double nearest the exact grid time: as an integer count of
    the input's time resolution over its power of ten when origin and step are multiples of it (times of
    0.02 s steps come back 0.02, 0.04, not 0.01999999999999978), else over the rate when it is a whole
    number of hertz (k/30 s); otherwise the plain sum."""
    k = np.arange(n, dtype=np.int64)
    if resolution > 0:
        scale = round(1.0 / resolution)
        o, d = origin * scale, dt * scale
        if abs(o - round(o)) <= 1e-6 * max(1.0, abs(o)) and abs(d - round(d)) <= 1e-6 * d and round(d) > 0:
            return (round(o) + round(d) * k) / scale
    fs = 1.0 / dt
    if abs(fs - round(fs)) <= 1e-9 * fs and round(fs) > 0:
        m = origin * round(fs)
        if abs(m - round(m)) <= 1e-6 * max(1.0, abs(m)):
            return (round(m) + k) / round(fs)
    return origin + dt * k


def _time_resolution(t: np.ndarray) -> float:
    """The coarsest of 1 ms, 0.1 ms, ... 1 µs of which every time is a multiple; 0 if none."""
    for q in (1e-3, 1e-4, 1e-5, 1e-6):
        x = t / q
        if np.all(np.abs(x - np.rint(x)) <= 1e-6):
            return q
    return 0.0


# --------------------------------------------------------------------------------------------
# gaps


def _refuse_long_steps(t: np.ndarray, rows: np.ndarray, missing: np.ndarray, dt: float, max_gap_s: float) -> None:
    """Refuse a run of dropped frames (missing time stamps) longer than max_gap_s."""
    long_ = np.flatnonzero(missing * dt > max_gap_s * (1 + 1e-9) + _TIME_SLACK_S)
    if long_.size:
        i = int(long_[0])
        r = int(rows[i + 1])
        raise ProcessingError(
            f"no time stamp (dropped frames) for {int(missing[i])} frame(s) ({missing[i] * dt:.3g} s) between "
            f"{t[i]:.6g} s and {t[i + 1]:.6g} s, longer than max_gap_s = {max_gap_s:g} s; "
            "raise max_gap_s or cut the recording there", path=("time", r),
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
        # The first input sample inside the gap (a NaN value), else the sample after it (dropped frames).
        inside = np.flatnonzero((k >= s) & (k < e))
        if inside.size:
            path: tuple[Any, ...] = (ARRAY_NAMES[ai], int(rows[inside[0]]), j)
            what = f"{ARRAY_NAMES[ai]}: {COLUMN_NAMES[ARRAY_NAMES[ai]][j]} is missing"
        else:
            path = ("time", int(rows[np.searchsorted(k, e)]))
            what = "no time stamp (dropped frames)"
        raise ProcessingError(
            f"{what} for {e - s} frame(s) ({(e - s) * dt:.3g} s) from {grid[s]:.6g} s to {grid[e - 1]:.6g} s, "
            f"longer than max_gap_s = {max_gap_s:g} s; raise max_gap_s or cut the recording there",
            path=path, expected=f"gaps of at most {max_gap_s:g} s")
    out = []
    for s, e in zip(starts.tolist(), ends.tolist()):
        dropped = bool(missing_time[s:e].all())
        out.append({"kind": "dropped frames" if dropped else "missing values",
                    "array": None if dropped else ARRAY_NAMES[ai], "angle": None if dropped else j + 1,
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
            f"{ARRAY_NAMES[ai]}: {COLUMN_NAMES[ARRAY_NAMES[ai]][j]} has no sample for {tv[g + 1] - tv[g]:.3g} s "
            f"between {tv[g]:.6g} s and {tv[g + 1]:.6g} s, a gap longer than max_gap_s = {max_gap_s:g} s; "
            "raise max_gap_s or cut the recording there", path=(ARRAY_NAMES[ai], r, j),
            expected=f"gaps of at most {max_gap_s:g} s")
    big = np.flatnonzero(missing > 0.5 * dt)
    return [{"kind": "missing samples", "array": ARRAY_NAMES[ai], "angle": j + 1, "start_s": float(tv[g] + dt),
             "end_s": float(tv[g + 1] - dt), "frames": round(missing[g] / dt)} for g in big]


def _note_gaps(gaps: list[dict[str, Any]], method: str, notes: list[str]) -> None:
    dropped = [g for g in gaps if g["kind"] == "dropped frames"]
    if dropped:
        where = ", ".join(f"{g['start_s']:.6g} s" for g in dropped[:5]) + (" ..." if len(dropped) > 5 else "")
        notes.append(f"{sum(g['frames'] for g in dropped)} dropped frame(s) (missing time stamps, at {where}) "
                     f"filled by {method} interpolation")
    other = [g for g in gaps if g["kind"] != "dropped frames" and g["frames"] > 0]
    for g in other[:10]:
        notes.append(f"{g['array']}: {COLUMN_NAMES[g['array']][g['angle'] - 1]} missing for {g['frames']} frame(s) at "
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

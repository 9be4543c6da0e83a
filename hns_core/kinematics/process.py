"""Time base, filtering and differentiation: measured angles in, θ, θ̇, θ̈ on a uniform grid out.

:func:`process` takes sample times and the three absolute segment angles (rad; NaN where a
marker was not tracked) and a :class:`~hns_core.kinematics.spec.ProcessingSpec`, and returns
:class:`Kinematics`: the angles, their first and second derivatives on a uniform time base,
flags for the frames that were interpolated or sit at the ends, and ``applied``, a
JSON-serialisable record of everything that was done (the spec as given and every value
resolved from the data). The stages, each a module of this package:

1. time base (:mod:`.timebase`): repeats merged, the rate detected and quoted, times snapped or
   resampled, gaps filled or refused;
2. filter: the one ``spec.filter`` names in the registry :data:`~.methods.FILTERS` (the default
   Whittaker smoother, :mod:`.whittaker`, its smoothing chosen per angle from the data; a zero-lag
   Butterworth, :mod:`.butterworth`; none);
3. derivatives: the method ``spec.derivative`` names in :data:`~.methods.DERIVATIVES`
   (:mod:`.derivatives`); derivatives given by the caller are used as given;
4. edges (:mod:`.edges`): the frames the end effects reach.

The defaults, the benchmark that chose them and the edge-flag rule are in docs/processing.md.
Everything here is numpy and scipy; no Python loop runs over frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ProcessingError, TrajectoryError
from .derivatives import Derivatives
from .edges import edges
from .methods import DERIVATIVES, FILTERS, ignored_fields
from .names import ANGLE_NAMES, COLUMN_NAMES
from .spec import ProcessingSpec
from .timebase import TimeBase, time_base

__all__ = ["Kinematics", "process", "MAX_ABS_VALUES"]

#: Magnitudes beyond these are not of a human movement (a unit error or hostile input) and are
#: refused before any work: |θ| 100 turns, |θ̇| 1e5 rad/s, |θ̈| 1e9 rad/s², a base 10 km from the
#: origin, accelerating at 1000 g.
MAX_ABS_VALUES = {"theta": 200 * math.pi, "theta_dot": 1e5, "theta_ddot": 1e9, "base": 1e4, "base_ddot": 1e4}
_UNITS = {"theta": "rad", "theta_dot": "rad/s", "theta_ddot": "rad/s²", "base": "m", "base_ddot": "m/s²"}
_BASE_NAMES = COLUMN_NAMES["base"]
_DEFAULT_SPEC = ProcessingSpec()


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
    base, base_raw, base_dot, base_ddot: ``(n, 2)`` the base of the trunk in the lab, x forward and
                  y up (m, m/s, m/s²), when its motion was given (positions: smoothed and
                  differentiated like the angles; accelerations: used as given, the others None);
                  all None for a fixed base.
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
    base: np.ndarray | None = None
    base_raw: np.ndarray | None = None
    base_dot: np.ndarray | None = None
    base_ddot: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def sample_rate_hz(self) -> float:
        return float(self.applied["time"]["sample_rate_hz"])



def process(
    time: np.ndarray,
    theta: np.ndarray,
    spec: ProcessingSpec = _DEFAULT_SPEC,
    *,
    theta_dot: np.ndarray | None = None,
    theta_ddot: np.ndarray | None = None,
    base: np.ndarray | None = None,
    base_ddot: np.ndarray | None = None,
    max_frames: int | None = None,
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
    base:
        Optional ``(n, 2)`` positions of the base of the trunk in the lab, x forward and y up (m);
        put on the time base, smoothed and differentiated with the same spec as the angles.
    base_ddot:
        Optional ``(n, 2)`` accelerations of the base (m/s²), used as given. Not with ``base``.
    max_frames:
        The most frames the uniform grid may have (after resampling and gap filling); a larger
        grid is refused with :class:`~hns_core.errors.LimitError` before it is allocated.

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
    t, th, given = _check_input(time, theta, theta_dot, theta_ddot, base, base_ddot)
    record, changed = spec.as_dict(), spec.changed()  # made for this request: the echo is never a kept one
    ignored = ignored_fields(spec, given["theta_ddot"], changed)
    for name in ignored:
        notes.append(f"{name} = {getattr(spec, name)!r} has no effect with filter {spec.filter!r} "
                     f"and derivative {spec.derivative!r}")
    grid = time_base(t, th, spec, notes, max_frames)            # 1. the time base
    angles = _angles(grid, spec, given, notes)                  # 2.-3. filter and derivatives
    moving = _base_motion(grid, spec, notes)                    # 3b. the base's motion
    reach_s = max(angles.reach_s, moving.reach_s)
    stencil = max(angles.stencil, moving.stencil)
    n = grid.time.shape[0]
    edge, edge_info = edges(n, grid.fs, spec, stencil, reach_s, given, angles.derivative["method"])  # 4. edges
    if edge_info["frames_each_end"]:
        notes.append(f"the first and last {edge_info['frames_each_end']} frame(s) "
                     f"({edge_info['seconds_each_end']:.3g} s) are flagged as edge frames: {edge_info['why']}")
    applied = {
        "spec": record,
        "changed": list(changed),
        "ignored": ignored,
        "given": {"theta_dot": given["theta_dot"], "theta_ddot": given["theta_ddot"]},
        "time": grid.info,
        "filter": angles.filter,
        "derivative": angles.derivative,
        "edge": edge_info,
        "units": {"time": "s", "theta": "rad", "theta_dot": "rad/s", "theta_ddot": "rad/s²"},
    }
    if moving.info is not None:
        applied["base"] = moving.info
        applied["units"] = {**applied["units"], "base": "m", "base_dot": "m/s", "base_ddot": "m/s²"}
    raw = grid.values[0]
    out = (grid.time, angles.x, raw, angles.d1, angles.d2, moving.raw, moving.x, moving.d1, moving.d2, edge,
           grid.interpolated)
    for arr in out:
        if arr is not None:
            arr.setflags(write=False)
    return Kinematics(time=grid.time, theta=angles.x, theta_raw=raw, theta_dot=angles.d1, theta_ddot=angles.d2,
                      edge=edge, interpolated=grid.interpolated, applied=_jsonable(applied), notes=tuple(notes),
                      base=moving.x, base_raw=moving.raw, base_dot=moving.d1, base_ddot=moving.d2)


@dataclass(frozen=True, eq=False)
class _Motion:
    """One array through the filter and the derivatives: the values used, their derivatives, what
    was applied, and how far the end effects reach (frames of a stencil, seconds of smoothing)."""

    x: np.ndarray | None
    d1: np.ndarray | None
    d2: np.ndarray | None
    filter: dict[str, Any] | None = None
    derivative: dict[str, Any] = field(default_factory=dict)
    stencil: int = 0
    reach_s: float = 0.0
    raw: np.ndarray | None = None
    info: dict[str, Any] | None = None


def _angles(grid: TimeBase, spec: ProcessingSpec, given: dict[str, bool], notes: list[str]) -> _Motion:
    """θ smoothed by the spec's filter and differentiated by its method; or θ̇ (and θ̈) as given."""
    fs = grid.fs
    raw, thd, thdd = grid.values[0], grid.values[1], grid.values[2]
    if given["theta_dot"] and given["theta_ddot"]:
        # A caller who measured θ, θ̇ and θ̈ (motion capture, sensors) gets all three used as given:
        # smoothing θ alone would make it disagree with the derivatives it came with.
        notes.append("θ, θ̇ and θ̈ were given: used as given, nothing smoothed or differentiated")
        return _Motion(raw, thd, thdd, {"type": "none", "reason": "θ̇ and θ̈ were given: θ is used as given too"},
                       {"method": "given", "source": "theta_dot and theta_ddot given by the caller, used as given "
                        "on the output time base; nothing differentiated"})
    theta_f, filt_info, reach_s = _filter(raw, fs, spec, notes, what="θ")
    if given["theta_dot"]:
        thd_f, thd_filt, thd_reach = _filter(thd, fs, spec, notes, what="θ̇")
        d = _differentiate(thd_f, 1.0 / fs, spec)
        info = {**d.info, "source": "theta_dot given by the caller and used as given; theta_ddot is its "
                "derivative, after the same filter applied to theta_dot", "theta_dot_filter": thd_filt}
        notes.append("θ̇ was given: used as given; θ̈ is its derivative (θ̇ filtered as the spec says first)")
        return _Motion(theta_f, thd, d.d1, filt_info, info, d.stencil, max(reach_s, thd_reach, d.reach_s))
    d = _differentiate(theta_f, 1.0 / fs, spec)
    return _Motion(d.smoothed, d.d1, d.d2, filt_info, {**d.info, "source": "computed"}, d.stencil,
                   max(reach_s, d.reach_s))


def _base_motion(grid: TimeBase, spec: ProcessingSpec, notes: list[str]) -> _Motion:
    """The base's positions smoothed and differentiated like the angles, or its accelerations as given,
    or nothing (a fixed base)."""
    b_raw, b_ddot = grid.values[3], grid.values[4]
    if b_raw is not None:
        b_f, b_filt, b_reach = _filter(b_raw, grid.fs, spec, notes, what="the base's position", names=_BASE_NAMES)
        db = _differentiate(b_f, 1.0 / grid.fs, spec)
        notes.append("the base of the trunk moves: its positions were smoothed and differentiated like the angles, "
                     "and its acceleration enters the forces")
        return _Motion(db.smoothed, db.d1, db.d2, stencil=db.stencil, reach_s=max(b_reach, db.reach_s), raw=b_raw,
                       info={"given": "positions", "filter": b_filt, "derivative": {**db.info, "source": "computed"}})
    if b_ddot is not None:
        notes.append("the base of the trunk moves: its accelerations were used as given")
        return _Motion(None, None, b_ddot, info={"given": "accelerations", "source": "base_x_ddot and base_y_ddot "
                                                 "given by the caller, used as given on the output time base"})
    return _Motion(None, None, None)


def _filter(x: np.ndarray, fs: float, spec: ProcessingSpec, notes: list[str], *, what: str,
            names: tuple[str, ...] = ANGLE_NAMES) -> tuple[np.ndarray, dict[str, Any], float]:
    """The spec's filter (:data:`~.methods.FILTERS`) applied to the (n, k) array x: the result, what
    was applied, and how far (s) its end effects reach into the signal (for the edge flags)."""
    return FILTERS.named(spec.filter).apply(x, fs, spec, notes, what, names)


def _differentiate(x: np.ndarray, dt: float, spec: ProcessingSpec) -> Derivatives:
    """The spec's derivative method (:data:`~.methods.DERIVATIVES`) applied to the (n, k) array x."""
    return DERIVATIVES.named(spec.derivative).run(x, dt, spec)


def _check_input(time: Any, theta: Any, theta_dot: Any, theta_ddot: Any, base: Any, base_ddot: Any
                 ) -> tuple[np.ndarray, list[np.ndarray | None], dict[str, bool]]:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.shape[0] < 1:
        raise TrajectoryError(f"time must be a 1-D array, got shape {t.shape}", path=("time",))
    n = t.shape[0]
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        i = int(bad_t[0])
        raise TrajectoryError(f"time[{i}] is {float(t[i])}", path=("time", i), expected="a finite time in s")
    arrays: list[np.ndarray | None] = []
    for name, x in (("theta", theta), ("theta_dot", theta_dot), ("theta_ddot", theta_ddot), ("base", base),
                    ("base_ddot", base_ddot)):
        if x is None:
            arrays.append(None)
            continue
        a = np.asarray(x, dtype=float)
        k = len(COLUMN_NAMES[name])
        if a.shape != (n, k):
            raise TrajectoryError(f"{name} must have shape ({n}, {k}) to match time, got {a.shape}",
                                  path=(name,), expected=f"an array of shape ({n}, {k})")
        inf = np.argwhere(np.isinf(a))
        if inf.size:
            i, j = (int(v) for v in inf[0])
            raise TrajectoryError(f"{name}[{i}, {j}] is infinite", path=(name, i, j),
                                  expected="a finite number, or NaN for a missing value")
        with np.errstate(invalid="ignore"):
            huge = np.argwhere(np.abs(a) > MAX_ABS_VALUES[name])
        if huge.size:
            i, j = (int(v) for v in huge[0])
            unit = _UNITS[name]
            raise TrajectoryError(f"{name}[{i}, {j}] = {a[i, j]:.6g} {unit} is not of a human movement (more than "
                                  f"{MAX_ABS_VALUES[name]:.3g} {unit}); is the unit right?", path=(name, i, j),
                                  expected=f"|{name}| ≤ {MAX_ABS_VALUES[name]:.3g} {unit}")
        arrays.append(a)
    if arrays[2] is not None and arrays[1] is None:
        raise ProcessingError("theta_ddot was given without theta_dot; give both, or theta_dot alone, or neither",
                              path=("theta_dot",), expected="theta_dot as well")
    if arrays[3] is not None and arrays[4] is not None:
        raise TrajectoryError("give the base's positions or its accelerations, not both", path=("base_ddot",),
                              expected="base positions (smoothed and differentiated here) or base accelerations")
    for j in range(3):
        if np.isnan(arrays[0][:, j]).all():
            raise TrajectoryError(f"{ANGLE_NAMES[j]} has no values", path=("theta", None, j),
                                  expected="at least some measured values")
    given = {"theta_dot": arrays[1] is not None, "theta_ddot": arrays[2] is not None}
    return t, arrays, given


def _jsonable(x: Any) -> Any:
    """Plain Python types all the way down (numpy scalars and arrays converted)."""
    t = type(x)  # the plain types first, by identity: most of the record is made of them
    if t is float:
        return x if math.isfinite(x) else None
    if t is str or t is int or t is bool or x is None:
        return x
    if t is dict:
        return {str(k): _jsonable(v) for k, v in x.items()}
    if t is list or t is tuple:
        return [_jsonable(v) for v in x]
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

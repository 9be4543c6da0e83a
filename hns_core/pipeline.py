"""The whole way from measured angles to forces, as one call.

    angles (deg or rad, absolute or relative)
      -> radians, absolute segment angles            (chain.absolute_from_relative)
      -> time base, smoothing, θ̇ and θ̈               (kinematics.process)
      -> F1–F3, joint moments, parts, M, K, CG forces (dynamics.Chain.inverse_dynamics)

Each step is a plain function of plain values and can be called alone; this module only
validates the arrays (with JSON pointers that name the caller's series: ``/theta2/17``)
and records what was done.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from time import perf_counter
from typing import Any, Literal

import numpy as np

from .chain import absolute_from_relative
from .dynamics import DEFAULT_CG_MARGIN_DEG, Chain, InverseDynamics
from .errors import Fault, InputError, TrajectoryError
from .kinematics import Kinematics, ProcessingSpec, process

__all__ = ["Analysis", "analyse", "SERIES_NAMES"]

AngleUnit = Literal["deg", "rad"]
Convention = Literal["absolute", "relative"]

SERIES_NAMES = ("theta1", "theta2", "theta3")


@dataclass(frozen=True, eq=False)
class Analysis:
    """Kinematics and dynamics of one trajectory, with what was done to get them.

    input: JSON-serialisable echo of the input as received (unit, convention, frames,
           whether derivatives were given) plus ``source`` when the angles came from a file.
    """

    kinematics: Kinematics
    dynamics: InverseDynamics
    chain: Chain
    input: dict[str, Any]
    notes: tuple[str, ...] = field(default=())
    #: Wall time of each stage, s: ``process`` (time base, smoothing, derivatives) and ``dynamics``.
    #: Not part of the result (it varies run to run); the service reports it in Server-Timing.
    timings: dict[str, float] = field(default_factory=dict)


def analyse(
    time: Sequence[float] | np.ndarray,
    theta1: Sequence[float] | np.ndarray,
    theta2: Sequence[float] | np.ndarray,
    theta3: Sequence[float] | np.ndarray,
    *,
    chain: Chain,
    angle_unit: AngleUnit,
    convention: Convention,
    processing: ProcessingSpec | None = None,
    model: Literal["nonlinear", "linear"] = "nonlinear",
    theta_dot: Sequence[Sequence[float] | np.ndarray | None] | None = None,
    theta_ddot: Sequence[Sequence[float] | np.ndarray | None] | None = None,
    mass_matrix: bool = True,
    cg_margin_deg: float = DEFAULT_CG_MARGIN_DEG,
    threads: int = 1,
    source: dict[str, Any] | None = None,
    allow_missing: bool = False,
) -> Analysis:
    """Angles in, forces out.

    Parameters
    ----------
    time:
        ``(n,)`` sample times in s.
    theta1, theta2, theta3:
        ``(n,)`` trunk, neck and head angles in ``angle_unit``, in ``convention``.
    chain:
        The subject's chain (``Chain(subject)``).
    processing:
        How to get θ̇ and θ̈ (default :class:`ProcessingSpec()`); ignored where derivatives are given.
    theta_dot, theta_ddot:
        Optional triples of ``(n,)`` arrays in ``angle_unit`` per s and per s²; when given they are
        used as is.
    allow_missing:
        Accept NaN in the angles (gaps in a tracked file), for the time base to interpolate or
        refuse; JSON input has no gaps and leaves this False.
    source:
        Where the angles came from (a file's mapping), echoed in ``input``.
    """
    t = _series("time", time, None, allow_missing=False)
    n = t.shape[0]
    angles = np.column_stack([_series(name, x, n, allow_missing=allow_missing)
                              for name, x in zip(SERIES_NAMES, (theta1, theta2, theta3))])
    derivs = [_triple(f"{name}", d, n) for name, d in (("dot", theta_dot), ("ddot", theta_ddot))]

    if angle_unit not in ("deg", "rad"):
        raise TrajectoryError(f"unknown angle unit {angle_unit!r}", pointer="/angle_unit", expected='"deg" or "rad"')
    if convention not in ("absolute", "relative"):
        raise TrajectoryError(f"unknown convention {convention!r}", pointer="/convention",
                              expected='"absolute" or "relative"')
    to_rad = np.pi / 180.0 if angle_unit == "deg" else 1.0
    notes: list[str] = []

    def absolute(x: np.ndarray | None) -> np.ndarray | None:
        if x is None:
            return None
        x = x * to_rad
        return absolute_from_relative(x) if convention == "relative" else x

    if convention == "relative":
        notes.append("relative joint angles converted to absolute segment angles: θ1 = φ1, θ2 = φ1 + φ2, "
                     "θ3 = φ1 + φ2 + φ3 (the same for the derivatives)")
    started = perf_counter()
    try:
        kin = process(t, absolute(angles), processing or ProcessingSpec(),
                      theta_dot=absolute(derivs[0]), theta_ddot=absolute(derivs[1]))
    except InputError as e:
        raise _renamed(e) from None
    processed = perf_counter()
    dyn = chain.inverse_dynamics(kin.theta, kin.theta_dot, kin.theta_ddot, model=model, mass_matrix=mass_matrix,
                                 cg_margin_deg=cg_margin_deg, threads=threads)
    timings = {"process": processed - started, "dynamics": perf_counter() - processed}
    singular = int(dyn.cg_force_singular.any(axis=1).sum())
    if singular:
        notes.append(f"{singular} frame(s) have a segment within {cg_margin_deg:g}° of horizontal: the CG forces "
                     "that depend on it are null there (Jx is singular)")
    given = "given" if derivs[1] is not None else "estimated"
    echo: dict[str, Any] = {"angle_unit": angle_unit, "convention": convention, "frames": int(n),
                            "derivatives": given}
    if source is not None:
        echo["source"] = source
    return Analysis(kin, dyn, chain, echo, tuple(notes) + tuple(kin.notes), timings)


_ARRAY_POINTER = re.compile(r"^/(theta|theta_dot|theta_ddot)(?:/(\d+)(?:/([0-2]))?)?$")


def _renamed(err: InputError) -> InputError:
    """kinematics.process points into its (n, 3) arrays (``/theta/17/1``); the caller passed three
    series, so point there instead (``/theta2/17``)."""
    faults = []
    for f in err.faults:
        m = _ARRAY_POINTER.match(f.pointer or "")
        if m:
            kind, row, col = m.groups()
            suffix = kind[len("theta"):]  # "", "_dot", "_ddot"
            if col is not None:
                pointer = f"/theta{int(col) + 1}{suffix}/{row}"
            elif row is not None:
                pointer = f"/theta1{suffix}/{row}"
            else:
                pointer = f"/theta1{suffix}"
            f = replace(f, pointer=pointer)
        faults.append(f)
    return type(err)(err.detail, faults=faults)


def _series(name: str, x: Any, n: int | None, *, allow_missing: bool) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be an array of numbers", pointer=f"/{name}") from None
    if a.ndim != 1 or a.shape[0] < 1:
        raise TrajectoryError(f"{name} must be a non-empty 1-D array, got shape {a.shape}", pointer=f"/{name}")
    if n is not None and a.shape[0] != n:
        raise TrajectoryError(f"{name} has {a.shape[0]} values but time has {n}", pointer=f"/{name}",
                              expected=f"{n} values, one per time")
    bad = ~np.isfinite(a) if not allow_missing else np.isinf(a)
    if bad.any():
        idx = np.flatnonzero(bad)
        faults = [Fault(f"{name}[{i}] is {a[i]!r}", pointer=f"/{name}/{i}", expected="a finite number")
                  for i in idx[:20]]
        more = f" (and {idx.size - 20} more)" if idx.size > 20 else ""
        raise TrajectoryError(f"{name} has {idx.size} non-finite value(s), first at index {idx[0]}{more}",
                              faults=faults)
    return a


def _triple(kind: str, d: Sequence[Any] | None, n: int) -> np.ndarray | None:
    """Three optional derivative series -> (n, 3) or None; all three or none."""
    if d is None or all(x is None for x in d):
        return None
    names = [f"{s}_{kind}" for s in SERIES_NAMES]
    missing = [nm for nm, x in zip(names, d) if x is None]
    if missing:
        raise TrajectoryError(f"give all three of {', '.join(names)} or none; missing {', '.join(missing)}",
                              pointer=f"/{missing[0]}")
    return np.column_stack([_series(nm, x, n, allow_missing=False) for nm, x in zip(names, d)])

"""The table of result columns: every per-frame series an analysis answers, with its name and unit.

One :class:`ResultColumn` per series: where it sits in the structured (JSON) answer (``key``),
its name in tables (CSV, OpenSim Storage), its unit, and the ``omit`` group that leaves it out.
Every answer format is fed by this table, so a column, its unit or its name exists once. The
table is in the structured answer's order; :func:`table_columns` gives the tables' order.

Units are SI; the names of tables carry them (``F1_Nm``, ``theta1_dot_rad_per_s``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from . import strength
from .normalisation import Normalisation, normalisation

if TYPE_CHECKING:  # the table only reads an Analysis
    from .analysis import Analysis

__all__ = ["ResultColumn", "COLUMNS", "JOINT_NAMES", "PARTS", "UNCERTAINTY_PARTS", "present_columns",
           "table_columns", "MATRIX_UNITS", "UNITS", "units"]

JOINT_NAMES = ("lumbosacral", "cervicothoracic", "craniocervical")
PARTS = ("inertial", "coriolis", "gravity", "spring", "base")
#: The parts of the per-frame uncertainty (hns_core.uncertainty.PARTS).
UNCERTAINTY_PARTS = ("noise", "smoothing", "subject")

#: Units of the per-request matrices.
MATRIX_UNITS = {"M": "kg·m²", "M0": "kg·m²", "K": "N·m/rad", "K_g": "N·m/rad", "K_s": "N·m/rad"}


@dataclass(frozen=True)
class ResultColumn:
    """One per-frame series of an answer.

    key:   its place in the structured answer, e.g. ``("components", "inertial", "F1")``.
    name:  its column name in tables (CSV, Storage), unit included.
    unit:  SI unit ("" for flags).
    group: the ``omit`` group that leaves it out of the structured answer, or None.
    table_group: the same for tables (the frame flags stay in tables whatever is omitted).
    order: its position in tables.
    get:   the series, ``(n,)``, from an analysis; None when the analysis has none (M not asked for).
    """

    key: tuple[str, ...]
    name: str
    unit: str
    group: str | None
    table_group: str | None
    order: int
    get: Callable[[Analysis], np.ndarray | None]

    @property
    def is_flag(self) -> bool:
        return self.unit == ""


def _column(j: int, arr: Callable[[Analysis], np.ndarray | None]) -> Callable[[Analysis], np.ndarray | None]:
    def get(a: Analysis) -> np.ndarray | None:
        x = arr(a)
        return None if x is None else x[:, j]
    return get


def _matrix(i: int, j: int) -> Callable[[Analysis], np.ndarray | None]:
    def get(a: Analysis) -> np.ndarray | None:
        M = a.dynamics.M
        return None if M is None else M[:, i, j]
    return get


def _uncertainty(what: str, part: str | None = None) -> Callable[[Analysis], np.ndarray | None]:
    """The uncertainty's totals (part None) or one part, of F or the joint moments (None without them). A normalised
    answer whose divisor D is uncertain has its own subject part and total, those of F/D (times D, N·m:
    ``Uncertainty.divided``), so that every N·m column is divided by D alike (:func:`_normalised`)."""
    def get(a: Analysis) -> np.ndarray | None:
        u = a.uncertainty
        if u is None or (what == "joint_moments" and "joint_moments" in a.options.omit):
            return None
        if u.divided is not None and a.options.normalise != "none" and part in (None, "subject"):
            return u.divided["total" if part is None else "subject"][what]
        return getattr(u, what) if part is None else u.parts[part][what]
    return get


def _strength_pct(joint: str) -> Callable[[Analysis], np.ndarray | None]:
    j = JOINT_NAMES.index(joint)

    def get(a: Analysis) -> np.ndarray | None:
        st = a.subject.strength.get(joint)
        return None if st is None else strength.percent(a.dynamics.joint_moments[:, j], st)
    return get


def _strength_pct_sd(joint: str) -> Callable[[Analysis], np.ndarray | None]:
    """strength_pct's standard uncertainty (:func:`hns_core.strength.percent_sd`, from the joint moment's total
    uncertainty in N·m): None where strength_pct is absent or the uncertainty is (omitted, or not made)."""
    j = JOINT_NAMES.index(joint)

    def get(a: Analysis) -> np.ndarray | None:
        st, u = a.subject.strength.get(joint), a.uncertainty
        if st is None or u is None or "joint_moments" in a.options.omit:
            return None
        return strength.percent_sd(a.dynamics.joint_moments[:, j], u.joint_moments[:, j], st)
    return get


def _build() -> tuple[ResultColumn, ...]:
    """The table, in the structured answer's order; ``order`` is the tables' order."""
    cols: list[ResultColumn] = []
    rank: dict[str, int] = {}

    def add(key: tuple[str, ...], name: str, unit: str, group: str | None, order_group: str,
            get: Callable[[Analysis], np.ndarray | None], table_group: str | bool | None = False) -> None:
        # tables: time, kinematics, F, joint moments, parts, CG forces, M, base, flags
        base = {"time": 0, "kinematics": 100, "F": 200, "F_sd": 250, "joint_moments": 300, "joint_moments_sd": 350,
                "uncertainty": 380, "components": 400, "cg_forces": 500, "M": 600, "base_force": 700,
                "flags": 900}[order_group]
        rank[order_group] = rank.get(order_group, 0) + 1
        cols.append(ResultColumn(key, name, unit, group, group if table_group is False else table_group,
                                 base + rank[order_group], get))

    add(("time",), "time_s", "s", None, "time", lambda a: a.kinematics.time)
    for j in range(3):
        add((f"F{j + 1}",), f"F{j + 1}_Nm", "N·m", None, "F", _column(j, lambda a: a.dynamics.F))
    for j in range(3):
        add((f"F{j + 1}_sd",), f"F{j + 1}_sd_Nm", "N·m", "uncertainty", "F_sd", _column(j, _uncertainty("F")))
    for j in range(3):
        for k in range(3):
            add(("M", f"{j + 1}{k + 1}"), f"M{j + 1}{k + 1}_kg_m2", "kg·m²", None, "M", _matrix(j, k))
    for axis, j in (("x", 0), ("y", 1)):
        add((f"base_force_{axis}",), f"base_force_{axis}_N", "N", None, "base_force",
            _column(j, lambda a: a.dynamics.base_force))
    for j, joint in enumerate(JOINT_NAMES):
        add(("joint_moments", joint), f"moment_{joint}_Nm", "N·m", "joint_moments", "joint_moments",
            _column(j, lambda a: a.dynamics.joint_moments))
    for j, joint in enumerate(JOINT_NAMES):
        add(("joint_moments_sd", joint), f"moment_{joint}_sd_Nm", "N·m", "uncertainty", "joint_moments_sd",
            _column(j, _uncertainty("joint_moments")))
    for part in UNCERTAINTY_PARTS:
        for j in range(3):
            add(("uncertainty", part, f"F{j + 1}"), f"F{j + 1}_sd_{part}_Nm", "N·m", "uncertainty", "uncertainty",
                _column(j, _uncertainty("F", part)))
        for j, joint in enumerate(JOINT_NAMES):
            add(("uncertainty", part, "joint_moments", joint), f"moment_{joint}_sd_{part}_Nm", "N·m", "uncertainty",
                "uncertainty", _column(j, _uncertainty("joint_moments", part)))
    for joint in strength.JOINTS:  # present where the joint's strength is known (hns_core.strength)
        add(("strength_pct", joint), f"strength_pct_{joint}", "%", "joint_moments", "joint_moments",
            _strength_pct(joint))
    for joint in strength.JOINTS:  # present where strength_pct is, unless the uncertainty is omitted
        add(("strength_pct_sd", joint), f"strength_pct_sd_{joint}", "%", "uncertainty", "joint_moments_sd",
            _strength_pct_sd(joint))
    for part in PARTS:
        for j in range(3):
            add(("components", part, f"F{j + 1}"), f"F{j + 1}_{part}_Nm", "N·m", "components", "components",
                _column(j, lambda a, part=part: getattr(a.dynamics, part)))
    for j in range(3):
        add(("cg_forces", f"F{j + 1}"), f"Fcg{j + 1}_N", "N", "cg_forces", "cg_forces",
            _column(j, lambda a: a.dynamics.cg_force))
    kin = (("", "rad", "rad", lambda a: a.kinematics.theta),
           ("_dot", "rad/s", "rad_per_s", lambda a: a.kinematics.theta_dot),
           ("_ddot", "rad/s²", "rad_per_s2", lambda a: a.kinematics.theta_ddot),
           ("_raw", "rad", "rad", lambda a: a.kinematics.theta_raw))
    for suffix, unit, tag, arr in kin:
        for j in range(3):
            add(("kinematics", f"theta{j + 1}{suffix}"), f"theta{j + 1}{suffix}_{tag}", unit, "kinematics",
                "kinematics", _column(j, arr))
    base = (("", "m", "m", lambda a: a.kinematics.base),
            ("_dot", "m/s", "m_per_s", lambda a: a.kinematics.base_dot),
            ("_ddot", "m/s²", "m_per_s2", lambda a: a.kinematics.base_ddot),
            ("_raw", "m", "m", lambda a: a.kinematics.base_raw))
    for suffix, unit, tag, arr in base:  # present only when the base moves (given, or from a file's landmark)
        for j, axis in enumerate("xy"):
            add(("kinematics", f"base_{axis}{suffix}"), f"base_{axis}{suffix}_{tag}", unit, "kinematics",
                "kinematics", _column(j, arr))
    add(("kinematics", "edge"), "edge", "", "kinematics", "flags", lambda a: a.kinematics.edge, table_group=None)
    add(("kinematics", "interpolated"), "interpolated", "", "kinematics", "flags",
        lambda a: a.kinematics.interpolated, table_group=None)
    return tuple(cols)


#: Every result column, in the structured answer's order.
COLUMNS: tuple[ResultColumn, ...] = _build()

#: The unit of every numeric field of the structured answer (``units`` in the JSON answer).
UNITS: dict[str, str] = {
    "time": "s", "F1": "N·m", "F2": "N·m", "F3": "N·m", **MATRIX_UNITS,
    "F1_sd": "N·m", "F2_sd": "N·m", "F3_sd": "N·m", "joint_moments_sd": "N·m", "uncertainty": "N·m",
    "base_force_x": "N", "base_force_y": "N",
    "joint_moments": "N·m", "strength_pct": "% of the maximal voluntary moment in the direction the moment acts",
    "strength_pct_sd": "% of the maximal voluntary moment in the direction the moment acts",
    "components": "N·m", "cg_forces": "N",
    "kinematics.theta": "rad", "kinematics.theta_dot": "rad/s", "kinematics.theta_ddot": "rad/s²",
    "kinematics.theta_raw": "rad", "kinematics.base": "m", "kinematics.base_dot": "m/s",
    "kinematics.base_ddot": "m/s²", "subject.height": "m", "subject.mass": "kg", "subject.gravity": "m/s²",
    "subject.stiffness": "N/m", "subject.<segment>.length": "m", "subject.<segment>.mass": "kg",
    "subject.<segment>.com": "m", "subject.<segment>.inertia": "kg·m²", "cg_forces.margin_deg": "deg",
}


def _normalised(c: ResultColumn, values: np.ndarray, norm: Normalisation | None) -> tuple[ResultColumn, np.ndarray]:
    """A N·m or N column divided as ``norm`` says, its name and unit changed with it; the others as they are."""
    if norm is None or c.unit not in ("N·m", "N"):
        return c, values
    moment = c.unit == "N·m"
    suffix = "_Nm" if moment else "_N"
    assert c.name.endswith(suffix), c.name
    name = c.name[: -len(suffix)] + "_" + (norm.moment_tag if moment else norm.force_tag)
    unit = norm.moment_unit if moment else norm.force_unit
    return replace(c, name=name, unit=unit), values / (norm.moment_divisor if moment else norm.force_divisor)


def units(analysis: Analysis) -> dict[str, str]:
    """:data:`UNITS` as this analysis answers them (normalised moments and forces in their units)."""
    norm = normalisation(analysis.options.normalise, analysis.options.subject)
    if norm is None:
        return UNITS
    return {k: (norm.moment_unit if v == "N·m" and not k.startswith("subject") else
                norm.force_unit if v == "N" and not k.startswith("subject") else v) for k, v in UNITS.items()}


def present_columns(analysis: Analysis, omit: Sequence[str] = (), *, table: bool = False
                    ) -> list[tuple[ResultColumn, np.ndarray]]:
    """The columns this analysis has and the caller did not omit, with their values, in the
    structured answer's order (``table=True``: the tables' rule for omitting); N·m and N columns
    normalised when the options say (:func:`~hns_core.normalisation.normalisation`)."""
    norm = normalisation(analysis.options.normalise, analysis.options.subject)
    out = []
    for c in COLUMNS:
        group = c.table_group if table else c.group
        if group is not None and group in omit:
            continue
        values = c.get(analysis)
        if values is not None:
            out.append(_normalised(c, values, norm))
    return out


def table_columns(analysis: Analysis, omit: Sequence[str] = ()) -> list[tuple[ResultColumn, np.ndarray]]:
    """The columns of a table (CSV, Storage), in the tables' order: numbers first, flags last."""
    return sorted(present_columns(analysis, omit, table=True), key=lambda cv: cv[0].order)

"""From a :class:`~hns_core.recording.Recording` to the three segment angles θ1 (trunk), θ2 (neck), θ3 (head).

Two routes:

* **angle columns** (kinematics CSV, generic files): the caller names the three columns (or they
  are recognised by unambiguous names: trunk/spine, neck, head or theta1..3 / θ1..3); the unit
  comes from the file when it states it, else from the caller -- never guessed. The columns are
  taken as they are: they must already follow the convention the caller states.
* **tracked points** (trajectory exports, KVA): the caller names four landmarks -- ``base`` (base
  of the trunk, hip / lumbosacral level), ``c7``, ``head_joint`` (the head-neck joint: tragus, C1)
  and ``vertex`` (top of the head) -- and the direction the subject ``facing`` in the image. The
  trunk is base->c7, the neck c7->head_joint, the head head_joint->vertex; each absolute angle from
  the upward vertical is ``atan2(forward_dx, up_dy)``, positive when the segment tips forward
  (the project's convention: x forward, y up).

Angles are unwrapped over time (NaN-aware: across holes too). Rows where a mapped channel is NaN
stay NaN; gaps are the processing step's business.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from hns_core.errors import InputError, MappingError
from hns_core.recording import AngleChannel, PointChannel, Recording

__all__ = ["LANDMARKS", "ROLES", "AngleSelection", "select_angles", "suggest_mapping"]

ROLES = ("theta1", "theta2", "theta3")
"""The three angles: trunk, neck, head."""

LANDMARKS = ("base", "c7", "head_joint", "vertex")
"""The four tracked points that define the three segments, from the bottom up."""

Convention = Literal["absolute", "relative"]
_SEGMENTS = (("theta1", "trunk", "base", "c7"), ("theta2", "neck", "c7", "head_joint"),
             ("theta3", "head", "head_joint", "vertex"))
_ROLE_WORDS = {
    "theta1": re.compile(r"\b(?:trunk|spine|spinal|torso)\b|(?:theta|θ)\s*_?\s*1\b"),
    "theta2": re.compile(r"\b(?:neck|cervical)\b|(?:theta|θ)\s*_?\s*2\b"),
    "theta3": re.compile(r"\bhead\b|(?:theta|θ)\s*_?\s*3\b"),
}
_LANDMARK_WORDS = {
    "base": re.compile(r"\b(?:hips?|pelvis|l5|s1|l5 ?s1|lumbosacral|sacrum|(?:greater )?trochanter|hanche|cadera)\b"),
    "c7": re.compile(r"\bc ?7\b|\bvertebra prominens\b"),
    "head_joint": re.compile(r"\b(?:tragus|c ?1|ear|atlas|head ?joint)\b"),
    "vertex": re.compile(r"\b(?:vertex|crown|top of (?:the )?head|head ?top|top ?head)\b"),
}


@dataclass(frozen=True, eq=False)
class AngleSelection:
    """The three segment angles of a recording.

    Attributes
    ----------
    time:
        ``(n,)`` seconds, as in the recording.
    theta:
        ``(n, 3)`` radians: θ1 trunk, θ2 neck, θ3 head, in ``convention``; NaN where a source is.
    convention:
        "absolute" (each segment from the upward vertical) or "relative" (joint angles
        φ1 = θ1, φ2 = θ2 - θ1, φ3 = θ3 - θ2).
    source:
        JSON-serialisable account of what was used: columns or points, their units and where the
        units came from ("file" or "user"), facing and Y orientation, whether the mapping was guessed.
    notes:
        Warnings and decisions (unwrapping, suspicious units, an upside-down trunk).
    """

    time: np.ndarray
    theta: np.ndarray
    convention: Convention
    source: dict[str, Any]
    notes: tuple[str, ...]


def select_angles(
    recording: Recording,
    *,
    columns: Mapping[str, str | int] | None = None,
    landmarks: Mapping[str, str] | None = None,
    facing: str | None = None,
    angle_unit: str | None = None,
    convention: str | None = None,
) -> AngleSelection:
    """Pick or compute θ1..θ3 from a recording.

    Parameters
    ----------
    recording:
        What a reader returned.
    columns:
        ``{"theta1": name or 1-based column number, "theta2": ..., "theta3": ...}`` for angle
        columns. A number is needed when names repeat.
    landmarks:
        ``{"base": label, "c7": label, "head_joint": label, "vertex": label}`` for tracked points
        (labels as in :attr:`PointChannel.label`).
    facing:
        "left" or "right": the direction the subject faces in the image. Required for points.
    angle_unit:
        "deg" or "rad" for angle columns whose unit the file does not state. Must agree with a
        unit the file states.
    convention:
        "absolute" or "relative": the convention of the angle columns (required; the result of
        points is always absolute).

    Without ``columns`` or ``landmarks`` the mapping is guessed only when the names leave no doubt.

    Raises
    ------
    MappingError
        A mapping that is missing, ambiguous or names what the file does not have (``available``
        lists what it has); an unstated angle unit; a contradiction with the file's unit; points
        with different Y orientations.
    InputError
        An invalid ``convention``, ``facing`` or ``angle_unit``.
    """
    conv = _choice(convention, ("absolute", "relative"), "convention")
    unit = _choice(angle_unit, ("deg", "rad"), "angle_unit", required=False)
    side = _choice(facing, ("left", "right"), "facing", required=False)
    if columns is not None and landmarks is not None:
        raise MappingError("give either columns (angle columns) or landmarks (tracked points), not both",
                           available=[*_column_names(recording), *_point_labels(recording)])
    if columns is None and landmarks is None:
        if recording.kind == "angles":
            columns = _guess_columns(recording)
        elif recording.kind == "positions":
            landmarks = _guess_landmarks(recording)
        elif recording.kind == "mixed":
            raise MappingError("the file has both angle columns and tracked points: map either columns or landmarks",
                               available=[*_column_names(recording), *_point_labels(recording)])
        else:
            raise MappingError(f"{recording.filename} has neither angle columns nor tracked points", available=[])
        guessed = True
    else:
        guessed = False
    if columns is not None:
        return _from_columns(recording, columns, unit, conv, side, guessed)
    assert landmarks is not None
    return _from_landmarks(recording, landmarks, side, conv, guessed)


def suggest_mapping(recording: Recording) -> dict[str, Any] | None:
    """The mapping :func:`select_angles` would use without being told, or None when the file
    leaves a doubt: ``{"columns": {...}}`` for angle files, ``{"landmarks": {...}}`` for points."""
    try:
        if recording.kind == "angles":
            return {"columns": _guess_columns(recording)}
        if recording.kind == "positions":
            return {"landmarks": _guess_landmarks(recording)}
    except MappingError:
        return None
    return None


def _choice(value: str | None, allowed: Sequence[str], name: str, *, required: bool = True) -> Any:
    if value is None:
        if required:
            raise InputError(f"{name} must be given: {' or '.join(repr(a) for a in allowed)}", pointer=f"/{name}",
                             expected=" or ".join(repr(a) for a in allowed))
        return None
    if value not in allowed:
        raise InputError(f"{name} must be {' or '.join(repr(a) for a in allowed)}, got {value!r}",
                         pointer=f"/{name}", expected=" or ".join(repr(a) for a in allowed))
    return value


def _column_names(rec: Recording) -> list[str]:
    return [a.name for a in rec.angles]


def _point_labels(rec: Recording) -> list[str]:
    return [p.label for p in rec.points]


def _normalise(name: str) -> str:
    return re.sub(r"[^0-9a-zθ]+", " ", name.lower()).strip()


def _unwrap(a: np.ndarray) -> np.ndarray:
    """``np.unwrap`` over the finite samples only, so that a jump across a hole is unwrapped too."""
    out = a.copy()
    ok = np.isfinite(a)
    if np.count_nonzero(ok) > 1:
        out[ok] = np.unwrap(a[ok])
    return out


def _result(rec: Recording, theta: np.ndarray, conv: Convention, source: dict[str, Any],
            notes: list[str]) -> AngleSelection:
    unwrapped = np.column_stack([_unwrap(theta[:, k]) for k in range(3)]) if theta.size else theta
    changed = [ROLES[k] for k in range(3) if theta.size and not np.array_equal(unwrapped[:, k], theta[:, k],
                                                                                equal_nan=True)]
    if changed:
        notes.append(f"{', '.join(changed)} unwrapped: jumps of a full turn (±360°) removed")
    time = np.array(rec.time, dtype=np.float64)
    time.flags.writeable = False
    unwrapped.flags.writeable = False
    return AngleSelection(time, unwrapped, conv, source, tuple(notes))


# --------------------------------------------------------------------------------------------
# angle columns


def _guess_columns(rec: Recording) -> dict[str, str | int]:
    names = _column_names(rec)
    roles = [[r for r, pat in _ROLE_WORDS.items() if pat.search(_normalise(n))] for n in names]
    if len(names) == 3 and all(len(r) == 1 for r in roles) and len({r[0] for r in roles}) == 3:
        return {r[0]: a.column for r, a in zip(roles, rec.angles, strict=True)}
    raise MappingError(
        f"cannot tell which of the {len(names)} angle column(s) are θ1 (trunk), θ2 (neck) and θ3 (head): "
        "map them with columns={'theta1': ..., 'theta2': ..., 'theta3': ...}", available=names)


def _find_column(rec: Recording, role: str, ref: str | int) -> AngleChannel:
    names = _column_names(rec)
    if isinstance(ref, bool) or not isinstance(ref, (str, int)):
        raise MappingError(f"{role}: expected a column name or a 1-based column number, got {ref!r}",
                           available=names, pointer=f"/columns/{role}")
    if isinstance(ref, int):
        found = [a for a in rec.angles if a.column == ref]
        if not found:
            cols = ", ".join(f"{a.column} ('{a.name}')" for a in rec.angles)
            raise MappingError(f"{role}: the file has no angle column number {ref} (its angle columns: {cols})",
                               available=names, pointer=f"/columns/{role}")
        return found[0]
    found = [a for a in rec.angles if a.name == ref] or [a for a in rec.angles if a.name.strip().lower()
                                                         == ref.strip().lower()]
    if not found:
        raise MappingError(f"{role}: the file has no angle column {ref!r}", available=names, pointer=f"/columns/{role}")
    if len(found) > 1:
        cols = " and ".join(str(a.column) for a in found)
        raise MappingError(f"{role}: columns {cols} are all named {ref!r}: give the column number instead",
                           available=names, pointer=f"/columns/{role}")
    return found[0]


def _from_columns(rec: Recording, columns: Mapping[str, str | int], unit: str | None, conv: Convention,
                  facing: str | None, guessed: bool) -> AngleSelection:
    names = _column_names(rec)
    if not rec.angles:
        raise MappingError("the file has no angle columns (it has tracked points: map landmarks and facing)",
                           available=_point_labels(rec), pointer="/columns")
    if set(columns) != set(ROLES):
        raise MappingError(f"columns must map exactly theta1, theta2 and theta3, got {sorted(columns)}",
                           available=names, pointer="/columns")
    chans = [_find_column(rec, role, columns[role]) for role in ROLES]
    if len({c.column for c in chans}) < 3:
        raise MappingError("the same column is mapped to two angles", available=names, pointer="/columns")
    notes: list[str] = []
    theta = np.empty((rec.n_samples, 3))
    used: dict[str, Any] = {}
    for k, (role, ch) in enumerate(zip(ROLES, chans, strict=True)):
        if ch.unit is not None and unit is not None and ch.unit != unit:
            raise MappingError(f"{role}: column '{ch.name}' is in {ch.unit} as the file states; angle_unit={unit!r} "
                               "contradicts it", available=names, pointer="/angle_unit")
        u = ch.unit or unit
        if u is None:
            raise MappingError(f"the angle unit must be stated: the file does not say whether column '{ch.name}' is "
                               "in degrees or radians; pass angle_unit='deg' or 'rad'", available=["deg", "rad"],
                               pointer="/angle_unit")
        theta[:, k] = np.deg2rad(ch.values) if u == "deg" else ch.values
        used[role] = {"name": ch.name, "column": ch.column, "unit": u, "unit_from": "file" if ch.unit else "user"}
    notes += _unit_warnings(chans, used)
    if facing is not None:
        notes.append("facing is not used for angle columns: their signs are taken as the file gives them")
    notes.append(f"angle columns are taken as they are: they must be {conv} angles, positive when tipping forward")
    source = {"kind": "columns", "columns": used, "convention": conv, "guessed": guessed, "facing": facing,
              "format": rec.format}
    return _result(rec, theta, conv, source, notes)


def _unit_warnings(chans: Sequence[AngleChannel], used: Mapping[str, Any]) -> list[str]:
    notes = []
    by_user = [(c, used[r]["unit"]) for c, r in zip(chans, ROLES, strict=True) if used[r]["unit_from"] == "user"]
    user_deg = [c for c, u in by_user if u == "deg"]
    user_rad = [c for c, u in by_user if u == "rad"]
    if user_deg:
        v = np.concatenate([c.values for c in user_deg])
        v = v[np.isfinite(v)]
        if v.size and float(np.max(np.abs(v))) <= 2 * math.pi:
            notes.append(f"every value of {', '.join(repr(c.name) for c in user_deg)} lies within ±2π (±6.3): "
                         "if these are radians, pass angle_unit='rad' (read as degrees, as stated)")
    if user_rad:
        v = np.concatenate([c.values for c in user_rad])
        v = v[np.isfinite(v)]
        if v.size and float(np.max(np.abs(v))) > 2 * math.pi:
            notes.append(f"values of {', '.join(repr(c.name) for c in user_rad)} exceed 2π: if these are degrees, "
                         "pass angle_unit='deg' (read as radians, as stated)")
    return notes


# --------------------------------------------------------------------------------------------
# tracked points


def _guess_landmarks(rec: Recording) -> dict[str, str]:
    labels = _point_labels(rec)
    hits = {role: [lb for lb in labels if pat.search(_normalise(lb))] for role, pat in _LANDMARK_WORDS.items()}
    chosen = {role: found[0] for role, found in hits.items() if len(found) == 1}
    if len(chosen) == 4 and len(set(chosen.values())) == 4:
        return chosen
    missing = [r for r in LANDMARKS if not hits[r]]
    ambiguous = [r for r in LANDMARKS if len(hits[r]) > 1]
    why = "; ".join(filter(None, [f"no point looks like {', '.join(missing)}" if missing else "",
                                  f"several points could be {', '.join(ambiguous)}" if ambiguous else ""]))
    raise MappingError(f"cannot tell which tracked points are the landmarks ({why or 'a point matches two roles'}): "
                       "map them with landmarks={'base': ..., 'c7': ..., 'head_joint': ..., 'vertex': ...}",
                       available=labels)


def _from_landmarks(rec: Recording, landmarks: Mapping[str, str], facing: str | None, conv: Convention,
                    guessed: bool) -> AngleSelection:
    labels = _point_labels(rec)
    if not rec.points:
        raise MappingError("the file has no tracked points (it has angle columns: map columns)",
                           available=_column_names(rec), pointer="/landmarks")
    if facing is None:
        raise MappingError("facing must be given to compute angles from points: 'left' or 'right', the direction the "
                           "subject faces in the image", available=["left", "right"], pointer="/facing")
    if set(landmarks) != set(LANDMARKS):
        raise MappingError(f"landmarks must map exactly base, c7, head_joint and vertex, got {sorted(landmarks)}",
                           available=labels, pointer="/landmarks")
    by_label = {p.label: p for p in rec.points}
    points: dict[str, PointChannel] = {}
    for role in LANDMARKS:
        ref = landmarks[role]
        if not isinstance(ref, str) or ref not in by_label:
            raise MappingError(f"{role}: the file has no tracked point {ref!r}", available=labels,
                               pointer=f"/landmarks/{role}")
        points[role] = by_label[ref]
    if len({p.label for p in points.values()}) < 4:
        raise MappingError("the same point is mapped to two landmarks", available=labels, pointer="/landmarks")
    orientations = {p.y_up for p in points.values()}
    if len(orientations) > 1:
        ups = ", ".join(f"'{p.label}' Y {'up' if p.y_up else 'down'}" for p in points.values())
        raise MappingError(f"the landmarks do not share one Y orientation ({ups}): they cannot be combined",
                           available=labels, pointer="/landmarks")
    y_up = orientations.pop()
    sign_x = 1.0 if facing == "right" else -1.0
    sign_y = 1.0 if y_up else -1.0
    theta = np.empty((rec.n_samples, 3))
    for k, (_, _, lower, upper) in enumerate(_SEGMENTS):
        p, q = points[lower], points[upper]
        theta[:, k] = np.arctan2(sign_x * (q.x - p.x), sign_y * (q.y - p.y))
    notes = [f"absolute angles from the upward vertical, positive tipping forward; subject facing {facing}, "
             f"image Y {'up' if y_up else 'down'}"]
    trunk = theta[:, 0][np.isfinite(theta[:, 0])]
    if trunk.size and abs(float(np.median(trunk))) > math.pi / 2:
        notes.append("the trunk points downward on average (base above C7): check the landmarks, and whether the "
                     "file's Y axis really points " + ("up" if y_up else "down"))
    if conv == "relative":
        notes.append("angles computed from points are absolute: convention 'relative' applies to angle columns only")
    units = sorted({p.length_unit or "unstated" for p in points.values()})
    source = {
        "kind": "landmarks",
        "landmarks": {r: {"label": p.label, "column": p.column, "length_unit": p.length_unit}
                      for r, p in points.items()},
        "segments": {role: f"{lower}->{upper}" for role, _, lower, upper in _SEGMENTS},
        "facing": facing, "y_up": y_up, "unit": "rad", "unit_from": "computed", "length_units": units,
        "convention": "absolute", "guessed": guessed, "format": rec.format,
    }
    return _result(rec, theta, "absolute", source, notes)

"""What every file reader returns: the samples of one file on one time axis, as the file had them.

A :class:`Recording` is a plain value. It holds what the file says and what the reader had
to decide to read it (encoding, separators, the unit of the time column); it does not
filter, resample or choose which columns are the three segment angles. That is
:mod:`hns_core.mapping` (mapping) and :mod:`hns_core.kinematics` (time base, filtering,
differentiation).

Arrays are float64 of shape ``(n_samples,)``; NaN marks a sample the file does not have
(an empty cell, a track that starts later). Time is in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

__all__ = ["AngleChannel", "PointChannel", "Recording"]

AngleUnit = Literal["deg", "rad"]


@dataclass(frozen=True, eq=False)
class AngleChannel:
    """One column of angle values.

    name:   the column's header as written in the file (names may repeat; ``column`` does not).
    column: 1-based position of the column in the file (or in the file's own ordering of series).
    values: ``(n_samples,)`` angle values in ``unit``; NaN where the file has none.
    unit:   "deg" or "rad" when the file states it, None when it does not (most Kinovea CSVs).
    """

    name: str
    column: int
    values: np.ndarray
    unit: AngleUnit | None = None


@dataclass(frozen=True, eq=False)
class PointChannel:
    """One tracked point: its x and y (and, for 3-D files, z) coordinates over time.

    label:  the name users map to a landmark: ``"<object>"`` for single-point objects
            (markers, tracks: ``"C7"``), ``"<object>/<point>"`` for multi-point drawings
            (``"Angle 1/o"``, ``"Human model 1/Chin"``). Unique within a recording; duplicate
            object names get `` #2``, `` #3`` ... in file order (and a note says so).
    obj, key: the object's name and the point's key as in the file.
    column: 1-based column of the X coordinate in the file (or the block's order).
    x, y:   ``(n_samples,)`` coordinates; NaN where the point was not tracked.
    length_unit: "px", "cm", "m", ... when the file states it, else None.
    y_up:   True when +y points up (Kinovea's calibrated "world" export, the default),
            False for image pixels (KVA files, Kinovea's "pixels" export mode).
    z:      ``(n_samples,)`` third coordinate of a 3-D file (C3D, TRC), in the file's own
            axes; None for 2-D formats. For 3-D points ``y_up`` is True only when the
            file's default vertical (:attr:`Recording.up_axis`) is +y; which way is up and
            forward is :mod:`hns_core.sagittal`'s business, not this flag's.
    """

    label: str
    obj: str
    key: str
    column: int
    x: np.ndarray
    y: np.ndarray
    length_unit: str | None = None
    y_up: bool = True
    # -- 3-D files (C3D, TRC); additive, defaulted: 2-D readers leave it None --
    z: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Recording:
    """The contents of one file.

    filename:     the file's name as the caller gave it (echoed, never used as a path).
    format:       stable identifier of the format family, e.g. ``"kinovea-kinematics-csv"``,
                  ``"kinovea-trajectory-csv"``, ``"kinovea-scatter-csv"``, ``"kinovea-trajectory-txt"``,
                  ``"kinovea-json"``,
                  ``"kinovea-xlsx"``, ``"kinovea-ods"``, ``"kinovea-kva"``, ``"kinovea-msxml"``,
                  ``"generic-csv"``, ``"generic-json"``, ``"c3d"``, ``"opensim-trc"``,
                  ``"opensim-storage"``.
    format_name:  the same for people ("Kinovea kinematics-dialog CSV"); ``readers.SUPPORTED_FORMATS`` lists them all.
    version:      the version family the layout belongs to ("Kinovea 2023.1+", "Kinovea 0.8.26-0.9.5").
    time:         ``(n_samples,)`` seconds, in file order (may be negative, non-uniform, repeated).
    time_source:  how the seconds were obtained ("column 1 'Time (ms)', milliseconds").
    angles:       angle columns (may be empty).
    points:       tracked points (may be empty).
    frame_rate_hz: the frame rate the file states (JSON, KVA), else None.
    encoding, separator, decimal: what the reader detected (None where not applicable).
    notes:        every decision the reader made that a user should know about.
    extra:        format-specific facts worth echoing (JSON-serialisable values only).
    up_axis:      for 3-D files, the format's default vertical in the file's axes: ``"+y"``
                  (TRC, OpenSim's convention) or ``"+z"`` (C3D, the lab convention of Vicon,
                  Qualisys and OptiTrack exports); None for 2-D formats.
    """

    filename: str
    format: str
    format_name: str
    version: str
    time: np.ndarray
    time_source: str
    angles: tuple[AngleChannel, ...] = ()
    points: tuple[PointChannel, ...] = ()
    frame_rate_hz: float | None = None
    encoding: str | None = None
    separator: str | None = None
    decimal: str | None = None
    notes: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    # -- 3-D files (C3D, TRC); additive, defaulted: 2-D readers leave it None --
    up_axis: str | None = None

    @property
    def n_samples(self) -> int:
        return int(self.time.shape[0])

    @property
    def kind(self) -> Literal["angles", "positions", "mixed", "empty"]:
        """What the file carries: angle columns, tracked points, both, or neither."""
        if self.angles and self.points:
            return "mixed"
        if self.angles:
            return "angles"
        if self.points:
            return "positions"
        return "empty"

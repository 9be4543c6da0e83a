"""Kinovea project files (``.kva``, XML; FORMATS.md §11, §13, §14.16).

A KVA holds raw image pixels (origin top-left, **Y down**) and raw video timestamps, plus what is
needed to convert them:

* **time**: ``frame = round((timestamp - TimeOrigin) / AverageTimeStampsPerFrame)`` and
  ``seconds = frame / CaptureFramerate`` (the capture rate, so high-speed footage gets real time);
* **space**: a line calibration (``<CalibrationLine>``: a segment of known length, the axis it
  defines, the origin and offset) is a similarity transform to world coordinates with **Y up**;
  it is applied. A plane (perspective) calibration is not: those points stay in pixels, Y down,
  and a note says so. Lens distortion is never undone.

Tracked points come from three generations of the file:

* ``<Tracks><Track><TrackPointList><TrackPoint>x;y;t</TrackPoint>`` trajectories (all versions;
  up to 0.8.16 ``t`` counts from the track's ``TimePosition``);
* 2023.1-2024.1 (and 0.9.x) trackable drawings: ``<Trackability><TrackableDrawing id>
  <TrackablePoint key><Timeline><Frame time location/>``;
* 2025.1+: ``<TrackablePoint key><TrackId>`` referring to a hidden ``<Track id>``.

Up to 0.9.5, track points also carry Kinovea's own calibrated values (``UserXInvariant``,
``UserYInvariant``, ``UserTime``); when every point of a track has them they are used as they are.
Unknown elements are ignored (forward compatibility).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from xml.etree.ElementTree import Element

import numpy as np

from hns_core.readers.containers import local, parse_xml
from hns_core.readers.registry import FormatInfo, Probe, Reader
from hns_core.readers.series import PointTrack, assemble, parse_timecode, resolve_time
from hns_core.readers.text import fail, shown
from hns_core.recording import Recording

__all__ = ["FORMATS", "READER", "read", "read_kva", "sniff"]

KVA = FormatInfo("kinovea-kva", "Kinovea project file (KVA)",
                 ("0.8.x (UserX values)", "0.9.x", "2023.1-2024.1 (trackable drawings)", "2025.1+ (Trackability tracks)"),
                 "positions")
FORMATS = (KVA,)

_EMPTY_GUID = "00000000-0000-0000-0000-000000000000"
Transform = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Space:
    """How image pixels become the exported coordinates."""

    transform: Transform
    y_up: bool
    unit: str | None
    notes: tuple[str, ...]
    summary: dict[str, object]


@dataclass(frozen=True)
class _Timing:
    per_frame: float | None   # AverageTimeStampsPerFrame
    fps: float | None         # CaptureFramerate (else the video rate)
    origin: float             # TimeOrigin


@dataclass
class _Samples:
    obj: str
    key: str
    instance: int
    time: list[float]
    x: list[float]
    y: list[float]
    legacy: bool  # UserXInvariant/UserYInvariant/UserTime values (calibrated, Y up, seconds)
    unit: str | None = None

    def add(self, t: float, x: float, y: float) -> None:
        self.time.append(t)
        self.x.append(x)
        self.y.append(y)


def read_kva(data: bytes, filename: str, *, time_unit: str | None = None) -> Recording:
    """Read the tracked points of a KVA project file.

    Raises
    ------
    ReaderError
        For malformed XML, a malformed point or timestamp (naming the track), a file without a
        frame rate, or one without any tracked point.
    """
    root = parse_xml(data, filename)
    if local(root.tag) != "KinoveaVideoAnalysis":
        raise fail(filename, f"the XML root is <{local(root.tag)}>, not <KinoveaVideoAnalysis>",
                   expected="a Kinovea .kva project file")
    head = {local(el.tag): (el.text or "").strip() for el in root if len(el) == 0}
    producer = head.get("Producer", "")
    timing = _Timing(_float(head.get("AverageTimeStampsPerFrame")),
                     _float(head.get("CaptureFramerate")) or _float(head.get("VideoFramerate") or
                                                                    head.get("UserFramerate")),
                     _float(head.get("TimeOrigin")) or 0.0)
    space = _space(root, filename)
    samples = _trackables(root, filename) + _tracks(root, filename, _version(producer) <= (0, 8, 16))
    samples = [s for s in samples if s.time]
    if not samples:
        raise fail(filename, "the project has no tracked trajectory or tracked drawing",
                   expected="a .kva with at least one tracked point")
    notes: list[str] = []
    points = [_point_track(s, n, timing, space, filename) for n, s in enumerate(samples)]
    legacy_only = all(s.legacy for s in samples)
    rt = resolve_time(np.concatenate([p.time for p in points]), what="the KVA's time", filename=filename,
                      stated="s", user=time_unit,
                      stated_by="the UserTime timecodes" if legacy_only else
                      "the timestamps, TimeOrigin, AverageTimeStampsPerFrame and CaptureFramerate")
    out = assemble(points=points, filename=filename)
    if any(not s.legacy for s in samples):
        notes.append(f"times: frame = round((timestamp - {timing.origin:g}) / {timing.per_frame:g}), seconds = "
                     f"frame / {timing.fps:g} (TimeOrigin, AverageTimeStampsPerFrame, CaptureFramerate)")
        notes += space.notes
    if any(s.legacy for s in samples):
        notes.append("points of Kinovea 0.9.5 and older were read from their UserXInvariant/UserYInvariant/UserTime "
                     "values (Kinovea's calibrated coordinates, Y up, and textual times)")
        if _version(producer) <= (0, 8, 16):
            notes.append("Kinovea 0.8.16 and older wrote each track's times from the track's own start")
    return Recording(
        filename=filename, format=KVA.id, format_name=KVA.name,
        version=producer.replace("Kinovea.", "Kinovea ", 1) or "Kinovea (unknown version)",
        time=out.time, time_source=f"the KVA's {'timecodes' if legacy_only else 'timestamps'}: {rt.how}",
        points=out.points, frame_rate_hz=timing.fps, encoding="UTF-8", notes=(*notes, *out.notes),
        extra={"producer": producer, "format_version": head.get("FormatVersion"), "image_size": head.get("ImageSize"),
               "calibration": space.summary},
    )


def _version(producer: str) -> tuple[int, ...]:
    nums = re.findall(r"[0-9]{1,6}", producer)
    return tuple(int(n) for n in nums) if nums else (9999,)


def _float(text: str | None) -> float | None:
    try:
        v = float(text) if text else None
    except ValueError:
        return None
    return v if v is not None and math.isfinite(v) else None


def _point_track(s: _Samples, n: int, timing: _Timing, space: _Space, filename: str) -> PointTrack:
    t, x, y = (np.array(a, dtype=np.float64) for a in (s.time, s.x, s.y))
    if s.legacy:
        return PointTrack(s.obj, s.key, s.instance, n + 1, t, x, y, s.unit, True)
    if not timing.per_frame or not timing.fps or timing.per_frame <= 0 or timing.fps <= 0:
        raise fail(filename, f"'{s.obj}': the project states no usable AverageTimeStampsPerFrame/CaptureFramerate",
                   expected="a .kva with its frame rate (Kinovea 0.9 or newer)")
    seconds = np.round((t - timing.origin) / timing.per_frame) / timing.fps
    wx, wy = space.transform(x, y)
    return PointTrack(s.obj, s.key, s.instance, n + 1, seconds, wx, wy, space.unit, space.y_up)


# --------------------------------------------------------------------------------------------
# points


def _child(el: Element, name: str) -> Element | None:
    return next((c for c in el if local(c.tag) == name), None)


def _text(el: Element | None) -> str:
    return (el.text or "").strip() if el is not None else ""


def _xy(text: str | None, what: str, filename: str, n: int) -> list[float]:
    """``"x;y[;...]"`` as floats (at least ``n`` of them)."""
    parts = (text or "").strip().split(";")
    try:
        values = [float(p) for p in parts[:n]]
    except ValueError:
        values = []
    if len(values) < n or not all(math.isfinite(v) for v in values):
        want = "x;y;t" if n == 3 else "x;y"
        raise fail(filename, f"{what}: expected '{want}', found {shown(text or '')}", expected=f"'{want}' numbers")
    return values


def _trackables(root: Element, filename: str) -> list[_Samples]:
    """Points of tracked drawings: ``<Timeline><Frame>`` (<= 2024.1) or ``<TrackId>`` (2025.1+)."""
    names = {el.get("id"): el.get("name") for el in root.iter() if el.get("id") and el.get("name")}
    tracks = {el.get("id"): el for el in root.iter() if local(el.tag) == "Track" and el.get("id")}
    out: list[_Samples] = []
    for k, drawing in enumerate(el for el in root.iter() if local(el.tag) == "TrackableDrawing"):
        name = drawing.get("name") or names.get(drawing.get("id")) or f"Drawing {k + 1}"
        for tp in (c for c in drawing if local(c.tag) == "TrackablePoint"):
            key = tp.get("key") or "0"
            s = _Samples(name, key, -1 - k, [], [], [], False)
            track_id = _text(_child(tp, "TrackId"))
            if track_id in tracks:
                _track_points(tracks[track_id], s, filename, relative=False)
            timeline = _child(tp, "Timeline")
            for frame in (f for f in (timeline if timeline is not None else ()) if local(f.tag) == "Frame"):
                what = f"drawing '{name}', point '{key}'"
                ts = _xy(frame.get("time"), f"{what}, frame time", filename, 1)[0]
                px, py = _xy(frame.get("location"), f"{what}, frame location", filename, 2)
                s.add(ts, px, py)
            out.append(s)
    return out


def _tracks(root: Element, filename: str, relative: bool) -> list[_Samples]:
    """Stand-alone trajectories (``<Tracks><Track>``) not used by a tracked drawing."""
    used = {_text(_child(tp, "TrackId")) for tp in root.iter() if local(tp.tag) == "TrackablePoint"}
    out = []
    for k, track in enumerate(el for el in root.iter() if local(el.tag) == "Track"):
        if track.get("id") in used:
            continue
        label = _child(track, "MainLabel")
        name = track.get("name") or (label.get("Text") if label is not None else None) or f"Track {k + 1}"
        s = _Samples(name, "0", k, [], [], [], False)
        _track_points(track, s, filename, relative)
        out.append(s)
    return out


def _track_points(track: Element, s: _Samples, filename: str, relative: bool) -> None:
    """Append a ``<Track>``'s points to ``s``: its legacy User* values when all points have them, else raw."""
    plist = _child(track, "TrackPointList")
    pts = [p for p in (plist if plist is not None else ()) if local(p.tag) == "TrackPoint"]
    legacy = bool(pts) and all(p.get("UserXInvariant") and p.get("UserYInvariant") and p.get("UserTime") for p in pts)
    start = _float(_text(_child(track, "TimePosition"))) or 0.0
    for i, p in enumerate(pts):
        what = f"track '{s.obj}', point {i + 1}"
        if legacy:
            t = parse_timecode(p.get("UserTime", ""))
            if t is None:
                raise fail(filename, f"{what}: expected a timecode in UserTime, found {shown(p.get('UserTime', ''))}",
                           expected="a Kinovea timecode such as 0:00:00:02")
            x = _xy(p.get("UserXInvariant"), f"{what}, UserXInvariant", filename, 1)[0]
            y = _xy(p.get("UserYInvariant"), f"{what}, UserYInvariant", filename, 1)[0]
        else:
            x, y, t = _xy(p.text, what, filename, 3)
            t += start if relative else 0.0
        s.add(t, x, y)
    s.legacy = legacy
    if legacy and plist is not None:
        s.unit = plist.get("UserUnitLength") or None


# --------------------------------------------------------------------------------------------
# calibration


def _pixels(reason: str, unit_note: str = "") -> _Space:
    def identity(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x, y

    return _Space(identity, False, "px", (f"coordinates stay in image pixels, Y down: {reason}{unit_note}",),
                  {"kind": "none", "applied": False, "reason": reason})


def _space(root: Element, filename: str) -> _Space:
    cal = _child(root, "Calibration")
    if cal is None:
        return _pixels("the project has no <Calibration> (Kinovea 0.8.x)")
    notes = []
    cam = _child(cal, "CameraCalibration")
    if cam is not None and any(_float(c.text) for c in cam if local(c.tag) in ("K1", "K2", "K3", "P1", "P2")):
        notes.append("the project has lens-distortion parameters: coordinates were not undistorted")
    drawing = _child(cal, "CalibrationDrawingId")
    if drawing is not None and (drawing.text or "").strip() not in ("", _EMPTY_GUID):
        notes.append("the calibration comes from a drawing that may be tracked over time: its saved position was used")
    unit_el = _child(cal, "Unit")
    unit = (unit_el.get("Abbreviation") or (unit_el.text or "").strip() or None) if unit_el is not None else None
    line = _child(cal, "CalibrationLine")
    if line is None:
        kind = "a plane (perspective) calibration is not applied" if _child(cal, "CalibrationPlane") is not None \
            else "no line calibration"
        space = _pixels(kind)
        return _Space(space.transform, False, "px", (*space.notes, *notes), space.summary)
    try:
        return _line_space(line, unit, notes, filename)
    except _UnsupportedCalibrationError as err:
        space = _pixels(str(err))
        return _Space(space.transform, False, "px", (*space.notes, *notes), space.summary)


class _UnsupportedCalibrationError(Exception):
    """A line calibration this reader does not convert (kept in pixels, with a note)."""


def _line_space(line: Element, unit: str | None, notes: list[str], filename: str) -> _Space:
    """The similarity transform of Kinovea's line calibration (``CalibratorPlane.MakeQuad`` + ``CalibratedToWorld``).

    The line A->B (image pixels) of length L builds a square D=A, C (along the line for
    ``LineHorizontal``), mapped to the calibrated plane ``[0, L]²`` with D at (0, L); world
    coordinates are ``(cx - origin_x + offset_x, origin_y - cy + offset_y)``, Y up.
    """
    seg = _child(line, "Segment")
    length = _float(_text(_child(line, "Length")))
    if seg is None or _child(seg, "A") is None or _child(seg, "B") is None or not length or length <= 0:
        raise _UnsupportedCalibrationError("the line calibration has no segment and length (an older format)")
    a = np.array(_xy(_text(_child(seg, "A")), "calibration segment A", filename, 2))
    b = np.array(_xy(_text(_child(seg, "B")), "calibration segment B", filename, 2))
    origin_el, offset_el = _child(line, "Origin"), _child(line, "Offset")
    origin = _xy(origin_el.text, "calibration origin", filename, 2) if origin_el is not None else [0.0, length]
    offset = _xy(offset_el.text, "calibration offset", filename, 2) if offset_el is not None else [0.0, 0.0]
    axis = _text(_child(line, "Axis")) or "LineHorizontal"
    d = b - a
    if not np.hypot(*d) > 0:
        raise _UnsupportedCalibrationError("the calibration line has zero length")
    if axis == "LineHorizontal":
        u, v = d, np.array([d[1], -d[0]])
    elif axis == "LineVertical":
        u, v = np.array([-d[1], d[0]]), d
    elif axis == "ImageAxes":
        n = float(np.hypot(*d))
        u, v = np.array([n, 0.0]), np.array([0.0, -n])
    else:
        raise _UnsupportedCalibrationError(f"the calibration axis {axis!r} is not known")
    su, sv = length / float(u @ u), length / float(v @ v)

    def transform(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = x - a[0], y - a[1]
        cx = (dx * u[0] + dy * u[1]) * su
        cy = length - (dx * v[0] + dy * v[1]) * sv
        return cx - origin[0] + offset[0], origin[1] - cy + offset[1]

    scale = length / float(np.hypot(*d))
    tilt = math.degrees(math.atan2(-u[1], u[0]))
    notes = [f"line calibration applied: {scale:.6g} {unit or 'units'} per pixel, Y up, origin at the calibration "
             f"origin ({axis})", *notes]
    if abs(tilt) > 0.5:
        notes.append(f"the calibration line tilts the world axes by {tilt:.1f} degrees from the image axes (as in "
                     "Kinovea's own exports): 'vertical' follows the calibration, not the image")
    return _Space(transform, True, unit, tuple(notes),
                  {"kind": "line", "applied": True, "axis": axis, "units_per_pixel": scale, "unit": unit,
                   "tilt_deg": round(tilt, 3)})


def sniff(probe: Probe) -> bool:
    """True for an XML document whose root is ``<KinoveaVideoAnalysis>``."""
    return probe.xml_root() == "KinoveaVideoAnalysis" or "<kinoveavideoanalysis" in (probe.xml_head() or "")


def read(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a KVA project file (``sniff(probe)`` is True); see :func:`read_kva`."""
    return read_kva(probe.data, probe.filename, time_unit=time_unit)


READER = Reader("kva", FORMATS, sniff, read)

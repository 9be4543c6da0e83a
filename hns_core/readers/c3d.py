"""C3D motion-capture files (Vicon, Qualisys, OptiTrack, Motion Analysis, Theia...): 3-D marker trajectories.

What is read
    The 3-D points of the ``POINT`` section: their labels (``POINT:LABELS``, ``LABELS2``...),
    the length unit the file states (``POINT:UNITS``: "mm", "m"...; stated on every channel,
    never converted), the point rate and the first frame. Time is
    ``(first_frame - 1 + k) / rate`` for the k-th stored frame: frame 1 is 0 s and a trial
    cropped in the capture software keeps its offset. A sample whose residual is negative
    (the C3D convention for "not seen") or whose coordinates are not finite is missing (NaN).
    A file without points whose ``ROTATION`` section holds segment poses (a markerless export: Theia3D)
    gives those instead (:attr:`Recording.segments`: each segment's origin and local axes per frame).
    Analog channels (force plates, EMG), rotations beside points and model outputs stored as
    points (Vicon's ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``, ``POWERS``...) are not marker
    positions: they are left out, and a note says so.

Axes
    The coordinates stay in the file's lab axes. C3D files from Vicon, Qualisys and OptiTrack
    are Z-up by default, so :attr:`Recording.up_axis` is ``"+z"``; the lab axes say nothing
    about which way the subject faces (that is :mod:`hns_core.sagittal`'s ``forward``).

How
    The points are decoded by ezc3d (pyomeca's C3D library). ezc3d only reads from a path, so the
    bytes go to a private temporary file under :func:`tempfile.gettempdir` (:func:`_private_copy`):
    where the system has ``/proc/self/fd``, a file without a name (created unnamed, or unlinked
    before ezc3d opens it through its descriptor), which goes with the process however it ends;
    elsewhere a named one deleted in a ``finally``. ezc3d trusts what a file declares (counts,
    offsets, dimensions) and some inconsistencies make it allocate without bound or read out of
    bounds, so this module first
    walks the header and the whole parameter section itself, exactly as ezc3d will, and hands the
    file over only when every count is consistent, every parameter ezc3d will index is present,
    every byte ezc3d will read lies inside the file, and the work is under the caps below.

Faults
    A :class:`~hns_core.errors.ReaderError` names the file; ``line`` is the 1-based frame for a
    fault in the data (a truncated file) and None for the header and parameters, where
    ``column`` names the header word or the parameter (``"POINT:USED"``).
"""

from __future__ import annotations

import contextlib
import os
import struct
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hns_core.errors import InputError
from hns_core.readers import limits
from hns_core.readers.registry import FormatInfo, Preflight, Probe
from hns_core.readers.series import parse_time_unit
from hns_core.readers.text import fail
from hns_core.recording import PointChannel, Recording, SegmentChannel

__all__ = ["FORMATS", "preflight", "read", "sniff"]

FORMATS: tuple[FormatInfo, ...] = (
    FormatInfo("c3d", "C3D motion-capture file (Vicon, Qualisys, OptiTrack, Motion Analysis, Theia...)",
               ("Intel (PC) byte order", "DEC byte order"), "positions", extensions=(".c3d",)),
)

_BLOCK = 512
_PARAMETER_BLOCKS_MAX = 255      # the block count is one byte
_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
_MODEL_OUTPUTS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
_TYPE_SIZE = {-1: 1, 1: 1, 2: 2, 4: 4}
_EMPTY_PARAMETER_LOOPS_MAX = 1 << 20
"""An empty parameter (a 0 among its dimensions) reads nothing, but ezc3d loops over the dimensions before
the 0: up to 255⁶ times for 255×255×255×255×255×255×0. A million loops take about a millisecond."""
_EZC3D_ERRORS = (RuntimeError, OSError, ValueError, IndexError, KeyError, TypeError, AttributeError, MemoryError,
                 OverflowError)
"""What ezc3d raises for a file it cannot read: SWIG turns std::runtime_error, ios_base::failure,
invalid_argument, out_of_range and bad_alloc into these; its Python layer adds the rest."""


def sniff(probe: Probe) -> bool:
    """True for a C3D file: binary (a zero byte in the first block), the header's second byte is
    0x50 and the parameter section's processor byte (when it lies in the first 64 KiB) is Intel,
    DEC or MIPS; or the name ends in ``.c3d`` and the start is binary (so that a broken C3D is
    answered as one). Text never passes: it has no zero byte."""
    head: bytes = probe.head
    named = str(probe.filename).lower().endswith(".c3d")
    if b"\x00" not in head[:_BLOCK]:
        return False
    if len(head) >= 2 and head[1] == 0x50 and head[0] >= 2:
        at = (head[0] - 1) * _BLOCK + 3
        if at < len(head):
            return head[at] in _PROCESSORS
        return named
    return named


# --------------------------------------------------------------------------------------------
# the gate: header and parameters, walked as ezc3d walks them


@dataclass
class _Param:
    group_id: int
    name: str
    type: int
    dims: tuple[int, ...]
    start: int          # byte offset of the values
    count: int          # number of elements (strings count as their characters)


@dataclass
class _Layout:
    processor: str
    points: int
    frames: int
    frames_how: str
    first_frame: int            # 0-based, as ezc3d reports it
    rate: float
    rate_how: str
    point_float: bool
    point_scale: float
    analog_used: int
    analog_per_frame: int
    analog_rate: float
    data_offset: int
    frame_bytes: int
    labels: list[str]
    units: str | None
    model_outputs: set[str]
    rotation_used: int
    read_bytes: int             # what ezc3d will allocate, estimated
    rotation_labels: list[str] = field(default_factory=list)
    rotation_ratio: int = 1
    notes: list[str] = field(default_factory=list)


class _Reader:
    """Numbers from the file's bytes in its processor's byte order (Intel and DEC are little-endian)."""

    def __init__(self, data: bytes, filename: str, processor: int) -> None:
        self.data, self.filename, self.dec = data, filename, processor == 85
        self.processor = _PROCESSORS[processor]

    def need(self, at: int, n: int, what: str) -> None:
        if at < 0 or at + n > len(self.data):
            raise fail(self.filename, f"the file ends inside {what} (byte {at + 1}); it has {len(self.data)} bytes",
                       column=what, expected="a complete C3D file")

    def u8(self, at: int) -> int:
        return self.data[at]

    def i8(self, at: int) -> int:
        v = self.data[at]
        return v - 256 if v > 127 else v

    def u16(self, at: int) -> int:
        return int.from_bytes(self.data[at: at + 2], "little")

    def i16(self, at: int) -> int:
        return int.from_bytes(self.data[at: at + 2], "little", signed=True)

    def f32(self, at: int) -> float:
        b = self.data[at: at + 4]
        if self.dec:  # VAX F-float to IEEE, as ezc3d converts it
            b = bytes((b[2], b[3], b[0], (b[1] - 1) & 0xFF if b[1] else 0))
        return float(struct.unpack("<f", b)[0])


def _walk_parameters(r: _Reader, start: int, end: int) -> tuple[dict[int, str], dict[int, dict[str, _Param]]]:
    """Every group and parameter, following the ``offset to next`` chain as ezc3d does.

    ezc3d refuses an entry that does not start exactly where the previous one's offset points
    ("Bad c3d formatting"); so does this walk. It also refuses what ezc3d would mishandle:
    negative lengths, text without dimensions, and any entry reaching past ``end``.
    """
    groups: dict[int, str] = {}
    params: dict[int, dict[str, _Param]] = {}
    pos = nxt = start
    while nxt:
        if pos != nxt:
            raise fail(r.filename, f"the parameter section is corrupt: an entry should start at byte {nxt + 1} "
                       f"but the previous one ends at byte {pos + 1}", column="parameters",
                       expected="consistent 'offset to next' fields")
        if pos + 1 > end:
            raise fail(r.filename, "the parameter section runs past its end without a closing entry",
                       column="parameters", expected="a parameter section that ends before the data")
        n_name = r.i8(pos)
        if n_name == 0:
            break
        r.need(pos, 4 + abs(n_name), "a parameter entry")
        gid = r.i8(pos + 1)
        if gid == 0:
            raise fail(r.filename, f"the parameter section is corrupt: an entry at byte {pos + 1} has group id 0",
                       column="parameters", expected="a non-zero group id")
        raw_name = r.data[pos + 2: pos + 2 + abs(n_name)]
        name = raw_name.split(b"\x00", 1)[0].decode("latin-1")
        at = pos + 2 + abs(n_name)
        offset = r.u16(at)
        at += 2
        nxt = at + offset - 2 if offset else 0
        if gid < 0:
            r.need(at, 1, f"group {name}")
            n_desc = r.i8(at)
            at += 1
        else:
            r.need(at, 2, f"parameter {name}")
            ptype, ndims = r.i8(at), r.i8(at + 1)
            at += 2
            where = f"parameter {name}"
            if ptype not in _TYPE_SIZE:
                raise fail(r.filename, f"{where} has the unknown type {ptype}", column=name,
                           expected="-1 (text), 1 (byte), 2 (integer) or 4 (float)")
            if ndims < 0 or ndims > 7 or (ndims == 0 and ptype == -1):
                raise fail(r.filename, f"{where} has {ndims} dimensions", column=name,
                           expected="0 to 7 dimensions (at least 1 for text)")
            r.need(at, ndims, where)
            dims = tuple(r.u8(at + k) for k in range(ndims)) if ndims else (1,)
            at += ndims
            size = _TYPE_SIZE[ptype]
            count = int(np.prod(dims))
            if count * size > end - at:
                raise fail(r.filename, f"{where} declares {'×'.join(map(str, dims))} values, more than the "
                           "parameter section holds", column=name, expected="dimensions that fit the file")
            if count == 0:
                # no values (Vicon Nexus writes an empty POINT:DESCRIPTIONS as 80×0), but ezc3d still loops
                # over the dimensions before the first 0 without reading: bound that loop, not bytes
                loops = 1
                for d in dims:
                    if d == 0:
                        break
                    loops *= d
                if loops > _EMPTY_PARAMETER_LOOPS_MAX:
                    raise fail(r.filename, f"{where} declares {'×'.join(map(str, dims))} values: none, but the C3D "
                               f"library would loop {loops:,} times over them", column=name,
                               expected=f"an empty parameter with at most {_EMPTY_PARAMETER_LOOPS_MAX:,} entries "
                               "before its 0 dimension")
            r.need(at, count * size + 1, where)
            params.setdefault(gid, {})[name] = _Param(gid, name, ptype, dims, at, count)
            at += count * size
            n_desc = r.i8(at)
            at += 1
        if n_desc < 0:
            raise fail(r.filename, f"the description of {name or 'an entry'} has a negative length",
                       column=name or "parameters", expected="a length from 0 to 127")
        r.need(at, n_desc, f"the description of {name}")
        at += n_desc
        if gid < 0:
            groups[-gid] = name
        if at > end:
            raise fail(r.filename, f"{name or 'an entry'} of the parameter section runs into the data (byte {at})",
                       column=name or "parameters", expected="parameters that end before the data")
        pos = at
    return groups, params


class _Params:
    """Lookup by ``GROUP:NAME`` with ezc3d's rules: the first group of that name, the last parameter."""

    def __init__(self, r: _Reader, groups: dict[int, str], params: dict[int, dict[str, _Param]]) -> None:
        self.r = r
        self.group_ids: dict[str, int] = {}
        for gid in sorted(set(groups) | set(params)):
            self.group_ids.setdefault(groups.get(gid, ""), gid)
        self.params = params

    def has_group(self, group: str) -> bool:
        return group in self.group_ids

    def get(self, group: str, name: str) -> _Param | None:
        gid = self.group_ids.get(group)
        return None if gid is None else self.params.get(gid, {}).get(name)

    def numbers(self, p: _Param) -> list[float]:
        r, n = self.r, p.count
        if p.type == 4:
            return [r.f32(p.start + 4 * k) for k in range(n)]
        if p.type == 2:
            return [float(r.i16(p.start + 2 * k)) for k in range(n)]
        if p.type == 1:
            return [float(r.i8(p.start + k)) for k in range(n)]
        raise fail(r.filename, f"parameter {p.name} is text where a number is expected", column=p.name,
                   expected="a number")

    def strings(self, p: _Param) -> list[str]:
        if p.type != -1:
            return []
        width = p.dims[0]
        raw = self.r.data[p.start: p.start + p.count]
        n = p.count // width if width else (int(np.prod(p.dims[1:])) if len(p.dims) > 1 else 0)
        out = []
        for k in range(n):
            cell = raw[k * width: (k + 1) * width].replace(b"\x00", b"")
            out.append(cell.decode("utf-8", errors="replace").rstrip(" "))
        return out

    def first(self, group: str, name: str, default: float, *, needed: bool = True) -> tuple[float, _Param | None]:
        """The first value of a numeric parameter that ezc3d indexes with ``[0]``: absent gives
        ``default`` (ezc3d's own), present-but-empty is refused (ezc3d would read out of bounds)."""
        p = self.get(group, name)
        if p is None:
            return default, None
        if p.count == 0 and needed:
            raise fail(self.r.filename, f"parameter {group}:{name} has no value", column=f"{group}:{name}",
                       expected="at least one value")
        if p.type == -1:
            raise fail(self.r.filename, f"parameter {group}:{name} is text where a number is expected",
                       column=f"{group}:{name}", expected="a number")
        vals = self.numbers(p)
        return (vals[0] if vals else default), p

    def concatenated(self, group: str, name: str, *, text: bool) -> list[Any]:
        """``NAME``, ``NAME2``, ``NAME3``... joined, as ezc3d joins labels, scales and offsets."""
        out: list[Any] = []
        k = 1
        while True:
            p = self.get(group, name if k == 1 else f"{name}{k}")
            if p is None:
                return out
            out += self.strings(p) if text else (self.numbers(p) if p.type != -1 else [])
            k += 1


@dataclass(frozen=True)
class _Header:
    """The header words ezc3d reads (1-based 16-bit words; the scale and the rate are floats)."""

    parameter_block: int  # byte 1
    first: int            # word 4: the first frame
    last: int             # word 5: the last frame
    scale: float          # words 7-8: negative for float storage
    data_start: int       # word 9: the block where the data begins
    analog_word: int      # word 10: analog samples per frame
    rate: float           # words 11-12: the frame rate


@dataclass(frozen=True)
class _Frames:
    count: int
    how: str
    first: int            # 0-based, as ezc3d reports it
    reads_to_end: bool    # ezc3d then reads every frame the file holds, whatever the count says


@dataclass(frozen=True)
class _Analog:
    used: int
    rate: float
    per_frame: int        # sub-frames ezc3d makes in every frame, even for ANALOG:USED = 0


# What a read allocates at its peak, per item, ezc3d 1.7 included (the resident peak of whole reads in
# a fresh process, fitted over shapes from 1 to 100 points, empty and full sub-frames, rotations:
# tests/readers/test_hostile_c3d.py checks that the estimate bounds each). The bytes of a read are
# estimated from the header with these and refused over C3D_MAX_READ_BYTES before ezc3d is called.
_COST_MARKER_SAMPLE = 210
# A frame's own objects, and the doubling of ezc3d's vector of frames: 240 B fitted here, but the same
# read (4 points × 100,000 frames) peaked 17 MiB higher on CI's machine than here (113.8 against 96.6
# MiB: where the allocator puts the old and the new vector is not ours to choose), so the cost is the
# fitted one plus that allowance.
_COST_FRAME = 420
_COST_SUBFRAME = 26         # an analog or rotation sub-frame, even an empty one
_COST_CHANNELS = 24         # an analog sub-frame's vector of channels, when there are channels
_COST_ANALOG_SAMPLE = 10
_COST_ROTATION = 200


def _layout(data: bytes, filename: str, *, check_bytes: bool = True) -> _Layout:
    r, h = _open(data, filename)
    data_offset = (h.data_start - 1) * _BLOCK
    pstart = (h.parameter_block - 1) * _BLOCK
    end = min(pstart + _PARAMETER_BLOCKS_MAX * _BLOCK, data_offset, len(data))
    ps = _Params(r, *_walk_parameters(r, pstart + 4, end))
    notes: list[str] = []
    used, _ = ps.first("POINT", "USED", 0.0)
    rate_param, _ = ps.first("POINT", "RATE", 0.0)
    points = int(used)
    if points < 0:
        raise fail(filename, f"POINT:USED is {points}", column="POINT:USED", expected="a number of points ≥ 0")
    frames = _frames(ps, h)
    if frames.reads_to_end:
        notes.append(f"frames: {frames.how}")
    rate, rate_how = _point_rate(ps, h, points, rate_param, frames)
    scale, _ = ps.first("POINT", "SCALE", -1.0)
    point_float = scale < 0
    analog = _analog(ps, h, rate_param)
    point_bytes = points * (16 if point_float else 8)
    frame_bytes = point_bytes + analog.per_frame * analog.used * (4 if h.scale < 0 else 2)
    held = len(data) - data_offset if len(data) > data_offset else 0
    available = held // frame_bytes if frame_bytes else frames.count  # a segments-only file has no frame data
    short = (frame_bytes > 0 and 0 < available < frames.count and held == available * frame_bytes
             and not frames.reads_to_end)
    declared = frames.count
    if short:
        # the data end exactly after a whole frame, short of the count declared (an NDI Optotrak export:
        # header frames 1 to 1149, POINT:FRAMES = 1149, 29 frames of data): ezc3d reads the frames there are
        # and so does hns, with a note. A partial frame at the end is a truncated file (below).
        header_range = f"the header's frames {h.first} to {h.last}" if h.first else f"the header's last frame {h.last}"
        notes.append(f"frames: the file declares {frames.count} frames ({frames.how}; {header_range}) but its data "
                     f"end, on a whole frame, after {available}: those {available} frames are read, as the C3D "
                     "library reads them; check that the export is complete")
        frames = _Frames(available, f"the whole frames the data hold; {frames.how} declares more", frames.first,
                         False)
    elif h.last and h.first and h.last - h.first + 1 != frames.count and not frames.reads_to_end:
        notes.append(f"frames: {frames.how}, followed over the header's frame range {h.first} to {h.last} "
                     f"({h.last - h.first + 1} frames), as the C3D library does")
    if frames.count > available:
        raise fail(filename, f"the file is truncated: it declares {frames.count} frames ({frames.how}) of "
                   f"{frame_bytes} bytes from block {h.data_start}, but holds only {available} whole frame(s); "
                   f"frame {available + 1} is incomplete or missing", line=available + 1, column="data",
                   expected=f"{frames.count} complete frames", line_kind="frame")
    # ezc3d reads to the end of the file when its count goes past it (a long trial's, or a short export's)
    iterations = available + 1 if (frames.reads_to_end or short) else frames.count
    read_bytes = _check_sizes(ps, points, iterations, analog, len(data))
    rotation_used, rotation_bytes = _check_rotations(ps, r, rate, frames.count, iterations, frames.reads_to_end,
                                                     declared if short else 0)
    if check_bytes:
        _check_read_bytes(filename, read_bytes + rotation_bytes)
    labels = ps.concatenated("POINT", "LABELS", text=True)
    units = ps.concatenated("POINT", "UNITS", text=True)
    model_outputs = {lb for name in _MODEL_OUTPUTS for lb in ps.concatenated("POINT", name, text=True) if lb}
    rotation_labels = ps.concatenated("ROTATION", "LABELS", text=True) if rotation_used else []
    ratio = int(ps.first("ROTATION", "RATIO", 1.0, needed=False)[0]) if rotation_used else 1
    return _Layout(r.processor, points, frames.count, frames.how, frames.first, float(rate), rate_how, point_float,
                   float(scale), analog.used, analog.per_frame, float(analog.rate), data_offset, frame_bytes,
                   labels, units[0].strip() if units and units[0].strip() else None, model_outputs, rotation_used,
                   read_bytes + rotation_bytes, rotation_labels=rotation_labels, rotation_ratio=max(ratio, 1),
                   notes=notes)


def _open(data: bytes, filename: str) -> tuple[_Reader, _Header]:
    """The header's words, once the signature, the parameter block and its processor byte are checked."""
    if len(data) < _BLOCK:
        raise fail(filename, f"the file has {len(data)} bytes; a C3D file starts with a {_BLOCK}-byte header",
                   column="header", expected="a complete C3D file")
    if data[1] != 0x50:
        raise fail(filename, f"this is not a C3D file: its second byte is 0x{data[1]:02x}, a C3D header has 0x50",
                   column="header", expected="a C3D file")
    pblock = data[0]
    if pblock < 2:
        raise fail(filename, f"the header points to block {pblock} for the parameters", column="header word 1",
                   expected="block 2 or later")
    pstart = (pblock - 1) * _BLOCK
    if pstart + 4 > len(data):
        raise fail(filename, f"the file ends before its parameter section (block {pblock})", column="parameters",
                   expected="a complete C3D file")
    proc = data[pstart + 3]
    if proc not in _PROCESSORS:
        raise fail(filename, f"the parameter section's processor byte is {proc}", column="parameters",
                   expected="84 (Intel), 85 (DEC) or 86 (MIPS)")
    if proc == 86:
        raise fail(filename, "this C3D file is in big-endian (MIPS/SGI) byte order, which the C3D library hns uses "
                   "does not read", column="parameters", unsupported=True,
                   expected="the file re-saved in Intel (PC) byte order, e.g. by Mokka or the capture software")
    r = _Reader(data, filename, proc)

    def word(k: int) -> int:  # 1-based 16-bit header word
        return r.u16(2 * (k - 1))

    h = _Header(pblock, word(4), word(5), r.f32(12), word(9), word(10), r.f32(20))
    if h.data_start < pblock + 1:
        raise fail(filename, f"the header puts the data at block {h.data_start}, inside the header or parameters",
                   column="header word 9", expected=f"a data block after block {pblock}")
    return r, h


def _frames(ps: _Params, h: _Header) -> _Frames:
    """POINT:FRAMES when non-zero (a long trial's when negative), else the header's first and last frames
    (ezc3d's rule)."""
    frames_param, frames_p = ps.first("POINT", "FRAMES", 0.0)
    first = h.first - 1 if h.first else 0
    declared = int(frames_param)
    if declared > 0:
        return _Frames(declared, f"POINT:FRAMES = {declared}", first, False)
    if declared < 0:
        n = _long_trial_frames(ps, declared, frames_p)
        return _Frames(n, f"POINT:FRAMES = {declared} (a count above 32767 stored as a signed 16-bit number), read "
                       f"as {n}", first, True)
    last = h.last - 1 if (h.last and h.first) else h.last
    return _Frames(last - first + 1, f"the header's frames {first + 1} to {last + 1}", first, False)


def _point_rate(ps: _Params, h: _Header, points: int, rate_param: float, frames: _Frames) -> tuple[float, str]:
    """The point rate (POINT:RATE, or the header's when the parameter is 0), once the file is known to
    have points, a usable rate and at least one frame."""
    filename = ps.r.filename
    segments = int(ps.first("ROTATION", "USED", 0.0, needed=False)[0]) if ps.has_group("ROTATION") else 0
    if rate_param == 0.0 and (points or segments):
        rate, rate_how = h.rate, f"the header's frame rate {h.rate:g} Hz (POINT:RATE is 0)"
    else:
        rate, rate_how = rate_param, f"POINT:RATE = {rate_param:g} Hz"
    if points == 0 and segments > 0:
        pass  # a markerless export (Theia3D): the segments' poses are read instead of points
    elif points == 0:
        analog_used = int(ps.first("ANALOG", "USED", 0.0)[0])
        what = (f"{analog_used} analog channel(s) (force plates, EMG...)" if analog_used else "no analog data either")
        rot = " and segment rotations (ROTATION)" if ps.has_group("ROTATION") else ""
        raise fail(filename, f"this C3D file has no 3-D points (POINT:USED = 0); it holds {what}{rot}",
                   column="POINT:USED", unsupported=True,
                   expected="a C3D export that includes the marker trajectories")
    if not (np.isfinite(rate) and limits.FRAME_RATE_MIN_HZ <= rate <= 1e6):
        raise fail(filename, f"the point rate is {rate:g} Hz ({rate_how})", column="POINT:RATE",
                   expected=f"a frame rate from {limits.FRAME_RATE_MIN_HZ:g} Hz to 1 MHz")
    if frames.count <= 0:
        raise fail(filename, f"the file declares {frames.count} frames ({frames.how})", column="POINT:FRAMES",
                   expected="at least one frame")
    return rate, rate_how


def _analog(ps: _Params, h: _Header, rate_param: float) -> _Analog:
    """The analog channels, which ezc3d reads with the points (their values are not used here), and the
    sub-frames it makes per point frame, decided as ezc3d decides them (from POINT:RATE itself)."""
    filename = ps.r.filename
    used_f, _ = ps.first("ANALOG", "USED", 0.0)
    rate, _ = ps.first("ANALOG", "RATE", 0.0)
    ps.first("ANALOG", "GEN_SCALE", 1.0)
    used = int(used_f)
    if used < 0:
        raise fail(filename, f"ANALOG:USED is {used}", column="ANALOG:USED", expected="a number ≥ 0")
    if not np.isfinite(rate) or rate < 0:
        raise fail(filename, f"the analog rate is {rate:g} Hz", column="ANALOG:RATE",
                   expected="an analog rate of 0 Hz or more")
    if int(rate_param) == 0 or (h.analog_word == 1 and ps.has_group("SHADOW")):
        per_frame = 1  # SHADOW files leave ANALOG:RATE unset; ezc3d keeps the header's 1 for them
    else:
        per_frame = int(rate / rate_param)  # both finite, POINT:RATE ≥ 1 Hz: an exact (if huge) count
    if used and per_frame:
        shadow = ps.has_group("SHADOW")
        for name in ("SCALE", "OFFSET"):
            n = len(ps.concatenated("ANALOG", name, text=False))
            if n < used and not (shadow and n == 0):
                raise fail(filename, f"ANALOG:{name} has {n} value(s) for {used} analog channels",
                           column=f"ANALOG:{name}", expected=f"{used} values, one per channel")
    return _Analog(used, rate, per_frame)


def _check_sizes(ps: _Params, points: int, iterations: int, analog: _Analog, file_bytes: int) -> int:
    """The marker and analog caps; returns the bytes ezc3d will allocate for points and analogs."""
    filename = ps.r.filename
    if points * iterations > limits.C3D_MAX_MARKER_SAMPLES:
        raise limits.exceeded(filename, "C3D_MAX_MARKER_SAMPLES", limits.C3D_MAX_MARKER_SAMPLES,
                              f"the file has {points} points × {iterations} frames = {points * iterations:,} marker "
                              "samples", column="data",
                              advice="a shorter trial, or fewer points (remove unused markers and model outputs)")
    subframes = analog.per_frame * iterations
    # ezc3d makes every sub-frame, with or without channels: one without counts as one sample
    if subframes * max(analog.used, 1) > limits.C3D_MAX_ANALOG_SAMPLES:
        found = (f"the file has {analog.used} analog channel(s) × {subframes:,} samples" if analog.used else
                 f"ANALOG:RATE / POINT:RATE gives {analog.per_frame:,} analog sub-frames in each of {iterations:,} "
                 f"frames, {subframes:,} in all, which the C3D library makes even without analog channels "
                 "(ANALOG:USED = 0)")
        raise limits.exceeded(filename, "C3D_MAX_ANALOG_SAMPLES", limits.C3D_MAX_ANALOG_SAMPLES, found,
                              column="ANALOG:RATE" if not analog.used else "data",
                              advice="an export without the analog channels (force plates, EMG), or a shorter trial")
    channels = (_COST_CHANNELS + _COST_ANALOG_SAMPLE * analog.used) * subframes if analog.used else 0
    return (file_bytes + _COST_MARKER_SAMPLE * points * iterations + _COST_FRAME * iterations
            + _COST_SUBFRAME * subframes + channels)


def _check_read_bytes(filename: str, estimate: int) -> None:
    if estimate > limits.C3D_MAX_READ_BYTES:
        raise limits.exceeded(filename, "C3D_MAX_READ_BYTES", limits.C3D_MAX_READ_BYTES,
                              f"reading this file would take about {estimate / 2**20:,.0f} MiB (its points, analog "
                              "samples and rotations as the C3D library holds them)", column="data", unit=" bytes",
                              advice="a shorter trial, fewer points, or an export without analogs and rotations")


def _long_trial_frames(ps: _Params, declared: int, p: _Param | None) -> int:
    """The frame count of a trial longer than 32767 frames: TRIAL:ACTUAL_END_FIELD and
    ACTUAL_START_FIELD (two 16-bit words each) when present, else POINT:FRAMES read unsigned."""
    end, start = ps.get("TRIAL", "ACTUAL_END_FIELD"), ps.get("TRIAL", "ACTUAL_START_FIELD")
    if end is not None and start is not None and end.type == 2 and start.type == 2 and end.count >= 2 \
            and start.count >= 2:
        e = [int(v) & 0xFFFF for v in ps.numbers(end)[:2]]
        s = [int(v) & 0xFFFF for v in ps.numbers(start)[:2]]
        n = (e[0] + (e[1] << 16)) - (s[0] + (s[1] << 16)) + 1
        if n > 0:
            return n
    if p is not None and p.type == 2:
        return declared + 65536
    raise fail(ps.r.filename, f"POINT:FRAMES is {declared}", column="POINT:FRAMES", expected="a number of frames > 0")


def _check_rotations(ps: _Params, r: _Reader, rate: float, frames: int, iterations: int, reads_to_end: bool,
                     short: int = 0) -> tuple[int, int]:
    """The segments of a ROTATION section (ezc3d writes an empty one into every file it saves), and the
    bytes ezc3d will allocate for them: it makes ratio sub-frames per frame whatever ROTATION:USED says."""
    if not ps.has_group("ROTATION"):
        return 0, 0
    filename = r.filename
    for name in ("DATA_START", "USED"):
        if ps.get("ROTATION", name) is None:
            raise fail(filename, f"the ROTATION group has no {name} parameter", column=f"ROTATION:{name}",
                       expected=f"ROTATION:{name}")
    start, _ = ps.first("ROTATION", "DATA_START", 0.0)
    used = int(ps.first("ROTATION", "USED", 0.0)[0])
    if ps.get("ROTATION", "RATIO") is not None:
        ratio_f, how = ps.first("ROTATION", "RATIO", 0.0)[0], "ROTATION:RATIO"
    elif ps.get("ROTATION", "RATE") is not None:
        ratio_f, how = ps.first("ROTATION", "RATE", 0.0)[0] / rate, "ROTATION:RATE / POINT:RATE"
    else:
        raise fail(filename, "the ROTATION group has neither RATIO nor RATE", column="ROTATION:RATIO",
                   expected="ROTATION:RATIO")
    if used < 0 or not np.isfinite(ratio_f) or ratio_f < 0:
        raise fail(filename, f"ROTATION:USED is {used} and its ratio ({how}) {ratio_f:g}", column="ROTATION:USED",
                   expected="numbers ≥ 0")
    if reads_to_end:
        # ezc3d would then index frames it did not read when it adds the rotations
        raise fail(filename, "this file has more than 32767 frames and a ROTATION section, a combination the C3D "
                   "library hns uses cannot read safely", column="ROTATION", unsupported=True,
                   expected="the trial exported without segment rotations, or cropped below 32768 frames")
    if short:
        raise fail(filename, f"this file declares {short} frames but its data end after {frames}, and it has a "
                   "ROTATION section: a combination the C3D library hns uses cannot read safely (it would add "
                   "rotations to frames it did not read)", column="ROTATION", unsupported=True,
                   expected="a complete export, or one without segment rotations")
    ratio = int(ratio_f)
    subframes = ratio * iterations
    n = used * subframes
    if max(used, 1) * subframes > limits.C3D_MAX_ROTATION_SAMPLES:  # an empty sub-frame counts as one
        found = (f"the file has {n:,} segment rotations" if used else
                 f"{how} gives {ratio:,} rotation sub-frames in each of {iterations:,} frames, {subframes:,} in all, "
                 "which the C3D library makes even without segments (ROTATION:USED = 0)")
        raise limits.exceeded(filename, "C3D_MAX_ROTATION_SAMPLES", limits.C3D_MAX_ROTATION_SAMPLES, found,
                              column="ROTATION", advice="an export without segment rotations")
    if n:
        begin = (int(start) - 1) * _BLOCK
        if int(start) < 2 or begin + n * 17 * 4 > len(r.data):
            raise fail(filename, f"the rotations (ROTATION:DATA_START = block {int(start)}) do not fit in the file",
                       column="ROTATION:DATA_START", expected="rotation data inside the file")
    return used, _COST_SUBFRAME * subframes + _COST_ROTATION * n


# --------------------------------------------------------------------------------------------
# reading


def preflight(probe: Probe) -> Preflight:
    """What :func:`read` will cost, from the header and parameters alone (the gate it runs first):
    exactly the frames it will return at the file's point rate, and the memory ezc3d will take.

    The memory cap (``C3D_MAX_READ_BYTES``) is left to :func:`read`, which applies it before ezc3d
    runs: the caller weighs the frames first (a file of too many frames is refused for its frames,
    the more telling reason) and then the bytes.

    Raises
    ------
    ReaderError, UnsupportedFormatError
        As :func:`read` would, for a header or parameters it refuses.
    """
    lay = _layout(bytes(probe.data), str(probe.filename), check_bytes=False)
    return Preflight(lay.frames, True, lay.rate, lay.read_bytes)


def read(probe: Probe, *, time_unit: str | None = None) -> Recording:
    """Read a C3D file's 3-D marker trajectories.

    Parameters
    ----------
    probe:
        ``probe.data`` (the bytes) and ``probe.filename`` (echoed, never opened).
    time_unit:
        Must be None, ``"s"`` or ``"frames@<the file's rate>"``: a C3D states its own time base.

    Returns
    -------
    Recording
        ``format="c3d"``, one :class:`PointChannel` per marker with ``x``, ``y``, ``z`` in the
        file's axes and ``length_unit`` as stated by ``POINT:UNITS``; ``up_axis="+z"``;
        ``frame_rate_hz`` the point rate.

    Raises
    ------
    UnsupportedFormatError
        Neither 3-D points nor segment poses (an analog-only file), or big-endian (MIPS) byte order.
    ReaderError
        Not a C3D, truncated, inconsistent counts, over the caps.
    InputError
        ``time_unit`` names no unit or contradicts the file's rate.
    """
    data, filename = bytes(probe.data), str(probe.filename)
    lay = _layout(data, filename)
    time = (lay.first_frame + np.arange(lay.frames, dtype=np.float64)) / lay.rate
    time_source = (f"frames {lay.first_frame + 1} to {lay.first_frame + lay.frames} at {lay.rate:g} Hz "
                   f"({lay.rate_how}); frame 1 is 0 s")
    _check_time_unit(time_unit, lay.rate, filename)
    if lay.points == 0:
        return _read_segments(data, filename, lay, time, time_source)
    xyz, residual = _decode(data, filename, lay)
    notes = [f"C3D, {lay.processor} byte order, points stored as "
             + ("32-bit floats" if lay.point_float else f"16-bit integers × {lay.point_scale:g}"),
             f"time: {time_source}", f"frames: {lay.frames} ({lay.frames_how})", *lay.notes]
    labels, label_notes = _labels(lay.labels, lay.points)
    notes += label_notes
    keep = [k for k, lb in enumerate(labels) if lb not in lay.model_outputs]
    dropped = [labels[k] for k in range(lay.points) if labels[k] in lay.model_outputs]
    if dropped:
        notes.append(f"{len(dropped)} point(s) that the file lists as model outputs (POINT:ANGLES, FORCES, MOMENTS, "
                     f"POWERS...) are not marker positions and were left out: {_names(dropped)}")
    if not keep:
        raise fail(filename, "every point of this C3D file is a model output (angles, forces, moments...), none is a "
                   "marker", column="POINT:LABELS", unsupported=True,
                   expected="a C3D export that includes the marker trajectories")
    if lay.units:
        notes.append(f"length unit: '{lay.units}' as stated by POINT:UNITS (coordinates are kept in it)")
    else:
        notes.append("length unit: the file states none (POINT:UNITS is empty); C3D files are usually in mm, "
                     "but nothing was assumed")
    notes.append("axes: the file's lab axes; up is +z by default (the usual C3D lab convention), forward is "
                 "not stated by the file")
    if lay.analog_used:
        notes.append(f"{lay.analog_used} analog channel(s) at {lay.analog_rate:g} Hz (force plates, EMG...) were "
                     "ignored: hns uses the 3-D points only")
    if lay.rotation_used:
        notes.append(f"{lay.rotation_used} segment rotation(s) (ROTATION section) were ignored: the file has markers")
    invalid = residual < 0
    nonfinite = ~np.all(np.isfinite(xyz), axis=0) & ~invalid
    if invalid.any():
        notes.append(f"{int(invalid[keep].sum())} marker sample(s) with a negative residual (not seen by the "
                     "cameras) are missing (NaN)")
    if nonfinite[keep].any():
        notes.append(f"{int(nonfinite[keep].sum())} marker sample(s) with non-finite coordinates are missing (NaN)")
    missing = invalid | nonfinite
    xyz = np.where(missing[None], np.nan, xyz)
    zeros = np.all(xyz == 0.0, axis=0)
    if zeros[keep].any():
        notes.append(f"{int(zeros[keep].sum())} marker sample(s) lie exactly at (0, 0, 0) with a valid residual; "
                     "they were kept, though some systems write gaps that way")
    frames = np.arange(lay.first_frame + 1, lay.first_frame + 1 + lay.frames, dtype=np.int64)  # the file's numbers
    frames.flags.writeable = False
    points = tuple(
        PointChannel(labels[k], labels[k], "", k + 1, _frozen(xyz[0, k]), _frozen(xyz[1, k]), lay.units,
                     y_up=False, z=_frozen(xyz[2, k]), lines=frames)
        for k in keep
    )
    extra = {"processor": lay.processor, "point_storage": "float" if lay.point_float else "integer",
             "point_scale": lay.point_scale, "first_frame": lay.first_frame + 1, "frames": lay.frames,
             "points_in_file": lay.points, "analog_channels": lay.analog_used, "analog_rate_hz": lay.analog_rate,
             "model_outputs_dropped": dropped}
    return Recording(
        filename=filename, format="c3d", format_name=FORMATS[0].name, version=f"C3D ({lay.processor})",
        time=_frozen(time), time_source=time_source, points=points, frame_rate_hz=lay.rate,
        notes=tuple(notes), extra=extra, up_axis="+z", line_kind="frame",
    )


def _read_segments(data: bytes, filename: str, lay: _Layout, time: np.ndarray, time_source: str) -> Recording:
    """A markerless export (Theia3D): no points, a ROTATION section of 4×4 segment poses."""
    poses = _decode(data, filename, lay, rotations=True)[0]   # (4, 4, segments, frames)
    labels, label_notes = _labels(lay.rotation_labels, lay.rotation_used)
    frames = np.arange(lay.first_frame + 1, lay.first_frame + 1 + lay.frames, dtype=np.int64)
    frames.flags.writeable = False
    segments = []
    for k, label in enumerate(labels):
        m = poses[:, :, k, :]
        origin = _frozen(m[:3, 3, :].T)
        axes = np.ascontiguousarray(np.transpose(m[:3, :3, :], (2, 0, 1)))   # axes[i, :, c]: local axis c
        axes.flags.writeable = False
        segments.append(SegmentChannel(label, k + 1, origin, axes, lay.units, frames))
    missing = int(sum((~np.isfinite(sg.origin).all(axis=1)).sum() for sg in segments))
    notes = [f"C3D, {lay.processor} byte order, no 3-D points: {lay.rotation_used} segment pose(s) (the ROTATION "
             "section, 4×4 matrices: a markerless export such as Theia3D's) are read instead; map θ1–θ3 with "
             "segments (the segment's long axis, its local z, projected into the sagittal plane) and the base with "
             "the pelvis",
             f"time: {time_source}", f"frames: {lay.frames} ({lay.frames_how})", *lay.notes, *label_notes]
    if lay.rotation_ratio > 1:
        notes.append(f"ROTATION:RATIO is {lay.rotation_ratio}: the first of each frame's {lay.rotation_ratio} poses is "
                     "used, at the point rate")
    if missing:
        notes.append(f"{missing} segment pose(s) are not finite (not tracked) and are missing (NaN)")
    notes.append(f"length unit: '{lay.units}' as stated by POINT:UNITS (the segments' origins are kept in it)"
                 if lay.units else "length unit: the file states none (POINT:UNITS is empty); nothing was assumed")
    notes.append("axes: the file's lab axes; up is +z by default (the usual C3D lab convention), forward is "
                 "not stated by the file")
    if lay.analog_used:
        notes.append(f"{lay.analog_used} analog channel(s) at {lay.analog_rate:g} Hz were ignored")
    extra = {"processor": lay.processor, "first_frame": lay.first_frame + 1, "frames": lay.frames,
             "points_in_file": 0, "segments_in_file": lay.rotation_used, "analog_channels": lay.analog_used,
             "analog_rate_hz": lay.analog_rate, "model_outputs_dropped": []}
    return Recording(
        filename=filename, format="c3d", format_name=FORMATS[0].name, version=f"C3D ({lay.processor})",
        time=_frozen(time), time_source=time_source, frame_rate_hz=lay.rate, notes=tuple(notes), extra=extra,
        up_axis="+z", line_kind="frame", segments=tuple(segments),
    )


def _check_time_unit(time_unit: str | None, rate: float, filename: str) -> None:
    if time_unit is None:
        return
    unit = parse_time_unit(time_unit, rate)
    if unit is None:
        raise InputError(f"time_unit {time_unit!r} is not a unit of time", path=("mapping", "time_unit"),
                         expected="no time_unit: a C3D states its frame rate")
    if unit.name == "frames" and unit.seconds is not None and abs(unit.seconds * rate - 1.0) < 1e-6:
        return
    raise fail(filename, f"this C3D file is timed by its frames at {rate:g} Hz; time_unit={time_unit!r} contradicts "
               "it", column="time_unit", expected=f"no time_unit, or 'frames@{rate:g}'")


@contextlib.contextmanager
def _private_copy(data: bytes) -> Iterator[str]:
    """A path to a private copy of ``data`` for a library that reads only from a path. With
    ``/proc/self/fd`` the copy has no name in the file system while it is read (``O_TMPFILE``, else
    unlinked at once), so a process killed during the read (the OOM killer, a health check) leaves
    nothing behind: a named copy, as large as the file, was left in the temporary directory for each such
    kill."""
    tmp = tempfile.gettempdir()
    nameless = os.path.isdir("/proc/self/fd")
    name: str | None = None
    fd = -1
    if nameless and hasattr(os, "O_TMPFILE"):
        try:
            fd = os.open(tmp, os.O_TMPFILE | os.O_RDWR, 0o600)
        except OSError:  # a file system without unnamed files
            fd = -1
    if fd < 0:
        fd, name = tempfile.mkstemp(prefix="hns-upload-", suffix=".c3d", dir=tmp)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        if name is not None and nameless:
            os.unlink(name)
            name = None
        yield f"/proc/self/fd/{fd}" if name is None else name
    finally:
        os.close(fd)
        if name is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(name)


def _decode(data: bytes, filename: str, lay: _Layout, *, rotations: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(3, points, frames)`` coordinates and ``(points, frames)`` residuals, decoded by ezc3d; with
    ``rotations``, ``(4, 4, segments, frames)`` segment poses (the first sub-frame of each frame) instead."""
    import ezc3d  # the native library loads on first use, not when the readers are imported

    with _private_copy(data) as path:
        try:
            # The library's own object, not its Python mapping: that would also copy out the analog
            # channels and rotations, which hns does not use.
            c = ezc3d.ezc3d.c3d(path, ezc3d.ezc3d.Options(keepParametersTrailingSpaces=False,
                                                          ignoreBadFormatting=False))
            if rotations:
                rot = np.asarray(c.get_rotations(), dtype=np.float64)
                del c
            else:
                pts = np.asarray(c.get_points(), dtype=np.float64)
                res = np.asarray(c.get_point_residuals(), dtype=np.float64)
                del c
        except _EZC3D_ERRORS as err:
            detail = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise fail(filename, f"the C3D library could not read this file: {detail}", column="data",
                       expected="a valid C3D file") from None
    if rotations:
        want = lay.frames * lay.rotation_ratio
        if rot.ndim != 4 or rot.shape[:3] != (4, 4, lay.rotation_used) or rot.shape[3] < want:
            got = rot.shape[3] if rot.ndim == 4 else 0
            raise fail(filename, f"the C3D library read {got} rotation sub-frame(s); the file declares {want} of "
                       f"{lay.rotation_used} segments", line=min(got // lay.rotation_ratio, lay.frames) + 1,
                       column="ROTATION", expected="a consistent C3D file", line_kind="frame")
        return rot[:, :, :, : want : lay.rotation_ratio], np.empty(0)
    if pts.ndim != 3 or pts.shape[0] < 3 or pts.shape[1] != lay.points or pts.shape[2] < lay.frames:
        got = pts.shape[2] if pts.ndim == 3 else 0
        raise fail(filename, f"the C3D library read {got} frame(s) of {pts.shape[1] if pts.ndim == 3 else 0} points; "
                   f"the header declares {lay.frames} of {lay.points}", line=min(got, lay.frames) + 1, column="data",
                   expected="a consistent C3D file", line_kind="frame")
    xyz = pts[:3, :, : lay.frames]
    if res.shape == (1, lay.points, pts.shape[2]):
        residual = res[0, :, : lay.frames]
    else:
        residual = np.zeros((lay.points, lay.frames))
    return xyz, residual


def _labels(raw: Sequence[str], n: int) -> tuple[list[str], list[str]]:
    labels = [s.strip() for s in raw[:n]]
    notes = []
    if len(labels) < n:
        notes.append(f"POINT:LABELS names {len(labels)} of the {n} points; the others were labelled "
                     f"'Point {len(labels) + 1}' onwards")
        labels += [f"Point {k + 1}" for k in range(len(labels), n)]
    empty = [k for k, lb in enumerate(labels) if not lb]
    for k in empty:
        labels[k] = f"Point {k + 1}"
    if empty:
        notes.append(f"{len(empty)} point(s) have an empty label and were labelled 'Point <number>'")
    seen: dict[str, int] = {}
    renamed = []
    taken = set(labels)
    for k, lb in enumerate(labels):
        seen[lb] = seen.get(lb, 0) + 1
        if seen[lb] > 1:
            m = seen[lb]
            while f"{lb} #{m}" in taken:
                m += 1
            labels[k] = f"{lb} #{m}"
            taken.add(labels[k])
            renamed.append(f"'{labels[k]}'")
    if renamed:
        notes.append(f"point labels repeat; later ones were labelled {', '.join(renamed)} in file order")
    return labels, notes


def _names(names: Sequence[str]) -> str:
    shown = ", ".join(f"'{n}'" for n in names[:6])
    return shown + (f" and {len(names) - 6} more" if len(names) > 6 else "")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


"""``hns stream``: live frames through the fixed-lag processing, from a file or Lab Streaming Layer.

::

    hns stream (--replay FILE | --lsl-in NAME) [--server URL] [--lsl-out NAME] [--out FILE.csv]
               [--options JSON] [--lag S] [--speed X] [--seconds S] [--lsl-timeout S]

* ``--replay FILE``: a recording hns reads (any format; the mapping in ``--options`` as for the file
  endpoint) sent frame by frame at real speed (``--speed 2``: twice as fast, ``0``: as fast as
  possible), how the tests and a user can try a stream without a capture system.
* ``--lsl-in NAME``: subscribe to the LSL stream of that name: angles (channel labels trunk, neck,
  head or theta1..3, or ``columns`` in ``--options``; unit from the channels' ``unit`` metadata or
  ``angle_unit``) or 3-D markers (labels ``<marker>_X``/``_Y``/``_Z``, or with ``.``, ``-`` or a space;
  ``landmarks``, ``forward`` and ``up`` in ``--options``, as for C3D and TRC; a ``forward`` or ``up``
  left to ``"auto"`` is estimated once, from the stream's first ``PIN_S`` seconds, and then kept). Its
  nominal rate is the stream's rate; timestamps are dejittered. It ends after ``--seconds`` of frames,
  or when it has sent nothing for ``--lsl-timeout`` s; its last frames are then answered as at a stop.
* Without ``--server`` the processing runs here (hns_core.streaming); with ``--server URL`` the frames
  go to that service's ``/v1/stream`` (binary records) and its answers come back.
* The answers go to ``--out`` (CSV: one row per frame, the record's columns with their units), to
  ``--lsl-out NAME`` (an LSL stream of float64 channels, labels and units in its metadata, each sample
  stamped with its frame's time in the LSL clock) and, as notices and a summary, to stderr.

LSL finds streams on the network by multicast and the peers of its configuration (``LSLAPICFG``
names a configuration file); tests/lsl_api.cfg keeps them to this machine.
Ctrl-C or SIGTERM (kill, a job scheduler's timeout) while frames flow ends the input there: the frames
read so far are answered as at a stop (the fixed lag's last frames included), the outputs closed and
the summary printed; a second Ctrl-C stops at once.

Exit status: 0 when every frame sent was answered, 1 when frames were refused or unanswered, 2 for
a usage error (a bad option, a stream not found), 130 when stopped by Ctrl-C and 143 by SIGTERM (as
``hns batch``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .interrupts import Terminated, on_sigterm

__all__ = ["add_parser", "run", "lsl_recording"]


def add_parser(sub: Any) -> None:
    s = sub.add_parser("stream", help="stream frames (a file replayed, or LSL) through the fixed-lag processing",
                       description=__doc__.split("::")[0] + __doc__.split("::")[1].split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    src = s.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", metavar="FILE", type=Path, help="a recording, sent at real speed")
    src.add_argument("--lsl-in", metavar="NAME", help="an LSL stream of angles or 3-D markers")
    s.add_argument("--server", metavar="URL", help="an hns service (its /v1/stream); default: here, in-process")
    s.add_argument("--lsl-out", metavar="NAME", help="publish the answers as an LSL stream of this name")
    s.add_argument("--out", metavar="FILE", type=Path, help="write the answers as CSV")
    s.add_argument("--options", metavar="JSON", help="the file endpoint's options (mapping, subject, processing, "
                   "model, omit, ...) as JSON or @file.json")
    s.add_argument("--lag", type=float, default=None, help="lag_s (default 0.1)")
    s.add_argument("--warmup", type=float, default=None, help="warmup_s (default 2)")
    s.add_argument("--speed", type=float, default=1.0, help="replay speed: 1 real time, 0 as fast as possible")
    s.add_argument("--seconds", type=float, default=None, help="an LSL input: stop after this many seconds of frames")
    s.add_argument("--lsl-timeout", type=float, default=10.0, help="seconds to wait for the LSL stream to be "
                   "found, and after its frames stop before it is taken to have ended")


class UsageError(Exception):
    pass


class _Interrupt:
    """Ctrl-C and SIGTERM while frames flow: the first ends the input (the sources look at :attr:`how`
    between chunks, at least every LSL pull's 0.2 s), so that what was read is still answered; a second
    stops at once. (Raised where it lands, a KeyboardInterrupt left the fixed lag's last frames
    unanswered, the outputs unclosed and no summary.)"""

    def __init__(self) -> None:
        self.how: str | None = None  # "Ctrl-C" or "SIGTERM" once asked

    def __bool__(self) -> bool:
        return self.how is not None

    def install(self) -> None:
        signal.signal(signal.SIGINT, self._asked)
        signal.signal(signal.SIGTERM, self._asked)

    def _asked(self, signum: int, frame: Any) -> None:
        if self.how is not None:
            raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        self.how = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        print(f"hns stream: {self.how}: the input ends here; the frames read are answered as at a stop "
              "(again to stop at once)", file=sys.stderr)


# --- sources: (rate, channels, an iterator of (t (n,), values (n, C)) chunks, what was used) -----------

def _replay(path: Path, options: Any, speed: float, stop: _Interrupt
            ) -> tuple[float, dict[str, Any], Iterator[tuple[Any, Any]]]:
    from hns_core.analysis import AnalysisOptions
    from hns_core.errors import InputError
    from hns_core.kinematics import estimate_rate
    from hns_core.mapping import select
    from hns_core.readers import read_file

    core = options.core_values()
    try:
        opts = AnalysisOptions.create(**core)
        rec = read_file(path.read_bytes(), path.name, time_unit=opts.mapping.time_unit)
        sel = select(rec, opts.mapping, opts.convention, angle_unit=opts.angle_unit)
    except InputError as e:
        raise UsageError(f"{path}: {e}") from None
    rate = estimate_rate(sel.time).sample_rate_hz
    values = sel.theta if sel.base is None else np.column_stack([sel.theta, sel.base])
    keep = np.isfinite(sel.time) & np.isfinite(values).all(axis=1)  # a frame with a missing value is not sent
    t, v = sel.time[keep], values[keep]
    info = {"source": str(path), "format": rec.format_name, "convention": sel.convention,
            "base": sel.base is not None, "frames": int(t.shape[0]), "skipped": int((~keep).sum()),
            "notes": list(rec.notes) + list(sel.notes)}

    def frames() -> Iterator[tuple[Any, Any]]:
        start = time.perf_counter()
        for k in range(t.shape[0]):
            if speed > 0:
                wait = start + (t[k] - t[0]) / speed - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            if stop:
                return
            yield t[k:k + 1], v[k:k + 1]

    return rate, info, frames()


_AXIS = re.compile(r"^(.*?)[ _.:\-]?([xyz])$", re.IGNORECASE)

LSL_LINGER_S = 1.0
"""``--lsl-out``: seconds the answers' outlet stays open after its last sample, while it has consumers."""

PIN_S = 2.0
"""An LSL marker stream whose ``forward`` or ``up`` is ``"auto"``: seconds of frames the directions are estimated
from, once; they are then kept for the whole stream (estimated chunk by chunk they would jump between chunks)."""


def _is_auto(value: Any) -> bool:
    return value is None or (isinstance(value, str) and value.strip().lower() == "auto")


def lsl_recording(labels: list[str], units: list[str | None], t: np.ndarray, data: np.ndarray, name: str) -> Any:
    """A Recording of one LSL chunk: 3-D points when every label ends in x, y or z (``<marker>_X``), else
    angle columns; so that the mapping of C3D/TRC and angle files applies to live data unchanged."""
    from hns_core.recording import AngleChannel, PointChannel, Recording

    parts = [_AXIS.match(lb) for lb in labels]
    if labels and all(parts):
        markers: dict[str, dict[str, int]] = {}
        for i, m in enumerate(parts):
            assert m is not None
            markers.setdefault(m.group(1), {})[m.group(2).lower()] = i
        points = []
        for k, (marker, axes) in enumerate(markers.items()):
            if set(axes) != {"x", "y", "z"}:
                raise UsageError(f"marker {marker!r} of {name} does not have X, Y and Z channels")
            unit = units[axes["x"]]
            points.append(PointChannel(label=marker, obj=marker, key=marker, column=k + 1, x=data[:, axes["x"]],
                                       y=data[:, axes["y"]], z=data[:, axes["z"]],
                                       length_unit={"millimeters": "mm", "meters": "m", "centimeters": "cm"}
                                       .get(unit or "", unit)))
        return Recording(name, "lsl", "Lab Streaming Layer", "LSL", t, "LSL timestamps (dejittered)",
                         points=tuple(points), up_axis="+z")
    names = {"degrees": "deg", "deg": "deg", "radians": "rad", "rad": "rad"}
    angles = tuple(AngleChannel(name=lb, column=i + 1, values=data[:, i], unit=names.get(units[i] or ""))
                   for i, lb in enumerate(labels))
    return Recording(name, "lsl", "Lab Streaming Layer", "LSL", t, "LSL timestamps (dejittered)", angles=angles)


def _lsl_in(name: str, options: Any, timeout: float, seconds: float | None, stop: _Interrupt
            ) -> tuple[float, dict[str, Any], Iterator[tuple[Any, Any]]]:
    import pylsl

    from hns_core.analysis import AnalysisOptions
    from hns_core.errors import InputError
    from hns_core.mapping import select

    found = pylsl.resolve_byprop("name", name, timeout=timeout)
    if not found:
        raise UsageError(f"no LSL stream named {name!r} found within {timeout:g} s")
    inlet = pylsl.StreamInlet(found[0], max_buflen=10, processing_flags=pylsl.proc_clocksync | pylsl.proc_dejitter)
    info = inlet.info()
    rate = info.nominal_srate()
    if not rate or rate <= 0:
        raise UsageError(f"LSL stream {name!r} has no nominal rate (irregular): a stream needs a rate")
    labels, units = [], []
    ch = info.desc().child("channels").child("channel")
    for i in range(info.channel_count()):
        labels.append(ch.child_value("label") or f"channel {i + 1}")
        units.append(ch.child_value("unit") or None)
        ch = ch.next_sibling()
    opts = AnalysisOptions.create(**options.core_values())
    inlet.open_stream(timeout=timeout)
    probe = lsl_recording(labels, units, np.zeros(1), np.zeros((1, len(labels))), name)
    base = opts.mapping.base_motion != "fixed" and bool(probe.points)
    used = {"source": f"LSL stream {name!r} ({info.type()}, {info.channel_count()} channels at {rate:g} Hz)",
            "labels": labels, "convention": opts.convention, "base": base, "notes": []}

    mapping = opts.mapping
    # up defaults to the recording's +z (not estimated); forward defaults to "auto"
    pin = bool(probe.points) and (_is_auto(mapping.forward) or (isinstance(mapping.up, str) and _is_auto(mapping.up)))
    held: list[tuple[np.ndarray, np.ndarray]] = []

    def selected(t: np.ndarray, data: np.ndarray) -> Any:
        try:
            return select(lsl_recording(labels, units, t, data, name), mapping, opts.convention,
                          angle_unit=opts.angle_unit)
        except InputError as e:
            raise UsageError(f"LSL stream {name!r}: {e}") from None

    def pinned(t: np.ndarray, data: np.ndarray) -> Any:
        """The first PIN_S s selected with forward/up estimated on them, which the rest of the stream keeps."""
        nonlocal mapping, pin
        sel = selected(t, data)
        frame = sel.source["sagittal"]
        mapping = dataclasses.replace(mapping, forward=list(frame["forward"]), up=list(frame["up"]))
        pin = False
        how = "; ".join(f"{k.replace('_from', '')} {frame[k]}" for k in ("forward_from", "up_from") if k in frame)
        f, u = (np.round(frame[k], 4).tolist() for k in ("forward", "up"))
        print(f"hns stream: forward {f} and up {u} estimated from the first {t[-1] - t[0] + 1 / rate:.2f} s of "
              f"{name!r} ({how}); kept for the whole stream", file=sys.stderr)
        return sel

    def emit(t: np.ndarray, sel: Any) -> Iterator[tuple[Any, Any]]:
        v = sel.theta if not base or sel.base is None else np.column_stack([sel.theta, sel.base])
        ok = np.isfinite(v).all(axis=1)
        if ok.any():
            yield t[ok], v[ok]

    def released() -> Iterator[tuple[Any, Any]]:
        """The chunks held for the first PIN_S s, as one, selected with forward/up estimated on them."""
        t, data = np.concatenate([h[0] for h in held]), np.concatenate([h[1] for h in held])
        held.clear()
        yield from emit(t, pinned(t, data))

    def frames() -> Iterator[tuple[Any, Any]]:
        first: float | None = None
        heard = time.monotonic()
        while not stop:
            chunk, stamps = inlet.pull_chunk(timeout=0.2)
            now = time.monotonic()
            if not stamps:
                if first is not None and now - heard > timeout:  # the input went quiet: its end
                    break
                continue
            heard = now
            t = np.asarray(stamps, dtype=float)
            if first is None:
                first = float(t[0])
            if seconds is not None and t[-1] - first >= seconds:
                t, chunk = t[t - first < seconds], chunk[:int((t - first < seconds).sum())]
                if not t.size:
                    break
            data = np.asarray(chunk, dtype=float)
            last = seconds is not None and t[-1] - first >= seconds - 1.5 / rate
            if pin:
                held.append((t, data))
                if t[-1] - held[0][0][0] < PIN_S - 0.5 / rate and not last:
                    continue
                yield from released()
            else:
                yield from emit(t, selected(t, data))
            if last:
                break
        if held:  # the input ended within its first PIN_S s
            yield from released()
        inlet.close_stream()

    return rate, used, frames()


# --- sinks -----------------------------------------------------------------------------------------------

class _Out:
    """Where the answers go: CSV, an LSL outlet, the notices to stderr."""

    def __init__(self, args: argparse.Namespace, names: list[str], units: list[str], rate: float,
                 clock_offset: float) -> None:
        self.names = names
        self.csv = None
        if args.out is not None:
            self.csv = open(args.out, "w", encoding="utf-8", newline="")
            self.csv.write(",".join(names) + "\n")
        self.outlet = None
        if args.lsl_out:
            import pylsl

            info = pylsl.StreamInfo(args.lsl_out, "Forces", len(names), rate, pylsl.cf_double64,
                                    f"hns-{args.lsl_out}")
            chans = info.desc().append_child("channels")
            for n, u in zip(names, units):
                c = chans.append_child("channel")
                c.append_child_value("label", n)
                c.append_child_value("unit", u)
            info.desc().append_child_value("manufacturer", "hns")
            self.outlet = pylsl.StreamOutlet(info)
        self.offset = clock_offset  # LSL clock minus the frames' time
        self.frames = 0

    def records(self, rec: np.ndarray) -> None:
        self.frames += rec.shape[0]
        if self.csv is not None:
            for row in rec.tolist():
                self.csv.write(",".join("" if math.isnan(v) else repr(v) for v in row) + "\n")
        if self.outlet is not None:
            for row in rec:
                self.outlet.push_sample(row.tolist(), float(row[0]) + self.offset)

    @staticmethod
    def say(msg: dict[str, Any]) -> None:
        kind = msg.get("type")
        if kind == "summary":
            keep = {k: msg[k] for k in ("frames_in", "frames_out", "refused", "gaps", "restarts", "unanswered")
                    if k in msg}
            print(f"hns stream: summary {json.dumps(keep)}", file=sys.stderr)
        elif kind in ("smoothing", "notice", "error"):
            where = f" (frame {msg['frame']})" if msg.get("frame") is not None else ""
            print(f"hns stream: {kind}{where}: {msg.get('detail')}", file=sys.stderr)

    def close(self) -> None:
        if self.csv is not None:
            self.csv.close()
        if self.outlet is not None:
            # liblsl sends an outlet's samples from its own threads and drops what is still queued when the outlet
            # is destroyed (a consumer then sees "transmission broke off" and lacks the last answers): give the
            # consumers LSL_LINGER_S to receive them before the outlet goes
            if self.outlet.have_consumers():
                time.sleep(LSL_LINGER_S)
            self.outlet = None


def _units(columns: list[Any]) -> list[str]:
    return [c.unit for c in columns]


def _local(args: argparse.Namespace, start: dict[str, Any], frames: Iterator[tuple[Any, Any]], rate: float,
           offset: Callable[[float], float]) -> dict[str, Any]:
    from hns_core.analysis import AnalysisOptions
    from hns_core.streaming import Frames, Notice, Refusal, StreamConfig, StreamProcessor, record_layout

    opts = AnalysisOptions.create(**{k: v for k, v in start.items() if k not in ("type", "sample_rate_hz", "lag_s",
                                                                               "warmup_s", "base_motion")})
    config = StreamConfig.create(sample_rate_hz=rate, lag_s=start.get("lag_s", 0.1),
                                 warmup_s=start.get("warmup_s", 2.0), base_motion=start["base_motion"], options=opts)
    proc = StreamProcessor(config)
    keep, names = record_layout(proc.columns, opts)
    out: _Out | None = None

    def handle(events: list[Any]) -> None:
        for e in events:
            if isinstance(e, Frames):
                assert out is not None
                out.records(e.record[:, keep])
            elif isinstance(e, Notice):
                _Out.say({"type": "smoothing" if e.kind == "smoothing" else "notice", "detail": e.message,
                          "frame": e.frame})
            elif isinstance(e, Refusal):
                _Out.say({"type": "error", "detail": e.detail, "frame": e.frame})

    for t, v in frames:
        if out is None:
            out = _Out(args, names, _units([proc.columns[i] for i in keep]), rate, offset(float(t[0])))
        handle(proc.push(t, v))
    if out is None:
        raise UsageError("no frames arrived")
    handle(proc.stop())
    out.close()
    summary = proc.summary()
    _Out.say({"type": "summary", **summary})
    return summary


def _remote(args: argparse.Namespace, start: dict[str, Any], frames: Iterator[tuple[Any, Any]], rate: float,
            offset: Callable[[float], float]) -> dict[str, Any]:
    from websockets.exceptions import ConnectionClosed, InvalidStatus
    from websockets.sync.client import connect

    from hns_core.results import COLUMNS

    url = args.server.rstrip("/").replace("https://", "wss://").replace("http://", "ws://") + "/v1/stream"
    try:
        ws = connect(url, max_size=None, open_timeout=10)
    except InvalidStatus as e:
        raise UsageError(f"{args.server} refused the stream: HTTP {e.response.status_code} "
                         f"{e.response.body.decode(errors='replace')}") from None
    except OSError as e:
        raise UsageError(f"{args.server}: {e}") from None
    ws.send(json.dumps({**start, "sample_rate_hz": rate}))
    started = json.loads(ws.recv(timeout=30))
    if started.get("type") != "started":
        _Out.say(started)
        for m in ws:
            _Out.say(json.loads(m))
        raise UsageError(f"{args.server} refused the start message: {started.get('detail')}")
    names = started["record"]
    unit = {c.name: c.unit for c in COLUMNS}
    state: dict[str, Any] = {"out": None, "summary": None}
    ready = threading.Event()

    def reader() -> None:
        ready.wait()
        try:
            for m in ws:
                if isinstance(m, bytes):
                    state["out"].records(np.frombuffer(m, dtype="<f8").reshape(-1, len(names)))
                else:
                    msg = json.loads(m)
                    _Out.say(msg)
                    if msg.get("type") == "summary":
                        state["summary"] = msg
        except ConnectionClosed:
            pass

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    try:
        for t, v in frames:
            if state["out"] is None:
                state["out"] = _Out(args, names, [unit.get(n, "") for n in names], rate, offset(float(t[0])))
                ready.set()
            ws.send(np.column_stack([t, v]).astype("<f8").tobytes())
        ready.set()
        ws.send(json.dumps({"type": "stop"}))
    except ConnectionClosed:
        pass
    thread.join()
    if state["out"] is not None:
        state["out"].close()
    if state["summary"] is None:
        raise UsageError(f"{args.server} closed the stream without a summary: {ws.close_code} {ws.close_reason}")
    return state["summary"]


def run(args: argparse.Namespace) -> int:
    from service.problems import Problem
    from service.routes.files import _options  # the options field's own parsing and refusals

    signal.signal(signal.SIGTERM, on_sigterm)  # default: killed at once, no summary, exit -15
    stop = _Interrupt()
    raw = args.options
    if raw is not None and raw.startswith("@"):
        raw = Path(raw[1:]).read_text(encoding="utf-8")
    try:
        options = _options(raw)
    except Problem as p:
        print(f"hns stream: --options: {p.detail}", file=sys.stderr)
        return 2
    try:
        if args.replay is not None:
            rate, used, frames = _replay(args.replay, options, args.speed, stop)
            offset: Callable[[float], float]
            try:
                import pylsl

                now = pylsl.local_clock
            except ImportError:  # pragma: no cover - pylsl is a dependency
                now = time.monotonic
            started = now()
            offset = lambda t0: started - t0  # noqa: E731 - the replay's frames in the LSL clock
        else:
            rate, used, frames = _lsl_in(args.lsl_in, options, args.lsl_timeout, args.seconds, stop)
            offset = lambda t0: 0.0  # noqa: E731 - the input's own timestamps are the LSL clock
        for note in used.get("notes", []):
            print(f"hns stream: {note}", file=sys.stderr)
        core = options.core_values()
        start = {"type": "start", **{k: v for k, v in core.items() if k != "mapping"}, "angle_unit": "rad",
                 "convention": used["convention"], "base_motion": "channels" if used["base"] else "fixed"}
        if args.lag is not None:
            start["lag_s"] = args.lag
        if args.warmup is not None:
            start["warmup_s"] = args.warmup
        print(f"hns stream: {used['source']} at {rate:g} Hz -> {args.server or 'in-process'}", file=sys.stderr)
        stop.install()
        summary = (_remote if args.server else _local)(args, start, frames, rate, offset)
    except UsageError as e:
        print(f"hns stream: {e}", file=sys.stderr)
        if stop:  # interrupted before any frame came ("no frames arrived"): the interrupt's status
            return 143 if stop.how == "SIGTERM" else 130
        return 2
    except KeyboardInterrupt as e:  # before frames flowed, or a second Ctrl-C / SIGTERM
        return 143 if isinstance(e, Terminated) else 130
    if stop:
        return 143 if stop.how == "SIGTERM" else 130
    bad = summary.get("refused", 0) or summary.get("unanswered", 0)
    return 1 if bad else 0

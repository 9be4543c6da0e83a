"""/v1/stream: a WebSocket of live frames in, forces out ``lag_s`` later (hns_core.streaming does the work).

The protocol (docs/streaming.md): the client's first message is ``start`` (the options; schema
``StreamStart``); then ``frames`` messages (JSON) or binary messages of little-endian float64
records (t, θ1, θ2, θ3[, base x, base y]); then ``stop`` (or it closes). The server answers
``started``, then ``forces`` (JSON for JSON frames, binary records for binary frames, their layout
in ``started``), ``smoothing`` when λ is learnt or changes, ``notice`` for gaps, restarts and
dropped repeats, ``error`` for a frame or message it cannot use (with its ``field`` and ``frame``),
and at the end ``summary``, then closes with 1000.

Bounded and observable: at most HNS_MAX_STREAMS per worker (the handshake over it is answered 503
with Retry-After); the Origin check of the HTTP routes applies to the handshake (403); a client
whose unsent answers exceed HNS_STREAM_MAX_UNSENT_BYTES has its next message left unread until they are
under a quarter of it (backpressure), and is closed with 1013 and a reason only if they do not get there
within HNS_STREAM_STALL_SECONDS; a stream
silent for HNS_STREAM_IDLE_SECONDS is answered to its end and closed (1001); protocol violations
close with 1007 (a message that cannot be decoded), 1008 (one that breaks the protocol) or 1009 (one over
HNS_STREAM_MAX_MESSAGE_BYTES, told by service/ws.py, as a text message not UTF-8 is), after the ``error``
and, once a start was taken, the answers to every frame accepted and the summary (its ``reason`` names the
error, its ``close`` the code). Learning the smoothing runs on a thread, so one stream's relearning never
holds the others' frames.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import multiprocessing
import os
import pickle
from collections import deque
from time import perf_counter
from typing import Any

import numpy as np
import orjson
from fastapi import APIRouter, WebSocket
from pydantic import ValidationError
from starlette.responses import Response

from hns_core.analysis import OMITTABLE, AnalysisOptions
from hns_core.errors import InputError
from hns_core.results import UNITS
from hns_core.streaming import Frames, Notice, Refusal, StreamConfig, StreamProcessor, record_layout

from .. import __version__, learning_process
from ..jsonkeys import duplicate_key
from ..locations import body_pointer, json_pointer
from ..origins import origin_refusal
from ..problems import PROBLEM_JSON, PROBLEM_TYPES
from ..schemas.stream import StreamStart

router = APIRouter(tags=["live streams"])
log = logging.getLogger("hns.service")

#: Close codes (RFC 6455 §7.4.1).
NORMAL, GOING_AWAY, INVALID_DATA, POLICY, TOO_BIG, TRY_AGAIN = 1000, 1001, 1007, 1008, 1009, 1013
#: The protocol closes after which the frames accepted are still answered and summarised (the summary's
#: ``reason`` starts with the name): the client broke the protocol but reads its answers.
PROTOCOL_CLOSES = {INVALID_DATA: "invalid data", POLICY: "protocol error", TOO_BIG: "too big"}
#: service/ws.py's events (its TOO_BIG and NOT_UTF8), named here: the app's import does not need websockets.
TOO_BIG_EVENT, NOT_UTF8_EVENT = "hns.stream.too_big", "hns.stream.not_utf8"


#: The share of a worker's time its streams' relearning steps may take: after each step the next one waits
#: (1 / RELEARN_DUTY − 1) times as long as that step took. First models are not paced (until a stream has one
#: it is not answered); a later step is, and the stream's model answers meanwhile.
RELEARN_DUTY = 0.25
#: The worker's interpreter-lock switch interval (``sys.setswitchinterval``, set when a worker starts; CPython's
#: default is 5 ms): how long a learning step's thread may hold the lock while a live frame waits.
GIL_SWITCH_INTERVAL_S = 0.0005


class Streams:
    """The worker's count of open streams (one event loop per worker: no lock needed), and its relearning
    steps, paced and run in a process of the worker's own (:meth:`relearn`; that process runs at the lowest
    priority and ends with the worker: service/learning_process.py)."""

    def __init__(self) -> None:
        self.open = 0
        self._turn: asyncio.Lock | None = None
        self._free_at = 0.0
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None
        self._pool_failed = False

    async def relearn(self, job: Any) -> Any:
        """Run a stream's relearning step, one at a time per worker and at most RELEARN_DUTY of the time, in the
        worker's learning process: streams started together relearn together (at 3, 4.5, 6.75, 10.1 s... of their
        segments), and 64 steps of 15–25 ms on threads held the event loop's interpreter lock for over a second
        (docs/streaming.md). Should that process fail (it could not start, or died), steps run on a thread."""
        if self._turn is None:
            self._turn = asyncio.Lock()
        async with self._turn:
            wait = self._free_at - perf_counter()
            if wait > 0:
                await asyncio.sleep(wait)
            started = perf_counter()
            model = await self._run(job)
            done = perf_counter()
            self._free_at = done + (done - started) * (1.0 / RELEARN_DUTY - 1.0)
        return model

    async def _run(self, job: Any) -> Any:
        if not self._pool_failed and self._pool is None:
            try:  # forkserver: a fresh interpreter, not a copy of the worker's threads and sockets
                self._pool = concurrent.futures.ProcessPoolExecutor(
                    1, mp_context=multiprocessing.get_context("forkserver"), initializer=learning_process.init,
                    initargs=(os.getpid(),))
            except Exception as e:  # no process can be had here (a sandbox, a daemonic parent)
                self._fail(e)
        if self._pool is not None:
            try:
                return await asyncio.get_running_loop().run_in_executor(self._pool, job.run)
            except (OSError, pickle.PicklingError, concurrent.futures.process.BrokenProcessPool) as e:
                self._fail(e)  # the process could not start or died: this step and the next ones on a thread
        return await asyncio.to_thread(job.run)

    def _fail(self, e: BaseException) -> None:
        log.warning("stream learning process unavailable (%s): relearning steps run on a thread", e)
        self._pool_failed = True
        self.close()

    def close(self) -> None:
        """End the learning process (the worker is stopping); a step still running in it is not waited for.

        The process is sent SIGTERM as well as the pool's shutdown: a worker's exit (multiprocessing's
        ``_exit_function``) closes the pool's task queue before the pool's thread has queued the process's
        stop, then waits for the process, which waits on that queue, and for its own worker to end: the worker
        hung at exit until it was killed."""
        if self._pool is not None:
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
            for p in processes:
                with contextlib.suppress(OSError, ValueError, AttributeError):  # already gone, or closed
                    p.terminate()


def _metrics() -> Any:
    from .. import metrics  # imported when the app runs, after the launcher chose the metrics directory

    return metrics


async def _deny(ws: WebSocket, slug: str, detail: str, headers: dict[str, str] | None = None) -> None:
    pt = PROBLEM_TYPES[slug]
    body = orjson.dumps({"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                         "instance": ws.url.path})
    _metrics().REFUSALS.labels(str(pt.status), slug).inc()
    await ws.send_denial_response(Response(body, status_code=pt.status, media_type=PROBLEM_JSON, headers=headers))


@router.websocket("/v1/stream", name="stream")
async def stream(ws: WebSocket) -> None:
    app = ws.app
    settings = app.state.settings
    refused = origin_refusal(ws.scope, settings.origins)
    if refused is not None:
        await _deny(ws, "forbidden-origin", refused)
        return
    streams: Streams = app.state.streams
    if streams.open >= settings.max_streams:
        await _deny(ws, "busy", f"this worker has {streams.open} open streams, its limit (HNS_MAX_STREAMS = "
                    f"{settings.max_streams}): retry shortly", headers={"Retry-After": "1"})
        return
    streams.open += 1
    m = _metrics()
    m.STREAMS_OPEN.inc()
    try:
        await ws.accept()
        code = await _Session(ws, settings).run()
        m.STREAM_CLOSES.labels(str(code)).inc()
    finally:
        streams.open -= 1
        m.STREAMS_OPEN.dec()


class _Close(Exception):
    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason[:120]  # a close frame's reason is at most 123 bytes


class _Session:
    """One stream: receive, compute, and an outbox drained by its own task."""

    def __init__(self, ws: WebSocket, settings: Any) -> None:
        self.ws = ws
        self.settings = settings
        self.m = _metrics()
        self.proc: StreamProcessor | None = None
        self.outbox: deque[tuple[bytes, bool]] = deque()  # (payload, is text) not yet handed to ASGI's send
        self.unsent = 0
        self.sending = False  # the sender task holds a message it has not yet handed to the transport
        self.fast: Any = None  # service/ws.py's protocol once the stream takes its data messages directly
        self.proto: Any = None  # service/ws.py's protocol, if the connection has it
        self.ended: tuple[int, str] | None = None  # how a stream ended by a directly handed message closes
        self.wake = asyncio.Event()
        self.closing: _Close | None = None
        self.learning: asyncio.Task[Any] | None = None
        self.sender: asyncio.Task[None] | None = None
        self.binary: bool | None = None  # the answers' form: set by the first frames message
        self.record = 0  # float64 values per input record
        self.notes: list[str] = []
        self.started = 0.0
        self.answer_s: list[float] = []  # the last answers' server times, for the summary (bounded)
        self.task: asyncio.Task[Any] | None = None
        self.pending_in = self.pending_out = self.messages = self.direct_n = 0
        self.last = perf_counter()
        self.idle_hit = False
        self.finishing = False  # the stream's task is past its receive loop: nothing interrupts it any more
        self.paused = False  # the client's next message waits for the answers to drain (backpressure)
        self.pauses = 0
        self.paused_s = 0.0
        self.peak_unsent = 0  # the most answers unsent after a message (or learning step) was answered
        self.backoff: asyncio.Task[None] | None = None  # the direct path's wait for the answers to drain
        self.flushed = perf_counter()
        self.out_now = 0  # frames answered by the message being handled

    # --- the outbox -------------------------------------------------------------------------------

    def _count(self, frames_in: int, frames_out: int, took: float, force: bool = False) -> None:
        """The metrics, kept here and handed to prometheus-client about every 0.5 s (each of its calls
        costs microseconds, a frame's whole budget): counts exact, the answer time of one message in 8."""
        self.pending_in += frames_in
        self.pending_out += frames_out
        self.messages += 1
        if not self.messages % 8:
            self.m.STREAM_ANSWER.observe(took)
        now = perf_counter()
        if force or now - self.flushed > 0.5:
            if self.pending_in:
                self.m.STREAM_FRAMES_IN.inc(self.pending_in)
            if self.pending_out:
                self.m.STREAM_FRAMES_OUT.inc(self.pending_out)
            if self.direct_n:
                self.m.STREAM_MESSAGES_DIRECT.inc(self.direct_n)
            self.pending_in = self.pending_out = self.direct_n = 0
            self.flushed = now

    def put(self, payload: bytes, text: bool) -> None:
        """One message out: on the direct path written to the transport at once when nothing is queued before
        it, else queued for the sender task (ASGI's send). Never refused here: the bound on unsent answers is
        backpressure on the client's next message (:meth:`_over_high`), and 1013 only when they do not drain."""
        fast = self.fast
        if fast is not None and not self.outbox and not self.sending:
            if self.closing is None:
                fast.send_direct(payload, text)
            return
        self.outbox.append((payload, text))
        self.unsent += len(payload)
        self.wake.set()

    # --- backpressure -----------------------------------------------------------------------------

    def _pending(self) -> int:
        """The answers not yet taken by the kernel: the outbox's and the transport's buffer."""
        proto = self.proto
        return self.unsent + (proto.unsent() if proto is not None else 0)

    def _over_high(self) -> bool:
        """Whether the client's next message must wait: its answers unsent over HNS_STREAM_MAX_UNSENT_BYTES (the
        high-water mark; measured after the answers of each message, their peak is the summary's)."""
        pending = self._pending()
        if pending > self.peak_unsent:
            self.peak_unsent = pending
        return pending > self.settings.stream_max_unsent_bytes and self.closing is None

    async def _wait_drain(self) -> bool:
        """Wait, not reading, until the unsent answers are under the low-water mark (a quarter of the high one):
        True; False if they are not within HNS_STREAM_STALL_SECONDS (the client does not read). Polled every
        20 ms: the transport says nothing as its buffer drains (only at its own marks, 64 kB)."""
        low = self.settings.stream_max_unsent_bytes // 4
        stall = float(self.settings.stream_stall_seconds)
        self.paused = True
        self.pauses += 1
        start = perf_counter()
        try:
            while self._pending() > low:
                if perf_counter() - start > stall:
                    return False
                if self.proto is not None and self.proto.transport.is_closing():
                    return True  # the client is gone: its disconnect comes next
                if self.sender is not None and self.sender.done():
                    return True
                await asyncio.sleep(0.02)
            return True
        finally:
            self.paused = False
            self.last = perf_counter()  # the client was silent because we did not read it
            self.paused_s += self.last - start

    def _stalled(self) -> _Close:
        stall = self.settings.stream_stall_seconds
        return _Close(TRY_AGAIN, f"the client is not reading its answers: {self._pending()} bytes unsent for "
                                 f"{stall:g} s (over {self.settings.stream_max_unsent_bytes // 4} after "
                                 f"{self.settings.stream_max_unsent_bytes})")

    def _pause_direct(self) -> None:
        """The direct path's backpressure: the protocol holds the client's next frames until the answers drain."""
        fast = self.fast
        assert fast is not None
        fast.hold()
        if fast.held and self.backoff is None:
            self.backoff = asyncio.get_running_loop().create_task(self._resume_direct())

    async def _resume_direct(self) -> None:
        drained = await self._wait_drain()
        self.backoff = None
        if not drained:
            self.closing = self._stalled()
            self._detach()
            self._interrupt()
            return
        if self.fast is not None:
            self.fast.release()  # may hold again (and start this task again)

    def _interrupt(self) -> None:
        """Cancel the stream's task, once (it then closes as ``closing``, ``ended`` or the idle timer say)."""
        if (self.task is not None and not self.finishing and not self.task.done()
                and not self.task.cancelling()):
            self.task.cancel()

    def _detach(self) -> None:
        """No more data messages straight from the protocol: what comes next goes through ASGI's queue."""
        if self.fast is not None:
            fast, self.fast = self.fast, None
            fast.direct = None
            fast.release()  # what it held goes to uvicorn's parser (the client's close, or messages not used)

    def json(self, obj: dict[str, Any]) -> None:
        self.put(orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY), True)

    async def _send_loop(self) -> None:
        send = self.ws._send  # the ASGI send itself: Starlette's wrapper adds only checks done here
        while True:
            while self.outbox:
                payload, text = self.outbox.popleft()
                self.unsent -= len(payload)
                self.sending = True
                try:
                    if text:
                        await send({"type": "websocket.send", "text": payload.decode()})
                    else:
                        await send({"type": "websocket.send", "bytes": payload})
                finally:
                    self.sending = False
            self.wake.clear()
            await self.wake.wait()

    async def _watchdog(self, idle: float) -> None:
        """Ends a stream that has sent nothing for ``idle`` s (one timer per stream, not one per message)."""
        while True:
            await asyncio.sleep(min(idle, 1.0))
            if perf_counter() - self.last > idle and self.task is not None and not self.paused:
                self.idle_hit = True
                self._interrupt()
                return

    async def _drain(self, timeout: float = 5.0) -> None:
        """Wait until the outbox is empty (at most ``timeout`` s: a client that does not read is not waited for)."""
        deadline = perf_counter() + timeout
        while self.outbox and perf_counter() < deadline and self.sender is not None and not self.sender.done():
            await asyncio.sleep(0.002)

    # --- the stream -------------------------------------------------------------------------------

    async def run(self) -> int:
        from .. import ws as hns_ws  # here, not at import: service.ws needs websockets, the app's import does not

        self.proto = self.ws.scope.get("extensions", {}).get(hns_ws.DIRECT)
        if self.proto is not None:  # a message too big or not UTF-8 is ours to close (1009, 1007), after its answers
            self.proto.events = True
        self.sender = asyncio.create_task(self._send_loop())
        self.task = asyncio.current_task()
        self.watchdog = asyncio.create_task(self._watchdog(float(self.settings.stream_idle_seconds)))
        code, reason = NORMAL, ""
        try:
            code, reason = await self._receive_loop()
        except _Close as c:
            code, reason = c.code, c.reason
        except asyncio.CancelledError:
            self._detach()
            if self.closing is None and self.ended is None and not self.idle_hit:  # the server is shutting down
                raise
            assert self.task is not None
            self.task.uncancel()
            self.finishing = True
            if self.closing is not None:
                code, reason = self.closing.code, self.closing.reason
            elif self.ended is not None:
                code, reason = self.ended
            else:
                idle = float(self.settings.stream_idle_seconds)
                if self.proc is not None:
                    self._stop(f"idle: no message for {idle:g} s", GOING_AWAY)
                    code, reason = GOING_AWAY, f"idle for {idle:g} s"
                else:
                    code, reason = GOING_AWAY, f"idle: no start message for {idle:g} s"
        except Exception:  # a bug: the client is told, the worker goes on
            log.exception("stream failed")
            code, reason = 1011, "internal error"
            self.json({"type": "error", "detail": "internal error: the server logged it"})
        self.finishing = True
        self._detach()
        if code in PROTOCOL_CLOSES and self.proc is not None and self.closing is None:
            # the client broke the protocol after frames it was owed answers for: those are answered (only the
            # work stop does for them) and summarised, after the error that says what was wrong, then the close
            try:
                self._stop(f"{PROTOCOL_CLOSES[code]}: {reason}", code)
            except Exception:  # a bug: the client is told, the worker goes on
                log.exception("stream failed")
                code, reason = 1011, "internal error"
                self.json({"type": "error", "detail": "internal error: the server logged it"})
        if code in (NORMAL, GOING_AWAY, INVALID_DATA, POLICY, TOO_BIG) or code == 1011:
            await self._drain()
        if self.learning is not None:
            self.learning.cancel()
        if self.backoff is not None:
            self.backoff.cancel()
        self.watchdog.cancel()
        self._count(0, 0, 0.0, force=True)
        self.sender.cancel()
        if code == TRY_AGAIN and self.proto is not None and self.proto.close_now(code, reason):
            return code  # the client does not read: its close frame is queued behind what the transport holds
        try:
            await asyncio.wait_for(self.ws.close(code, reason), 2.0)
        except Exception:  # the client is gone, or does not read: the connection ends with the handler
            pass
        return code

    async def _receive_loop(self) -> tuple[int, str]:
        receive = self.ws._receive  # the ASGI receive itself (the handshake is done)
        while True:
            if self.closing is not None:
                raise self.closing
            if self._over_high():
                fast = self.fast  # the direct path's messages wait too: read meanwhile, they were answered at once
                if fast is not None:
                    fast.hold()
                if not await self._wait_drain():
                    raise self._stalled()
                if fast is not None and fast is self.fast:
                    fast.release()
            msg = await receive()
            arrived = self.last = perf_counter()
            kind = msg["type"]
            if kind == "websocket.disconnect":
                if self.proc is not None:  # the client closed: what is computed is not sent (nobody reads)
                    self.proc.stop()
                return int(msg.get("code") or NORMAL), ""
            if kind == TOO_BIG_EVENT:
                raise self._violation(TOO_BIG, f"a message of {msg['size']} bytes: at most {msg['max']} "
                                               "(HNS_STREAM_MAX_MESSAGE_BYTES)")
            if kind == NOT_UTF8_EVENT:
                raise self._violation(INVALID_DATA, f"a text message that is not UTF-8: {msg['detail']}")
            end = self._message(msg.get("text"), msg.get("bytes"), arrived)
            if end is not None:
                return end

    def _direct(self, text: str | None, data: bytes | None) -> None:
        """A data message handed over by the protocol (service/ws.py), handled as the receive loop would; a
        message that ends the stream (stop, a violation, a bug) ends its task as the receive loop would."""
        arrived = self.last = perf_counter()
        self.direct_n += 1
        try:
            end = self._message(text, data, arrived)
        except _Close as c:
            end = (c.code, c.reason)
        except Exception:  # a bug: the client is told, the worker goes on
            log.exception("stream failed")
            self.json({"type": "error", "detail": "internal error: the server logged it"})
            end = (1011, "internal error")
        if end is not None:
            self._detach()
            self.ended = end
            self._interrupt()
        elif self.fast is not None and self._over_high():
            self._pause_direct()

    def _message(self, text: str | None, data: bytes | None, arrived: float) -> tuple[int, str] | None:
        """One data message (text or binary), from either path; returns (code, reason) if it ends the stream,
        raises _Close for a protocol violation."""
        if data is not None:
            self._binary(data, arrived)
            return None
        try:
            obj = orjson.loads(text)
        except orjson.JSONDecodeError as e:
            raise self._violation(INVALID_DATA, f"a text message that is not JSON: {e}") from None
        if not isinstance(obj, dict) or not isinstance(obj.get("type"), str):
            raise self._violation(POLICY, "every text message is a JSON object with a \"type\"")
        t = obj["type"]
        if t != "start" and self.proc is not None:
            # a key given twice: orjson keeps the last ({"type": "frames", ..., "type": "stop"} was a stop, its
            # frames dropped without a word); a legal message holds each key once and no other string than
            # "frames", so counting the quoted keys finds it at memchr speed (the start is checked whole)
            for key in obj:
                if text.count(f'"{key}"') > 1:
                    self._message_error(f"the key {key!r} appears more than once in a {t!r} message (which was meant "
                                        "cannot be told)", f"/{key}", self.proc.frames_in)
                    return None
        if t == "frames":
            self._json_frames(obj, arrived, "true" in text or "false" in text)
        elif t == "start":
            self._start(text)
        elif t == "stop":
            if self.proc is None:
                raise self._violation(POLICY, "stop before start")
            self._stop("stop")
            return NORMAL, "stopped"
        else:
            raise self._violation(POLICY, f"unknown message type {t!r}: start, frames or stop")
        return None

    def _violation(self, code: int, detail: str) -> _Close:
        self.json({"type": "error", "detail": detail, "close": code})
        return _Close(code, detail)

    # --- start ------------------------------------------------------------------------------------

    def _start(self, text: str) -> None:
        if self.proc is not None:
            raise self._violation(POLICY, "a second start message: one stream per connection")
        dup = duplicate_key(text.encode("utf-8", "surrogatepass"))
        if dup is not None:  # refused as in the HTTP bodies and the options form field: which was meant is unknown
            self.json({"type": "error", "detail": str(dup), "field": dup.pointer + json_pointer((dup.key,)),
                       "expected": "each key once in an object"})
            raise _Close(POLICY, "the start message was refused (see the error messages)")
        try:
            body = StreamStart.model_validate_json(text)
            options = AnalysisOptions.create(**body.core_values())
            config = StreamConfig.create(**body.stream_values(), options=options)
        except ValidationError as e:
            for err in e.errors(include_url=False):
                self.json({"type": "error", "detail": err["msg"], "field": json_pointer(err["loc"])})
            raise _Close(POLICY, "the start message was refused (see the error messages)") from None
        except InputError as e:
            for f in e.faults:
                self.json({"type": "error", "detail": f.detail, "field": body_pointer(f.path),
                           **({"expected": f.expected} if f.expected else {})})
            raise _Close(POLICY, "the start message was refused (see the error messages)") from None
        self.proc = StreamProcessor(config, learn_inline=False)
        self.record = 1 + config.channels
        self.m.STREAM_LAG.observe(config.lag_frames / config.sample_rate_hz)
        cols = self.proc.columns
        omit = set(options.omit)
        self.keep, self.names = record_layout(cols, options)
        self.groups = self._json_groups(cols, options)
        self.options = options
        inputs = ["t_s", "theta1", "theta2", "theta3"] + (["base_x_m", "base_y_m"] if config.base else [])
        unit = options.array_unit
        self.json({"type": "started", "sample_rate_hz": config.sample_rate_hz, "lag_s": config.lag_frames /
                   config.sample_rate_hz, "lag_frames": config.lag_frames, "warmup_s": self.proc.warmup /
                   config.sample_rate_hz, "input_record": [n if not n.startswith("theta") else f"{n}_{unit}"
                                                           for n in inputs],
                   "angle_unit": unit, "convention": options.convention, "record": self.names,
                   "record_bytes": 8 * len(self.names), "omitted": [g for g in OMITTABLE if g in omit],
                   "model": options.model, "subject": options.subject.as_dict(),
                   "processing": self.proc.applied(), "units": UNITS, "hns_version": __version__})
        self.started = perf_counter()
        fast = self.proto
        if fast is not None and self.settings.stream_path == "direct":
            fast.direct = self._direct  # from the next message on (service/ws.py)
            self.fast = fast

    @staticmethod
    def _json_groups(cols: Any, options: AnalysisOptions) -> list[tuple[tuple[str, ...], Any]]:
        """How a forces message is built from a record: (key path, column indices or a layout)."""
        pos = {c.key: i for i, c in enumerate(cols)}
        omit = set(options.omit)
        out: list[tuple[tuple[str, ...], Any]] = [(("t",), pos[("time",)]),
                                                  (("F",), [pos[(f"F{j}",)] for j in (1, 2, 3)]),
                                                  (("base_force",), [pos[("base_force_x",)], pos[("base_force_y",)]])]
        if ("F1_sd",) in pos:  # the band, unless omit holds "uncertainty"
            out.append((("F_sd",), [pos[(f"F{j}_sd",)] for j in (1, 2, 3)]))
        if "joint_moments" not in omit:
            for joint in ("lumbosacral", "cervicothoracic", "craniocervical"):
                out.append((("joint_moments", joint), pos[("joint_moments", joint)]))
            if ("joint_moments_sd", "lumbosacral") in pos:
                for joint in ("lumbosacral", "cervicothoracic", "craniocervical"):
                    out.append((("joint_moments_sd", joint), pos[("joint_moments_sd", joint)]))
        if "components" not in omit:
            for part in ("inertial", "coriolis", "gravity", "spring", "base"):
                out.append((("components", part), [pos[("components", part, f"F{j}")] for j in (1, 2, 3)]))
        if "cg_forces" not in omit:
            out.append((("cg_forces",), [pos[("cg_forces", f"F{j}")] for j in (1, 2, 3)]))
        if options.include_mass_matrix:
            out.append((("M",), ("matrix", [pos[("M", f"{i}{j}")] for i in (1, 2, 3) for j in (1, 2, 3)])))
        if "kinematics" not in omit:
            for suffix in ("", "_dot", "_ddot", "_raw"):
                out.append((("kinematics", f"theta{suffix}"), [pos[("kinematics", f"theta{j}{suffix}")]
                                                              for j in (1, 2, 3)]))
            if ("kinematics", "base_x") in pos:
                for suffix in ("", "_dot", "_ddot", "_raw"):
                    out.append((("kinematics", f"base{suffix}"), [pos[("kinematics", f"base_{a}{suffix}")]
                                                                  for a in "xy"]))
        out.append((("edge",), ("flag", pos[("kinematics", "edge")])))
        out.append((("interpolated",), ("flag", pos[("kinematics", "interpolated")])))
        return out

    # --- frames -----------------------------------------------------------------------------------

    def _binary(self, data: bytes, arrived: float) -> None:
        if self.proc is None:
            raise self._violation(POLICY, "a binary message before start")
        if self.binary is False:
            raise self._violation(POLICY, "binary frames after JSON frames: one form per stream")
        self.binary = True
        size = 8 * self.record
        if not data or len(data) % size:
            raise self._violation(INVALID_DATA, f"a binary message of {len(data)} bytes: records are {size} bytes "
                                                f"({self.record} little-endian float64)")
        rec = np.frombuffer(data, dtype="<f8").reshape(-1, self.record)
        self._push(rec[:, 0], rec[:, 1:], arrived)

    def _json_frames(self, obj: dict[str, Any], arrived: float, literals: bool = False) -> None:
        """A frames message; ``literals``: its text holds ``true`` or ``false`` (no legal frames message does: its
        only strings are its keys and "frames"), so that its arrays are checked value by value."""
        if self.proc is None:
            raise self._violation(POLICY, "frames before start")
        if self.binary is True:
            raise self._violation(POLICY, "JSON frames after binary frames: one form per stream")
        self.binary = False
        first = self.proc.frames_in
        unknown = sorted(set(obj) - {"type", "t", "theta", "base"})
        if unknown:
            return self._message_error(f"unknown field {unknown[0]!r} in a frames message: t, theta"
                                       + (", base" if self.proc.C == 5 else ""), f"/{unknown[0]}", first)
        t, theta = obj.get("t"), obj.get("theta")
        if not isinstance(t, list) or not t:
            return self._message_error("t must be a non-empty list of times (s)", "/t", first)
        n = len(t)
        if not isinstance(theta, list) or len(theta) != n:
            return self._message_error(f"theta must be a list of {n} [θ1, θ2, θ3] (one per time)", "/theta", first)
        base = obj.get("base")
        if self.proc.C == 5:
            if not isinstance(base, list) or len(base) != n:
                return self._message_error(f"base_motion is \"channels\": base must be a list of {n} [x, y] (m)",
                                           "/base", first)
        elif base is not None:
            return self._message_error("base is given but base_motion is \"fixed\" (set it in the start message)",
                                       "/base", first)
        values = self._array(theta, 3, "/theta", first, literals)
        if values is None:
            return None
        times = self._array(t, 0, "/t", first, literals)
        if times is None:
            return None
        if base is not None:
            b = self._array(base, 2, "/base", first, literals)
            if b is None:
                return None
            values = np.column_stack([values, b])
        self._push(times, values, arrived)
        return None

    def _array(self, rows: list[Any], width: int, field: str, first: int, careful: bool = False
               ) -> np.ndarray | None:
        """A list of numbers (width 0) or of [width numbers] as floats; null becomes NaN (refused per frame
        by the core, with its field); anything else (a string, true or false, a list) is an error for the whole
        message, with its place. Numbers only are taken at once: an array numpy makes of them is of integers or
        floats (strings make one of strings, null one of objects); ``careful`` (the message holds true or false,
        which numpy would take as 1 and 0 beside numbers) checks every value."""
        if not careful:
            try:
                a = np.array(rows)
                if a.dtype.kind in "fi" and a.shape == ((len(rows), width) if width else (len(rows),)):
                    return a.astype(float, copy=False)
            except (TypeError, ValueError):
                pass
        for i, row in enumerate(rows):
            cells = [row] if not width else row
            if width and (not isinstance(row, list) or len(row) != width):
                self._message_error(f"{field[1:]}[{i}] must be a list of {width} numbers", f"{field}/{i}", first + i)
                return None
            for j, v in enumerate(cells):
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                    where = f"{field}/{i}" + (f"/{j}" if width else "")
                    place = f"{field[1:]}[{i}]" + (f"[{j}]" if width else "")
                    self._message_error(f"{place}: {v!r} is not a number", where, first + i)
                    return None
        a = np.array([[math.nan if v is None else v for v in (r if width else [r])] for r in rows], dtype=float)
        return a if width else a[:, 0]

    def _message_error(self, detail: str, field: str, frame: int) -> None:
        self.json({"type": "error", "detail": f"{detail}; the message's frames were not used", "field": field,
                   "frame": frame})

    def _push(self, t: np.ndarray, values: np.ndarray, arrived: float) -> None:
        proc = self.proc
        assert proc is not None
        self.out_now = 0
        self._emit(proc.push(t, values))
        if proc.pending is not None and self.learning is None:
            self.learning = asyncio.create_task(self._learn(proc.pending))
        took = perf_counter() - arrived
        self._count(t.shape[0], self.out_now, took)
        if len(self.answer_s) < 100_000:
            self.answer_s.append(took)

    async def _learn(self, job: Any) -> None:
        first = self.proc is None or self.proc.model is None  # a first model is not paced: nothing answers yet
        model = await (asyncio.to_thread(job.run) if first else self.ws.app.state.streams.relearn(job))
        proc = self.proc
        self.learning = None
        if proc is not None and self.closing is None:
            self.out_now = 0
            self._emit(proc.adopt(job, model))
            self._count(0, self.out_now, 0.0)
            if proc.pending is not None:
                self.learning = asyncio.create_task(self._learn(proc.pending))

    def _emit(self, events: list[Any]) -> None:
        out = 0
        for e in events:
            if isinstance(e, Frames):
                out += e.n
                self.put(self._answer(e), not self.binary)
            elif isinstance(e, Notice):
                msg = {"type": "smoothing" if e.kind == "smoothing" else "notice", "kind": e.kind, "detail": e.message,
                       "frame": e.frame, **({"t": e.time} if e.time is not None else {}), **e.data}
                self.json(msg)
                if len(self.notes) < 200:
                    self.notes.append(e.message)
            elif isinstance(e, Refusal):
                self.json({"type": "error", "detail": e.detail, "frame": e.frame,
                           "field": json_pointer(e.path)})
        self.out_now += out

    def _answer(self, e: Frames) -> bytes:
        """THE serialisation of answered frames, whichever path the stream's messages take: binary records (the
        layout "started" gives) for binary frames, else a JSON forces message (UTF-8)."""
        if self.binary:
            return np.ascontiguousarray(e.record[:, self.keep], dtype="<f8").tobytes()
        return self._forces(e)

    def _forces(self, e: Frames) -> bytes:
        rec = e.record
        msg: dict[str, Any] = {"type": "forces"}
        for path, how in self.groups:
            if isinstance(how, tuple):
                if how[0] == "flag":
                    value: Any = (rec[:, how[1]] > 0).tolist()
                else:
                    value = rec[:, how[1]].reshape(-1, 3, 3).tolist()
            else:
                value = rec[:, how].tolist()
            if len(path) == 1:
                msg[path[0]] = value
            else:
                msg.setdefault(path[0], {})[path[1]] = value
        return orjson.dumps(msg)

    def _stop(self, why: str, close: int = NORMAL) -> None:
        """Answer every frame still owed (``proc.stop``), then the summary: ``reason`` why the stream ends,
        ``close`` the close code that follows it."""
        proc = self.proc
        assert proc is not None
        if self.learning is not None:
            self.learning.cancel()
            self.learning = None
        self.out_now = 0
        self._emit(proc.stop())
        self._count(0, self.out_now, 0.0, force=True)
        took = np.array(self.answer_s) if self.answer_s else np.zeros(1)
        self.json({"type": "summary", "reason": why, "close": close, **proc.summary(), "processing": proc.applied(),
                   "model": self.options.model, "subject": self.options.subject.as_dict(),
                   "input": {"angle_unit": self.options.array_unit, "convention": self.options.convention,
                             "frames": proc.frames_in, "form": "binary" if self.binary else "json",
                             "base": "channels" if proc.C == 5 else "fixed"},
                   "unsent": {"max_bytes": self.peak_unsent, "high_bytes": self.settings.stream_max_unsent_bytes,
                              "low_bytes": self.settings.stream_max_unsent_bytes // 4, "pauses": self.pauses,
                              "paused_s": round(self.paused_s, 3)},
                   "server_time_per_message_ms": {"median": float(np.median(took) * 1e3),
                                                  "p99": float(np.percentile(took, 99) * 1e3),
                                                  "max": float(took.max() * 1e3), "messages": len(self.answer_s)},
                   "notes": self.notes, "units": UNITS, "hns_version": __version__})

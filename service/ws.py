"""/v1/stream's WebSocket protocol: uvicorn's sans-I/O protocol with a direct path for a stream's data messages.

Through ASGI one data message costs the worker about 45 µs of the 57 µs a frame costs it in all
(docs/streaming.md, "Latency and cost"): the websockets parser's generators, the message queued for
the application and read reading paused and resumed around it, a task switch to the stream's
receive loop and another to its sender, and the answer framed by websockets and sent through ASGI.
:class:`StreamProtocol` keeps everything uvicorn does (it is uvicorn's own protocol class, chosen
with uvicorn's ``ws`` setting) and adds one short cut, taken only once the application has accepted
a ``/v1/stream`` connection through its route and validated the start message there:

* the frames after the handshake request are split here; a data message that is one frame (FIN,
  masked, no reserved bit, not larger than ``ws_max_size``), valid UTF-8 if it is text, arriving while
  no message waits in uvicorn's queue for the application and no fragmented message is open, is
  unmasked here and handed straight to the stream (:attr:`direct`, set by ``service/routes/stream.py``);
* every other frame (control frames, fragments, anything while a message is queued, anything before
  the stream attached or after it detached) is given as it came to uvicorn's own parser and handlers,
  which do what they always do; a frame the parser would refuse (reserved bits, unmasked, too big, a
  bad control frame or opcode) hands everything from there on to it, so it answers exactly as before;
* once the application sets :attr:`events` (the stream does when it starts), a data message over
  ``ws_max_size`` sent as one frame, and a text message that is not UTF-8, are not closed here (1009, 1007:
  uvicorn's close, before the application could answer what it owed) but queued for the application in
  order as a TOO_BIG or NOT_UTF8 event; it answers, then closes with that code. The too-big payload is
  dropped as it arrives (never held), and the frames after it parsed as usual;
* :meth:`send_direct` writes an answer as the unmasked, unfragmented frame websockets would build,
  straight to the transport; :meth:`unsent` says how many bytes the transport still holds, so the
  stream's bound on unsent answers counts the transport's own buffer;
* :meth:`hold` and :meth:`release` are the stream's backpressure: while held, no frame is handed on
  and the socket is not read (what was read meanwhile, at most two reads, is kept and handled on
  release); :meth:`close_now` writes the close frame behind what the transport holds (1013: uvicorn's
  send would wait for a client that does not read).

The first data_received of this protocol is the whole handshake request (uvicorn's HTTP protocol
rebuilds it and hands it over in one call); splitting starts only if the parser holds nothing after
it, that is, when it waits at a frame boundary. With per-message compression negotiated the short
cut is never taken (its frames need the extension).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol
from websockets.frames import apply_mask
from websockets.protocol import State

__all__ = ["DIRECT", "NOT_UTF8", "StreamProtocol", "TOO_BIG"]

#: The key of ``scope["extensions"]`` under which the application finds the connection's protocol.
DIRECT = "hns.stream.direct"
#: The events queued for an application that set :attr:`StreamProtocol.events`, in place of uvicorn's own close:
#: ``{"type": TOO_BIG, "size": n, "max": m}`` for a message over ``ws_max_size``, ``{"type": NOT_UTF8, "detail":
#: ...}`` for a text message that is not UTF-8. The application answers what it owes, then closes (1009, 1007).
TOO_BIG = "hns.stream.too_big"
NOT_UTF8 = "hns.stream.not_utf8"

_OPEN = State.OPEN
_OPCODES = frozenset({0x0, 0x1, 0x2, 0x8, 0x9, 0xA})
_H16 = struct.Struct("!BBH")
_H64 = struct.Struct("!BBQ")

#: What the stream is handed: (text, None) for a text message, (None, data) for a binary one.
DirectHandler = Callable[[str | None, bytes | None], None]


class StreamProtocol(WebSocketsSansIOProtocol):
    """uvicorn's websockets-sansio protocol with the direct path described in the module's docstring."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.direct: DirectHandler | None = None
        self.events = False  # the application takes TOO_BIG and NOT_UTF8 events and closes itself
        self._discard = 0  # bytes still to drop of a message over ws_max_size (its mask and payload)
        self.held = False  # the stream's backpressure: no frame is handed on, and reading paused, until release()
        self._held = bytearray()  # what was read but not handed on while held (at most two reads' worth)
        self._split: bool | None = None  # None: the handshake request not yet seen; False: uvicorn's parser only
        self._rest = bytearray()  # an incomplete frame's first bytes
        self._need = 0  # how many bytes _rest must hold before the frame it starts can be split
        self._fragmented = False  # a fragmented message is open: its frames go to uvicorn's parser
        self._max = self.config.ws_max_size

    def handle_connect(self, event: Any) -> None:
        super().handle_connect(event)
        if self.response.status_code == 101 and not self.conn.extensions:
            self.scope["extensions"][DIRECT] = self

    def data_received(self, data: bytes) -> None:
        if self._split:
            if self.held:  # read before the pause took (or resumed by uvicorn's receive): kept, reading paused again
                self._held += data
                self.transport.pause_reading()
                return
            if self._discard:
                n = min(self._discard, len(data))
                self._discard -= n
                if n == len(data):
                    return
                data = data[n:]
            if self._rest:
                # appended, and split only once the frame is whole: a large frame dripped in small pieces costs
                # its length in copies, not its length squared
                self._rest += data
                if len(self._rest) < self._need:
                    return
                data, self._rest = bytes(self._rest), bytearray()
            self._frames(data)
            return
        super().data_received(data)
        if self._split is None:
            self._split = (self.handshake_initiated and self.response.status_code == 101 and not self.conn.extensions
                           and not self.conn.reader.buffer and self.conn.parser_exc is None
                           and not self.transport.is_closing())

    def _frames(self, data: bytes) -> None:
        """Split ``data`` into frames: each to the stream directly when it may be, else to uvicorn's parser."""
        off, size = 0, len(data)
        need = 2  # the bytes from off that the next step needs
        while size - off >= 2:
            b0, b1 = data[off], data[off + 1]
            length, at = b1 & 0x7F, off + 2
            if length == 126:
                if size - off < 4:
                    need = 4
                    break
                length, at = int.from_bytes(data[off + 2:off + 4], "big"), off + 4
            elif length == 127:
                if size - off < 10:
                    need = 10
                    break
                length, at = int.from_bytes(data[off + 2:off + 10], "big"), off + 10
            op = b0 & 0x0F
            if (length > self._max and self.events and 0x1 <= op <= 0x2 and b0 & 0xF0 == 0x80 and b1 & 0x80
                    and not self._fragmented and not self.close_sent and self.conn.state is _OPEN):
                # a message over ws_max_size: the application is told, in order after the messages before it, and
                # closes 1009 once it has answered them; its payload is dropped as it comes, never held, and the
                # frames after it (the client's close) are parsed as usual
                self.queue.put_nowait({"type": TOO_BIG, "size": length, "max": self._max})
                skip = at + 4 + length
                if skip >= size:
                    self._discard = skip - size
                    return
                off = skip
                continue
            if (b0 & 0x70 or not b1 & 0x80 or length > self._max or op not in _OPCODES
                    or (op >= 0x8 and (length > 125 or not b0 & 0x80))):
                # what uvicorn's parser refuses: it sees everything from here on and answers as it always has
                self._split = False
                super().data_received(data[off:])
                return
            end = at + 4 + length
            if end > size:
                need = end - off
                break
            direct = self.direct
            if (direct is not None and 0x1 <= op <= 0x2 and b0 & 0x80 and not self._fragmented
                    and self.queue.empty() and not self.close_sent and self.conn.state is _OPEN):
                payload = apply_mask(data[at + 4:end], data[at:at + 4])
                if op == 0x2:
                    off = end
                    direct(None, payload)
                    if self.held:
                        self._held += data[off:]
                        return
                    continue
                try:
                    text = payload.decode()
                except UnicodeDecodeError:  # queued as NOT_UTF8 (or closed 1007 by uvicorn's handler)
                    pass
                else:
                    off = end
                    direct(text, None)
                    if self.held:
                        self._held += data[off:]
                        return
                    continue
            if op == 0x1 or op == 0x2:
                self._fragmented = not b0 & 0x80
            elif op == 0x0 and b0 & 0x80:
                self._fragmented = False
            frame, off = data[off:end], end
            super().data_received(frame)
            if self.transport.is_closing():
                return
        if off < size:
            self._rest = bytearray(data[off:])
            self._need = need

    def send_receive_event_to_app(self) -> None:
        """uvicorn's, but a text message that is not UTF-8 is queued as a NOT_UTF8 event for an application that
        takes it (uvicorn closes 1007 at once, before the application can answer what it owes)."""
        if not self.events or self.curr_msg_data_type != "text" or self.close_sent:
            super().send_receive_event_to_app()
            return
        data = self.frames[0] if len(self.frames) == 1 else b"".join(self.frames)
        self.frames = []
        try:
            event: dict[str, Any] = {"type": "websocket.receive", "text": data.decode()}
        except UnicodeDecodeError as e:
            event = {"type": NOT_UTF8, "detail": str(e)}
        self.queue.put_nowait(event)  # type: ignore[arg-type]
        if not self.read_paused:
            self.read_paused = True
            self.transport.pause_reading()

    def hold(self) -> None:
        """Hand no more frames on and stop reading (the stream's answers wait unread: TCP then slows the client)."""
        if self._split:
            self.held = True
            self.transport.pause_reading()

    def release(self) -> None:
        """Go on: what was read meanwhile is handled (it may hold again), then reading resumes unless uvicorn
        itself holds it (a message waits in its queue for the application)."""
        if not self.held:
            return
        self.held = False
        data, self._held = bytes(self._held), bytearray()
        if data:
            self.data_received(data)
        if not self.held and not self.read_paused and not self.transport.is_closing():
            self.transport.resume_reading()

    def close_now(self, code: int, reason: str) -> bool:
        """Send the close frame at once, behind what the transport holds: uvicorn's ASGI send first waits for the
        transport to drain under its mark, so a client that does not read never got it (and saw 1006). False if
        the connection is already closing."""
        if self.close_sent or self.conn.state is not _OPEN or self.transport.is_closing():
            return False
        self.queue.put_nowait({"type": "websocket.disconnect", "code": code, "reason": reason})
        self.conn.send_close(code, reason)
        self.transport.write(b"".join(self.conn.data_to_send()))
        self.close_sent = True
        if self.read_paused:
            self.read_paused = False
            self.transport.resume_reading()
        self.close_timer = self.loop.call_later(self.close_timeout, self.transport.close)
        return True

    def unsent(self) -> int:
        """The bytes the transport holds unsent."""
        return self.transport.get_write_buffer_size()

    def send_direct(self, payload: bytes, text: bool) -> int:
        """Write one data message as websockets would frame it (FIN, unmasked); returns the bytes the
        transport holds unsent after it, or -1 if the connection is closing (nothing is written: ASGI's
        send would refuse it too)."""
        if self.close_sent or self.conn.state is not _OPEN or self.transport.is_closing():
            return -1
        n = len(payload)
        op = 0x81 if text else 0x82
        if n < 126:
            head = bytes((op, n))
        elif n < 65536:
            head = _H16.pack(op, 126, n)
        else:
            head = _H64.pack(op, 127, n)
        self.transport.write(head + payload)
        return self.transport.get_write_buffer_size()

"""Guards on every request body, enforced while it streams in (pure ASGI middleware).

* **Size.** A declared ``Content-Length`` over the limit is answered 413 at once, without
  reading the body. A body that turns out to be larger (chunked uploads, a lying header) is cut
  off as soon as the running count passes the limit: whatever the application would have
  answered is replaced by 413. At most ``max_bytes`` bytes are ever read.
* **Bytes in flight.** All bodies a worker is receiving at once count against one budget
  (``max_bytes_in_flight``): a request whose declared length (or running count) would go over it
  is answered 503 with ``Retry-After``, so slow uploads cannot pile up a worker's memory.
* **Idle bodies.** A body that sends nothing for ``timeout_s`` seconds is answered 408 and the
  connection closed (uvicorn has no read timeout of its own once a request has started).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

import orjson

from .problems import PROBLEM_JSON, PROBLEM_TYPES

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

__all__ = ["BodyLimitMiddleware"]


class _BodyRefused(Exception):
    def __init__(self, slug: str, detail: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.slug, self.detail, self.headers = slug, detail, headers or {}


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, *, max_bytes: int, max_bytes_in_flight: int | None = None,
                 timeout_s: float | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.max_in_flight = max_bytes_in_flight
        self.timeout_s = timeout_s
        self.in_flight = 0  # bytes of bodies being received by this worker (one event loop: no lock needed)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _content_length(scope)
        if declared == -1:
            await _problem(send, scope, "malformed-request", "the Content-Length header is not a number")
            return
        if declared is not None and declared > self.max_bytes:
            await _problem(send, scope, "body-too-large",
                           f"the body is {declared} bytes; the limit is {self.max_bytes} bytes", close=True)
            return
        reserved = declared or 0
        if self.max_in_flight is not None and reserved and self.in_flight + reserved > self.max_in_flight:
            await _problem(send, scope, "busy", f"this worker is receiving {self.in_flight} bytes of other requests; "
                           f"{reserved} more would exceed its budget of {self.max_in_flight}: retry shortly",
                           close=True, headers={"retry-after": "1"})
            return
        self.in_flight += reserved
        count = 0
        refused: _BodyRefused | None = None
        started = False
        more = True

        async def guarded_receive() -> Message:
            nonlocal count, refused, reserved, more
            if refused is not None:
                raise refused
            try:
                message = await (asyncio.wait_for(receive(), self.timeout_s) if self.timeout_s and more
                                 else receive())
            except TimeoutError:
                refused = _BodyRefused("body-timeout", f"the body sent nothing for {self.timeout_s:g} s; the "
                                       "connection is closed")
                raise refused from None
            if message["type"] == "http.request":
                count += len(message.get("body", b""))
                more = bool(message.get("more_body", False))
                if count > self.max_bytes:
                    refused = _BodyRefused("body-too-large", f"the body is larger than the limit of {self.max_bytes} "
                                           "bytes")
                    raise refused
                if count > reserved:  # an undeclared (chunked) body: count it as it comes
                    if self.max_in_flight is not None and self.in_flight + count - reserved > self.max_in_flight:
                        refused = _BodyRefused("busy", f"this worker is receiving more than its budget of "
                                               f"{self.max_in_flight} bytes: retry shortly", {"retry-after": "1"})
                        raise refused
                    self.in_flight += count - reserved
                    reserved = count
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if refused is not None:
                return  # the application's answer to a refused body is replaced below
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, guarded_receive, guarded_send)
        except _BodyRefused:
            pass
        finally:
            self.in_flight -= reserved
        if refused is not None and not started:
            await _problem(send, scope, refused.slug, refused.detail, close=True, headers=refused.headers)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                n = int(value)
            except ValueError:
                return -1
            return n if n >= 0 else -1
    return None


async def _problem(send: Send, scope: Scope, slug: str, detail: str, *, close: bool = False,
                   headers: dict[str, str] | None = None) -> None:
    pt = PROBLEM_TYPES[slug]
    body = orjson.dumps({"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                         "instance": scope.get("path", "")})
    out = [(b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode())]
    out += [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    if close:
        out.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": pt.status, "headers": out})
    await send({"type": "http.response.body", "body": body})

"""The request-body limit, enforced while the body streams in (pure ASGI middleware).

A declared ``Content-Length`` over the limit is answered 413 at once, without reading the
body. A body that turns out to be larger (chunked uploads, a lying header) is cut off as
soon as the running count passes the limit: whatever the application would have answered
is replaced by 413. At most ``limit`` bytes are ever read.
"""

from __future__ import annotations

from typing import Any, Awaitable, Callable, MutableMapping

import orjson

from .problems import PROBLEM_JSON, PROBLEM_TYPES

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

__all__ = ["BodyLimitMiddleware"]


class _BodyTooLarge(Exception):
    pass


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, *, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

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

        count = 0
        exceeded = False
        started = False

        async def limited_receive() -> Message:
            nonlocal count, exceeded
            message = await receive()
            if message["type"] == "http.request":
                count += len(message.get("body", b""))
                if count > self.max_bytes:
                    exceeded = True
                    raise _BodyTooLarge
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if exceeded:
                return  # the application's answer to a truncated body is replaced below
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except _BodyTooLarge:
            pass
        if exceeded and not started:
            await _problem(send, scope, "body-too-large",
                           f"the body is larger than the limit of {self.max_bytes} bytes", close=True)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                n = int(value)
            except ValueError:
                return -1
            return n if n >= 0 else -1
    return None


async def _problem(send: Send, scope: Scope, slug: str, detail: str, *, close: bool = False) -> None:
    pt = PROBLEM_TYPES[slug]
    body = orjson.dumps({"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                         "instance": scope.get("path", "")})
    headers = [(b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode())]
    if close:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": pt.status, "headers": headers})
    await send({"type": "http.response.body", "body": body})

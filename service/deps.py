"""Request checks shared by the routes: media types and content negotiation."""

from __future__ import annotations

import difflib
from typing import Any, TypeVar

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError

from . import jsonarrays
from .hints import with_hints
from .jsonkeys import duplicate_key
from .locations import json_pointer
from .problems import Problem
from .timing import Timings, timings_of

__all__ = ["require_media_type", "negotiate", "json_body", "json_body_doc", "INLINE_PARSE_BYTES"]

M = TypeVar("M", bound=BaseModel)


INLINE_PARSE_BYTES = 256 * 1024
"""JSON bodies up to this size are parsed on the event loop (about 0.5 ms of CPU at most: a
1000-frame trajectory is about 64 KiB and 0.1 ms); larger ones on the thread pool, so that one
large legal request never holds the loop that answers every other connection of its worker (a
2,000,000-frame body is about 0.5 s of parsing; issue 19). Below this size the thread hand-off
would cost more than it saves."""


def json_body(model: type[M]) -> Any:
    """A dependency parsing the request body as ``model`` straight from the bytes.

    pydantic's own JSON parser builds the model about 4x faster than FastAPI's default
    (``json.loads``, then validation of the Python objects): 0.2 ms instead of 0.9 ms for a
    1000-frame trajectory, 36 ms instead of 92 ms for 100 000 frames. Errors are the same
    RequestValidationError, so they become the same problems; invalid JSON is a 400.
    A model with a ``prepare()`` method has it called right after a successful parse, in the same
    thread: work that scales with the body (turning its arrays into numpy arrays) is done off the
    loop with the parse. Bodies over :data:`INLINE_PARSE_BYTES` are parsed on the thread pool.
    Document the body with :func:`json_body_doc`."""

    async def parse(request: Request) -> M:
        raw = await request.body()
        timings = timings_of(request)
        if len(raw) > INLINE_PARSE_BYTES:
            return await run_in_threadpool(_parse, model, raw, timings)
        return _parse(model, raw, timings)

    return Depends(parse)


def _parse(model: type[M], raw: bytes, timings: Timings) -> M:
    try:
        with timings.stage("parse"):
            parsed = _in_pieces(model, raw) if len(raw) > INLINE_PARSE_BYTES else None
            if parsed is None:
                parsed = model.model_validate_json(raw)
                prepare = getattr(parsed, "prepare", None)
                if prepare is not None:
                    prepare()
            dup = duplicate_key(raw)
    except ValidationError as e:
        raise RequestValidationError(with_hints(model, [{**err, "loc": ("body", *err["loc"])}
                                                        for err in e.errors(include_url=False)], skip=1)) from None
    if dup is not None:
        raise Problem("invalid-request", f"{dup.pointer or '/'}: {dup}",
                      errors=[{"detail": str(dup), "pointer": dup.pointer + json_pointer((dup.key,)),
                               "expected": "each key once in an object"}])
    return parsed


def _in_pieces(model: type[M], raw: bytes) -> M | None:
    """A large body parsed with its long arrays in pieces (:mod:`service.jsonarrays`), for a model
    naming them (``SERIES``) and taking them as arrays (``adopt``); None when the pieces do not
    recognise it, and the whole body is then parsed in one call, so that any refusal is the model's."""
    names = getattr(model, "SERIES", None)
    if not names:
        return None
    found = jsonarrays.split(raw, names)
    if found is None:
        return None
    rest, spans = found
    try:
        parsed = model.model_validate_json(rest)
    except ValidationError:
        return None
    arrays = {}
    for name, (start, end) in spans.items():
        values = jsonarrays.numbers(raw, start, end)
        if values is None:
            return None
        arrays[name] = values
    parsed.adopt(arrays)  # type: ignore[attr-defined]
    return parsed


def json_body_doc(model: type[BaseModel]) -> dict[str, Any]:
    """``openapi_extra`` declaring the JSON request body of a route that uses :func:`json_body`
    (the schema itself is added to the components by the app's OpenAPI generator)."""
    return {"requestBody": {"required": True, "content": {"application/json": {
        "schema": {"$ref": f"#/components/schemas/{model.__name__}"}}}}}


def require_media_type(*media_types: str) -> object:
    """A dependency answering 415 unless the request's Content-Type is one of ``media_types``.

    It runs before the body is validated, so a wrong media type is never reported as a
    validation error. It is a coroutine so that FastAPI runs it on the event loop instead of
    sending it to the thread pool (a sync dependency costs a thread hop per request)."""

    async def check(request: Request) -> None:
        raw = request.headers.get("content-type", "")
        mt = raw.split(";", 1)[0].strip().lower()
        if mt not in media_types:
            raise Problem("unsupported-media-type",
                          f"Content-Type must be {' or '.join(media_types)}, got {raw or 'none'}",
                          errors=[{"detail": "unsupported Content-Type", "parameter": "Content-Type",
                                   "in": "header", "expected": " or ".join(media_types)}])

    return Depends(check)


def known_form_fields(*names: str, required: tuple[str, ...] = ("files",)) -> object:
    """A dependency answering 422 for a form field the operation does not take (a misspelt
    ``optons`` would otherwise be ignored, and its settings lost without a word); the problem also
    names the ``required`` fields missing (a file sent under the wrong name is both). The form is the
    one FastAPI has already parsed (Starlette keeps it on the request)."""

    async def check(request: Request) -> None:
        form = await request.form()
        unknown = {}
        for key in dict.fromkeys(form.keys()):
            if key not in names:
                close = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
                unknown[key] = f": did you mean {close[0]!r}?" if close else f": the fields are {', '.join(names)}"
        if unknown:
            errors = [{"detail": f"unknown form field{hint}", "parameter": key, "in": "form",
                       "expected": " or ".join(names)} for key, hint in unknown.items()]
            errors += [{"detail": "missing", "parameter": name, "in": "form", "expected": "a form field"}
                       for name in required if name not in form]
            key, hint = next(iter(unknown.items()))
            raise Problem("invalid-request", f"unknown form field {key!r}{hint}", errors=errors)

    return Depends(check)


def negotiate(request: Request, offers: tuple[str, ...]) -> str:
    """The best of ``offers`` for the Accept header (q-values honoured, */* and type/* wildcards);
    406 when none is acceptable. No Accept header means the first offer. An offer's quality is that of
    the most specific range that names it (RFC 9110 §12.5.1): ``application/json;q=0, */*`` refuses JSON
    and accepts the rest."""
    header = request.headers.get("accept")
    if not header:
        return offers[0]
    ranges: list[tuple[float, int, str]] = []
    for i, part in enumerate(header.split(",")):
        fields = [f.strip() for f in part.split(";")]
        mt, q = fields[0].lower(), 1.0
        for f in fields[1:]:
            if f[:2].lower() == "q=":
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if mt:
            ranges.append((q, i, mt))
    best: tuple[float, int, str] | None = None
    for pos, offer in enumerate(offers):
        main = offer.split("/")[0]
        quality = 0.0
        for named in (offer, f"{main}/*", "*/*"):  # the exact type, then its type's range, then any
            qs = [q for q, _, mt in ranges if mt == named]
            if qs:
                quality = max(qs)
                break
        if quality > 0 and (best is None or quality > best[0]):
            best = (quality, pos, offer)
    if best is None:
        raise Problem("not-acceptable", f"cannot answer with {header!r}; available: {', '.join(offers)}",
                      errors=[{"detail": "no acceptable media type", "parameter": "Accept", "in": "header",
                               "expected": " or ".join(offers)}])
    return best[2]


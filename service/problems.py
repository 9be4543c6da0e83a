"""RFC 9457 problem details: every error class maps to one problem type and one status, here.

A problem body is ``application/problem+json``::

    {"type": "urn:hns:problem:invalid-subject", "title": "Invalid subject", "status": 422,
     "detail": "...", "instance": "/v1/inverse-dynamics",
     "errors": [{"detail": "...", "pointer": "/subject/trunk/mass"}]}

``errors`` lists every fault with its location: a JSON pointer into the request body,
a query parameter, or a file with line and column.
"""

from __future__ import annotations

import difflib
import logging
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.responses import Response

from hns_core import errors as core

from .locations import json_errors, json_pointer, summary

__all__ = ["PROBLEM_JSON", "ProblemType", "Problem", "problem_body", "install_handlers", "problem_response",
           "PROBLEM_TYPES"]

PROBLEM_JSON = "application/problem+json"
log = logging.getLogger("hns.service")


@dataclass(frozen=True)
class ProblemType:
    slug: str
    title: str
    status: int
    description: str

    @property
    def uri(self) -> str:
        return f"urn:hns:problem:{self.slug}"


def _t(slug: str, title: str, status: int, description: str) -> ProblemType:
    return ProblemType(slug, title, status, description)


#: The table: core error class or HTTP condition -> problem type.
PROBLEM_TYPES: dict[str, ProblemType] = {
    "malformed-request": _t("malformed-request", "Malformed request", 400,
                            "The body is not valid JSON, or a multipart form could not be parsed."),
    "not-found": _t("not-found", "Not found", 404, "No such resource."),
    "method-not-allowed": _t("method-not-allowed", "Method not allowed", 405,
                             "The resource does not accept this method."),
    "not-acceptable": _t("not-acceptable", "Not acceptable", 406,
                         "The Accept header asks for a representation this operation cannot give."),
    "body-too-large": _t("body-too-large", "Request too large", 413,
                         "The body, the number of files or the number of frames (after resampling and gap filling) "
                         "exceeds the service's limit."),
    "unsupported-media-type": _t("unsupported-media-type", "Unsupported media type", 415,
                                 "The request's Content-Type is not the one this operation accepts."),
    "invalid-request": _t("invalid-request", "Invalid request", 422,
                          "A field is missing, has the wrong type or is out of range."),
    "invalid-subject": _t("invalid-subject", "Invalid subject", 422,
                          "The anthropometry is impossible (non-positive length or mass, CG outside its segment, "
                          "...)."),
    "invalid-trajectory": _t("invalid-trajectory", "Invalid trajectory", 422,
                             "The time or angle arrays cannot be used (unequal lengths, time not increasing, ...)."),
    "invalid-processing": _t("invalid-processing", "Invalid processing", 422,
                             "A filtering, resampling or differentiation choice cannot be applied (e.g. cutoff at or "
                             "above Nyquist)."),
    "mapping-required": _t("mapping-required", "Column or landmark mapping needed", 422,
                           "Which columns are theta1..theta3, or which tracked points are the landmarks, is missing, "
                           "ambiguous or names something the file does not have; `available` lists what the file has."),
    "unreadable-file": _t("unreadable-file", "Unreadable file", 422,
                          "The file could not be parsed; the error names the line and column."),
    "files-failed": _t("files-failed", "Every file failed", 422,
                       "Every uploaded file of the request failed: `files` holds each file's own problem, in upload "
                       "order, and `errors` every fault of every file, each with its file. (A request of one file "
                       "that fails is answered with that file's own problem.)"),
    "unsupported-format": _t("unsupported-format", "Unsupported file format", 422,
                             "The file was recognised but carries nothing hns can use; the detail names the export "
                             "to use instead."),
    "forbidden-origin": _t("forbidden-origin", "Origin not allowed", 403,
                           "A browser on another web site sent this request: only the service's own page and the "
                           "origins in HNS_ALLOWED_ORIGINS may."),
    "unknown-host": _t("unknown-host", "Host not served", 421,
                       "The Host header names a host this service does not answer for (its own addresses, the "
                       "loopback names and HNS_ALLOWED_HOSTS): a web page reached through a rebound DNS name is "
                       "refused."),
    "body-timeout": _t("body-timeout", "Request body too slow", 408,
                       "The request body stopped arriving for longer than the service waits."),
    "header-timeout": _t("header-timeout", "Request head too slow", 408,
                         "The request line and headers did not arrive within HNS_HEADER_TIMEOUT_SECONDS."),
    "headers-too-large": _t("headers-too-large", "Request headers too large", 431,
                            "The request line and headers exceed HNS_MAX_HEADER_BYTES, or there are more than "
                            "HNS_MAX_HEADERS header fields."),
    "busy": _t("busy", "Busy", 503, "The worker has as much work in flight as its budget allows: retry after "
               "the Retry-After header's seconds."),
    "internal-error": _t("internal-error", "Internal error", 500, "A bug in hns. The server logged it."),
}

_CORE_TYPES: tuple[tuple[type[core.InputError], str], ...] = (
    (core.SubjectError, "invalid-subject"),
    (core.TrajectoryError, "invalid-trajectory"),
    (core.ProcessingError, "invalid-processing"),
    (core.MappingError, "mapping-required"),
    (core.LimitError, "body-too-large"),
    (core.UnsupportedFormatError, "unsupported-format"),
    (core.ReaderError, "unreadable-file"),
    (core.InputError, "invalid-request"),
)


class Problem(Exception):
    """An HTTP-level problem raised by the service itself (limits, media types, ...)."""

    def __init__(self, slug: str, detail: str, *, errors: Iterable[dict[str, Any]] = (),
                 headers: dict[str, str] | None = None, **extra: Any) -> None:
        super().__init__(detail)
        self.type = PROBLEM_TYPES[slug]
        self.detail = detail
        self.errors = list(errors)
        self.headers = headers or {}
        self.extra = extra


def problem_body(err: core.InputError, detail: str, errors: list[dict[str, Any]]) -> dict[str, Any]:
    """The problem body (without ``instance``) for a core input error whose faults have been
    located (``service/locations.py``)."""
    slug = next(s for cls, s in _CORE_TYPES if isinstance(err, cls))
    pt = PROBLEM_TYPES[slug]
    body: dict[str, Any] = {"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                            "errors": errors}
    if isinstance(err, core.MappingError) and err.available:
        body["available"] = err.available
    return body


def problem_response(body: dict[str, Any], *, status: int | None = None,
                     headers: dict[str, str] | None = None) -> Response:
    return Response(orjson.dumps(body), status_code=status or body["status"], media_type=PROBLEM_JSON, headers=headers)


def _routing_detail(request: Request, exc: StarletteHTTPException) -> str | None:
    """What the router's own 404 and 405 (Starlette's bare "Not Found", "Method Not Allowed") leave unsaid: the
    endpoint nearest the path asked for, or the methods the path takes. None for every other refusal."""
    path = request.url.path
    # the published API (FastAPI builds its document once and keeps it): each path with its methods
    routes = {p: {m.upper() for m in ops} for p, ops in request.app.openapi().get("paths", {}).items()}
    if exc.status_code == 404 and exc.detail == "Not Found":
        paths = [p for p in routes if "{" not in p]
        last = path.rstrip("/").rsplit("/", 1)[-1].lower()
        near = ([p for p in paths if last and p.rsplit("/", 1)[-1].lower() == last][:1] or  # /v1/files
                difflib.get_close_matches(path, paths, n=1, cutoff=0.6))
        hint = (f"did you mean {' or '.join(f'{m} {near[0]}' for m in sorted(routes[near[0]]))}? " if near else "")
        return f"no endpoint at {path}: {hint}the endpoints are listed at /docs and in /openapi.json"
    if exc.status_code == 405 and exc.detail == "Method Not Allowed":
        allow = (getattr(exc, "headers", None) or {}).get("Allow", "")  # the router's own list
        allowed = [m.strip() for m in allow.split(",") if m.strip() and m.strip() != "HEAD"] or sorted(
            routes.get(path, set()))
        return f"{path} takes {' or '.join(allowed) if allowed else 'another method'}, not {request.method}"
    return None


def _body(pt: ProblemType, detail: str, request: Request, errors: list[dict[str, Any]] | None = None,
          **extra: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"type": pt.uri, "title": pt.title, "status": pt.status, "detail": detail,
                            "instance": request.url.path}
    if errors:
        body["errors"] = errors
    body.update(extra)
    return body


_UNION_TAG = re.compile(r"^(constrained-|literal\[|function-|json-or-python|tagged-union|nullable|list\[|dict\[|"
                        r"(float|int|str|bool|none|list|dict)$)")


def _pointer(loc: Iterable[Any]) -> tuple[str, str]:
    """FastAPI's error location -> (where, JSON pointer or parameter name). pydantic names the
    member of a union that failed in the location ("constrained-float", "literal['auto']"): those
    are not fields, and are left out of the pointer."""
    parts = [p for p in loc if not (isinstance(p, str) and _UNION_TAG.match(p))]
    where = str(parts.pop(0)) if parts else "body"
    return where, json_pointer(parts)


def validation_errors(exc: RequestValidationError, *, form: bool = False) -> tuple[str, list[dict[str, Any]]]:
    """Translate pydantic's errors; returns the problem slug and the error list. ``form``: the body is a
    multipart form, whose fields are named as parameters, not JSON pointers."""
    errors = []
    malformed = False
    for e in exc.errors():
        where, pointer = _pointer(e.get("loc", ()))
        if e.get("type") == "json_invalid":
            malformed = True
            ctx = e.get("ctx") or {}
            errors.append({"detail": f"the body is not valid JSON: {ctx.get('error', e.get('msg'))}",
                           "pointer": "", "position": e.get("loc", [None, None])[-1]})
            continue
        item: dict[str, Any] = {"detail": e.get("msg", "invalid value")}
        if where == "body" and form:
            item["parameter"] = pointer.lstrip("/").split("/", 1)[0] or "body"
            item["in"] = "form"
        elif where == "body":
            item["pointer"] = pointer
        else:
            item["parameter"] = pointer.lstrip("/") or where
            item["in"] = where
        errors.append(item)
    merged: dict[tuple[Any, ...], dict[str, Any]] = {}  # one entry per place (a union's members fail together)
    for item in errors:
        key = (item.get("pointer"), item.get("parameter"), item.get("in"))
        if key in merged and "position" not in item:
            if item["detail"] not in merged[key]["detail"]:
                merged[key]["detail"] += "; or " + item["detail"]
        else:
            merged[key] = item
    errors = list(merged.values())
    return ("malformed-request" if malformed else "invalid-request"), errors


def install_handlers(app: FastAPI) -> None:
    """Register the exception handlers that turn every error into a problem response."""

    @app.exception_handler(core.InputError)
    async def _core(request: Request, exc: core.InputError) -> Response:
        errors = json_errors(exc)
        body = problem_body(exc, summary(exc, errors), errors)
        body["instance"] = request.url.path
        return problem_response(body)

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> Response:
        return problem_response(_body(exc.type, exc.detail, request, exc.errors, **exc.extra), headers=exc.headers)

    @app.exception_handler(ClientDisconnect)
    async def _gone(request: Request, exc: ClientDisconnect) -> Response:
        # The client went away mid-upload: nothing to answer, nothing broken; one line in the log.
        log.info("client disconnected before its request was read: %s %s", request.method, request.url.path)
        return Response(status_code=499)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        form = request.headers.get("content-type", "").lower().startswith("multipart/form-data")
        slug, errors = validation_errors(exc, form=form)
        pt = PROBLEM_TYPES[slug]
        if len(errors) != 1:
            detail = f"{len(errors)} invalid fields"
        elif slug == "invalid-request":
            where = errors[0].get("pointer") or errors[0].get("parameter") or "body"
            detail = f"{where}: {errors[0]['detail']}"
        else:
            detail = errors[0]["detail"]
        return problem_response(_body(pt, detail, request, errors))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        if isinstance(exc.__cause__, ClientDisconnect):  # FastAPI wraps a failed form read in a 400
            return await _gone(request, exc.__cause__)
        slug = {400: "malformed-request", 404: "not-found", 405: "method-not-allowed", 406: "not-acceptable",
                413: "body-too-large", 415: "unsupported-media-type", 422: "invalid-request"}.get(exc.status_code)
        if exc.status_code == 400 and str(exc.detail).startswith(("Too many files", "Too many fields")):
            slug = "body-too-large"  # the form parser's own cap, above the service's: the same kind of refusal
        if slug is None:
            pt = ProblemType("http-error", "HTTP error", exc.status_code, "")
            body = {"type": "about:blank", "title": pt.title, "status": exc.status_code, "detail": str(exc.detail),
                    "instance": request.url.path}
        else:
            body = _body(PROBLEM_TYPES[slug], _routing_detail(request, exc) or str(exc.detail), request)
        return problem_response(body, headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> Response:
        log.exception("internal error on %s %s", request.method, request.url.path)
        return problem_response(_body(PROBLEM_TYPES["internal-error"],
                                      "an unexpected error occurred; it has been logged", request))

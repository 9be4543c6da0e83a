"""The ASGI application (``service.app:app``) and its composition.

Routers are thin: they parse with the models in ``schemas/``, call one hns_core function with
one frozen options value, and answer through ``encoders/``. Every error becomes an RFC 9457
problem (``problems.py``); the body limits are enforced while the body streams in (``limits.py``).
"""

from __future__ import annotations

import asyncio
import gc
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

from . import __version__
from .admission import Admission
from .hosts import HostMiddleware
from .limits import BodyLimitMiddleware
from .observability import instrument, watch_event_loop
from .origins import OriginMiddleware
from .problems import PROBLEM_TYPES, install_handlers
from .routes import dynamics, files, formats, health, model, page, stream
from .runtime import Runtime
from .schemas import FileOptions, InverseDynamicsRequest, Problem, StreamStart
from .settings import Settings
from .supervisor import die_with_supervisor

__all__ = ["create_app", "app"]

DESCRIPTION = """
Inverse dynamics of the head–neck–spine chain (trunk, neck, head) in the sagittal plane,
modelled as a triple inverted pendulum: from three segment-angle trajectories to the
generalized forces F1–F3 (N·m), with the mass matrix M and the stiffness matrix K.

**Conventions.** x forward (the direction the subject faces), y up. θ1 (trunk), θ2 (neck),
θ3 (head) are absolute segment angles from the upward vertical, positive when the segment
tips forward; relative (joint) angles φ1 = θ1, φ2 = θ2 − θ1, φ3 = θ3 − θ2 are accepted.
SI units and radians inside; degrees only where a field says so. F1–F3 are torques, though
the paper calls them forces; the equivalent horizontal forces at the centres of gravity are
in `cg_forces` (N).

**Physics.** The exact equations M(θ) θ̈ + h(θ, θ̇) + G(θ) + S(θ) = F, computed with
Pinocchio's RNEA, or the paper's small-angle model M0 θ̈ + K θ = F, corrected. The printed
paper has errors (the sign of gravity, several matrix terms, row sums instead of a matrix
product): this service implements the corrected derivation; see docs/errata.md.

**Errors** are RFC 9457 `application/problem+json` documents whose `errors` member locates
every fault (a JSON pointer, a query parameter, or a file with line and column).
"""


def _operation_id(route: APIRoute) -> str:
    return route.name


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    runtime = Runtime(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runtime.warm_up()
        # The OpenAPI document, built on first use (/openapi.json, /docs, the router's 404/405 hints), takes
        # ~150 ms of the event loop: built here, before the worker serves, no request stalls the loop for it
        app.openapi()
        # What lives as long as the worker (modules, the app, the default chain) is moved out of
        # the cyclic collector's reach, so the collections each request's allocations trigger do
        # not rescan it: 0.37 -> 0.12 ms of collection per 1000-frame request, measured in-process.
        gc.collect()
        gc.freeze()
        # A thread holding the interpreter lock (a stream's learning step, an analysis's Python parts) hands it
        # back to the event loop after this long instead of CPython's 5 ms, so that live answers do not wait
        # behind it: with 64 streams at 200 Hz on one worker p99 11 -> 6.8 ms (docs/streaming.md).
        sys.setswitchinterval(stream.GIL_SWITCH_INTERVAL_S)
        die_with_supervisor()  # a worker whose supervisor is gone drains and exits
        watch = asyncio.create_task(watch_event_loop())  # hns_event_loop_lag_seconds
        try:
            yield
        finally:
            watch.cancel()
            app.state.streams.close()  # the streams' learning process

    app = FastAPI(title="hns — head–neck–spine inverse dynamics", version=__version__,
                  description=DESCRIPTION, lifespan=lifespan, generate_unique_id_function=_operation_id,
                  openapi_url="/openapi.json", docs_url=None, redoc_url=None)  # /docs: routes/page.py
    app.state.runtime = runtime
    app.state.settings = settings
    app.state.admission = Admission(settings.max_frames_in_flight)
    app.state.streams = stream.Streams()
    install_handlers(app)
    for r in (dynamics.router, files.router, formats.router, model.router, health.router, page.router,
              stream.router):
        app.include_router(r)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes,
                       max_bytes_in_flight=settings.max_body_bytes_in_flight, timeout_s=settings.body_timeout_seconds)
    if settings.origins:  # CORS answers for the allowed origins (their preflights, their reads)
        app.add_middleware(CORSMiddleware, allow_origins=list(settings.origins), allow_methods=["GET", "POST"],
                           allow_headers=["content-type", "accept", "x-request-id"],
                           expose_headers=["server-timing", "hns-files-failed"])
    app.add_middleware(OriginMiddleware, allowed=settings.origins)
    # outermost of these: a Host the service does not answer for (DNS rebinding) is refused before anything
    app.add_middleware(HostMiddleware, allowed=settings.hosts, bind_host=settings.host)
    instrument(app, settings)  # GET /metrics; X-Request-ID, JSON access log, metrics around every answer

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description,
                                 routes=app.routes)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            # Models the routes reference by hand: problem documents, bodies parsed by json_body, and the
            # start message of the /v1/stream WebSocket (which OpenAPI cannot describe as an operation).
            for by_hand in (Problem, InverseDynamicsRequest, FileOptions, StreamStart):
                doc = by_hand.model_json_schema(ref_template="#/components/schemas/{model}")
                components.update(doc.pop("$defs", {}))
                components[by_hand.__name__] = doc
            components["Problem"]["description"] = "RFC 9457 problem details. `type` is one of: " + ", ".join(
                f"`{t.uri}` ({t.status}: {t.title})" for t in PROBLEM_TYPES.values())
            schema["components"]["schemas"] = dict(sorted(components.items()))
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


app = create_app()

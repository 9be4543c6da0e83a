"""Liveness, readiness and version."""

from __future__ import annotations

import platform

import fastapi
import numpy
import pinocchio
import scipy
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from .. import __version__
from ..schemas import Health, Version

router = APIRouter(tags=["health"])


@router.get("/livez", operation_id="livez", response_model=Health, summary="The process is alive")
def livez() -> Health:
    return Health(status="ok")


@router.get("/readyz", operation_id="readyz", response_model=Health, summary="The model is built and warmed",
            responses={503: {"model": Health, "description": "Still starting: the default model is being built"}})
def readyz(request: Request) -> JSONResponse:
    ready = request.app.state.runtime.ready
    return JSONResponse({"status": "ready" if ready else "starting"}, status_code=200 if ready else 503)


@router.get("/version", operation_id="version", response_model=Version, summary="Versions of hns and its engines")
def version() -> Version:
    return Version(name="hns", version=__version__, python=platform.python_version(),
                   pinocchio=pinocchio.__version__, numpy=numpy.__version__, scipy=scipy.__version__,
                   fastapi=fastapi.__version__)



"""GET /livez, /readyz, /version."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel

from .results import out_field

__all__ = ["Version", "Health"]


class Version(BaseModel):
    name: str = out_field("The service", "hns")
    version: str = out_field("hns version", "0.1.0")
    python: str = out_field("Python version", "3.11.7")
    pinocchio: str = out_field("Pinocchio (pin) version", "4.1.0")
    numpy: str = out_field("numpy version", "2.4.6")
    scipy: str = out_field("scipy version", "1.17.1")
    fastapi: str = out_field("FastAPI version", "0.168.0")


class Health(BaseModel):
    status: Literal["ok", "ready", "starting"] = out_field("Liveness (ok) or readiness (ready, starting)", "ok")

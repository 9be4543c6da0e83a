"""POST /v1/inverse-dynamics: angle trajectories as JSON in, forces out."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool

from hns_core.pipeline import analyse

from ..deps import json_body, json_body_doc, require_media_type
from ..encoding import JSONBytes
from ..problems import Problem
from ..schemas import InverseDynamicsRequest, InverseDynamicsResult
from ..timing import HEADER, HEADER_DOC, timings_of
from ..translate import processing_from, result_dict, subject_from
from ._docs import JSON_ERRORS

router = APIRouter(prefix="/v1", tags=["inverse dynamics"])


@router.post(
    "/inverse-dynamics", operation_id="inverse_dynamics", response_model=InverseDynamicsResult,
    responses={200: {"headers": HEADER_DOC}, **JSON_ERRORS}, dependencies=[require_media_type("application/json")],
    openapi_extra=json_body_doc(InverseDynamicsRequest),
    summary="Generalized forces F1–F3 (with M, K, joint moments, parts, CG forces) from angle trajectories",
)
async def inverse_dynamics(
    body: Annotated[InverseDynamicsRequest, json_body(InverseDynamicsRequest)], request: Request
) -> JSONBytes:
    return await run_in_threadpool(_inverse_dynamics, body, request)


def _inverse_dynamics(body: InverseDynamicsRequest, request: Request) -> JSONBytes:
    settings = request.app.state.settings
    if len(body.time) > settings.max_frames:
        raise Problem("body-too-large", f"{len(body.time)} frames; the limit is {settings.max_frames}",
                      errors=[{"detail": "too many frames", "pointer": "/time"}])
    request.state.frames = len(body.time)  # counted by service/observability.py (metrics, access log)
    chain = request.app.state.runtime.chain(subject_from(body.subject))
    analysis = analyse(
        body.time, body.theta1, body.theta2, body.theta3, chain=chain,
        angle_unit=body.angle_unit, convention=body.convention, processing=processing_from(body.processing),
        model=body.model, mass_matrix=body.include_mass_matrix, cg_margin_deg=body.cg_margin_deg,
        theta_dot=(body.theta1_dot, body.theta2_dot, body.theta3_dot),
        theta_ddot=(body.theta1_ddot, body.theta2_ddot, body.theta3_ddot),
        threads=settings.rnea_threads,
    )
    timings = timings_of(request)
    timings.merge(analysis.timings)
    with timings.stage("encode"):
        response = JSONBytes(result_dict(analysis, body.omit))
    response.headers[HEADER] = timings.header()
    return response

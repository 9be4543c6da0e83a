"""The model of a subject: resolved parameters, M0, K and stability; and its URDF."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from hns_core.chain import to_urdf
from hns_core.stability import upright_stability

from .. import __version__
from ..encoding import JSONBytes
from ..schemas import ModelRequest, ModelResponse, SegmentIn, SubjectIn
from ..translate import MATRIX_UNITS, stability_dict, subject_dict, subject_from, subject_from_query
from ._docs import JSON_ERRORS, QUERY_ERRORS

router = APIRouter(prefix="/v1/model", tags=["model"])


@router.post("", operation_id="model", response_model=ModelResponse, responses=JSON_ERRORS,
             summary="Resolve a subject: parameters, M0, K (= K_g + K_s) and the stability of upright")
def model(body: ModelRequest, request: Request) -> JSONBytes:
    subject = subject_from(body.subject)
    chain = request.app.state.runtime.chain(subject)
    return JSONBytes({
        "subject": subject_dict(subject),
        "M0": chain.M0, "K": chain.K, "K_g": chain.K_g, "K_s": chain.K_s,
        "stability": stability_dict(upright_stability(subject)),
        "units": {**MATRIX_UNITS, "stability.modes.eigenvalue": "1/s²", "stability.modes.frequency_hz": "Hz",
                  "stability.modes.growth_rate": "1/s", "stability.critical_common_stiffness": "N/m",
                  "stability.stiffness_eigenvalues": "N·m/rad"},
        "hns_version": __version__,
    })


def _q(description: str, *, ge: float | None = None, gt: float | None = None) -> object:
    return Query(description=description, ge=ge, gt=gt, allow_inf_nan=False)


@router.get("/urdf", operation_id="model_urdf", summary="The subject's chain as a URDF document",
            response_class=Response, responses={
                200: {"content": {"application/xml": {"schema": {"type": "string"}}},
                      "description": "URDF (XML). x forward, z up, joints about +y; load with gravity (0, 0, −g)."},
                **QUERY_ERRORS})
def model_urdf(
    height: Annotated[float | None, _q("Body height, m (default 1.75)", gt=0)] = None,
    mass: Annotated[float | None, _q("Body mass, kg (default 75)", gt=0)] = None,
    gravity: Annotated[float | None, _q("m/s² (default 9.81)", ge=0)] = None,
    stiffness: Annotated[list[float] | None, Query(description="k1, k2, k3 in N/m: give the parameter three "
                                                   "times (?stiffness=1000&stiffness=1000&stiffness=500)",
                                                   min_length=3, max_length=3)] = None,
    trunk_length: Annotated[float | None, _q("m", gt=0)] = None,
    trunk_mass: Annotated[float | None, _q("kg", gt=0)] = None,
    trunk_com: Annotated[float | None, _q("CG from the proximal joint, m", gt=0)] = None,
    trunk_inertia: Annotated[float | None, _q("About the CG, kg·m²", ge=0)] = None,
    neck_length: Annotated[float | None, _q("m", gt=0)] = None,
    neck_mass: Annotated[float | None, _q("kg", gt=0)] = None,
    neck_com: Annotated[float | None, _q("CG from the proximal joint, m", gt=0)] = None,
    neck_inertia: Annotated[float | None, _q("About the CG, kg·m²", ge=0)] = None,
    head_length: Annotated[float | None, _q("m", gt=0)] = None,
    head_mass: Annotated[float | None, _q("kg", gt=0)] = None,
    head_com: Annotated[float | None, _q("CG from the proximal joint, m", gt=0)] = None,
    head_inertia: Annotated[float | None, _q("About the CG, kg·m²", ge=0)] = None,
) -> Response:
    given = locals()
    segments = {name: SegmentIn(**{f: given[f"{name}_{f}"] for f in ("length", "mass", "com", "inertia")})
                for name in ("trunk", "neck", "head")}
    spec = SubjectIn.model_construct(height=height, mass=mass, gravity=gravity, stiffness=stiffness, **segments)
    subject = subject_from_query(spec)
    return Response(to_urdf(subject), media_type="application/xml",
                    headers={"Content-Disposition": 'inline; filename="hns_subject.urdf"'})

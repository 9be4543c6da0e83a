"""The model of a subject: resolved parameters, M0, K and stability; and its URDF."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from hns_core.chain import to_urdf
from hns_core.stability import upright_stability
from hns_core.subject import LIMITS

from .. import __version__
from ..encoding import JSONBytes
from ..schemas import ModelRequest, ModelResponse, SegmentIn, SubjectIn
from ..translate import MATRIX_UNITS, stability_dict, subject_from, subject_from_query
from ._docs import JSON_ERRORS, QUERY_ERRORS

router = APIRouter(prefix="/v1/model", tags=["model"])


@router.post("", operation_id="model", response_model=ModelResponse, responses=JSON_ERRORS,
             summary="Resolve a subject: parameters, M0, K (= K_g + K_s) and the stability of upright")
def model(body: ModelRequest, request: Request) -> JSONBytes:
    subject = subject_from(body.subject)
    chain = request.app.state.runtime.chain(subject)
    return JSONBytes({
        "subject": subject.as_dict(),
        "M0": chain.M0, "K": chain.K, "K_g": chain.K_g, "K_s": chain.K_s,
        "stability": stability_dict(upright_stability(subject)),
        "units": {**MATRIX_UNITS, "stability.modes.eigenvalue": "1/s²", "stability.modes.frequency_hz": "Hz",
                  "stability.modes.growth_rate": "1/s", "stability.critical_common_stiffness": "N/m",
                  "stability.stiffness_eigenvalues": "N·m/rad"},
        "hns_version": __version__,
    })


def _q(description: str, kind: str) -> object:
    lim = LIMITS[kind]
    low = {"ge": lim.low} if lim.low_inclusive else {"gt": lim.low}
    return Query(description=f"{description}, {lim.unit}", le=lim.high, allow_inf_nan=False, **low)


@router.get("/urdf", operation_id="model_urdf", summary="The subject's chain as a URDF document",
            response_class=Response, responses={
                200: {"content": {"application/xml": {"schema": {"type": "string"}}},
                      "description": "URDF (XML). x forward, z up, joints about +y; load with gravity (0, 0, −g)."},
                **QUERY_ERRORS})
def model_urdf(
    height: Annotated[float | None, _q("Body height (default 1.75 m)", "height")] = None,
    mass: Annotated[float | None, _q("Body mass (default 75 kg)", "mass")] = None,
    gravity: Annotated[float | None, _q("Gravitational acceleration (default 9.81 m/s²)", "gravity")] = None,
    stiffness: Annotated[list[float] | None, Query(description="k1, k2, k3 in N/m: give the parameter three "
                                                   "times (?stiffness=1000&stiffness=1000&stiffness=500)",
                                                   min_length=3, max_length=3)] = None,
    trunk_length: Annotated[float | None, _q("Trunk length", "length")] = None,
    trunk_mass: Annotated[float | None, _q("Trunk mass", "segment_mass")] = None,
    trunk_com: Annotated[float | None, _q("Trunk CG distance from its proximal joint", "com")] = None,
    trunk_inertia: Annotated[float | None, _q("Trunk inertia about its CG", "inertia")] = None,
    neck_length: Annotated[float | None, _q("Neck length", "length")] = None,
    neck_mass: Annotated[float | None, _q("Neck mass", "segment_mass")] = None,
    neck_com: Annotated[float | None, _q("Neck CG distance from its proximal joint", "com")] = None,
    neck_inertia: Annotated[float | None, _q("Neck inertia about its CG", "inertia")] = None,
    head_length: Annotated[float | None, _q("Head length", "length")] = None,
    head_mass: Annotated[float | None, _q("Head mass", "segment_mass")] = None,
    head_com: Annotated[float | None, _q("Head CG distance from its proximal joint", "com")] = None,
    head_inertia: Annotated[float | None, _q("Head inertia about its CG", "inertia")] = None,
) -> Response:
    given = locals()
    segments = {name: SegmentIn(**{f: given[f"{name}_{f}"] for f in ("length", "mass", "com", "inertia")})
                for name in ("trunk", "neck", "head")}
    spec = SubjectIn.model_construct(height=height, mass=mass, gravity=gravity, stiffness=stiffness, **segments)
    subject = subject_from_query(spec)
    return Response(to_urdf(subject), media_type="application/xml",
                    headers={"Content-Disposition": 'inline; filename="hns_subject.urdf"'})

"""The model of a subject: resolved parameters, M0, K and stability; and its URDF."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from hns_core.chain import to_urdf
from hns_core.errors import InputError
from hns_core.results import MATRIX_UNITS
from hns_core.stability import Stability, upright_stability
from hns_core.subject import LIMITS, SEGMENT_NAMES, Subject

from .. import __version__
from ..encoders import JSONBytes
from ..problems import Problem
from ..schemas import ModelRequest, ModelResponse
from ._docs import JSON_ERRORS, QUERY_ERRORS

router = APIRouter(prefix="/v1/model", tags=["model"])


@router.post("", operation_id="model", response_model=ModelResponse, responses=JSON_ERRORS,
             summary="Resolve a subject: parameters, M0, K (= K_g + K_s) and the stability of upright")
def model(body: ModelRequest, request: Request) -> JSONBytes:
    subject = Subject.create(**body.subject.given(), at=("subject",))
    chain = request.app.state.runtime.chain(subject)
    return JSONBytes({
        "subject": subject.as_dict(),
        "M0": chain.M0, "K": chain.K, "K_g": chain.K_g, "K_s": chain.K_s,
        "stability": _stability(upright_stability(subject, at=("subject",))),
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
    values: dict[str, Any] = {k: v for k, v in (("height", height), ("mass", mass), ("gravity", gravity),
                                                 ("stiffness", stiffness)) if v is not None}
    for name in SEGMENT_NAMES:
        seg = {f: given[f"{name}_{f}"] for f in ("length", "mass", "com", "inertia")
               if given[f"{name}_{f}"] is not None}
        if seg:
            values[name] = seg
    try:
        subject = Subject.create(**values)
    except InputError as e:  # a fault at ("trunk", "mass") is the query parameter trunk_mass
        errors = [{"detail": f.detail, "parameter": "_".join(str(p) for p in f.path[:2] if not isinstance(p, int)),
                   "in": "query", **({"expected": f.expected} if f.expected else {})} for f in e.faults]
        raise Problem("invalid-subject", str(e.detail), errors=errors) from None
    return Response(to_urdf(subject), media_type="application/xml",
                    headers={"Content-Disposition": 'inline; filename="hns_subject.urdf"'})


def _stability(st: Stability) -> dict[str, Any]:
    return {
        "stable": st.stable,
        "modes": [{"kind": m.kind, "eigenvalue": m.eigenvalue, "frequency_hz": m.frequency_hz,
                   "growth_rate": m.growth_rate, "shape": list(m.shape)} for m in st.modes],
        "stiffness_eigenvalues": list(st.stiffness_eigenvalues),
        "critical_common_stiffness": st.critical_common_stiffness,
        "critical_scale": st.critical_scale,
    }

"""POST /v1/model and GET /v1/model/urdf: the subject's model and the stability of upright."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from .common import Matrix3, StrictModel, SubjectIn
from .results import K_EXAMPLE, M3_EXAMPLE, SUBJECT_EXAMPLE, SubjectOut, out_field

__all__ = ["ModelRequest", "ModeOut", "StabilityOut", "ModelResponse"]


class ModelRequest(StrictModel):
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject; defaults for every field.",
                               examples=[{"height": 1.75, "mass": 75.0}])


class ModeOut(BaseModel):
    kind: Literal["oscillatory", "divergent", "neutral"] = out_field("How the mode moves", "divergent")
    eigenvalue: float = out_field("λ of K v = λ M0 v, 1/s²", -518.3)
    frequency_hz: float | None = out_field("Natural frequency of an oscillatory mode, Hz", None)
    growth_rate: float | None = out_field("e-folding rate of a divergent mode, 1/s", 22.8)
    shape: list[float] = out_field("(θ1, θ2, θ3) amplitudes, largest = +1 (no unit)", [-0.02, 1.0, -0.58])


class StabilityOut(BaseModel):
    stable: bool = out_field("Upright is passively stable (K positive definite)", False)
    modes: list[ModeOut] = out_field("The three modes, most unstable first",
                              [{"kind": "divergent", "eigenvalue": -518.3, "frequency_hz": None,
                                "growth_rate": 22.8, "shape": [-0.02, 1.0, -0.58]}])
    stiffness_eigenvalues: list[float] = out_field("Eigenvalues of K, N·m/rad", [-122.18, -5.52, -4.92])
    critical_common_stiffness: float | None = out_field("Upright is stable for k1 = k2 = k3 above this, N/m; null "
                                                 "without gravity, or when springs cannot hold some "
                                                 "direction (a segment with its CG at its joint)", 8292.2)
    critical_scale: float | None = out_field("Scaling the given stiffnesses by more than this stabilises upright (no "
                                      "unit); null when some k is zero", None)


class ModelResponse(BaseModel):
    subject: SubjectOut = out_field("The subject, every value resolved", SUBJECT_EXAMPLE)
    M0: Matrix3 = out_field("Mass matrix at upright, kg·m²", M3_EXAMPLE)
    K: Matrix3 = out_field("Stiffness at upright, N·m/rad", K_EXAMPLE)
    K_g: Matrix3 = out_field("Gravity part of K, N·m/rad", K_EXAMPLE)
    K_s: Matrix3 = out_field("Spring part of K, N·m/rad", [[0.0] * 3] * 3)
    stability: StabilityOut = out_field("Eigen-analysis of (M0, K)", {"stable": False})
    units: dict[str, str] = out_field("Unit of every numeric field", {"M0": "kg·m²", "K": "N·m/rad"})
    hns_version: str = out_field("Version of hns", "0.1.0")

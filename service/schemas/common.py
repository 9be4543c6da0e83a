"""What every request model shares: the strict base, models built from the core's option fields,
the subject, and the settings common to the JSON and the file endpoints.

Defaults, ranges, units and descriptions are not written here: :func:`fields_from` reads them
from the core's declarations (:mod:`hns_core.fields`), so a cap or a default exists once, and the
core checks the same declarations when it builds its options.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from hns_core import subject
from hns_core.analysis import AnalysisOptions
from hns_core.fields import Meta, described_fields
from hns_core.kinematics import ProcessingSpec

__all__ = ["StrictModel", "fields_from", "options_model", "model_for", "SegmentIn", "SubjectIn", "SegmentSdIn",
           "SubjectSdIn", "ProcessingIn",
           "SharedOptions", "Matrix3"]


class StrictModel(BaseModel):
    """Request models: unknown fields, NaN and infinities refused; no type coercion."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


#: The request model of each group of options (a segment's overrides), by the core's class.
_MODELS: dict[type, type[BaseModel]] = {}


def model_for(cls: type) -> type[BaseModel]:
    """The request model built for the core's options class ``cls`` by :func:`options_model`."""
    return _MODELS[cls]


def _annotation(meta: Meta) -> Any:
    """The pydantic type of a described field."""
    bounds = {k: getattr(meta, k) for k in ("gt", "ge", "lt", "le") if getattr(meta, k) is not None}
    t: Any
    if meta.is_group:
        t = model_for(meta.kind)
    elif meta.kind is tuple:
        t = Annotated[list[Annotated[float, Field(allow_inf_nan=False, **bounds)]],
                      Field(min_length=meta.length, max_length=meta.length)]
    elif meta.kind is bool:
        t = bool
    elif meta.kind is list:
        t = list[Literal[meta.allowed]]  # type: ignore[valid-type]
    elif meta.allowed is not None:
        t = Literal[meta.allowed]  # type: ignore[valid-type]
    elif meta.kind is int:
        t = Annotated[int, Field(**bounds)]
    elif meta.kind is float:
        t = Annotated[float, Field(allow_inf_nan=False, **bounds)]
    else:
        t = meta.kind
    if meta.words:
        t = t | Literal[meta.words]  # type: ignore[operator, valid-type]
    if meta.nullable:
        t = t | None
    return t


def fields_from(cls: type, *, only: tuple[str, ...] | None = None, optional: bool = False) -> dict[str, Any]:
    """pydantic field definitions for the described fields of a core options class: type, default,
    description (with the unit) and example, all from the declarations. ``optional``: every field
    defaults to None (left out = not given), as for the entries of ``per_file``. A field's label is
    its title, its unit is ``x-unit``; an option only one method reads (``cls.applies_when(name)``,
    as for :class:`ProcessingSpec`) says so: ``"x-applies-when": {"filter": "butterworth"}``."""
    applies_when = getattr(cls, "applies_when", lambda name: None)
    out: dict[str, Any] = {}
    for name, (default, meta) in described_fields(cls).items():
        if only is not None and name not in only:
            continue
        ann = _annotation(meta)
        if isinstance(default, tuple):
            default = list(default)
        elif isinstance(default, str):
            default = str(default)  # the plain word (the core's DefaultWord marks it as not given)
        if optional:
            ann, default = ann | None, None
        kw: dict[str, Any] = {"description": meta.description}
        if meta.label is not None:
            kw["title"] = meta.label
        if meta.example is not None:
            kw["examples"] = [meta.example]
        extra = {"x-unit": meta.unit} if meta.unit else {}
        when = applies_when(name)
        if when is not None:
            extra["x-applies-when"] = when
        if extra:
            kw["json_schema_extra"] = extra
        out[name] = (ann, Field(default, **kw)) if not isinstance(default, list) else \
            (ann, Field(default_factory=lambda d=default: list(d), **kw))
    return out


def options_model(name: str, cls: type, doc: str, base: type[BaseModel] = StrictModel) -> type[BaseModel]:
    """The request model of a core options class: one field per described field (:func:`fields_from`);
    kept for the groups that name ``cls`` (:func:`model_for`)."""
    model = create_model(name, __base__=base, __doc__=doc, **fields_from(cls))
    _MODELS[cls] = model
    return model


# --- subject: the core's declarations (hns_core.subject.SubjectOptions, SegmentOptions) -----------

class _SubjectBase(StrictModel):
    def given(self) -> dict[str, Any]:
        """The values given, as :meth:`hns_core.subject.Subject.create` takes them."""
        return self.model_dump(exclude_none=True)


SegmentIn = options_model("SegmentIn", subject.SegmentOptions, "Overrides for one segment; every field is optional "
                          "and defaults from height and mass.")
SegmentSdIn = options_model("SegmentSdIn", subject.SegmentSdOptions, "Standard deviations of one segment's values "
                            "(the same units as the values); every field optional.")
SubjectSdIn = options_model("SubjectSdIn", subject.SubjectSdOptions, "Standard deviations of the subject's values, "
                            "shaped like the subject, for the answer's uncertainty. A value the request gives is "
                            "taken as measured (sd 0) unless an sd is given here; a default carries the between-"
                            "person spread of its source (ANSUR II, Zatsiorsky–Seluyanov; docs/model.md).")
JointStrengthIn = options_model("JointStrengthIn", subject.JointStrengthOptions, "A joint's maximal voluntary "
                                "isometric moments, N·m; a value left out is the default.")
StrengthIn = options_model("StrengthIn", subject.StrengthOptions, "Maximal voluntary moments per joint, for "
                           "strength_pct; a joint left out has its default (docs/model.md).")
SubjectIn = options_model("SubjectIn", subject.SubjectOptions, "The subject. Every field is optional: the defaults "
                          "are the paper's anthropometry for a 1.75 m, 75 kg subject without springs.", _SubjectBase)


# --- processing, and the settings shared by the JSON and file endpoints --------------------------

ProcessingIn = create_model(
    "ProcessingIn", __base__=StrictModel, __doc__=(
        "How angles become angular velocities and accelerations. Leave out a field to get its default (shown "
        "here); the answer's `processing` echoes every value used and what was resolved from the data (sample "
        "rate, cutoffs, smoothing, edge frames). See docs/processing.md."),
    **fields_from(ProcessingSpec))

_SHARED = ("angle_unit", "convention", "model", "include_mass_matrix", "omit", "cg_margin_deg", "normalise", "theta_sd",
           "theta_dot_sd", "theta_ddot_sd")


class _SharedBase(StrictModel):
    subject: SubjectIn = Field(default_factory=SubjectIn, description="The subject (SI units); defaults for "
                               "every field.", examples=[{"height": 1.75, "mass": 75.0}])
    processing: ProcessingIn = Field(default_factory=ProcessingIn,  # type: ignore[valid-type]
                                     description="Filtering and differentiation; defaults are echoed.",
                                     examples=[{"filter": "whittaker", "derivative": "central"}])

    def core_values(self) -> dict[str, Any]:
        """The values given, by the names of :meth:`hns_core.analysis.AnalysisOptions.create`."""
        scalars = {k: v for k, v in self.model_dump(include=set(_SHARED), exclude_unset=True).items()}
        return {"subject": self.subject.given(), "processing": self.processing.model_dump(exclude_unset=True),
                **scalars}


SharedOptions = create_model("SharedOptions", __base__=_SharedBase,
                             __doc__="Options shared by the JSON and the file endpoints.",
                             **fields_from(AnalysisOptions, only=_SHARED))

Matrix3 = Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                    Field(min_length=3, max_length=3)]

"""The messages of /v1/stream (a WebSocket): the start message a client sends first, and its frames.

The start message carries the JSON endpoint's options at the top level, as in its body
(``subject``, ``processing``, ``model``, ``angle_unit``, ``convention``, ``include_mass_matrix``,
``omit``, ``cg_margin_deg``), with the stream's own: ``sample_rate_hz`` (required), ``lag_s``,
``warmup_s`` and ``base_motion``. Their defaults, ranges and descriptions are the core's
(:mod:`hns_core.streaming`, :mod:`hns_core.analysis`); docs/streaming.md has the whole protocol.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import ConfigDict, Field, create_model

from hns_core.kinematics.spec import MAX_SAMPLE_RATE_HZ
from hns_core.streaming import BASE_MOTIONS, DEFAULT_LAG_S, HONOURED_PROCESSING, MAX_LAG_S, MAX_WARMUP_S, WARMUP_S

from .common import SharedOptions

__all__ = ["StreamStart"]


class _StartBase(SharedOptions):  # type: ignore[misc, valid-type]
    # the processing fields a stream honours (the others are refused with the field named), for clients and the
    # page's live view to read rather than copy
    model_config = ConfigDict(json_schema_extra={"x-honoured-processing": list(HONOURED_PROCESSING)})

    def stream_values(self) -> dict[str, Any]:
        """The stream's own fields, by the names of :meth:`hns_core.streaming.StreamConfig.create`."""
        return {"sample_rate_hz": self.sample_rate_hz, "lag_s": self.lag_s, "warmup_s": self.warmup_s,
                "base_motion": self.base_motion}


StreamStart = create_model(
    "StreamStart", __base__=_StartBase,
    __doc__="The first message of a /v1/stream WebSocket: what the frames are and how to answer them.",
    type=(Literal["start"], Field(description="\"start\".", examples=["start"])),
    sample_rate_hz=(float, Field(gt=0, le=MAX_SAMPLE_RATE_HZ, allow_inf_nan=False, description="The rate the frames "
                                 "are sampled at, Hz: frames lie on t₀ + k / sample_rate_hz (a stream is not "
                                 "resampled).", examples=[200.0])),
    lag_s=(float, Field(DEFAULT_LAG_S, ge=0, le=MAX_LAG_S, allow_inf_nan=False, description="How far behind the "
                        "newest frame the answers are, s: frame t is answered when frame t + lag_s has arrived. "
                        "At least 2 frames; longer is more accurate (docs/streaming.md, accuracy against the lag).",
                        examples=[0.1])),
    warmup_s=(float, Field(WARMUP_S, ge=0, le=MAX_WARMUP_S, allow_inf_nan=False, description="Seconds of frames "
                           "kept before the smoothing is first chosen from them; the first answers come then.",
                           examples=[2.0])),
    base_motion=(Literal[BASE_MOTIONS], Field("fixed", description="\"fixed\": frames are (t, θ1, θ2, θ3); "
                                              "\"channels\": (t, θ1, θ2, θ3, base x, base y), the base of the trunk "
                                              "in the lab in m, smoothed and differentiated like the angles.",
                                              examples=["fixed"])),
)

"""The processing spec: every choice of the time base, filter and derivative, with its default.

Each field is declared once with :func:`hns_core.fields.option` (default, range, unit,
description); the service builds its request model from the same declarations.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from ..errors import ProcessingError
from ..fields import option, validate
from .methods import DERIVATIVES, FILTERS, describe, owner

__all__ = ["ProcessingSpec", "RESAMPLE", "INTERPOLATIONS", "MAX_SAMPLE_RATE_HZ", "MIN_SAMPLE_RATE_HZ", "MAX_GAP_S"]

RESAMPLE = ("auto", "never", "always")
INTERPOLATIONS = ("cubic", "linear", "pchip")

#: The fastest output grid accepted: above every motion-capture and inertial sensor rate in use
#: (mocap 100–2000 Hz, IMUs up to a few kHz), far below a rate that would turn a short clip into
#: millions of frames. The frame budget (HNS_MAX_FRAMES in the service) is checked on top of it.
MAX_SAMPLE_RATE_HZ = 100_000.0
#: The slowest output grid accepted: slower sampling cannot describe a head–neck movement.
MIN_SAMPLE_RATE_HZ = 0.01
#: The longest gap that may be interpolated: a head–neck movement is not recoverable across more.
MAX_GAP_S = 10.0


@dataclass(frozen=True, kw_only=True)
class ProcessingSpec:
    """Every processing choice, with its default. Parameters are stored as given; what is
    resolved from the data (sample rate, cutoffs chosen by "auto", λ chosen by GCV, edge
    frames) is reported in :attr:`hns_core.kinematics.Kinematics.applied`, never written back here.

    The fields, by stage (each field's own description, unit and range are in its declaration):

    * time base: ``sample_rate_hz``, ``snap_tolerance_s``, ``resample``, ``interpolation``,
      ``max_gap_s``;
    * filter: ``filter`` and the options of each filter (its record in :data:`~.methods.FILTERS`
      names them);
    * derivatives: ``derivative`` and the options of each method (:data:`~.methods.DERIVATIVES`);
    * edges and automatic choices: ``edge_s``, ``auto_max_frames``.

    Times that lie on a uniform grid within their rounding (Kinovea writes integer
    milliseconds, so 30 fps steps alternate 33/34 ms) are *snapped* to the grid: the values were
    sampled on it and only the stamps were rounded. The Whittaker smoother of order m is the
    discrete counterpart of a smoothing spline of degree 2m − 1 (2 cubic, 3 quintic, 4 septic).
    """

    sample_rate_hz: float | str = option(
        "auto", doc="Output sample rate in Hz, or \"auto\": detected from the times (a least-squares fit to a "
        "uniform grid, quoted to the precision the times allow).", unit="Hz", ge=MIN_SAMPLE_RATE_HZ,
        le=MAX_SAMPLE_RATE_HZ,
        auto="auto", example="auto")
    snap_tolerance_s: float | str = option(
        "auto", doc="How far a time (s) may lie from a uniform grid and still be snapped to it (Kinovea rounds "
        "times to 1 ms); \"auto\": 1.2 × half the resolution the times are written with, at most 0.4 frame.",
        unit="s", ge=0, le=1.0, auto="auto", example="auto")
    resample: str = option(
        "auto", doc="\"auto\": snap times that fit a uniform grid, resample others; \"never\": refuse non-uniform "
        "times; \"always\": interpolate onto the grid.", kind=str, choices=RESAMPLE, example="auto")
    interpolation: str = option(
        "cubic", doc="How gaps are filled and times resampled: cubic spline (not-a-knot), pchip or linear.",
        kind=str, choices=INTERPOLATIONS, example="cubic")
    max_gap_s: float = option(
        0.1, doc="Longest run of missing samples that is interpolated, in s; longer gaps are refused with their "
        "location.", unit="s", ge=0, le=MAX_GAP_S, example=0.1)
    filter: str = option(
        FILTERS[0].name, doc=lambda: f"Smoothing before differentiation: {describe(FILTERS)}.", kind=str,
        choices=FILTERS.names, example=FILTERS[0].name)
    cutoff_hz: float | str = option(
        "auto", doc="Butterworth cutoff of the whole zero-lag filter in Hz (below Nyquist, at least 1e-4 of the "
        "sample rate), or \"auto\": by residual analysis, per angle.", unit="Hz", gt=0, le=MAX_SAMPLE_RATE_HZ / 2,
        auto="auto", example="auto")
    filter_order: int = option(
        2, doc="Butterworth order of each pass (run forward and backward, so the overall order is twice this).",
        kind=int, ge=1, le=8, example=2)
    winter_correction: bool = option(
        True, doc="Design each Butterworth pass so that the two passes together have their −3 dB point at "
        "cutoff_hz (Winter).", kind=bool, example=True)
    pad_s: float | str = option(
        "auto", doc="Odd-reflection padding at each end before Butterworth filtering, s; \"auto\": two periods of "
        "the cutoff, at most the clip's length.", unit="s", ge=0, le=3600.0, auto="auto", example="auto")
    whittaker_order: int | str = option(
        "auto", doc="Order m of the difference the Whittaker smoother penalises (2 cubic, 3 quintic, 4 septic "
        "spline equivalent); \"auto\": 4, and 3 for an angle whose λ search at order 4 ends at its floor, which "
        "float64 accuracy sets (6.8 Hz at 1000 Hz, 3.4 Hz at 500 Hz; order 3 reaches 0.002 × the sample rate); on a "
        "clip of 6 to 9 frames (order m needs 2m + 2), the highest order it holds.",
        kind=int, choices=(2, 3, 4), auto="auto", example="auto")
    whittaker_lambda: float | str = option(
        "block_cv", doc="Whittaker smoothing λ (dimensionless, per frame), or chosen per angle from the data: "
        "\"block_cv\" (default): the larger λ (more smoothing) of generalized cross-validation's and block "
        "cross-validation's, robust to noise correlated over less than cv_block_s (motion-capture artifacts); "
        "\"gcv\": generalized cross-validation alone, which assumes white noise (right for video tracking noise, "
        "fooled by correlated artifacts at 100 Hz and above). A given λ: at most 1e16 / 4^order (6.25e14 at "
        "order 2, 1.5625e14 at order 3, 3.90625e13 at order 4), beyond which float64 cannot hold the smoother's "
        "system.", gt=0, le=1e15, auto=("block_cv", "gcv"),
        example="block_cv")
    # 0.05 s: longer than the correlation time of motion-capture artifacts (marker noise about 25 ms,
    # wobble decaying in about 60 ms but losing coherence within a few of its own periods, 40–80 ms at
    # 12–25 Hz), short against the period of voluntary head–neck–trunk motion (a 2h + 1 = 0.1 s block is a
    # quarter period at 2.5 Hz).
    cv_block_s: float = option(
        0.05, doc="Half-width (s) of the block of frames block cross-validation leaves out around each predicted "
        "frame: longer than the correlation time of marker noise and soft-tissue wobble, short against the "
        "period of voluntary motion. Rounded down to whole frames, at least 1; 0: leave-one-out. Used with "
        "whittaker_lambda = \"block_cv\" only.", unit="s", ge=0, le=1.0, example=0.05)
    derivative: str = option(
        DERIVATIVES[0].name, doc=lambda: f"How θ̇ and θ̈ are computed from the smoothed angles: {describe(DERIVATIVES)}.",
        kind=str, choices=DERIVATIVES.names, example=DERIVATIVES[0].name)
    central_accuracy: int = option(
        4, doc="Order of accuracy of the central differences (4: 5-point stencils, 2: 3-point).", kind=int,
        choices=(2, 4), example=4)
    savgol_window_s: float = option(
        0.6, doc="Savitzky–Golay window, s (rounded to an odd number of frames).", unit="s", gt=0, le=3600.0,
        example=0.6)
    savgol_polyorder: int = option(
        6, doc="Savitzky–Golay polynomial order.", kind=int, ge=2, le=12, example=6)
    spline_lambda: float | str = option(
        "gcv", doc="Cubic smoothing spline λ (s³, as scipy's make_smoothing_spline), or \"gcv\".", unit="s³",
        gt=0, le=1e12, auto="gcv", example="gcv")
    edge_s: float | str = option(
        "auto", doc="Frames this close to either end (s) are flagged `edge`; \"auto\": the reach of the "
        "smoother's and the stencil's end effects.", unit="s", ge=0, le=3600.0, auto="auto", example="auto")
    auto_max_frames: int = option(
        20000, doc="GCV and residual analysis look at most at this many frames (in 4 evenly spaced windows), "
        "so long recordings stay fast.", kind=int, ge=100, le=10_000_000, example=20000)

    def __post_init__(self) -> None:
        validate(self, ProcessingError, ("processing",), "processing choices")

    @staticmethod
    def applies_when(name: str) -> dict[str, str] | None:
        """``{"filter": "butterworth"}`` for an option only that method reads (``cutoff_hz``), else None:
        from the methods' records (the service marks it in the schema; the page shows the option only then)."""
        found = owner(name)
        return None if found is None else {found[0]: found[1]}

    def as_dict(self) -> dict[str, Any]:
        """Every field as given, JSON-serialisable; ``ProcessingSpec(**spec.as_dict()) == spec``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def changed(self) -> list[str]:
        """The fields set to something other than their default (what the caller chose)."""
        default = _DEFAULT
        return [f.name for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)]


_DEFAULT = ProcessingSpec()

"""Moments and forces relative to body size: what ``AnalysisOptions.normalise`` divides the N·m and N
series by, and the note that says so (the analysis makes the note, the result table divides, for every
answer format: both read it here, from the options' subject alone).

The divisor D is made of the subject's body mass, height and gravity, which may be uncertain themselves
(defaulted, or given with ``subject.sd``): the subject part of the normalised series is that of F/D, D's
own dependence on them included (:attr:`Normalisation.exponents`, used by
:func:`hns_core.uncertainty.estimate`), not F's subject part divided by D."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .subject import Subject

__all__ = ["Normalisation", "normalisation"]


@dataclass(frozen=True)
class Normalisation:
    """Moments and forces relative to body size (``AnalysisOptions.normalise``).

    by:       "mass" or "mass_height".
    moment_divisor, force_divisor: what every N·m and every N column is divided by: the body mass M (kg) for
              "mass"; M·g·h (N·m) and M·g (N) for "mass_height" (body weight × height, body weight).
    moment_unit, force_unit: the units then ("N·m/kg", "N/kg"; "BW·h", "BW": dimensionless).
    moment_tag, force_tag:   what replaces "Nm" and "N" at the end of the tables' column names.
    """

    by: str
    moment_divisor: float
    force_divisor: float
    moment_unit: str
    force_unit: str
    moment_tag: str
    force_tag: str
    mass_kg: float
    height_m: float
    gravity: float

    @property
    def exponents(self) -> dict[str, float]:
        """The moment divisor as a power product of the subject's primaries (names as
        :mod:`hns_core.uncertainty.subject_part` has them): D = M for "mass", M·g·h for "mass_height",
        so ∂ln D/∂p = exponent / p. (The uncertainties are N·m series: only the moment divisor divides one.)"""
        return {"mass": 1.0} if self.by == "mass" else {"mass": 1.0, "gravity": 1.0, "height": 1.0}

    @property
    def note(self) -> str:
        own = ("; the subject part of their uncertainty (and so its total) is that of the normalised series itself: "
               "it accounts for the divisor's own uncertainty (the body mass{} when defaulted or given with "
               "subject.sd), so it is not the N·m subject part divided").format(
                   "" if self.by == "mass" else ", height and gravity")
        if self.by == "mass":
            return (f"normalised by body mass ({self.mass_kg:g} kg): F, the joint moments, the parts of F and their "
                    "uncertainty are in N·m/kg (columns *_Nm_per_kg), the base and CG forces in N/kg (*_N_per_kg); "
                    "strength_pct and M are not normalised" + own)
        return (f"normalised by body weight × height: the moments (F, joint moments, parts of F and their "
                f"uncertainty) are divided by m·g·h = {self.mass_kg:g} kg × {self.gravity:g} m/s² × "
                f"{self.height_m:g} m = {self.moment_divisor:.6g} N·m (dimensionless, BW·h, OpenCap's "
                f"torques_BWht; columns *_BWht), the base and CG forces by m·g = {self.force_divisor:.6g} N (BW; "
                "columns *_BW); strength_pct and M are not normalised" + own)

    def as_dict(self) -> dict[str, Any]:
        return {"by": self.by, "moment_divisor": self.moment_divisor, "moment_unit": self.moment_unit,
                "force_divisor": self.force_divisor, "force_unit": self.force_unit, "mass_kg": self.mass_kg,
                "height_m": self.height_m, "gravity_m_per_s2": self.gravity}


def normalisation(by: str, s: Subject) -> Normalisation | None:
    """The normalisation ``by`` (``AnalysisOptions.normalise``) asks for, None for "none", from the subject
    actually used."""
    if by == "none":
        return None
    if by == "mass":
        return Normalisation("mass", s.mass, s.mass, "N·m/kg", "N/kg", "Nm_per_kg", "N_per_kg", s.mass, s.height,
                             s.gravity)
    weight = s.mass * s.gravity
    return Normalisation("mass_height", weight * s.height, weight, "BW·h", "BW", "BWht", "BW", s.mass, s.height,
                         s.gravity)

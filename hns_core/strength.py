"""Load against strength: each joint moment as a percentage of the maximal voluntary moment in the direction
it acts.

For a joint j with net moment τ_j(t) (N·m, conjugate to the joint angle φ_j: positive tends to flex, i.e.
to tip the segment above forward; :mod:`hns_core.dynamics`), and the subject's maximal voluntary
isometric moments MVC_flex and MVC_ext (both positive, N·m):

    strength_pct_j(t) = 100 · |τ_j(t)| / (MVC_flex if τ_j(t) > 0 else MVC_ext)

so a head held tipped forward, whose extensors hold it (τ < 0), is measured against extension strength.
The joints are the cervicothoracic (C7/T1, the neck on the trunk) and the lumbosacral (L5/S1, the trunk on
the pelvis).

Where the defaults come from (:data:`DEFAULTS`, each value with its sd, sample and reference):

* **neck, men**: Fice, Siegmund & Blouin (2014), *Prediction of three dimensional maximum isometric
  neck strength*, Ann Biomed Eng 42:967-976 (doi:10.1007/s10439-014-1046-0): 9 men, 29 ± 9 years,
  flexion 30 ± 6 N·m, extension 51 ± 11 N·m about the head-neck axis they measured at.
* **neck, women**: the same men's values scaled by the female/male ratios Vasavada, Danaraj & Siegmund
  (2008) measured in 14 pairs matched for height and neck length, *Head and neck anthropometry,
  vertebral geometry and neck strength in height-matched men and women*, J Biomech 41:114-121:
  women 32 % weaker in flexion, 20 % weaker in extension; sds scaled
  alike. So flexion 20.4 ± 4.1, extension 40.8 ± 8.8 N·m. Consistent with the women/men ratios of
  Cagnie et al. (2007), Arch Phys Med Rehabil 88:1441-1445 (doi:10.1016/j.apmr.2007.06.776): 16.6/24.0 =
  0.69 in flexion, 26.5/36.4 = 0.73 in extension.
* **lower back**: Moreno Catalá, Schroll, Laube & Arampatzis (2018), *Muscle strength and neuromuscular
  control in low-back pain: elite athletes versus general population*, Front Neurosci 12:436
  (doi:10.3389/fnins.2018.00436), Table 2: maximal isometric trunk moments of healthy non-athletes of the
  general population (n = 14) normalised to body mass, at 5° of trunk flexion (the posture nearest upright
  of the three measured): flexion 2.06 ± 0.37 N·m/kg, extension 3.86 ± 1.08 N·m/kg. A subject's default is
  these × its body mass (sds alike), the same for both sexes: the table does not give the group's sex mix,
  and per unit of body size men's and women's trunk strengths differ far less than absolute ones (Keller &
  Roy 2002: the sex differences were "markedly reduced" when the moments were normalised by height × body
  weight). The moment is about the study's dynamometer axis, taken here as the lumbosacral joint's; across
  its three postures (−15°, 5°, 30°) the means vary by 4 % in flexion and 14 % in extension.

These are population means of young healthy adults measured isometrically in neutral posture: a value
above 100 % means the moment exceeds what an average subject of that group produces at maximal effort,
not that this subject did; the echo says which values were used and where they came from.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JOINTS", "DIRECTIONS", "SEXES", "Strength", "DEFAULTS", "PER_KG", "REFERENCES", "resolve",
           "percent", "percent_sd", "SD_NOTE"]

#: How strength_pct_sd is made (the analysis's note says it).
SD_NOTE = ("strength_pct_sd is the standard uncertainty of strength_pct to first order: with pct = 100 |τ| / S, "
           "Var = (100/S)² Var(τ) + (100 |τ|/S²)² Var(S), Var(τ) the joint moment's total uncertainty "
           "(joint_moments_sd, in N·m, whatever normalise) and Var(S) the strength's published between-person sd "
           "(0 for a given strength), the two taken as independent (the lower back's default strength is per kg of "
           "body mass, and the moment's subject part moves with the mass too: that shared part is left out)")

JOINTS = ("cervicothoracic", "lumbosacral")
DIRECTIONS = ("flexion", "extension")
SEXES = ("male", "female")

REFERENCES = {
    "fice2014": "Fice JB, Siegmund GP, Blouin JS (2014) Prediction of three dimensional maximum isometric neck "
                "strength. Ann Biomed Eng 42:967-976. doi:10.1007/s10439-014-1046-0",
    "vasavada2008": "Vasavada AN, Danaraj J, Siegmund GP (2008) Head and neck anthropometry, vertebral geometry "
                    "and neck strength in height-matched men and women. J Biomech 41:114-121",
    "cagnie2007": "Cagnie B, Cools A, De Loose V, Cambier D, Danneels L (2007) Differences in isometric neck muscle "
                  "strength between healthy controls and women with chronic neck pain: the use of a reliable "
                  "measurement. Arch Phys Med Rehabil 88:1441-1445. doi:10.1016/j.apmr.2007.06.776",
    "morenocatala2018": "Moreno Catalá M, Schroll A, Laube G, Arampatzis A (2018) Muscle strength and neuromuscular "
                        "control in low-back pain: elite athletes versus general population. Front Neurosci 12:436. "
                        "doi:10.3389/fnins.2018.00436",
    "kellerroy2002": "Keller TS, Roy AL (2002) Posture-dependent isometric trunk extension and flexion strength in "
                     "normal male and female subjects (its abstract: 10 men, 10 women)",
}

_MEN = {"flexion": (30.0, 6.0), "extension": (51.0, 11.0)}
_WOMEN_RATIO = {"flexion": 0.68, "extension": 0.80}  # Vasavada 2008: 32 % and 20 % weaker

#: (joint, sex, direction) -> (mean N·m, sd N·m, how it was obtained, references)
DEFAULTS: dict[tuple[str, str, str], tuple[float, float, str, tuple[str, ...]]] = {
    **{("cervicothoracic", "male", d): (m, s, "measured: 9 men, maximal isometric neck moment", ("fice2014",))
       for d, (m, s) in _MEN.items()},
    **{("cervicothoracic", "female", d): (
        round(m * _WOMEN_RATIO[d], 1), round(s * _WOMEN_RATIO[d], 1),
        f"derived: the men's value × {_WOMEN_RATIO[d]:g}, the female/male ratio in {d} of height-matched pairs "
        "(consistent with Cagnie 2007's ratio)", ("fice2014", "vasavada2008", "cagnie2007"))
       for d, (m, s) in _MEN.items()},
}

#: (joint, direction) -> (mean N·m/kg, sd N·m/kg, how it was obtained, references): defaults for both sexes,
#: × the subject's body mass.
PER_KG: dict[tuple[str, str], tuple[float, float, str, tuple[str, ...]]] = {
    ("lumbosacral", d): (m, s, "measured: 14 healthy non-athletes, maximal isometric trunk moment at 5° of trunk "
                               "flexion, per kg of body mass (the same for both sexes: per unit of body size the "
                               "sexes differ far less than in absolute strength)",
                         ("morenocatala2018", "kellerroy2002"))
    for d, (m, s) in {"flexion": (2.06, 0.37), "extension": (3.86, 1.08)}.items()
}


@dataclass(frozen=True)
class Strength:
    """One joint's maximal voluntary moments (N·m, positive) and where they came from.

    flexion, extension: the moments, or None when unknown (no default, not given).
    sd:     the sd of each default (None for a given value).
    source: for each direction, "given" or how the default was obtained, with its references.
    men_for_unsexed: a default of the men's is used because the subject's sex is not given.
    """

    joint: str
    flexion: float | None
    extension: float | None
    sd: Mapping[str, float | None]
    source: Mapping[str, str]
    men_for_unsexed: bool = False

    @property
    def known(self) -> bool:
        return self.flexion is not None and self.extension is not None

    def as_dict(self) -> dict[str, Any]:
        return {"flexion": self.flexion, "extension": self.extension, "sd": dict(self.sd),
                "source": dict(self.source)}


def resolve(given: Mapping[str, Any] | None, sex: str | None, mass_kg: float) -> dict[str, Strength]:
    """Each joint's strength: the given moments where given, else the default: for ``sex`` (the men's when sex is
    not given, said in the source) or, per kg, × ``mass_kg`` (the subject's body mass). ``given`` is
    ``{joint: {direction: N·m}}`` (values already checked)."""
    out = {}
    who = sex or "male"
    for joint in JOINTS:
        own = dict((given or {}).get(joint) or {})
        values: dict[str, float | None] = {}
        sd: dict[str, float | None] = {}
        source: dict[str, str] = {}
        men = False
        for d in DIRECTIONS:
            if own.get(d) is not None:
                values[d], sd[d], source[d] = float(own[d]), None, "given"
                continue
            if (joint, d) in PER_KG:
                per_kg, s, how, refs = PER_KG[(joint, d)]
                values[d], sd[d] = per_kg * mass_kg, s * mass_kg
                source[d] = (f"default for both sexes: {per_kg:g} ± {s:g} N·m/kg × body mass {mass_kg:g} kg; {how}; "
                             + "; ".join(REFERENCES[r] for r in refs))
                continue
            default = DEFAULTS.get((joint, who, d))
            if default is None:
                values[d], sd[d] = None, None
                source[d] = ("no default (no published value is built in for this joint): give "
                             f"subject.strength.{joint}.{d}")
                continue
            mean, s, how, refs = default
            values[d], sd[d] = mean, s
            men = men or not sex
            unsexed = "" if sex else " (subject.sex not given: the men's value; give subject.sex)"
            source[d] = f"default for {who}s{unsexed}: {how}; " + "; ".join(REFERENCES[r] for r in refs)
        out[joint] = Strength(joint, values["flexion"], values["extension"], sd, source, men)
    return out


def percent(moment: np.ndarray, strength: Strength) -> np.ndarray | None:
    """100 · |τ| / MVC in the direction τ acts (flexion for τ > 0, extension for τ < 0), per frame; None
    when the joint's strength is not known. A moment of exactly 0 is 0 %."""
    if not strength.known:
        return None
    tau = np.asarray(moment, dtype=np.float64)
    assert strength.flexion is not None and strength.extension is not None
    mvc = np.where(tau > 0, strength.flexion, strength.extension)
    return 100.0 * np.abs(tau) / mvc


def percent_sd(moment: np.ndarray, moment_sd: np.ndarray, strength: Strength) -> np.ndarray | None:
    """The standard uncertainty of :func:`percent` per frame, %, to first order: pct = 100 |τ| / S with S the
    strength in the direction τ acts, so Var(pct) = (100/S)² Var(τ) + (100 |τ| / S²)² Var(S), τ's sd
    ``moment_sd`` (N·m) and S's the strength's sd (the default's published sd; 0 for a given value), taken as
    independent (:data:`SD_NOTE`). None when the joint's strength is not known (then :func:`percent` is too)."""
    if not strength.known:
        return None
    tau = np.asarray(moment, dtype=np.float64)
    assert strength.flexion is not None and strength.extension is not None
    flexing = tau > 0
    mvc = np.where(flexing, strength.flexion, strength.extension)
    mvc_sd = np.where(flexing, strength.sd.get("flexion") or 0.0, strength.sd.get("extension") or 0.0)
    return np.hypot(100.0 * np.asarray(moment_sd, dtype=np.float64) / mvc, 100.0 * np.abs(tau) * mvc_sd / (mvc * mvc))

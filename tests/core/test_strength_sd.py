"""strength_pct's standard uncertainty (hns_core.strength.percent_sd, the results table's strength_pct_sd): first
order in the joint moment and the strength, against central differences of strength_pct itself; absent where
strength_pct is absent and when the uncertainty is omitted."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from hns_core import strength
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.results import present_columns, table_columns

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import mocap_signals as ms

JOINTS = {"lumbosacral": 0, "cervicothoracic": 1}


def _analysis(**options):
    _, t, y = ms.recording("brisk", "white", 100.0, 0)
    return analyse(t[:300], y[:300], AnalysisOptions.create(angle_unit="rad", **options))


@pytest.mark.parametrize("subject", [{}, {"sex": "female", "mass": 60.0},
                                     {"strength": {"cervicothoracic": {"flexion": 25.0, "extension": 45.0}}}],
                         ids=["default", "female", "given-neck"])
def test_strength_pct_sd_is_first_order_in_the_moment_and_the_strength(subject) -> None:
    """Var(pct) = Σ (∂pct/∂x)² Var(x) over x = τ (its total sd, joint_moments_sd) and the flexion and extension
    strengths (their published sds; a given one's 0), the derivatives central differences of strength.percent."""
    a = _analysis(subject=subject)
    cols = {c.key: v for c, v in present_columns(a)}
    for joint, j in JOINTS.items():
        st = a.subject.strength[joint]
        tau, sd_tau = a.dynamics.joint_moments[:, j], a.uncertainty.joint_moments[:, j]
        h = 1e-6 * np.abs(tau).max()
        var = ((strength.percent(tau + h, st) - strength.percent(tau - h, st)) / (2 * h) * sd_tau) ** 2
        for d in strength.DIRECTIONS:
            s, sd = getattr(st, d), st.sd[d] or 0.0
            hs = 1e-6 * s
            up, down = (dataclasses.replace(st, **{d: s + hs}), dataclasses.replace(st, **{d: s - hs}))
            var += ((strength.percent(tau, up) - strength.percent(tau, down)) / (2 * hs) * sd) ** 2
        got = cols[("strength_pct_sd", joint)]
        np.testing.assert_allclose(got, np.sqrt(var), rtol=1e-6)
        assert np.all(got > 0)
        if "strength" in subject and joint == "cervicothoracic":  # a given strength: the moment's share alone
            np.testing.assert_allclose(got, 100 * sd_tau / np.where(tau > 0, 25.0, 45.0), rtol=1e-12)
        else:  # the default's between-person spread is most of it
            assert np.median(got / cols[("strength_pct", joint)]) > 0.15


def test_strength_pct_sd_is_where_strength_pct_is_and_the_uncertainty_is_not_omitted() -> None:
    a = _analysis()
    names = [c.name for c, _ in table_columns(a)]
    for joint in JOINTS:
        assert f"strength_pct_{joint}" in names and f"strength_pct_sd_{joint}" in names
    # normalised or not: strength_pct and its sd are ratios of N·m
    b = _analysis(normalise="mass_height")
    cb = {c.key: v for c, v in present_columns(b)}
    ca = {c.key: v for c, v in present_columns(a)}
    np.testing.assert_array_equal(cb[("strength_pct_sd", "lumbosacral")], ca[("strength_pct_sd", "lumbosacral")])
    no_band = _analysis(omit=["uncertainty"])
    keys = [c.key for c, _ in present_columns(no_band, no_band.options.omit)]
    assert ("strength_pct", "lumbosacral") in keys and not any(k[0] == "strength_pct_sd" for k in keys)
    no_moments = _analysis(omit=["joint_moments"])
    keys = [c.key for c, _ in present_columns(no_moments, no_moments.options.omit)]
    assert not any(k[0] in ("strength_pct", "strength_pct_sd") for k in keys)
    # a joint whose strength is unknown has neither
    unknown = dataclasses.replace(a.subject.strength["lumbosacral"], flexion=None)
    subject = dataclasses.replace(a.subject, strength={**a.subject.strength, "lumbosacral": unknown})
    c = {col.key for col, _ in present_columns(dataclasses.replace(a, options=dataclasses.replace(a.options,
                                                                                                 subject=subject)))}
    assert ("strength_pct", "lumbosacral") not in c and ("strength_pct_sd", "lumbosacral") not in c
    assert ("strength_pct_sd", "cervicothoracic") in c
    assert any(n.startswith("strength_pct_sd is the standard uncertainty") for n in a.notes)
    assert not any(n.startswith("strength_pct_sd") for n in no_band.notes)

"""Upright stability: eigenpairs of (M0, K), growth rates, the critical spring stiffness."""

from __future__ import annotations

import numpy as np
import pytest

from hns_core import equations as eq
from hns_core.dynamics import Chain
from hns_core.stability import upright_stability
from hns_core.subject import Subject


def test_modes_are_generalized_eigenpairs() -> None:
    s = Subject.create(stiffness=[1500, 4000, 9000])
    st = upright_stability(s)
    chain = Chain(s)
    for mode in st.modes:
        v = np.array(mode.shape)
        np.testing.assert_allclose(chain.K @ v, mode.eigenvalue * chain.M0 @ v, atol=1e-9 * np.abs(chain.K).max())
        assert max(mode.shape, key=abs) == 1.0
        if mode.kind == "divergent":
            assert mode.growth_rate == pytest.approx(np.sqrt(-mode.eigenvalue))
        else:
            assert mode.frequency_hz == pytest.approx(np.sqrt(mode.eigenvalue) / (2 * np.pi))
    assert [m.eigenvalue for m in st.modes] == sorted(m.eigenvalue for m in st.modes)


def test_gravity_alone_is_unstable_in_every_mode() -> None:
    st = upright_stability(Subject.default())
    assert not st.stable
    assert [m.kind for m in st.modes] == ["divergent"] * 3
    assert all(x < 0 for x in st.stiffness_eigenvalues)
    assert st.critical_scale is None


def test_derivation_numbers_for_1000_N_per_m_springs() -> None:
    # DERIVATION.md: with k = 1000 N/m upright is not stable; the unstable mode is neck against
    # head, θ ≈ (0.04, −1, 0.58), growing at ≈ 19 s⁻¹; a common k > 8216 N/m (m1 = 0.43 M) or
    # 8292 N/m (m1 = 0.497 M) is needed.
    placeholder = upright_stability(Subject.create(trunk={"mass": 0.43 * 75}, stiffness=[1000] * 3))
    recommended = upright_stability(Subject.create(stiffness=[1000] * 3))
    for st, k_crit in ((placeholder, 8216), (recommended, 8292)):
        assert not st.stable
        assert st.critical_common_stiffness == pytest.approx(k_crit, abs=0.5)
        assert st.critical_scale == pytest.approx(k_crit / 1000, abs=5e-4)
        assert [m.kind for m in st.modes] == ["divergent", "oscillatory", "oscillatory"]
    unstable = placeholder.modes[0]
    assert unstable.growth_rate == pytest.approx(19.3, abs=0.05)
    np.testing.assert_allclose(np.abs(unstable.shape), [0.04, 1.0, 0.58], atol=0.005)
    assert unstable.shape[1] * unstable.shape[2] < 0  # neck against head


def test_critical_common_stiffness_is_the_threshold() -> None:
    base = Subject.create(height=1.62, mass=58)
    k = upright_stability(base).critical_common_stiffness
    above = Subject.create(height=1.62, mass=58, stiffness=[k * (1 + 1e-6)] * 3)
    below = Subject.create(height=1.62, mass=58, stiffness=[k * (1 - 1e-6)] * 3)
    assert upright_stability(above).stable and not upright_stability(below).stable
    assert np.linalg.eigvalsh(eq.gravity_stiffness(above) + eq.spring_stiffness(above)).min() > 0


def test_zero_gravity_without_springs_is_neutral() -> None:
    st = upright_stability(Subject.create(gravity=0))
    assert [m.kind for m in st.modes] == ["neutral"] * 3
    assert st.critical_common_stiffness is None and not st.stable


@pytest.mark.parametrize("scale", [1e-300, 1.0, 1e3])
def test_critical_scale_is_the_threshold_for_the_subjects_own_springs(scale) -> None:
    """Scaling the subject's own stiffnesses just past critical_scale stabilises upright, just short
    of it does not, whatever the size of the stiffnesses (the pencil is solved against K_s)."""
    k = np.array([100.0, 200.0, 300.0]) * scale
    st = upright_stability(Subject.create(stiffness=list(k)))
    for factor, stable in ((1.001, True), (0.999, False)):
        s = Subject.create(stiffness=list(k * st.critical_scale * factor))
        assert bool(np.linalg.eigvalsh(eq.gravity_stiffness(s) + eq.spring_stiffness(s))[0] > 0) == stable


def test_vanishing_gravity_gives_a_vanishing_threshold_not_an_error() -> None:
    """A denormal g makes −K_g singular to rounding; the threshold is then ~0, not a LinAlgError."""
    st = upright_stability(Subject.create(gravity=5e-324))
    assert 0 <= st.critical_common_stiffness < 1e-300


def test_a_spring_of_zero_stiffness_to_rounding_has_no_critical_scale() -> None:
    assert upright_stability(Subject.create(stiffness=[1e8, 5e-324, 1e8])).critical_scale is None


def test_a_segment_without_rotational_inertia_is_refused_with_its_pointer() -> None:
    from hns_core.errors import SubjectError

    with pytest.raises(SubjectError) as info:
        upright_stability(Subject.create(head={"com": 5e-324, "inertia": 0.0}))
    assert info.value.fault.path == ("head", "inertia")

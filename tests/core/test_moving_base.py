"""A base that moves: the chain's base accelerates in the lab (gait, running, jumping).

The Pinocchio path (two prismatic joints below the trunk, prescribed accelerations) against an
independent closed form written mass by mass (tests/core/reference_model.py), identities, and
the whole pipeline from sampled base positions.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hns_core import equations as eq
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.chain import T, build_model
from hns_core.dynamics import Chain
from hns_core.errors import TrajectoryError
from hns_core.subject import Subject
from tests.core import reference_model as ref
from tests.core.test_dynamics import SUBJECTS, assert_rel, random_states

RNG = np.random.default_rng(20261216)


@pytest.mark.parametrize("subject", SUBJECTS[:5], ids=lambda s: f"H{s.height:.2f}")
@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_given_base_accelerations_match_the_closed_form(subject: Subject, model: str) -> None:
    p = ref.Params.of(subject)
    th, thd, thdd = random_states(RNG, 40)
    if model == "linear":
        th, thd, thdd = th * 1e-3, thd * 0.0, thdd * 1e-3  # the linear model is exact only to first order
    acc = RNG.normal(0, 8, (40, 2))
    r = Chain(subject).inverse_dynamics(th, thd, thdd, base_acceleration=acc, model=model)
    for i in range(40):
        B = ref.base_generalized_force(p, th[i], acc[i])
        F_base = ref.base_force(p, th[i], thd[i], thdd[i], acc[i])
        if model == "nonlinear":
            assert_rel(r.F[i], ref.generalized_forces(p, th[i], thd[i], thdd[i]) + B, 1e-10)
            assert_rel(r.base_force[i], F_base, 1e-10)
            assert_rel(r.base[i], B, 1e-12, scale=np.abs(B).max() + 1.0)
        else:
            assert_rel(r.base[i], ref.base_generalized_force(p, np.zeros(3), acc[i])
                       - np.array([g * acc[i, 1] * th[i, j] for j, g in enumerate(ref.gammas(p))]), 1e-12,
                       scale=np.abs(B).max() + 1.0)
            assert_rel(r.base_force[i], F_base, 1e-4, scale=np.abs(F_base).max())  # to first order
    parts = r.inertial + r.coriolis + r.gravity + r.spring + r.base
    np.testing.assert_allclose(parts, r.F, rtol=1e-12, atol=1e-9)


def test_an_upward_acceleration_is_more_gravity() -> None:
    """A base accelerating up at a is the same as standing still under gravity g + a (Einstein's lift)."""
    subject = SUBJECTS[3]
    th, thd, thdd = random_states(RNG, 30)
    a = 3.7
    lifted = Chain(subject).inverse_dynamics(th, thd, thdd, base_acceleration=np.tile([0.0, a], (30, 1)))
    heavier = Chain(Subject.create(**_overrides(subject), gravity=subject.gravity + a))
    still = heavier.inverse_dynamics(th, thd, thdd)
    np.testing.assert_allclose(lifted.F, still.F, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(lifted.base_force, still.base_force, rtol=1e-11)


def test_a_fixed_base_is_the_prismatic_chain_at_rest_and_its_support_force() -> None:
    subject = SUBJECTS[4]
    chain = Chain(subject)
    th, thd, thdd = random_states(RNG, 20)
    r = chain.inverse_dynamics(th, thd, thdd)
    assert r.base_acceleration is None and not r.base.any()
    data = chain.model.createData()
    S = eq.spring_vector(subject, th)
    for i in range(20):
        tau = pin.rnea(chain.model, data, T @ th[i], T @ thd[i], T @ thdd[i])  # the 3-DoF fixed chain
        assert_rel(r.F[i], tau @ T + S[i], 1e-10)
        assert_rel(r.base_force[i], ref.base_force(ref.Params.of(subject), th[i], thd[i], thdd[i], (0, 0)), 1e-10)
    assert build_model(subject, moving_base=True).nq == 5 and build_model(subject).nq == 3


def test_standing_still_the_support_force_is_the_weight() -> None:
    subject = Subject.default()
    r = Chain(subject).inverse_dynamics(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    weight = sum(s.mass for s in subject.segments) * subject.gravity
    np.testing.assert_allclose(r.base_force, np.tile([0.0, weight], (3, 1)), rtol=1e-13, atol=1e-12)


def test_base_positions_sampled_at_200_hz_give_the_forces_within_half_a_percent() -> None:
    """Walking-like base motion and head–neck motion, sampled at 200 Hz, through the default
    processing: interior F within 0.5 % of the closed form (the forces' peak)."""
    fs, T_s = 200.0, 6.0
    t = np.arange(0, T_s, 1 / fs)
    w = 2 * np.pi * np.array([[0.5, 0.8, 1.1]])
    amp = np.radians([8.0, 20.0, 30.0])
    th = amp * np.sin(w * t[:, None])
    thd = amp * w * np.cos(w * t[:, None])
    thdd = -amp * w ** 2 * np.sin(w * t[:, None])
    f_step = 1.8  # steps per second: the pelvis bobs and surges
    bx = 1.2 * t + 0.02 * np.sin(2 * np.pi * f_step * t)
    by = 0.9 + 0.025 * np.cos(2 * np.pi * f_step * t)
    acc = np.column_stack([-0.02 * (2 * np.pi * f_step) ** 2 * np.sin(2 * np.pi * f_step * t),
                           -0.025 * (2 * np.pi * f_step) ** 2 * np.cos(2 * np.pi * f_step * t)])
    subject = Subject.default()
    truth = Chain(subject).inverse_dynamics(th, thd, thdd, base_acceleration=acc)
    a = analyse(t, np.degrees(th), AnalysisOptions(), base=np.column_stack([bx, by]))
    inner = slice(int(fs), -int(fs))
    for j in range(3):
        err = np.abs(a.dynamics.F[inner, j] - truth.F[inner, j]).max()
        assert err <= 0.005 * np.abs(truth.F[:, j]).max(), (j, err)
    err_b = np.abs(a.dynamics.base_force[inner] - truth.base_force[inner]).max(axis=0)
    assert np.all(err_b <= 0.005 * np.abs(truth.base_force).max(axis=0))
    assert a.input.base == "positions" and a.kinematics.applied["base"]["given"] == "positions"
    # the base's part is of the size of the trunk's force: leaving it out would be wrong
    assert np.abs(truth.base[:, 0]).max() > 0.3 * np.abs(truth.F[:, 0]).max()


def test_base_accelerations_given_are_used_as_given() -> None:
    t = np.arange(0, 2, 0.01)
    th = np.column_stack([np.sin(t), 2 * np.sin(t), 3 * np.sin(t)])
    acc = np.column_stack([np.cos(3 * t), np.sin(2 * t)])
    a = analyse(t, th, AnalysisOptions(angle_unit="rad"), base_ddot=acc)
    np.testing.assert_array_equal(a.kinematics.base_ddot, acc)
    expected = Chain(Subject.default()).inverse_dynamics(a.kinematics.theta, a.kinematics.theta_dot,
                                                         a.kinematics.theta_ddot, base_acceleration=acc)
    np.testing.assert_array_equal(a.dynamics.F, expected.F)


@pytest.mark.parametrize("kwargs, path", [
    ({"base": np.zeros((5, 2)), "base_ddot": np.zeros((5, 2))}, ("base_ddot",)),
    ({"base": np.zeros((4, 2))}, ("base",)),
    ({"base_ddot": np.array([[0.0, 0.0]] * 4 + [[np.nan, 0.0]])}, ("base_ddot", 4, 0)),
    ({"base": np.array([[0.0, 0.0]] * 4 + [[0.0, 1e6]])}, ("base", 4, 1)),
])
def test_unusable_base_arrays_are_refused_with_their_path(kwargs, path) -> None:
    t = np.arange(5) * 0.01
    with pytest.raises(TrajectoryError) as e:
        analyse(t, np.zeros((5, 3)), AnalysisOptions(), **kwargs)
    assert e.value.fault.path == path


def _overrides(s: Subject) -> dict:
    return {"height": s.height, "mass": s.mass, "stiffness": list(s.stiffness),
            **{seg.name: {"length": seg.length, "mass": seg.mass, "com": seg.com, "inertia": seg.inertia}
               for seg in s.segments}}

"""Inverse dynamics: the Pinocchio path against an independent closed form, identities, round trips."""

from __future__ import annotations

import concurrent.futures

import numpy as np
import pinocchio as pin
import pytest

from hns_core import equations as eq
from hns_core.chain import T_INV, T, absolute_from_relative, build_model, relative_from_absolute, to_urdf
from hns_core.dynamics import Chain
from hns_core.errors import TrajectoryError
from hns_core.subject import Subject
from tests.core import reference_model as ref

RNG = np.random.default_rng(20261213)


def random_subject(rng: np.random.Generator) -> Subject:
    """A subject with every value perturbed, springs on, CGs off mid-length."""
    H = rng.uniform(1.4, 2.0)
    M = rng.uniform(45, 120)
    segs = {}
    for name, frac in (("trunk", 0.288), ("neck", 0.052), ("head", 0.13)):
        L = frac * H * rng.uniform(0.8, 1.2)
        segs[name] = {"length": L, "com": L * rng.uniform(0.3, 0.7)}
    segs["head"]["inertia"] = rng.uniform(0.01, 0.04)
    return Subject.create(height=H, mass=M, stiffness=list(rng.uniform(0, 3000, 3)),
                          gravity=rng.uniform(9.7, 9.9), **segs)


def random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles over the whole circle (large angles included), velocities and accelerations."""
    return rng.uniform(-np.pi, np.pi, (n, 3)), rng.normal(0, 3, (n, 3)), rng.normal(0, 20, (n, 3))


SUBJECTS = [Subject.default(), Subject.create(stiffness=[1000, 1000, 1000])] + [random_subject(RNG) for _ in range(6)]


def assert_rel(actual: np.ndarray, expected: np.ndarray, rtol: float, scale: float | None = None) -> None:
    """|actual − expected| ≤ rtol · scale, scale defaulting to max |expected| (guards zeros)."""
    scale = float(np.max(np.abs(expected))) if scale is None else scale
    err = float(np.max(np.abs(np.asarray(actual) - np.asarray(expected))))
    assert err <= rtol * max(scale, 1e-300), f"error {err:.3e} > {rtol:.0e} × {scale:.3e}"


# --- the Pinocchio path against the closed form of DERIVATION.md -----------------------------

@pytest.mark.parametrize("subject", SUBJECTS, ids=lambda s: f"H{s.height:.2f}")
def test_pinocchio_terms_match_closed_form(subject: Subject) -> None:
    p = ref.Params.of(subject)
    model = build_model(subject)
    data = model.createData()
    th, thd, thdd = random_states(RNG, 50)
    zero = np.zeros(3)
    for t, w, a in zip(th, thd, thdd):
        q, v = T @ t, T @ w
        M_rel = pin.crba(model, data, q)
        M_rel = np.triu(M_rel) + np.triu(M_rel, 1).T  # crba fills the upper triangle
        M_abs = T.T @ M_rel @ T
        G_abs = T.T @ pin.rnea(model, data, q, zero, zero)
        h_abs = T.T @ pin.rnea(model, data, q, v, zero) - G_abs
        assert_rel(M_abs, ref.mass_matrix(p, t), 1e-9)
        assert_rel(G_abs, ref.gravity(p, t), 1e-9)
        assert_rel(h_abs, ref.coriolis(p, t, w), 1e-9)
        assert_rel(T.T @ pin.rnea(model, data, q, v, T @ a) + ref.spring(p, t),
                   ref.generalized_forces(p, t, w, a), 1e-9)


@pytest.mark.parametrize("subject", SUBJECTS, ids=lambda s: f"H{s.height:.2f}")
def test_pipeline_matches_closed_form(subject: Subject) -> None:
    p = ref.Params.of(subject)
    th, thd, thdd = random_states(RNG, 200)
    r = Chain(subject).inverse_dynamics(th, thd, thdd)
    for i in range(len(th)):
        Q = ref.generalized_forces(p, th[i], thd[i], thdd[i])
        scale = np.max(np.abs(Q))
        assert_rel(r.F[i], Q, 1e-9)
        assert_rel(r.M[i], ref.mass_matrix(p, th[i]), 1e-9)
        assert_rel(r.inertial[i], ref.mass_matrix(p, th[i]) @ thdd[i], 1e-9, scale)
        assert_rel(r.coriolis[i], ref.coriolis(p, th[i], thd[i]), 1e-9, scale)
        assert_rel(r.gravity[i], ref.gravity(p, th[i]), 1e-9, scale)
        assert_rel(r.spring[i], ref.spring(p, th[i]), 1e-9, scale)
    np.testing.assert_allclose(r.inertial + r.coriolis + r.gravity + r.spring, r.F, rtol=0,
                               atol=1e-12 * np.abs(r.F).max())


def test_vectorised_mass_matrix_equals_crba() -> None:
    subject = SUBJECTS[-1]
    model = build_model(subject)
    data = model.createData()
    th = random_states(RNG, 100)[0]
    M = eq.mass_matrix(subject, th)
    for t, Mi in zip(th, M):
        pin.crba(model, data, T @ t)
        M_rel = np.triu(data.M) + np.triu(data.M, 1).T
        np.testing.assert_allclose(Mi, T.T @ M_rel @ T, rtol=1e-12, atol=1e-14)


# --- identities -------------------------------------------------------------------------------

@pytest.mark.parametrize("subject", SUBJECTS[:3], ids=lambda s: f"H{s.height:.2f}")
def test_mass_matrix_symmetric_positive_definite(subject: Subject) -> None:
    th, thd, thdd = random_states(RNG, 500)
    M = Chain(subject).inverse_dynamics(th, thd, thdd).M
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    assert np.linalg.eigvalsh(M).min() > 0


def test_rnea_equals_mass_coriolis_gravity() -> None:
    """M q̈ + C(q, q̇) q̇ + g(q) = RNEA(q, q̇, q̈), with Pinocchio's own crba, Coriolis matrix, gravity."""
    subject = SUBJECTS[3]
    model = build_model(subject)
    data = model.createData()
    for q, v, a in zip(*random_states(RNG, 50)):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v)
        g = pin.computeGeneralizedGravity(model, data, q)
        assert_rel(M @ a + C @ v + g, pin.rnea(model, data, q, v, a), 1e-12)
        # Ṁ − 2C is skew-symmetric (Ṁ by central differences of crba along q̇)
        h = 1e-6
        Mp, Mm = (pin.crba(model, data, q + s * h * v) for s in (1.0, -1.0))
        dM = (np.triu(Mp) + np.triu(Mp, 1).T - np.triu(Mm) - np.triu(Mm, 1).T) / (2 * h)
        N = dM - 2 * C
        assert_rel(N + N.T, np.zeros((3, 3)), 1e-6, np.abs(C).max())


@pytest.mark.parametrize("subject", SUBJECTS[1:5], ids=lambda s: f"H{s.height:.2f}")
def test_stiffness_is_hessian_of_potential_at_upright(subject: Subject) -> None:
    p = ref.Params.of(subject)
    h = 1e-4
    H = np.empty((3, 3))
    E = np.eye(3) * h
    for i in range(3):
        for j in range(3):
            H[i, j] = (ref.potential_energy(p, E[i] + E[j]) - ref.potential_energy(p, E[i] - E[j])
                       - ref.potential_energy(p, -E[i] + E[j]) + ref.potential_energy(p, -E[i] - E[j])) / (4 * h * h)
    chain = Chain(subject)
    assert_rel(chain.K, H, 1e-6)
    assert_rel(chain.K_g + chain.K_s, chain.K, 1e-15)
    assert np.all(np.linalg.eigvalsh(chain.K_g) < 0), "gravity must destabilise the inverted chain"


def test_energy_balance_on_a_trajectory() -> None:
    """dE/dt = F · θ̇ along an analytic trajectory, E = kinetic + gravitational + spring energy."""
    subject = SUBJECTS[4]
    p = ref.Params.of(subject)
    t = np.linspace(0, 2, 401)
    A = np.array([0.3, 0.8, 1.2])
    w = np.array([2.0, 5.0, 7.0])
    ph = np.array([0.1, 0.7, 1.9])
    th = A * np.sin(w * t[:, None] + ph)
    thd = A * w * np.cos(w * t[:, None] + ph)
    thdd = -A * w**2 * np.sin(w * t[:, None] + ph)
    r = Chain(subject).inverse_dynamics(th, thd, thdd)
    power = np.einsum("ni,ni->n", r.F, thd)
    dt = 1e-6

    def energy(tt: float) -> float:
        q = A * np.sin(w * tt + ph)
        qd = A * w * np.cos(w * tt + ph)
        return ref.kinetic_energy(p, q, qd) + ref.potential_energy(p, q)

    dEdt = np.array([(energy(tt + dt) - energy(tt - dt)) / (2 * dt) for tt in t])
    assert_rel(power, dEdt, 1e-6)


def test_forward_then_inverse_dynamics_returns_the_applied_forces() -> None:
    for subject in SUBJECTS:
        chain = Chain(subject)
        model = chain.model
        data = model.createData()
        th, thd, _ = random_states(RNG, 40)
        F_applied = RNG.normal(0, 50, (40, 3))
        thdd = np.empty_like(th)
        S = eq.spring_vector(subject, th)
        for i in range(40):
            tau_rel = T_INV.T @ (F_applied[i] - S[i])  # what the rigid chain sees, joint coordinates
            phidd = pin.aba(model, data, T @ th[i], T @ thd[i], tau_rel)
            thdd[i] = T_INV @ phidd
        r = chain.inverse_dynamics(th, thd, thdd)
        assert_rel(r.F, F_applied, 1e-9)


def test_mirror_symmetry_and_cg_geometry() -> None:
    subject = SUBJECTS[1]
    chain = Chain(subject)
    th, thd, thdd = random_states(RNG, 100)
    r1 = chain.inverse_dynamics(th, thd, thdd)
    r2 = chain.inverse_dynamics(-th, -thd, -thdd)
    assert_rel(r2.F, -r1.F, 1e-12)
    # Geometry, where a mirrored convention cannot hide: trunk tipped 30° forward.
    model = chain.model
    data = model.createData()
    theta = np.radians([30.0, 50.0, 70.0])
    pin.forwardKinematics(model, data, T @ theta)
    p = ref.Params.of(subject)
    for j, seg in enumerate(subject.segments, start=1):
        cg = data.oMi[j].act(np.array([0.0, 0.0, seg.com]))
        # 3-D model: x forward, z up. Forward lean puts every CG in front of the base (x > 0).
        assert cg[0] > 0 and cg[1] == 0
        np.testing.assert_allclose([cg[0], cg[2]], [ref.cg_x(p, theta)[j - 1], ref.cg_y(p, theta)[j - 1]], rtol=1e-12)
    vertex = data.oMi[3].act(np.array([0.0, 0.0, subject.head.length]))
    np.testing.assert_allclose(vertex[0], sum(s.length * np.sin(a) for s, a in zip(subject.segments, theta)),
                               rtol=1e-12)
    np.testing.assert_allclose(eq.cg_positions(subject, theta[None])[0],
                               np.array([ref.cg_x(p, theta), ref.cg_y(p, theta)]).T, rtol=1e-12)
    # Holding a forward lean still takes a backward (negative) moment: gravity pulls forward.
    still = chain.inverse_dynamics(theta[None], np.zeros((1, 3)), np.zeros((1, 3)))
    assert np.all(Chain(Subject.default()).inverse_dynamics(theta[None], np.zeros((1, 3)), np.zeros((1, 3))).F < 0)
    assert still.gravity[0, 0] < 0


# --- URDF ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("subject", SUBJECTS[:4], ids=lambda s: f"H{s.height:.2f}")
def test_urdf_round_trip_gives_the_same_dynamics(subject: Subject) -> None:
    built = build_model(subject)
    loaded = pin.buildModelFromXML(to_urdf(subject))
    loaded.gravity = pin.Motion(np.array([0, 0, -subject.gravity]), np.zeros(3))
    assert loaded.nq == built.nq == 3
    assert [loaded.names[i] for i in range(1, 4)] == ["lumbosacral", "cervicothoracic", "craniocervical"]
    d1, d2 = built.createData(), loaded.createData()
    for q, v, a in zip(*random_states(RNG, 30)):
        np.testing.assert_allclose(pin.rnea(loaded, d2, q, v, a), pin.rnea(built, d1, q, v, a), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pin.crba(loaded, d2, q), pin.crba(built, d1, q), rtol=1e-12, atol=1e-14)
    assert sum(i.mass for i in loaded.inertias) == pytest.approx(sum(s.mass for s in subject.segments), rel=1e-15)


# --- the linear model ---------------------------------------------------------------------------

def test_linear_model_converges_to_nonlinear_as_angles_vanish() -> None:
    chain = Chain(SUBJECTS[1])
    th, thd, thdd = random_states(RNG, 20)
    th, thd, thdd = th / np.pi, thd / 3, thdd / 20  # unit-size directions
    errors = []
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):
        nl = chain.inverse_dynamics(eps * th, eps * thd, eps * thdd).F
        li = chain.inverse_dynamics(eps * th, eps * thd, eps * thdd, model="linear").F
        errors.append(np.max(np.abs(nl - li)) / np.max(np.abs(li)))
    # The difference is second order (Coriolis ~ θ̇²), so the relative error falls like ε.
    for e_big, e_small in zip(errors, errors[1:]):
        assert e_small < e_big / 5
    assert errors[-1] < 1e-3


def test_linear_model_is_a_matrix_product() -> None:
    chain = Chain(SUBJECTS[1])
    th, _, thdd = random_states(RNG, 10)
    r = chain.inverse_dynamics(th, np.zeros_like(th), thdd, model="linear")
    for i in range(10):
        np.testing.assert_allclose(r.F[i], chain.M0 @ thdd[i] + chain.K @ th[i], rtol=1e-13)
    np.testing.assert_array_equal(r.coriolis, 0)
    np.testing.assert_allclose(r.M[3], chain.M0)


# --- the paper's worked numbers (ERRATA.md, placeholder subject m1 = 0.43 M, k = 1000 N/m) ----------

PLACEHOLDER = Subject.create(trunk={"mass": 0.43 * 75}, stiffness=[1000, 1000, 1000])


@pytest.mark.parametrize(
    "theta_deg, thd, thdd, exact, linear",
    [
        ((10, 20, 30), (0.5, -0.5, 1), (1, -2, 3), (283.7, 37.5, 32.3), (293.0, 40.7, 38.3)),
        ((-30, 45, 60), (1, -2, 3), (-3, 4, -5), (-285.9, -29.2, -14.8), (-326.1, -38.8, -23.6)),
        ((0, 0, 0), (0, 0, 0), (1, -1, 2), (4.589, 0.311, 0.412), (4.589, 0.311, 0.412)),
    ],
)
def test_errata_reference_states(theta_deg, thd, thdd, exact, linear) -> None:
    chain = Chain(PLACEHOLDER)
    args = (np.radians([theta_deg]), np.array([thd], float), np.array([thdd], float))
    digits = 0.05 if abs(exact[0]) > 10 else 0.0005
    np.testing.assert_allclose(chain.inverse_dynamics(*args).F[0], exact, atol=digits)
    np.testing.assert_allclose(chain.inverse_dynamics(*args, model="linear").F[0], linear, atol=digits)


def test_errata_matrices() -> None:
    chain = Chain(PLACEHOLDER)
    np.testing.assert_allclose(chain.M0, [[4.27382, 0.25283, 0.28378], [0.25283, 0.04410, 0.05124],
                                          [0.28378, 0.05124, 0.08967]], atol=5e-6)
    np.testing.assert_allclose(np.diag(chain.K_g), [-109.762, -4.921, -5.524], atol=5e-4)
    np.testing.assert_allclose(chain.K_s, [[1143.072, 137.592, 114.660], [137.592, 20.7025, 20.7025],
                                           [114.660, 20.7025, 25.878]], atol=5e-4)
    np.testing.assert_allclose(np.linalg.eigvalsh(chain.K), [-4.87, 9.75, 1064.6], atol=0.05)
    np.testing.assert_allclose(Chain(Subject.create(stiffness=[1000] * 3)).M0[0, 0], 4.69930, atol=5e-6)
    # Jx is invertible at upright: det = a1 a2 a3
    assert np.linalg.det(eq.cg_jacobian_x(PLACEHOLDER, np.zeros(3))) == pytest.approx(1.304e-3, abs=5e-7)


# --- CG forces, conventions, inputs, threads -------------------------------------------------------

def test_cg_forces_solve_the_transposed_jacobian_and_flag_horizontal_segments() -> None:
    subject = SUBJECTS[2]
    p = ref.Params.of(subject)
    th, thd, thdd = random_states(RNG, 300)
    th[:5, 2] = np.pi / 2 + np.radians([0, 1, -2, 4.9, 180])  # head horizontal (or flipped: 270°)
    th[5] = [-np.pi / 2 + 1e-3, 0.2, -0.3]  # trunk horizontal, neck and head not
    r = Chain(subject).inverse_dynamics(th, thd, thdd)
    Jx = eq.cg_jacobian_x(subject, th)
    ok = ~r.cg_force_singular.any(axis=1)
    Q = np.einsum("nji,nj->ni", Jx[ok], r.cg_force[ok])
    assert_rel(Q, r.F[ok], 1e-9)
    for i in np.flatnonzero(ok)[:20]:
        np.testing.assert_allclose(r.cg_force[i], ref.cg_forces(p, th[i], r.F[i]), rtol=1e-10)
    assert r.cg_force_singular[:5, 2].all() and np.isnan(r.cg_force[:5]).all()
    assert r.cg_force_singular[5].tolist() == [True, False, False]
    assert np.isnan(r.cg_force[5, 0]) and np.isfinite(r.cg_force[5, 1:]).all()
    assert np.isfinite(r.cg_force[ok]).all()


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_a_zero_margin_still_flags_segments_horizontal_to_float64_precision(model) -> None:
    """cg_margin_deg = 0: a segment at 90° (cos θ = 6.1e-17 in float64, not 0), 270° or 90° + 100 turns is
    horizontal, its CG forces null (they were 1e17-1e18 N); one 1e-9 rad off is not, and its (large) CG
    forces are the reference solve's."""
    subject = SUBJECTS[2]
    p = ref.Params.of(subject)
    th, thd, thdd = random_states(RNG, 8)
    th[:3, 2] = [np.radians(90.0), np.radians(270.0), np.radians(90.0) + 200 * np.pi]
    th[3, 2] = np.pi / 2 + 1e-9
    r = Chain(subject).inverse_dynamics(th, thd, thdd, model=model, cg_margin_deg=0.0)
    if model == "linear":  # the linearised relation has no horizontal segment
        assert not r.cg_force_singular.any() and np.isfinite(r.cg_force).all()
        return
    assert r.cg_force_singular[:3].all() and np.isnan(r.cg_force[:3]).all()
    assert not r.cg_force_singular[3:].any()
    np.testing.assert_allclose(r.cg_force[3], ref.cg_forces(p, th[3], r.F[3]), rtol=1e-6)
    assert np.abs(r.cg_force[3]).max() > 1e6


def test_relative_angles_convert_exactly() -> None:
    th = RNG.normal(size=(10, 3))
    phi = relative_from_absolute(th)
    np.testing.assert_array_equal(phi[:, 0], th[:, 0])
    np.testing.assert_allclose(phi[:, 1], th[:, 1] - th[:, 0])
    np.testing.assert_allclose(absolute_from_relative(phi), th, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(phi, th @ T.T, rtol=1e-15)


def test_joint_moments_are_the_relative_torques() -> None:
    subject = SUBJECTS[1]
    chain = Chain(subject)
    th, thd, thdd = random_states(RNG, 20)
    r = chain.inverse_dynamics(th, thd, thdd)
    data = chain.model.createData()
    S_rel = eq.spring_vector(subject, th) @ T_INV
    for i in range(20):
        tau = pin.rnea(chain.model, data, T @ th[i], T @ thd[i], T @ thdd[i])
        assert_rel(r.joint_moments[i], tau + S_rel[i], 1e-10)
    np.testing.assert_allclose(r.joint_moments[:, 2], r.F[:, 2])
    np.testing.assert_allclose(r.joint_moments[:, 0], r.F.sum(axis=1))


@pytest.mark.parametrize(
    "kwargs, path",
    [
        ({"theta": np.zeros((0, 3))}, ("theta",)),
        ({"theta": np.zeros((4, 2))}, ("theta",)),
        ({"theta_dot": np.zeros((5, 3))}, ("theta_dot",)),
        ({"theta_ddot": np.array([[0, 0, 0]] * 3 + [[0, np.nan, 0]])}, ("theta_ddot", 3, 1)),
        ({"base_acceleration": np.zeros((3, 2))}, ("base_ddot",)),
        ({"base_acceleration": np.array([[0, 0]] * 3 + [[np.inf, 0]])}, ("base_ddot", 3, 0)),
        ({"model": "paper"}, ("model",)),
    ],
)
def test_unusable_arrays_are_refused_with_their_location(kwargs, path) -> None:
    args = {"theta": np.zeros((4, 3)), "theta_dot": np.zeros((4, 3)), "theta_ddot": np.zeros((4, 3))}
    model = kwargs.pop("model", "nonlinear")
    args.update(kwargs)
    with pytest.raises(TrajectoryError) as e:
        Chain(Subject.default()).inverse_dynamics(**args, model=model)
    assert e.value.fault.path == path


def test_threads_and_concurrent_calls_give_identical_results() -> None:
    th, thd, thdd = random_states(RNG, 5000)
    chains = [Chain(s) for s in SUBJECTS[:4]]
    serial = [c.inverse_dynamics(th, thd, thdd).F for c in chains]
    np.testing.assert_array_equal(chains[0].inverse_dynamics(th, thd, thdd, threads=2).F, serial[0])
    with concurrent.futures.ThreadPoolExecutor(8) as ex:
        futures = [(i, ex.submit(chains[i].inverse_dynamics, th, thd, thdd)) for i in range(4) for _ in range(6)]
        for i, f in futures:
            np.testing.assert_array_equal(f.result().F, serial[i])


def test_spring_vector_is_the_gradient_of_the_spring_energy() -> None:
    """S(θ) = ∂V_s/∂θ by central differences of V_s = Σ k_i x_i², at large angles too."""
    subject = SUBJECTS[5]
    p = ref.Params.of(subject)
    p0 = ref.Params(**{**p.__dict__, "g": 0.0})  # springs only
    h = 1e-6
    for t in random_states(RNG, 20)[0]:
        grad = [(ref.potential_energy(p0, t + h * e) - ref.potential_energy(p0, t - h * e)) / (2 * h)
                for e in np.eye(3)]
        assert_rel(eq.spring_vector(subject, t[None])[0], np.array(grad), 1e-7)


# --- the per-process chain cache ---------------------------------------------------------------

def test_chain_cache_keys_on_the_whole_subject_with_its_sources() -> None:
    """Equal physics but different sources (height given vs default) are different keys, so no
    chain built for one subject is ever handed out as another's (the stale provenance of issue 9)."""
    from hns_core.dynamics import chain_for

    default = Subject.default()
    stated = Subject.create(height=1.75, mass=75)
    assert default == stated and default.sources != stated.sources  # Subject's equality ignores sources
    a, b = chain_for(default), chain_for(stated)
    assert a is not b
    assert a.subject.sources["height"] == "default" and b.subject.sources["height"] == "given"
    assert chain_for(Subject.default()) is a and chain_for(Subject.create(height=1.75, mass=75)) is b
    np.testing.assert_array_equal(a.M0, b.M0)


def test_chain_cache_is_bounded_least_recently_used_first() -> None:
    from hns_core import dynamics

    first = Subject.create(height=1.11)
    kept = dynamics.chain_for(first)
    for i in range(dynamics.CHAIN_CACHE_SIZE - 1):
        dynamics.chain_for(Subject.create(height=1.2 + 1e-3 * i))
        dynamics.chain_for(first)  # used again: stays
    assert dynamics.chain_for(first) is kept
    for i in range(dynamics.CHAIN_CACHE_SIZE):
        dynamics.chain_for(Subject.create(height=1.5 + 1e-3 * i))
    assert len(dynamics._chains) == dynamics.CHAIN_CACHE_SIZE
    assert dynamics.chain_for(first) is not kept  # evicted, then built anew


def test_chain_cache_from_many_threads_gives_one_chain_per_subject() -> None:
    from hns_core.dynamics import chain_for

    subjects = [Subject.create(height=1.6 + 0.01 * (i % 4)) for i in range(64)]
    with concurrent.futures.ThreadPoolExecutor(8) as ex:
        chains = list(ex.map(chain_for, subjects))
    for s, c in zip(subjects, chains):
        assert c is chain_for(s) and c.subject.height == s.height
    th = np.zeros((5, 3))
    with concurrent.futures.ThreadPoolExecutor(8) as ex:  # one shared chain, a Data per call
        forces = list(ex.map(lambda c: c.inverse_dynamics(th + 0.1, th, th).F, chains))
    for s, F in zip(subjects, forces):
        np.testing.assert_array_equal(F, Chain(s).inverse_dynamics(th + 0.1, th, th).F)


@pytest.mark.parametrize("subject", SUBJECTS[:4])
def test_fixed_base_rnea_and_force_at_the_base_match_the_moving_base_chain(subject) -> None:
    """A fixed base runs RNEA on the 3-joint chain and takes the force at the base from Newton's law
    for the whole chain; the 5-joint chain with the base at rest gives the same F, bit for bit, and
    the same force at the base from its prismatic joints, to rounding."""
    th, thd, thdd = random_states(RNG, 5000)
    chain = Chain(subject)
    fixed = chain.inverse_dynamics(th, thd, thdd)
    still = chain.inverse_dynamics(th, thd, thdd, base_acceleration=np.zeros((5000, 2)))
    np.testing.assert_array_equal(fixed.F, still.F)
    np.testing.assert_array_equal(fixed.joint_moments, still.joint_moments)
    scale = np.abs(still.base_force).max(axis=0)
    assert (np.abs(fixed.base_force - still.base_force).max(axis=0) <= 1e-13 * scale).all()
    # and the force at rest, upright, is the weight
    rest = chain.inverse_dynamics(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    np.testing.assert_allclose(rest.base_force, [[0.0, subject.mass * 0 + chain.total_mass * subject.gravity]],
                               rtol=1e-15, atol=1e-12)

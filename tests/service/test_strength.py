"""Load against strength (issue 18, item 6): strength_pct per joint and frame, 100 |τ| / MVC in the direction
the moment acts, with published defaults (their sd and references echoed), overridable, in every format."""

from __future__ import annotations

import io

import numpy as np
import pytest

from hns_core.strength import DEFAULTS, PER_KG

T = np.arange(300) / 100.0


def body(theta_deg, **extra):
    return {"time": T.tolist(), **{f"theta{j + 1}": list(np.broadcast_to(theta_deg[j], T.shape).astype(float))
                                   for j in range(3)}, **extra}


def post(client, payload, accept="application/json"):
    r = client.post("/v1/inverse-dynamics", json=payload, headers={"accept": accept})
    assert r.status_code == 200, r.text[:500]
    return r


@pytest.mark.parametrize(("sex", "posture", "direction"), [
    (None, (10.0, 25.0, 35.0), "extension"),       # leaning forward: the extensors hold the head (τ < 0)
    ("female", (10.0, 25.0, 35.0), "extension"),
    ("male", (-10.0, -25.0, -30.0), "flexion"),     # leaning back: the flexors hold it (τ > 0)
    ("female", (-10.0, -25.0, -30.0), "flexion"),
])
def test_the_neck_moment_against_the_strength_in_the_direction_it_acts(client, sex, posture, direction) -> None:
    subject = {"sex": sex} if sex else {}
    res = post(client, body(posture, subject=subject)).json()
    tau = np.asarray(res["joint_moments"]["cervicothoracic"])
    assert (np.sign(tau) == (-1 if direction == "extension" else 1)).all()
    mvc = DEFAULTS[("cervicothoracic", sex or "male", direction)][0]
    np.testing.assert_allclose(res["strength_pct"]["cervicothoracic"], 100 * np.abs(tau) / mvc, rtol=1e-12)
    echo = res["subject"]["strength"]["cervicothoracic"]
    assert echo[direction] == mvc and echo["sd"][direction] == DEFAULTS[("cervicothoracic", sex or "male",
                                                                          direction)][1]
    assert "Fice JB, Siegmund GP, Blouin JS (2014)" in echo["source"][direction]
    if sex == "female":
        assert "Vasavada AN, Danaraj J, Siegmund GP (2008)" in echo["source"][direction]
    notes = res["notes"]
    assert not any("is absent" in n for n in notes)
    assert any("subject.sex is not given" in n for n in notes) == (sex is None)
    assert res["units"]["strength_pct"].startswith("%")


@pytest.mark.parametrize(("sex", "mass", "posture", "direction"), [
    (None, None, (20.0, 25.0, 35.0), "extension"),       # leaning forward: the back's extensors hold the trunk
    ("female", 58.0, (20.0, 25.0, 35.0), "extension"),
    ("male", 90.0, (-15.0, -20.0, -25.0), "flexion"),    # leaning back: the abdominals hold it
])
def test_the_lower_back_moment_against_the_per_kg_strength_times_the_body_mass(client, sex, mass, posture,
                                                                              direction) -> None:
    """Moreno Catalá et al. 2018: 2.06 ± 0.37 (flexion) and 3.86 ± 1.08 (extension) N·m/kg × body mass, both sexes."""
    subject = {**({"sex": sex} if sex else {}), **({"mass": mass} if mass else {})}
    res = post(client, body(posture, subject=subject)).json()
    tau = np.asarray(res["joint_moments"]["lumbosacral"])
    assert (np.sign(tau) == (-1 if direction == "extension" else 1)).all()
    m = res["subject"]["mass"]
    assert m == (mass or 75.0)
    per_kg, sd = {"flexion": (2.06, 0.37), "extension": (3.86, 1.08)}[direction]
    np.testing.assert_allclose(res["strength_pct"]["lumbosacral"], 100 * np.abs(tau) / (per_kg * m), rtol=1e-12)
    echo = res["subject"]["strength"]["lumbosacral"]
    assert echo[direction] == pytest.approx(per_kg * m, rel=1e-12)
    assert echo["sd"][direction] == pytest.approx(sd * m, rel=1e-12)
    assert "Moreno Catalá M, Schroll A, Laube G, Arampatzis A (2018)" in echo["source"][direction]
    assert f"× body mass {m:g} kg" in echo["source"][direction] and "both sexes" in echo["source"][direction]


def test_the_published_values_are_the_ones_stated() -> None:
    """Fice et al. 2014, men: 30 ± 6 N·m flexion, 51 ± 11 N·m extension; women: × 0.68 and × 0.80. Moreno Catalá
    et al. 2018 (Table 2, healthy non-athletes, 5° of trunk flexion): 2.06 ± 0.37 and 3.86 ± 1.08 N·m/kg."""
    assert PER_KG[("lumbosacral", "flexion")][:2] == (2.06, 0.37)
    assert PER_KG[("lumbosacral", "extension")][:2] == (3.86, 1.08)
    assert DEFAULTS[("cervicothoracic", "male", "flexion")][:2] == (30.0, 6.0)
    assert DEFAULTS[("cervicothoracic", "male", "extension")][:2] == (51.0, 11.0)
    assert DEFAULTS[("cervicothoracic", "female", "flexion")][:2] == (20.4, 4.1)
    assert DEFAULTS[("cervicothoracic", "female", "extension")][:2] == (40.8, 8.8)


def test_a_subjects_own_strength_overrides_and_the_lumbar_joint_appears(client) -> None:
    strength = {"cervicothoracic": {"extension": 20.0}, "lumbosacral": {"flexion": 150.0, "extension": 250.0}}
    res = post(client, body((10.0, 25.0, 35.0), subject={"strength": strength, "sex": "male"})).json()
    tau = {j: np.asarray(res["joint_moments"][j]) for j in ("cervicothoracic", "lumbosacral")}
    np.testing.assert_allclose(res["strength_pct"]["cervicothoracic"], 100 * np.abs(tau["cervicothoracic"]) / 20.0)
    np.testing.assert_allclose(res["strength_pct"]["lumbosacral"], 100 * np.abs(tau["lumbosacral"]) / 250.0)
    echo = res["subject"]["strength"]
    assert echo["cervicothoracic"]["source"]["extension"] == "given" and echo["cervicothoracic"]["flexion"] == 30.0
    assert echo["lumbosacral"]["sd"] == {"flexion": None, "extension": None}
    assert not any("is absent" in n for n in res["notes"])


def test_a_moment_changing_direction_changes_the_strength_it_is_measured_against(client) -> None:
    """The head swinging from forward to back: each frame against its own direction's strength."""
    theta = [np.zeros_like(T), np.zeros_like(T), 40.0 * np.sin(2 * np.pi * 0.5 * T)]
    res = post(client, body(theta, subject={"sex": "male"})).json()
    tau = np.asarray(res["joint_moments"]["cervicothoracic"])
    assert (tau > 0).any() and (tau < 0).any()
    expected = 100 * np.abs(tau) / np.where(tau > 0, 30.0, 51.0)
    np.testing.assert_allclose(res["strength_pct"]["cervicothoracic"], expected, rtol=1e-12)


def test_strength_pct_is_in_the_csv_and_the_sto_and_leaves_with_the_joint_moments(client) -> None:
    payload = body((10.0, 25.0, 35.0), subject={"strength": {"lumbosacral": {"flexion": 150.0, "extension": 250.0}}})
    js = post(client, payload).json()
    csv = post(client, payload, "text/csv").text
    table = np.genfromtxt(io.StringIO(csv), delimiter=",", names=True, comments="#")
    np.testing.assert_allclose(table["strength_pct_cervicothoracic"], js["strength_pct"]["cervicothoracic"],
                               rtol=1e-12)
    np.testing.assert_allclose(table["strength_pct_lumbosacral"], js["strength_pct"]["lumbosacral"], rtol=1e-12)
    assert "Fice JB" in csv  # the references travel with the subject's echo
    sto = post(client, payload, "application/vnd.opensim.sto").text
    assert "strength_pct_cervicothoracic" in sto.split("endheader")[1].splitlines()[1]
    omitted = post(client, {**payload, "omit": ["joint_moments"]}).json()
    assert "strength_pct" not in omitted and "joint_moments" not in omitted
    assert "strength_pct_sd" not in omitted


def test_strength_pct_sd_is_in_every_format_and_leaves_with_the_uncertainty(client) -> None:
    """strength_pct_sd per joint, first order: √((100 sd_τ/S)² + (100 |τ| sd_S/S²)²) from the answer's own joint
    moments, their sds and the echoed strengths and sds (a given strength: sd 0); the same numbers in the CSV
    and the Storage columns strength_pct_sd_<joint>; gone with omit uncertainty, strength_pct staying."""
    payload = body((10.0, 25.0, 35.0), subject={"strength": {"lumbosacral": {"flexion": 150.0, "extension": 250.0}}})
    js = post(client, payload).json()
    echo = js["subject"]["strength"]
    for joint in ("cervicothoracic", "lumbosacral"):
        tau, sd_tau = np.asarray(js["joint_moments"][joint]), np.asarray(js["joint_moments_sd"][joint])
        direction = np.where(tau > 0, "flexion", "extension")
        S = np.array([echo[joint][d] for d in direction])
        sd_S = np.array([echo[joint]["sd"][d] or 0.0 for d in direction])
        expected = np.sqrt((100 * sd_tau / S) ** 2 + (100 * np.abs(tau) * sd_S / S ** 2) ** 2)
        np.testing.assert_allclose(js["strength_pct_sd"][joint], expected, rtol=1e-12)
    assert js["units"]["strength_pct_sd"].startswith("%")
    assert any(n.startswith("strength_pct_sd is the standard uncertainty") for n in js["notes"])
    table = np.genfromtxt(io.StringIO(post(client, payload, "text/csv").text), delimiter=",", names=True,
                          comments="#")
    sto = post(client, payload, "application/vnd.opensim.sto").text.split("endheader")[1]
    storage = np.genfromtxt(io.StringIO(sto), delimiter="\t", names=True)
    for joint in ("cervicothoracic", "lumbosacral"):
        np.testing.assert_allclose(table[f"strength_pct_sd_{joint}"], js["strength_pct_sd"][joint], rtol=1e-12)
        np.testing.assert_allclose(storage[f"strength_pct_sd_{joint}"], js["strength_pct_sd"][joint], rtol=1e-12)
    no_band = post(client, {**payload, "omit": ["uncertainty"]}).json()
    assert "strength_pct_sd" not in no_band and "strength_pct" in no_band
    csv = post(client, {**payload, "omit": ["uncertainty"]}, "text/csv").text
    assert "strength_pct_sd_" not in csv and "strength_pct_cervicothoracic" in csv


@pytest.mark.parametrize(("subject", "pointer"), [
    ({"strength": {"lumbosacral": {"flexion": -5}}}, "/subject/strength/lumbosacral/flexion"),
    ({"strength": {"lumbar": {"flexion": 5}}}, "/subject/strength/lumbar"),
    ({"sex": "f"}, "/subject/sex"),
])
def test_impossible_strengths_are_refused_where_they_are(client, subject, pointer) -> None:
    r = client.post("/v1/inverse-dynamics", json=body((0.0, 0.0, 0.0), subject=subject))
    assert r.status_code == 422, r.text[:300]
    assert any(e["pointer"] == pointer for e in r.json()["errors"]), r.json()


@pytest.mark.parametrize(("sex", "lean_deg"), [("male", 20.0), ("female", 20.0), ("male", -15.0)])
def test_a_held_posture_against_the_closed_form_of_the_gravity_moment(client, sex, lean_deg) -> None:
    """Held still, the moment at C7/T1 only carries the neck and head against gravity:
    τ_ct = F2 + F3 = −g (γ2 sin θ2 + γ3 sin θ3), γ2 = m2 a2 + m3 L2, γ3 = m3 a3 (docs/model.md), worked
    out here from the echoed subject, not from the answer's moments. Leaning forward it is an extension
    moment, measured against 51 N·m (men) or 40.8 N·m (women); leaning back a flexion one, against 30 or 20.4."""
    theta = np.radians([lean_deg / 2, lean_deg, lean_deg * 1.5])
    res = post(client, body(np.degrees(theta), subject={"sex": sex})).json()
    s = res["subject"]
    m2, a2, L2 = s["neck"]["mass"], s["neck"]["com"], s["neck"]["length"]
    m3, a3 = s["head"]["mass"], s["head"]["com"]
    tau = -s["gravity"] * ((m2 * a2 + m3 * L2) * np.sin(theta[1]) + m3 * a3 * np.sin(theta[2]))
    mvc = {("male", "flexion"): 30.0, ("male", "extension"): 51.0, ("female", "flexion"): 20.4,
           ("female", "extension"): 40.8}[(sex, "flexion" if tau > 0 else "extension")]
    assert (tau < 0) == (lean_deg > 0)
    pct = np.asarray(res["strength_pct"]["cervicothoracic"])
    inner = res["kinematics"]["edge"]
    held = ~np.asarray(inner, dtype=bool)
    np.testing.assert_allclose(pct[held], 100 * abs(tau) / mvc, rtol=1e-6)
    # and at L5/S1 the whole chain above the pelvis: τ_ls = −g (γ1 sin θ1 + γ2 sin θ2 + γ3 sin θ3), γ1 = m1 a1 +
    # (m2 + m3) L1, against the per-kg default × body mass
    m1, a1, L1 = s["trunk"]["mass"], s["trunk"]["com"], s["trunk"]["length"]
    tau_ls = tau - s["gravity"] * (m1 * a1 + (m2 + m3) * L1) * np.sin(theta[0])
    per_kg = 2.06 if tau_ls > 0 else 3.86
    ls = np.asarray(res["strength_pct"]["lumbosacral"])
    np.testing.assert_allclose(ls[held], 100 * abs(tau_ls) / (per_kg * s["mass"]), rtol=1e-6)

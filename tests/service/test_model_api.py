"""POST /v1/model, GET /v1/model/urdf, and the health endpoints."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hns_core.chain import build_model
from hns_core.dynamics import Chain
from hns_core.stability import upright_stability
from hns_core.subject import Subject
from service.schemas import ModelResponse

PROBLEM = "application/problem+json"


def test_model_defaults_match_the_core(client) -> None:
    r = client.post("/v1/model", json={})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    body = r.json()
    ModelResponse.model_validate(body)
    chain = Chain(Subject.default())
    np.testing.assert_allclose(body["M0"], chain.M0, rtol=1e-15)
    np.testing.assert_allclose(body["K"], chain.K, rtol=1e-15)
    assert body["subject"]["trunk"]["mass"] == pytest.approx(0.497 * 75)
    assert body["subject"]["sources"]["height"] == "default"
    assert body["stability"]["stable"] is False
    assert body["stability"]["critical_common_stiffness"] == pytest.approx(8292.16, abs=0.01)
    assert body["units"]["K"] == "N·m/rad"


def test_model_with_overrides_and_springs(client) -> None:
    subject = {"height": 1.62, "mass": 58, "stiffness": [9000, 9000, 9000], "head": {"mass": 4.1}}
    body = client.post("/v1/model", json={"subject": subject}).json()
    s = Subject.create(height=1.62, mass=58, stiffness=[9000] * 3, head={"mass": 4.1})
    st = upright_stability(s)
    assert body["stability"]["stable"] == st.stable
    np.testing.assert_allclose([m["eigenvalue"] for m in body["stability"]["modes"]],
                               [m.eigenvalue for m in st.modes], rtol=1e-12)
    assert body["subject"]["head"]["mass"] == 4.1 and body["subject"]["sources"]["head.mass"] == "given"


@pytest.mark.parametrize(
    "subject, pointer",
    [
        ({"trunk": {"com": 0.9}}, "/subject/trunk/com"),
        ({"trunk": {"mass": 80}}, "/subject/mass"),
        ({"height": -1}, "/subject/height"),
        ({"stiffness": [1, 2]}, "/subject/stiffness"),
        ({"neck": {"colour": "red"}}, "/subject/neck/colour"),
    ],
)
def test_model_refuses_impossible_subjects_with_a_pointer(client, subject, pointer) -> None:
    r = client.post("/v1/model", json={"subject": subject})
    assert r.status_code == 422 and r.headers["content-type"] == PROBLEM
    body = r.json()
    assert body["status"] == 422 and body["type"].startswith("urn:hns:problem:")
    assert pointer in [e.get("pointer") for e in body["errors"]], body


def test_urdf_loads_in_pinocchio_with_the_same_dynamics(client) -> None:
    r = client.get("/v1/model/urdf", params={"height": 1.8, "mass": 82, "trunk_mass": 40, "head_com": 0.1,
                                             "stiffness": [100, 200, 300]})
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/xml")
    loaded = pin.buildModelFromXML(r.text)
    built = build_model(Subject.create(height=1.8, mass=82, trunk={"mass": 40}, head={"com": 0.1},
                                       stiffness=[100, 200, 300]))
    q, v, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2, 3]), np.array([-1.0, 0.5, 2])
    np.testing.assert_allclose(pin.rnea(loaded, loaded.createData(), q, v, a),
                               pin.rnea(built, built.createData(), q, v, a), rtol=1e-12)


def test_urdf_query_errors_name_the_parameter(client) -> None:
    r = client.get("/v1/model/urdf", params={"head_com": 5})
    assert r.status_code == 422 and r.headers["content-type"] == PROBLEM
    assert r.json()["errors"][0]["parameter"] == "head_com"
    r = client.get("/v1/model/urdf", params={"mass": "heavy"})
    assert r.status_code == 422 and r.json()["errors"][0]["parameter"] == "mass"


def test_health_and_version(client) -> None:
    assert client.get("/livez").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    v = client.get("/version").json()
    assert v["name"] == "hns" and v["pinocchio"] == pin.__version__


def test_unknown_paths_and_methods_are_problems(client) -> None:
    r = client.get("/v1/nothing")
    assert r.status_code == 404 and r.headers["content-type"] == PROBLEM and r.json()["status"] == 404
    r = client.get("/v1/model")
    assert r.status_code == 405 and r.headers["content-type"] == PROBLEM

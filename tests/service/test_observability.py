"""Request ids, JSON log lines and metrics labels, in process (service/observability.py).

The real 2-worker server, multiprocess mode and the logs of `python -m service` are in
test_metrics.py; here the app runs in this process, with metrics in this process's registry.
"""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi import Request
from fastapi.testclient import TestClient

from service import metrics
from service.app import create_app
from service.observability import _problem_kind, multiprocess_dir, request_id_from
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
HEX32 = re.compile(r"[0-9a-f]{32}")
LIMIT = 4000


def body(n: int = 20) -> dict:
    return {"time": [i / 100 for i in range(n)], **{f"theta{j}": [0.1 * i for i in range(n)] for j in (1, 2, 3)}}


@pytest.fixture(scope="module")
def app():
    app = create_app(Settings(max_body_bytes=LIMIT))
    log = logging.getLogger("hns.test")

    @app.get("/test/items/{item_id}")
    def item(item_id: int, request: Request) -> dict:  # a sync route: runs in the thread pool
        request.state.frames = 7
        request.state.files = 2
        log.warning("item %d", item_id)
        return {"id": item_id}

    @app.get("/test/async")
    async def in_loop() -> dict:
        log.warning("on the event loop")
        return {}

    @app.get("/test/boom")
    def boom() -> dict:
        raise RuntimeError("a bug")

    return app


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def lines(err: str) -> list[dict]:
    return [json.loads(line) for line in err.splitlines() if line.startswith("{")]


def count(name: str, **labels: str) -> float:
    return metrics.REGISTRY.get_sample_value(name, labels) or 0.0


# --- the request id ---------------------------------------------------------------------------

@pytest.mark.parametrize("given", ["abc-123", "0f" * 16, "Root=1-5759e988-bd862e3f", "a" * 128, "x.y_z:1+2/3=4"])
def test_a_safe_request_id_is_echoed(client, given) -> None:
    r = client.get("/livez", headers={"X-Request-ID": given})
    assert r.status_code == 200 and r.headers["x-request-id"] == given


@pytest.mark.parametrize("given", ["", "a" * 129, "two words", 'quote"d', "new\\nline", "tab\tbed", "é", "{}", "a,b"])
def test_an_unsafe_request_id_is_replaced(client, given) -> None:
    r = client.get("/livez", headers={"X-Request-ID": given.encode("utf-8")})
    assert HEX32.fullmatch(r.headers["x-request-id"]), r.headers["x-request-id"]


def test_without_a_request_id_each_request_gets_a_new_one(client) -> None:
    ids = {client.get("/livez").headers["x-request-id"] for _ in range(5)}
    assert len(ids) == 5 and all(HEX32.fullmatch(i) for i in ids)


def test_request_id_from_reads_only_its_header() -> None:
    assert request_id_from([(b"x-correlation-id", b"nope"), (b"x-request-id", b"yes")]) == "yes"
    assert HEX32.fullmatch(request_id_from([(b"x-correlation-id", b"nope")]))


@pytest.mark.parametrize("method, path, kwargs, status", [
    ("get", "/no/such/page", {}, 404),
    ("delete", "/livez", {}, 405),
    ("post", "/v1/inverse-dynamics", {"json": {**body(), "subject": {"height": -1}}}, 422),
    ("post", "/v1/inverse-dynamics",
     {"content": b"{" * (LIMIT + 1), "headers": {"content-type": "application/json"}}, 413),
    ("post", "/v1/inverse-dynamics", {"content": b"{}", "headers": {"content-type": "text/plain"}}, 415),
    ("get", "/test/boom", {}, 500),
])
def test_every_answer_carries_the_id_problems_and_unhandled_errors_too(client, method, path, kwargs, status) -> None:
    headers = {**kwargs.pop("headers", {}), "X-Request-ID": f"req-{status}"}
    r = getattr(client, method)(path, headers=headers, **kwargs)
    assert r.status_code == status
    assert r.headers["x-request-id"] == f"req-{status}"
    assert r.headers["content-type"] == "application/problem+json"
    assert "req-" not in r.text  # the id is a header, never in the problem body (documented choice)


# --- log lines ----------------------------------------------------------------------------------

def test_every_log_line_of_a_request_carries_its_id(client, capsys) -> None:
    capsys.readouterr()
    client.get("/test/items/42", headers={"X-Request-ID": "thread-pool"})
    client.get("/test/async", headers={"X-Request-ID": "event-loop"})
    out = lines(capsys.readouterr().err)
    mine = [(rec["logger"], rec["message"], rec["request_id"]) for rec in out if rec["logger"] != "hns.access"]
    assert ("hns.test", "item 42", "thread-pool") in mine
    assert ("hns.test", "on the event loop", "event-loop") in mine
    assert all(rec["pid"] == os.getpid() and rec["level"] in {"INFO", "WARNING", "ERROR"} for rec in out)


def test_one_access_line_per_request_with_route_template_and_counts(client, capsys) -> None:
    capsys.readouterr()
    client.get("/test/items/42?x=1", headers={"X-Request-ID": "access-1"})
    access = [rec for rec in lines(capsys.readouterr().err) if rec["logger"] == "hns.access"]
    assert len(access) == 1
    rec = access[0]
    assert {k: rec[k] for k in ("request_id", "method", "route", "path", "status", "frames", "files")} == {
        "request_id": "access-1", "method": "GET", "route": "/test/items/{item_id}", "path": "/test/items/42",
        "status": 200, "frames": 7, "files": 2}
    assert isinstance(rec["ms"], float) and rec["ms"] > 0


def test_the_access_line_counts_the_frames_the_route_reports(client, capsys) -> None:
    capsys.readouterr()
    r = client.post("/v1/inverse-dynamics", json=body(25), headers={"X-Request-ID": "frames-25"})
    assert r.status_code == 200
    (rec,) = [rec for rec in lines(capsys.readouterr().err) if rec["request_id"] == "frames-25"]
    assert (rec["route"], rec["frames"], rec["files"]) == ("/v1/inverse-dynamics", 25, 0)


def test_an_unhandled_error_is_logged_with_its_request_id_and_traceback(client, capsys) -> None:
    capsys.readouterr()
    assert client.get("/test/boom", headers={"X-Request-ID": "bug-1"}).status_code == 500
    out = [rec for rec in lines(capsys.readouterr().err) if rec["request_id"] == "bug-1"]
    error = [rec for rec in out if rec["logger"] == "hns.service"]
    assert len(error) == 1 and "RuntimeError: a bug" in error[0]["exc"]
    assert [rec["status"] for rec in out if rec["logger"] == "hns.access"] == [500]


# --- metrics labels (single-process registry) ----------------------------------------------------

def test_requests_are_counted_by_route_template_not_by_path(client) -> None:
    before = count("hns_http_requests_total", method="GET", route="/test/items/{item_id}", status="200")
    for i in range(3):
        assert client.get(f"/test/items/{i}").status_code == 200
    assert count("hns_http_requests_total", method="GET", route="/test/items/{item_id}", status="200") == before + 3
    assert count("hns_frames_processed_total", route="/test/items/{item_id}") >= 21
    paths = {s.labels.get("route") for fam in metrics.REGISTRY.collect() for s in fam.samples}
    assert not any(p and p.startswith("/test/items/") and p != "/test/items/{item_id}" for p in paths)


def test_every_route_of_the_app_is_labelled_with_its_own_template(client) -> None:
    paths = {"/": "/", "/docs": "/docs", "/openapi.json": "/openapi.json", "/static/js/app.js": "/static/{name:path}",
             "/v1/model/urdf?height=1.7&mass=70": "/v1/model/urdf", "/version": "/version", "/metrics": "/metrics"}
    for path, route in paths.items():
        before = count("hns_http_requests_total", method="GET", route=route, status="200")
        assert client.get(path).status_code == 200, path
        assert count("hns_http_requests_total", method="GET", route=route, status="200") == before + 1, path


def test_unmatched_paths_and_odd_methods_share_one_label_value(client) -> None:
    before = count("hns_http_requests_total", method="GET", route="unmatched", status="404")
    for i in range(4):
        client.get(f"/scan/{i}/wp-login.php")
    assert count("hns_http_requests_total", method="GET", route="unmatched", status="404") == before + 4
    before = count("hns_http_requests_total", method="other", route="/livez", status="405")
    assert client.request("BREW", "/livez").status_code == 405
    assert count("hns_http_requests_total", method="other", route="/livez", status="405") == before + 1


def test_refusals_are_counted_by_status_and_problem_type(client) -> None:
    def refusals() -> tuple[float, float]:
        return (count("hns_refusals_total", status="413", kind="body-too-large"),
                count("hns_refusals_total", status="422", kind="invalid-request"))

    early = ("hns_http_requests_total", {"method": "POST", "route": "/v1/inverse-dynamics", "status": "413"})
    before, before_413 = refusals(), count(early[0], **early[1])
    # The body limit answers from the Content-Length, before routing: still labelled with its route.
    client.post("/v1/inverse-dynamics", content=b"x" * (LIMIT + 1), headers={"content-type": "application/json"})
    client.post("/v1/inverse-dynamics", json={**body(), "subject": {"height": -1}})
    assert refusals() == (before[0] + 1, before[1] + 1)
    assert count(early[0], **early[1]) == before_413 + 1


def test_the_frames_of_refused_requests_are_not_counted(client) -> None:
    before = count("hns_frames_processed_total", route="/v1/inverse-dynamics")
    refused = client.post("/v1/inverse-dynamics", json={**body(30), "processing": {"filter": "nonsense"}})
    assert refused.status_code == 422
    assert count("hns_frames_processed_total", route="/v1/inverse-dynamics") == before
    assert client.post("/v1/inverse-dynamics", json=body(30)).status_code == 200
    assert count("hns_frames_processed_total", route="/v1/inverse-dynamics") == before + 30


def test_metrics_endpoint_serves_the_text_format_and_is_not_in_the_openapi_document(client) -> None:
    r = client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain; version=")
    assert "# TYPE hns_http_requests_total counter" in r.text
    assert "# TYPE hns_http_request_duration_seconds histogram" in r.text
    assert "/metrics" not in client.get("/openapi.json").json()["paths"]


@pytest.mark.parametrize("raw, kind", [
    (b'{"type":"urn:hns:problem:invalid-subject","title":"x"}', "invalid-subject"),
    (b'{"type":"urn:hns:problem:made-up-slug","title":"x"}', "other"),
    (b'{"type":"about:blank","title":"HTTP error"}', "other"),
    (b'{"type":"urn:hns:problem:', "other"),
    (b"", "other"),
])
def test_problem_kind_is_always_a_known_slug(raw, kind) -> None:
    assert _problem_kind(raw) == kind


# --- the multiprocess directory --------------------------------------------------------------------

def test_a_configured_metrics_directory_is_created_and_wiped_of_metric_files_only(tmp_path) -> None:
    d = tmp_path / "metrics"
    d.mkdir()
    (d / "counter_123.db").write_bytes(b"old")
    (d / "notes.txt").write_text("not ours")
    before = os.environ.get("PROMETHEUS_MULTIPROC_DIR")
    with multiprocess_dir(str(d)) as path:
        assert path == d and os.environ["PROMETHEUS_MULTIPROC_DIR"] == str(d)
        assert sorted(p.name for p in d.iterdir()) == ["notes.txt"]
    assert os.environ.get("PROMETHEUS_MULTIPROC_DIR") == before
    assert d.is_dir()  # configured: kept (wiped again at the next start)
    with multiprocess_dir(str(tmp_path / "new" / "dir")) as path:
        assert path.is_dir()


def test_without_configuration_a_fresh_directory_is_made_and_removed() -> None:
    with multiprocess_dir(None) as path:
        assert path.is_dir() and not any(path.iterdir())
        (path / "counter_1.db").write_bytes(b"x")
    assert not path.exists()


DIED = """
import os
from service import metrics
metrics.REQUESTS.labels("GET", "/livez", "200").inc(5)
metrics.IN_FLIGHT.inc(3)   # and it dies with 3 requests in flight
print(os.getpid())
"""

LIVE = """
import json, os
from service import metrics
metrics.REQUESTS.labels("GET", "/livez", "200").inc(1)
metrics.IN_FLIGHT.inc(1)
text = metrics.exposition().decode()
print(json.dumps({"files": sorted(os.listdir(os.environ["PROMETHEUS_MULTIPROC_DIR"])), "samples": [
    line for line in text.splitlines()
    if line.startswith(("hns_http_requests_total", "hns_http_requests_in_flight"))]}))
"""


def test_dead_workers_lose_their_live_gauges_and_keep_their_counters(tmp_path) -> None:
    """Two processes in multiprocess mode (fixed when service.metrics is first imported, hence
    subprocesses): one counts and exits, the other scrapes."""
    env = {**os.environ, "PROMETHEUS_MULTIPROC_DIR": str(tmp_path)}

    def run(code: str) -> str:
        return subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout

    dead = run(DIED).strip()
    assert f"gauge_livesum_{dead}.db" in os.listdir(tmp_path)
    result = json.loads(run(LIVE))
    assert f"counter_{dead}.db" in result["files"] and f"gauge_livesum_{dead}.db" not in result["files"]
    assert sorted(result["samples"]) == ["hns_http_requests_in_flight 1.0",
                                         'hns_http_requests_total{method="GET",route="/livez",status="200"} 6.0']

"""Hostile and absurd input through HTTP: every fault a 4xx problem, bounded work, browsers kept out.

In-process (TestClient) for what one request shows; tests/service/test_hostile_server.py for
what needs a real server (timeouts, disconnects, long answers, memory of a worker).
"""

from __future__ import annotations

import json
import threading
import tracemalloc

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.admission import Admission
from service.app import create_app
from service.problems import Problem
from service.settings import Settings
from tests.service.test_files_api import generic_csv

PROBLEM = "application/problem+json"


def body(n: int = 60, fs: float = 30.0, scale_t: float = 1.0, **extra) -> dict:
    t = np.arange(n) / fs * scale_t
    th = 10 * np.sin(2 * np.pi * 0.5 * t[:, None] / scale_t) * np.array([0.3, 0.6, 1.0])
    return {"time": t.tolist(), **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)}, **extra}


def assert_problem(r, status: int, pointer: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM
    p = r.json()
    if pointer is not None:
        assert pointer in [e.get("pointer") for e in p.get("errors", [])], p
    return p


@pytest.mark.parametrize("change, pointer", [
    ({"theta2": [1e200] * 60}, "/theta2/0"),                                    # GCV found no finite value: a 500
    ({"theta1": [1e10] * 60}, "/theta1/0"),                                     # |F| = 1e20 N·m was answered
    ({"processing": {"filter": "butterworth", "cutoff_hz": 1e-9, "filter_order": 8}}, "/processing/cutoff_hz"),
    ({"processing": {"sample_rate_hz": 1e-9}}, "/processing/sample_rate_hz"),  # was blamed on whittaker_order
    ({"processing": {"sample_rate_hz": 1e9}}, "/processing/sample_rate_hz"),   # 100 frames grew past 10 GB
    ({"processing": {"max_gap_s": 1e6}}, "/processing/max_gap_s"),
])
def test_absurd_values_are_422_problems_with_their_pointer(client, change, pointer) -> None:
    assert_problem(client.post("/v1/inverse-dynamics", json={**body(), **change}), 422, pointer)


def test_times_of_1e300_are_refused_not_overflowed(client) -> None:
    """times × 1e300: an OverflowError in the central differences was a 500."""
    p = assert_problem(client.post("/v1/inverse-dynamics", json=body(scale_t=1e300)), 422, "/time/1")
    assert "not a time of a recording" in p["detail"]


def test_gaps_cannot_grow_past_the_frame_budget() -> None:
    """A 1e4 s gap with max_gap_s at its cap: the grid is refused before it is allocated (413)."""
    with TestClient(create_app(Settings(max_frames=100_000))) as small:
        b = body(n=20, fs=1000.0)
        b["time"][-1] = 1e4
        b["processing"] = {"max_gap_s": 10.0, "sample_rate_hz": 1000.0, "resample": "always"}
        tracemalloc.start()
        r = small.post("/v1/inverse-dynamics", json=b)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        p = assert_problem(r, 413)
        assert "frames" in p["detail"] and peak < 50e6


def test_duplicate_keys_are_refused_not_last_wins(client) -> None:
    raw = json.dumps(body())[:-1] + ', "subject": {"mass": 70, "mass": 80}}'
    p = assert_problem(client.post("/v1/inverse-dynamics", content=raw, headers={"content-type": "application/json"}),
                       422, "/subject/mass")
    assert "twice" in p["detail"]
    r = client.post("/v1/inverse-dynamics/files", files={"files": ("a.csv", generic_csv())},
                    data={"options": '{"angle_unit": "deg", "angle_unit": "rad"}'})
    err = assert_problem(r, 422, "/angle_unit")["errors"][0]
    assert err["parameter"] == "options" and err["in"] == "form"


def test_a_foreign_page_cannot_post_from_a_visitors_browser(client) -> None:
    p = assert_problem(client.post("/v1/model", json={}, headers={"origin": "https://evil.example"}), 403)
    assert "evil.example" in p["detail"]
    assert_problem(client.post("/v1/inverse-dynamics/files", files={"files": ("a.csv", generic_csv())},
                               headers={"origin": "null"}), 403)
    assert client.post("/v1/model", json={}, headers={"origin": "http://testserver"}).status_code == 200  # its own
    assert client.post("/v1/model", json={}).status_code == 200  # no Origin: not a browser page
    assert client.get("/v1/model/urdf", headers={"origin": "https://evil.example"}).status_code == 200  # reads pass


def test_allowed_origins_get_cors_answers() -> None:
    with TestClient(create_app(Settings(allowed_origins="https://lab.example, https://other.example/"))) as c:
        pre = c.options("/v1/inverse-dynamics", headers={"origin": "https://lab.example",
                                                         "access-control-request-method": "POST",
                                                         "access-control-request-headers": "content-type"})
        assert pre.status_code == 200 and pre.headers["access-control-allow-origin"] == "https://lab.example"
        r = c.post("/v1/inverse-dynamics", json=body(), headers={"origin": "https://other.example"})
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "https://other.example"
        assert c.post("/v1/model", json={}, headers={"origin": "https://evil.example"}).status_code == 403


def test_the_api_reference_has_the_pages_security_headers(client) -> None:
    r = client.get("/docs")
    assert r.status_code == 200 and r.headers["x-content-type-options"] == "nosniff"
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "<script>" not in r.text.replace(" ", "")  # no inline script to allow
    assert "/static/js/docs.js" in r.text


def test_one_file_too_many_is_413_whatever_the_form_parsers_own_cap(client) -> None:
    """1000 files got 413 but 1001 got 400 (the multipart parser's cap of 1000)."""
    files = [("files", (f"f{i}.csv", b"t,a,b,c\n0,1,2,3\n")) for i in range(1001)]
    assert_problem(client.post("/v1/inverse-dynamics/files", files=files), 413)
    assert_problem(client.post("/v1/inverse-dynamics/files", files=files[:65]), 413)


def test_form_fields_are_named_as_fields_not_pointers(client) -> None:
    r = client.post("/v1/inverse-dynamics/files", data={"options": "{}"}, files={"other": ("a.csv", b"x")})
    p = assert_problem(r, 422)
    unknown, missing = p["errors"]  # the file was sent under a name the operation does not take
    assert unknown["parameter"] == "other" and unknown["in"] == "form" and "pointer" not in unknown
    assert missing["parameter"] == "files" and missing["in"] == "form" and "pointer" not in missing


def test_a_nul_or_newline_in_a_file_name_never_reaches_a_csv_line_raw(client) -> None:
    raw = (b'--b\r\nContent-Disposition: form-data; name="files"; filename="a\x00b%0D%0Ac=1.csv"\r\n'
           b"Content-Type: text/csv\r\n\r\n" + generic_csv() + b"\r\n--b--\r\n")
    r = client.post("/v1/inverse-dynamics/files", content=raw,
                    headers={"content-type": "multipart/form-data; boundary=b", "accept": "text/csv"})
    assert r.status_code == 200, r.text
    file_line = next(ln for ln in r.content.split(b"\r\n") if ln.startswith(b"# file: "))
    assert b"\x00" not in r.content and file_line == b"# file: a b  c=1.csv"
    assert "\x00" not in r.headers["content-disposition"]


def test_the_admission_budget_answers_503_with_retry_after() -> None:
    adm = Admission(1000)
    first = adm.acquire(800)
    with pytest.raises(Problem) as busy:
        adm.acquire(300)
    assert busy.value.type.status == 503 and busy.value.headers["Retry-After"] == "1"
    adm.release(first)
    assert adm.acquire(5000) == 5000  # larger than the budget, but alone: admitted (no legal request refused forever)
    adm.release(5000)
    assert adm.in_flight == 0


def test_a_busy_worker_answers_503_and_is_not_blocked() -> None:
    """Two heavy requests at once on a worker whose budget holds one: the second is a 503 problem."""
    app = create_app(Settings(max_frames_in_flight=40_000))  # 25,000-frame requests: above SERIAL_FRAMES
    gate, entered = threading.Event(), threading.Event()
    admission_acquire = Admission.acquire

    def slow_acquire(self, frames):  # hold the first request inside its ticket until the second has been answered
        taken = admission_acquire(self, frames)
        if not entered.is_set():
            entered.set()
            gate.wait(10)
        return taken

    with TestClient(app) as c:
        Admission.acquire = slow_acquire
        try:
            out = {}
            th = threading.Thread(target=lambda: out.setdefault("first", c.post("/v1/inverse-dynamics",
                                                                                json=body(n=25_000, fs=100.0))))
            th.start()
            assert entered.wait(10)
            second = c.post("/v1/inverse-dynamics", json=body(n=25_000, fs=100.0))
            gate.set()
            th.join(30)
        finally:
            Admission.acquire = admission_acquire
        p = assert_problem(second, 503)
        assert second.headers["retry-after"] == "1" and "budget" in p["detail"]
        assert out["first"].status_code == 200
        assert app.state.admission.in_flight == 0  # released once the answer was sent
        assert c.post("/v1/inverse-dynamics", json=body(n=25_000, fs=100.0)).status_code == 200


def test_short_requests_run_one_at_a_time_and_never_queue_behind_a_long_one(monkeypatch) -> None:
    """Requests up to SERIAL_FRAMES frames take turns on a worker (no 503, each answered); a longer
    one runs beside them, so a short request is not held up by it."""
    import service.routes.dynamics as route
    from service.admission import SERIAL_FRAMES, work_frames

    app = create_app(Settings())
    lock = threading.Lock()
    running: list[int] = []
    peak = {"short": 0, "all": 0}
    long_entered, long_gate = threading.Event(), threading.Event()
    analyse = route.analyse

    def tracked(time, *a, **k):
        n = len(time)
        with lock:
            running.append(n)
            peak["short"] = max(peak["short"], sum(1 for m in running if m <= SERIAL_FRAMES))
            peak["all"] = max(peak["all"], len(running))
        try:
            if n > SERIAL_FRAMES:
                long_entered.set()
                assert long_gate.wait(30)  # held until the short ones are done
            else:
                threading.Event().wait(0.05)
            return analyse(time, *a, **k)
        finally:
            with lock:
                running.remove(n)

    monkeypatch.setattr(route, "analyse", tracked)
    with TestClient(app) as c:
        out: dict[str, object] = {}
        long = threading.Thread(target=lambda: out.setdefault(
            "long", c.post("/v1/inverse-dynamics", json=body(n=SERIAL_FRAMES + 5_000, fs=100.0))))
        long.start()
        assert long_entered.wait(30)
        shorts = [threading.Thread(target=lambda i=i: out.setdefault(i, c.post("/v1/inverse-dynamics",
                                                                               json=body(n=300, fs=100.0))))
                  for i in range(4)]
        for t in shorts:
            t.start()
        for t in shorts:
            t.join(30)
        done_before_long = all(i in out for i in range(4))
        long_gate.set()
        long.join(60)
    assert done_before_long  # the short ones were answered while the long one was still computing
    assert all(out[i].status_code == 200 for i in range(4)) and out["long"].status_code == 200
    assert peak == {"short": 1, "all": 2}
    # the lane is chosen from the work, not the samples: 300 samples resampled to 100 kHz are not short
    from hns_core.kinematics import ProcessingSpec

    t = (np.arange(300) / 100.0).tolist()
    assert work_frames(t, ProcessingSpec()) == 300
    assert work_frames(t, ProcessingSpec(sample_rate_hz=1e5)) > SERIAL_FRAMES
    assert work_frames([0.0, 0.01, 0.02, 1e4], ProcessingSpec()) > SERIAL_FRAMES  # a long gap to fill


def test_a_streamed_answer_is_the_same_bytes(client, monkeypatch) -> None:
    import service.encoders as enc

    b = body(n=400, fs=100.0)
    whole = client.post("/v1/inverse-dynamics", json=b)
    csv_whole = client.post("/v1/inverse-dynamics", json=b, headers={"accept": "text/csv"})
    monkeypatch.setattr(enc, "STREAM_FRAMES", 10)
    monkeypatch.setattr("service.encoders.json._ROWS", 7)
    streamed = client.post("/v1/inverse-dynamics", json=b)
    csv_streamed = client.post("/v1/inverse-dynamics", json=b, headers={"accept": "text/csv"})
    assert "content-length" not in streamed.headers  # sent in pieces
    assert streamed.content == whole.content and csv_streamed.content == csv_whole.content


def test_a_batch_ticket_is_admitted_as_one_and_released_once() -> None:
    from service.admission import BatchTicket

    adm = Admission(1000)
    alone = BatchTicket(adm, {0: 600, 2: 600})  # over the budget, but alone on the worker: admitted
    alone.resize(0, 700)  # its own other file is not another request
    assert adm.in_flight == 1300 and alone.shares == {0: 700, 2: 600}
    alone.release()
    other = adm.acquire(1)
    with pytest.raises(Problem):
        BatchTicket(adm, {0: 600, 2: 600})
    assert adm.in_flight == 1
    batch = BatchTicket(adm, {0: 300, 2: 300})
    batch.resize(0, 350)
    with pytest.raises(Problem) as busy:  # growing past the budget while another request holds some of it
        batch.resize(2, 700)
    assert busy.value.type.status == 503 and adm.in_flight == 651 and batch.shares == {0: 350, 2: 300}
    batch.resize(2, 10)
    assert adm.in_flight == 361
    batch.release()
    batch.release()
    batch.resize(0, 5000)  # late, from a thread still running after a cancelled request: nothing
    assert adm.in_flight == other == 1 and BatchTicket(adm, {}).held == 0

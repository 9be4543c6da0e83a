"""Issue 19, rows 1 and 2, through HTTP: a file's frames and memory are taken from its header,
before the reader runs. A C3D whose header asks for more than the frame limit, or whose read would
not fit the worker's budget of frames in flight, is refused without ezc3d being called."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from hns_core.readers import c3d
from service.admission import BYTES_PER_FRAME, file_ticket
from service.app import create_app
from service.settings import Settings
from tests.readers.c3d_builder import build_c3d
from tests.service.test_files_api import upload

MARKERS = {"landmarks": {"base": "P1", "c7": "P2", "head_joint": "P3", "vertex": "P4"}, "forward": [1, 0, 0]}


@pytest.fixture
def decodes(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The files ezc3d is handed (the reader's decode step, watched: it still runs)."""
    seen: list[str] = []
    decode = c3d._decode

    def watched(data: bytes, filename: str, lay: object) -> object:
        seen.append(filename)
        return decode(data, filename, lay)

    monkeypatch.setattr(c3d, "_decode", watched)
    return seen


def _walk(frames: int) -> bytes:
    t = np.arange(frames) / 100.0
    pts = np.zeros((4, frames, 3))
    for k, (x, z) in enumerate([(0, 900), (20, 1400), (60, 1550), (40, 1700)]):
        pts[k, :, 0] = x + 10 * np.sin(t + k)
        pts[k, :, 2] = z
    return build_c3d(pts)


def test_row_1_a_3_kb_c3d_asking_for_gigabytes_is_that_file_s_problem(client, decodes) -> None:
    bomb = build_c3d(np.ones((1, 120, 3)), groups={"ANALOG": {"RATE": 1e8}})
    r = upload(client, [("bomb.c3d", bomb), ("walk.c3d", _walk(300))], MARKERS)
    assert r.status_code == 200, r.text
    bad, good = r.json()["files"]
    assert bad["status"] == "error" and bad["problem"]["status"] == 422
    assert "C3D_MAX_ANALOG_SAMPLES" in bad["problem"]["detail"] and "ANALOG:USED = 0" in bad["problem"]["detail"]
    assert good["status"] == "ok", good
    assert decodes == ["walk.c3d"]  # the bomb never reached ezc3d


def test_row_2_frames_over_the_limit_are_refused_from_the_header(decodes) -> None:
    with TestClient(create_app(Settings(max_frames=1000))) as small:
        r = upload(small, [("long.c3d", _walk(1500)), ("ok.c3d", _walk(900))], MARKERS)
        resampled = upload(small, [("ok.c3d", _walk(900))], {**MARKERS, "processing": {"sample_rate_hz": 200}})
    assert r.status_code == 200, r.text
    long, ok = r.json()["files"]
    assert long["problem"]["status"] == 413 and long["problem"]["errors"][0]["file"] == "long.c3d"
    assert "1500 frames; the limit is 1000 (from the file's header, before reading it)" in long["problem"]["detail"]
    assert ok["status"] == "ok"
    # 900 frames at 100 Hz are 1,799 at 200 Hz: over the limit, and known before the read too (the only
    # file failed: its problem is the answer)
    assert resampled.status_code == 413 and "1799 at 200 Hz" in resampled.json()["detail"], resampled.text
    assert decodes == ["ok.c3d"]


def test_row_2_a_read_larger_than_the_free_budget_is_a_503_before_the_read(decodes) -> None:
    """The read's memory counts against the frames in flight: with another request holding most of the
    budget, a C3D of 40 markers is refused at once (503, Retry-After) and ezc3d is not called."""
    data = build_c3d(np.ones((40, 2000, 3)))
    pre = c3d.preflight(type("P", (), {"data": data, "filename": "m.c3d"})())
    from hns_core.kinematics import ProcessingSpec

    need = file_ticket(pre, ProcessingSpec(), 2_000_000, "m.c3d")
    assert need == -(-pre.read_bytes // BYTES_PER_FRAME) > 2000  # the read, not its 2,000 frames, sets the ticket
    app = create_app(Settings(max_frames_in_flight=need + 5000))
    with TestClient(app) as c:
        app.state.admission.acquire(10_000)  # another request in flight
        r = upload(c, [("m.c3d", data)], MARKERS)
        assert r.status_code == 503 and r.headers["retry-after"] == "1", r.text
        app.state.admission.release(10_000)
        alone = upload(c, [("m.c3d", data)], MARKERS)
    assert alone.status_code == 422, alone.text  # read, then refused for its landmarks (all at one point)
    assert decodes == ["m.c3d"]  # read once: when the budget allowed it
    assert app.state.admission.in_flight == 0


@pytest.fixture
def analysed(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The recordings the file endpoint analyses (watched: the analysis still runs)."""
    import service.routes.files as route

    seen: list[str] = []
    analyse = route.analyse_recording

    def watched(recording, *args, **kwargs):
        seen.append(recording.filename)
        return analyse(recording, *args, **kwargs)

    monkeypatch.setattr(route, "analyse_recording", watched)
    return seen


def _csv_ticket(data: bytes, name: str) -> int:
    from hns_core.kinematics import ProcessingSpec
    from hns_core.readers import identify

    return file_ticket(identify(data, name).preflight(), ProcessingSpec(), Settings().max_frames, name)


def test_a_batch_that_does_not_fit_a_busy_worker_is_a_503_before_any_file_is_analysed(analysed) -> None:
    """The batch is admitted as one, before its first file is read: with another request holding the
    budget, a batch whose first file would fit but not the two together is refused at once."""
    from tests.service.test_files_api import generic_csv

    files = [("a.csv", generic_csv()), ("b.csv", generic_csv())]
    one = _csv_ticket(files[0][1], "a.csv")
    app = create_app(Settings(max_frames_in_flight=10_000 + one + one // 2))
    with TestClient(app) as c:
        app.state.admission.acquire(10_000)  # another request in flight
        r = upload(c, files, {})
        assert app.state.admission.in_flight == 10_000  # the batch took nothing, or gave it all back
        app.state.admission.release(10_000)
        again = upload(c, files, {})
    assert r.status_code == 503 and r.headers["retry-after"] == "1", r.text
    assert r.json()["type"] == "urn:hns:problem:busy"
    assert analysed == ["a.csv", "b.csv"]  # only the retry's: the refused batch analysed nothing
    assert again.status_code == 200 and again.json()["ok"] == 2
    assert app.state.admission.in_flight == 0


def test_a_batch_over_the_budget_runs_alone_on_an_idle_worker(analysed) -> None:
    """Each file fits the budget, the batch does not: alone on its worker it is computed, as a single
    request over the budget is (its own files are not other requests, when admitted or resized)."""
    from tests.service.test_files_api import generic_csv

    files = [("a.csv", generic_csv()), ("b.csv", generic_csv()), ("c.csv", generic_csv())]
    one = _csv_ticket(files[0][1], "a.csv")
    app = create_app(Settings(max_frames_in_flight=one + one // 2))
    with TestClient(app) as c:
        r = upload(c, files, {})
        assert app.state.admission.in_flight == 0  # released once the answer was sent
    assert r.status_code == 200, r.text
    assert r.json()["ok"] == 3 and analysed == ["a.csv", "b.csv", "c.csv"]


def test_a_batch_with_unreadable_files_answers_the_others_and_releases_every_ticket(analysed) -> None:
    """Files refused at their preflight (a damaged zip, an empty file: no ticket) and files that fail in
    their read (after admission) are their own problems; the others are computed; nothing stays held."""
    from tests.service.test_files_api import generic_csv

    broken = b"time,trunk,neck,head\n0,1,2,3\n0.1,1,abc,3\n"
    files = [("a.csv", generic_csv()), ("damaged.xlsx", b"PK\x03\x04garbage"), ("empty.csv", b""),
             ("c.bin", bytes(range(256))), ("broken.csv", broken), ("d.csv", generic_csv())]
    app = create_app(Settings(max_frames_in_flight=_csv_ticket(generic_csv(), "a.csv")))
    with TestClient(app) as c:
        app.state.admission.acquire(1)  # another request, so the batch is not alone on the worker
        r = upload(c, files, {})
        assert app.state.admission.in_flight == 1
        app.state.admission.release(1)
        alone = upload(c, files, {})
        assert app.state.admission.in_flight == 0
    assert r.status_code == 503, r.text  # the good files' tickets do not fit beside it
    assert alone.status_code == 200 and alone.headers["hns-files-failed"] == "4", alone.text
    body = alone.json()
    assert [f["status"] for f in body["files"]] == ["ok", "error", "error", "error", "error", "ok"]
    damaged, empty, binary, bad = (f["problem"] for f in body["files"][1:5])
    assert damaged["type"] == "urn:hns:problem:unreadable-file" and damaged["file"] == "damaged.xlsx"
    assert "the zip archive is damaged" in damaged["detail"] and damaged["status"] == 422
    assert "the file is empty" in empty["detail"] and empty["errors"][0]["file"] == "empty.csv"
    assert "binary file" in binary["detail"]
    assert (bad["errors"][0]["line"], bad["errors"][0]["column"]) == (3, 3)
    assert analysed == ["a.csv", "d.csv"]


def test_inspect_admits_its_files_before_reading_any(monkeypatch) -> None:
    """/v1/inspect takes every file's read memory from its header first: a busy worker refuses the
    request before any file is read, and an idle one inspects them all."""
    import service.routes.files as route
    from hns_core.readers import identify
    from service.admission import read_ticket
    from tests.service.test_files_api import generic_csv

    seen: list[str] = []
    inspect_recording = route.inspect_recording
    monkeypatch.setattr(route, "inspect_recording", lambda rec: seen.append(rec.filename) or inspect_recording(rec))
    files = [("files", ("a.csv", generic_csv())), ("files", ("b.csv", generic_csv()))]
    read = read_ticket(identify(generic_csv(), "a.csv").preflight())
    app = create_app(Settings(max_frames_in_flight=1000 + read + read // 2))
    with TestClient(app) as c:
        app.state.admission.acquire(1000)
        busy = c.post("/v1/inspect", files=files)
        assert app.state.admission.in_flight == 1000
        app.state.admission.release(1000)
        idle = c.post("/v1/inspect", files=files)
        assert app.state.admission.in_flight == 0
    assert busy.status_code == 503 and busy.headers["retry-after"] == "1", busy.text
    assert idle.status_code == 200 and [f["status"] for f in idle.json()["files"]] == ["ok", "ok"]
    assert seen == ["a.csv", "b.csv"]

"""A worker takes no traffic before its warm-up is done, so no request meets a cold worker.

uvicorn runs the app's lifespan (which builds and runs the default chain) before the worker
listens on the socket the workers share: until one is warm a connection is refused (a probe
fails at once), and while only one is warm it takes every connection; the other joins when
its warm-up is done. Kubernetes' probes rely on this (deploy/kubernetes,
docs/deploy.md). Checked on a real 2-worker server whose warm-up waits for a token per worker.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.server


def served_by(log: Path, request_id: str) -> int | None:
    for line in log.read_text().splitlines():
        if line.startswith("{"):
            rec = json.loads(line)
            if rec.get("logger") == "hns.access" and rec.get("request_id") == request_id:
                return rec["pid"]
    return None


def ready(client: httpx.Client, log: Path, tag: str) -> tuple[int, int]:
    """(status, pid that answered) of GET /readyz on a new connection."""
    r = client.get("/readyz", headers={"X-Request-ID": tag})
    for _ in range(200):
        pid = served_by(log, tag)
        if pid is not None:
            return r.status_code, pid
        time.sleep(0.02)
    raise AssertionError(f"no access line for {tag}")


def test_no_worker_answers_before_its_warm_up(tmp_path) -> None:
    gate = tmp_path / "gate"
    gate.mkdir()
    log = tmp_path / "server.log"
    port = free_port()
    env = {**os.environ, "HNS_TEST_GATE": str(gate), "HNS_LOG_LEVEL": "info"}
    env.pop("PROMETHEUS_MULTIPROC_DIR", None)
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "tests.service.gated_app:app", "--host",
                                 "127.0.0.1", "--port", str(port), "--workers", "2", "--no-access-log"],
                                cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    fresh = dict(base_url=url, limits=httpx.Limits(max_keepalive_connections=0))
    try:
        # Both workers held in their warm-up: the socket is bound but nobody listens yet (a worker
        # starts listening once its start-up is done), so a connection is refused; not even a 503.
        deadline = time.monotonic() + 60
        while log.read_text().count("Waiting for application startup.") < 2:
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        for _ in range(3):
            with pytest.raises(httpx.ConnectError), httpx.Client(timeout=10, **fresh) as c:
                c.get("/readyz")

        # One token: one worker warms and then answers every connection, ready.
        (gate / "token-1").touch()
        with httpx.Client(timeout=60, **fresh) as c:
            deadline = time.monotonic() + 60
            while True:  # refused until that worker's warm-up is done
                try:
                    answers = [ready(c, log, "one-first")]
                    break
                except httpx.ConnectError:
                    assert time.monotonic() < deadline, log.read_text()
                    time.sleep(0.1)
            answers += [ready(c, log, f"one-{i}") for i in range(20)]
        assert {status for status, _ in answers} == {200}
        assert len({pid for _, pid in answers}) == 1

        # The second token: the other worker joins once it is warm.
        (gate / "token-2").touch()
        seen: set[int] = set()
        with httpx.Client(timeout=60, **fresh) as c:
            for i in range(400):
                status, pid = ready(c, log, f"two-{i}")
                assert status == 200
                seen.add(pid)
                if len(seen) == 2:
                    break
        assert len(seen) == 2, "the second worker never took a connection"
        assert {p.name for p in gate.iterdir()} == {f"taken-by-{pid}" for pid in seen}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

"""What a real server leaves behind when it stops, is interrupted or is flooded: processes, files, memory, sockets.

Each test counts what a long-running pod would accumulate (a directory in ``/tmp``, a process, a file
descriptor, resident memory) on a real ``python -m service`` (tests/conftest.py's running_server)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
import time

import pytest
from websockets.asyncio.client import connect

from tests.conftest import running_server

pytestmark = pytest.mark.server


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


async def _relearning_stream(url: str, seconds: float = 12.0, rate: float = 100.0) -> dict:
    """A binary stream of ``seconds`` of frames, sent faster than real time, long enough for relearning steps
    (their learning process and its fork server start at the first); returns the summary."""
    async with connect(url.replace("http://", "ws://") + "/v1/stream", max_size=None) as ws:
        await ws.send(json.dumps({"type": "start", "sample_rate_hz": rate, "angle_unit": "rad"}))
        json.loads(await ws.recv())
        n = int(seconds * rate)
        for k in range(0, n, 50):
            await ws.send(b"".join(struct.pack("<4d", j / rate, 0.1 * (j % 37) / 37, 0.2, 0.3 + 0.001 * j)
                                   for j in range(k, min(n, k + 50))))
            await asyncio.sleep(0.02)  # the learning steps run while frames come
        await ws.send(json.dumps({"type": "stop"}))
        summary = None
        async for m in ws:
            if isinstance(m, str) and json.loads(m)["type"] == "summary":
                summary = json.loads(m)
        return summary


def test_a_one_worker_server_stopped_by_sigterm_exits_0_and_removes_its_metrics_directory(tmp_path) -> None:
    """uvicorn drains on SIGTERM, then raises it again with the handler it found: the default one killed the
    process there, so the metrics directory `python -m service` made (removed in a `finally`) was left, one
    per run (1,057 of them in this machine's /tmp), and the server exited with -15."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    with running_server(tmp_path / "server.log", HNS_WORKERS="1", TMPDIR=str(tmp)) as (url, proc):
        made = [p.name for p in tmp.iterdir()]
        assert any(n.startswith("hns-metrics-") for n in made), made
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    assert sorted(p.name for p in tmp.iterdir()) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads processes from /proc")
def test_workers_stopped_by_sigterm_leave_no_process_and_no_directory_of_their_learning_process(tmp_path) -> None:
    """Two workers, one of which has run a stream's relearning steps (its learning process and multiprocessing's
    fork server, whose socket lives in a `pymp-*` directory of the worker's): after SIGTERM the server exits
    with 0, and no process of it and nothing in its temporary directory is left. Each worker died of the
    signal uvicorn raises again after draining, so multiprocessing's finalizers never removed the directory."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    with running_server(tmp_path / "server.log", TMPDIR=str(tmp)) as (url, proc):
        summary = asyncio.run(asyncio.wait_for(_relearning_stream(url), 120))
        assert summary is not None and summary["frames_out"] > 0
        descendants = _children(proc.pid)
        made = sorted(p.name for p in tmp.iterdir())
        assert any(n.startswith("pymp-") for n in made), made  # the fork server was started
        assert len(descendants) >= 5, descendants  # resource tracker, 2 workers, fork server, learning process
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in descendants) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [p for p in descendants if _alive(p)] == []
    assert sorted(p.name for p in tmp.iterdir()) == []

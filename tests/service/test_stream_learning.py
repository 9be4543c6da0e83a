"""A worker's relearning steps for its streams: paced, one at a time, in a learning process of the worker's own
(service/routes/stream.py, Streams.relearn), with a thread when that process cannot be had; the model learnt is
the one the step computes in place."""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import threading

import numpy as np
import pytest

from hns_core.analysis import AnalysisOptions
from hns_core.streaming import StreamConfig, StreamProcessor
from service.routes import stream


def _job():
    fs = 100.0
    t = np.arange(400) / fs
    y = np.column_stack([0.2 * np.sin(2 * np.pi * 0.5 * t), 0.3 * np.sin(2 * np.pi * 0.8 * t + 0.3),
                         0.25 * np.sin(2 * np.pi * 1.1 * t + 1.0)])
    y += np.random.default_rng(5).normal(0, 0.003, y.shape)
    proc = StreamProcessor(StreamConfig.create(sample_rate_hz=fs, options=AnalysisOptions(angle_unit="rad")),
                           learn_inline=False)
    proc.push(t, y)
    assert proc.pending is not None
    return proc.pending


def _same(a, b) -> None:
    assert a.stacked.shape == b.stacked.shape
    np.testing.assert_array_equal(a.stacked, b.stacked)
    assert [c.lam for c in a.channels] == [c.lam for c in b.channels]
    np.testing.assert_array_equal(a.band.factor, b.band.factor)


def test_a_relearning_step_runs_in_the_workers_learning_process_and_learns_the_same_model():
    job = _job()
    here = job.run()
    streams = stream.Streams()

    async def go():
        first = await streams.relearn(job)
        pid = await asyncio.get_running_loop().run_in_executor(streams._pool, os.getpid)
        return first, pid

    try:
        model, pid = asyncio.run(go())
        assert streams._pool is not None and not streams._pool_failed and pid != os.getpid()
    finally:
        streams.close()
    _same(model, here)


def test_steps_are_paced_to_their_share_of_the_time(monkeypatch):
    """After a step of d seconds the next one waits (1/RELEARN_DUTY − 1)·d (a clock of the test's own: steps that
    take 20 ms each, on the thread path)."""
    clock = [100.0]
    waits: list[float] = []

    class Step:
        def run(self):
            clock[0] += 0.02
            return "model"

    real_sleep, here = asyncio.sleep, threading.get_ident()

    async def sleep(seconds, *args, **kwargs):
        if threading.get_ident() != here:  # another loop's (a session TestClient's event-loop watch): untouched
            return await real_sleep(seconds, *args, **kwargs)
        waits.append(seconds)
        clock[0] += seconds

    monkeypatch.setattr(multiprocessing, "get_context", lambda method: (_ for _ in ()).throw(OSError("none")))
    monkeypatch.setattr(stream, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(stream.asyncio, "sleep", sleep)
    streams = stream.Streams()

    async def go():
        return [await streams.relearn(Step()) for _ in range(3)]

    assert asyncio.run(go()) == ["model"] * 3
    assert waits == pytest.approx([(1 / stream.RELEARN_DUTY - 1) * 0.02] * 2, rel=1e-9)


def test_without_a_learning_process_steps_run_on_a_thread(monkeypatch):
    def refuse(method):
        raise OSError("no forkserver here")

    monkeypatch.setattr(multiprocessing, "get_context", refuse)
    job = _job()
    streams = stream.Streams()
    model = asyncio.run(streams.relearn(job))
    assert streams._pool_failed and streams._pool is None
    _same(model, job.run())


def test_the_learning_process_runs_at_the_lowest_priority():
    """Relearning is background work: the live frames' worker must not wait for it (service/learning_process.py)."""
    streams = stream.Streams()

    async def go():
        await streams.relearn(_job())
        loop = asyncio.get_running_loop()
        return (await loop.run_in_executor(streams._pool, os.sched_getscheduler, 0),
                await loop.run_in_executor(streams._pool, os.nice, 0))

    try:
        policy, nice = asyncio.run(go())
    finally:
        streams.close()
    assert policy == os.SCHED_IDLE or nice == 19


_WORKER = """
import asyncio, json, os, signal, sys, time
from service.routes import stream
from tests.service.test_stream_learning import _job
streams = stream.Streams()
asyncio.run(streams.relearn(_job()))
(learner,) = streams._pool._processes
server = int(open(f"/proc/{learner}/stat").read().rsplit(")", 1)[1].split()[1])
print(json.dumps([learner, server]), flush=True)
if sys.argv[1] == "exit":
    os._exit(0)  # no shutdown of the pool: a worker that crashed, or exited past its lifespan
time.sleep(600)  # until the test kills it
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads processes from /proc")
@pytest.mark.parametrize("how", ["kill -9", "exit"])
def test_the_learning_process_and_its_fork_server_end_with_the_worker(how):
    """A pool's worker waits on its queue for ever and the fork server lives while it does: a worker killed, or
    ending without shutting its pool down, left both (~300 MB) running until the pod ended."""
    import json
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    p = subprocess.Popen([sys.executable, "-c", _WORKER, "exit" if how == "exit" else "wait"], cwd=root,
                         stdout=subprocess.PIPE, text=True)
    try:
        learner, server = json.loads(p.stdout.readline())
        assert _alive(learner) and _alive(server)
        if how == "kill -9":
            p.send_signal(signal.SIGKILL)
        p.wait(30)
        deadline = time.monotonic() + 20
        while (_alive(learner) or _alive(server)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(learner) and not _alive(server), f"left running after the worker's {how}"
    finally:
        p.kill()
        p.wait()
        p.stdout.close()

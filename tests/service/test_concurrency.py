"""Concurrent requests are independent: each gets exactly the answer it gets alone.

Against a real uvicorn server with 2 worker processes, and in-process through the thread pool
(where requests share one process and its chain cache, but never a Pinocchio Data).
"""

from __future__ import annotations

import concurrent.futures

import httpx
import numpy as np


def request(i: int) -> dict:
    t = np.arange(400) / 100
    rng = np.random.default_rng(i)
    A = rng.uniform(5, 30, 3)
    f = rng.uniform(0.2, 1.5, 3)
    th = A * np.sin(2 * np.pi * f * t[:, None])
    return {"time": t.tolist(), **{f"theta{j + 1}": th[:, j].tolist() for j in range(3)},
            "subject": {"height": 1.5 + 0.05 * i, "mass": 50 + 3 * i, "stiffness": [100.0 * i, 0, 50.0 * i]},
            "model": "nonlinear" if i % 3 else "linear"}


def run_concurrently(post, bodies, workers=8):
    with concurrent.futures.ThreadPoolExecutor(workers) as ex:
        return list(ex.map(post, bodies))


def test_concurrent_requests_on_a_real_server_match_their_answers_alone(server) -> None:
    bodies = [request(i) for i in range(8)]
    with httpx.Client(base_url=server, timeout=60) as c:
        alone = [c.post("/v1/inverse-dynamics", json=b).json() for b in bodies]
        together = run_concurrently(lambda b: c.post("/v1/inverse-dynamics", json=b).json(), bodies * 3)
    for i, answer in enumerate(together):
        expected = alone[i % len(bodies)]
        for key in ("F1", "F2", "F3", "M", "time"):
            assert answer[key] == expected[key], (i, key)
        assert answer["subject"] == expected["subject"]


def test_concurrent_requests_in_process_match_their_answers_alone(client) -> None:
    bodies = [request(i) for i in range(6)]
    alone = [client.post("/v1/inverse-dynamics", json=b).json()["F2"] for b in bodies]
    together = run_concurrently(lambda b: client.post("/v1/inverse-dynamics", json=b).json()["F2"], bodies * 4)
    assert together == alone * 4

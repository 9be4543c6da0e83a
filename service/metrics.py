"""The service's Prometheus metrics, and their exposition for ``GET /metrics``.

Every uvicorn worker is its own process, so a counter kept in memory would count only the
requests of whichever worker answers the scrape. In **multiprocess mode** (prometheus-client's,
chosen when ``PROMETHEUS_MULTIPROC_DIR`` names a directory before this module is imported)
each worker writes its values to memory-mapped files in that directory and any worker's
``/metrics`` sums them all. ``python -m service`` creates that directory fresh before the
workers start (``service.observability.multiprocess_dir``). Without it (``uvicorn
service.app:app``, or in-process tests) the values live in this process and ``/metrics``
shows this process's.

Importing this module fixes the mode: ``service/observability.py`` imports it only when the
app is built, after the launcher has set the directory.

| metric | type | labels |
|---|---|---|
| ``hns_http_requests_total`` | counter | ``method``, ``route``, ``status`` |
| ``hns_http_request_duration_seconds`` | histogram | ``method``, ``route`` |
| ``hns_http_requests_in_flight`` | gauge (sum over live workers) | |
| ``hns_frames_processed_total`` | counter | ``route`` |
| ``hns_files_processed_total`` | counter | ``route`` |
| ``hns_refusals_total`` | counter | ``status``, ``kind`` |
| ``hns_streams_open`` | gauge (sum over live workers) | |
| ``hns_stream_frames_in_total`` | counter | |
| ``hns_stream_frames_out_total`` | counter | |
| ``hns_stream_lag_seconds`` | histogram | (the lag each stream was started with) |
| ``hns_stream_answer_seconds`` | histogram | (a message's arrival to its answers queued, one message in 8) |
| ``hns_stream_closes_total`` | counter | ``code`` (the WebSocket close code) |
| ``hns_connections_closed_total`` | counter | ``reason`` |
| ``hns_event_loop_lag_seconds`` | histogram | |

``route`` is the route's template (``/v1/model/urdf``), never the raw path, or ``unmatched``
when no route matches (404s); ``method`` is one of the standard methods or ``other``; so
every label has a small, fixed set of values whatever clients send.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
    multiprocess,
)

from . import metric_files

__all__ = ["MULTIPROCESS_DIR", "REGISTRY", "REQUESTS", "DURATION", "IN_FLIGHT", "FRAMES", "FILES", "REFUSALS",
           "STREAMS_OPEN", "STREAM_FRAMES_IN", "STREAM_FRAMES_OUT", "STREAM_LAG", "STREAM_ANSWER", "STREAM_CLOSES",
           "STREAM_MESSAGES_DIRECT",
           "CONNECTIONS_CLOSED", "LOOP_LAG",
           "CONTENT_TYPE", "exposition", "sweep_dead_workers"]

#: The directory of multiprocess mode, or None in single-process mode.
MULTIPROCESS_DIR: str | None = (os.environ.get("PROMETHEUS_MULTIPROC_DIR")
                                or os.environ.get("prometheus_multiproc_dir") or None)
if MULTIPROCESS_DIR:
    os.makedirs(MULTIPROCESS_DIR, exist_ok=True)  # the launcher made it; a bare `uvicorn` run may not have

CONTENT_TYPE = CONTENT_TYPE_LATEST

#: This process's metrics. In multiprocess mode the exposition reads the files instead.
REGISTRY = CollectorRegistry(auto_describe=True)

#: Latency buckets, s: a 1000-frame request takes a few ms, a million frames about ten seconds.
BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0)

REQUESTS = Counter("hns_http_requests", "HTTP requests answered, by method, route template and status.",
                   ["method", "route", "status"], registry=REGISTRY)
DURATION = Histogram("hns_http_request_duration_seconds",
                     "Time from the request's arrival to the end of its answer, by method and route template.",
                     ["method", "route"], buckets=BUCKETS, registry=REGISTRY)
IN_FLIGHT = Gauge("hns_http_requests_in_flight", "Requests being handled now, summed over the live workers.",
                  multiprocess_mode="livesum", registry=REGISTRY)
FRAMES = Counter("hns_frames_processed", "Frames of trajectories in requests answered with success, by route.",
                 ["route"], registry=REGISTRY)
FILES = Counter("hns_files_processed", "Uploaded files in requests answered with success, by route.",
                ["route"], registry=REGISTRY)
REFUSALS = Counter("hns_refusals", "Requests refused with a problem document (4xx, 503), by status and "
                   "problem type (the slug of urn:hns:problem:<slug>).", ["status", "kind"], registry=REGISTRY)
LOOP_LAG = Histogram("hns_event_loop_lag_seconds",
                     "How late each worker's event loop ran a 50 ms timer: the longest any request (a probe "
                     "included) waited for the loop at that moment.", buckets=(0.001, 0.005, 0.01, 0.025, 0.05,
                                                                             0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
                     registry=REGISTRY)
CONNECTIONS_CLOSED = Counter("hns_connections_closed", "Connections closed without an answer before a request "
                             "head was complete, by reason (header_timeout: nothing sent in time; "
                             "pending_per_client, pending_total: the oldest pending connection, to make room).",
                             ["reason"], registry=REGISTRY)

STREAMS_OPEN = Gauge("hns_streams_open", "Open /v1/stream WebSockets, summed over the live workers.",
                     multiprocess_mode="livesum", registry=REGISTRY)
STREAM_FRAMES_IN = Counter("hns_stream_frames_in", "Frames received on /v1/stream.", registry=REGISTRY)
STREAM_FRAMES_OUT = Counter("hns_stream_frames_out", "Frames answered on /v1/stream.", registry=REGISTRY)
STREAM_LAG = Histogram("hns_stream_lag_seconds", "The lag (s of recording) each /v1/stream was started with.",
                       buckets=(0.01, 0.025, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0), registry=REGISTRY)
STREAM_ANSWER = Histogram("hns_stream_answer_seconds", "From a /v1/stream message's arrival to its answers queued "
                          "for the socket (the server's share of a frame's latency), one message in 8.",
                          buckets=(0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0),
                          registry=REGISTRY)
STREAM_CLOSES = Counter("hns_stream_closes", "/v1/stream WebSockets closed, by close code.", ["code"],
                        registry=REGISTRY)
STREAM_MESSAGES_DIRECT = Counter("hns_stream_messages_direct", "/v1/stream data messages handed to their stream "
                                 "straight from the WebSocket protocol (service/ws.py), not through ASGI.",
                                 registry=REGISTRY)

_LIVE_GAUGE = re.compile(r"gauge_live\w*?_(\d+)\.db\Z")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_dead_workers(path: str | None = None) -> list[int]:
    """``mark_process_dead`` for every worker that left live-gauge files and no longer runs (it
    crashed, or uvicorn replaced it): its requests in flight stop counting. Its counters stay,
    so that they never go backwards. Returns the pids swept."""
    path = path or MULTIPROCESS_DIR
    if not path:
        return []
    dead = sorted({int(m.group(1)) for f in Path(path).iterdir() if (m := _LIVE_GAUGE.match(f.name))} - {os.getpid()})
    dead = [pid for pid in dead if not _alive(pid)]
    for pid in dead:
        multiprocess.mark_process_dead(pid, path)
    return dead


def supervised() -> bool:
    """True under ``python -m service``'s supervisor, which merges dead workers' files itself (and must
    read a dead worker's in-flight gauge before anything removes it)."""
    return bool(os.environ.get("HNS_SUPERVISOR_PID"))


def exposition() -> bytes:
    """The Prometheus text exposition: every worker's values summed in multiprocess mode, read under the
    directory's shared lock (a merge of dead workers' files never shows half done)."""
    if MULTIPROCESS_DIR is None:
        return generate_latest(REGISTRY)
    if not supervised():
        sweep_dead_workers()
    registry = CollectorRegistry()
    multiprocess.MultiProcessCollector(registry, path=MULTIPROCESS_DIR)
    with metric_files.locked(MULTIPROCESS_DIR, exclusive=False):
        return generate_latest(registry)

"""The master process of ``python -m service``: uvicorn's supervisor, accounting for what a worker's
death costs.

uvicorn's supervisor restarts a worker that died (killed by the OOM killer, a crash, ``kill -9``)
or stopped answering its health check, and logs "Child process [pid] died": the requests the
worker had in flight are lost, their clients see the connection drop, and nothing says how many.
:class:`Supervisor` adds, for each worker replaced:

* one error line from the master (logger ``hns.supervisor``): the pid, how it ended (exit code,
  signal, or killed for not answering), and the number of requests it had in flight (its
  ``hns_http_requests_in_flight`` gauge, which it kept current in the metrics directory);
* ``hns_worker_deaths_total{reason="died"|"unresponsive"}`` and ``hns_requests_lost_total`` in
  ``/metrics``, counted in the directory's archive;
* its metric files merged into the archive and removed (``service/metric_files.py``), as are those
  of every worker that left otherwise (a restart): the directory and ``/metrics`` stay bounded
  however many workers come and go.

A worker that has not yet said it serves is not killed for a silent health check before
:data:`STARTUP_S` (uvicorn kills it after ``timeout_worker_healthcheck``, 20 s here, which a cold
start on a loaded machine can exceed: the workers were then killed and restarted in a loop).
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path
from socket import socket

from uvicorn.config import STARTUP_FAILURE, Config
from uvicorn.supervisors.multiprocess import Multiprocess, Process, logger

from . import metric_files

__all__ = ["ServerConfig", "Supervisor", "die_with", "die_with_supervisor"]

log = logging.getLogger("hns.supervisor")

STARTUP_S = 120.0
"""How long a worker may take to start serving before a silent health check counts as a hang: its
warm-up (the default chain built and run, compiled kernels) holds the interpreter for long stretches
on a loaded machine, and the pod's startupProbe allows 2 minutes too."""

DEATHS = ("hns_worker_deaths", "Workers that died or were killed for not answering uvicorn's health check, and were "
          "replaced, by reason (died, unresponsive).")
LOST = ("hns_requests_lost", "Requests a worker had in flight when it died: their clients got no answer.")


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(0)


class ServerConfig(Config):
    """uvicorn's Config, with SIGTERM ending a process by a normal exit (status 0) once uvicorn has drained.

    uvicorn takes SIGTERM while it serves, drains, then restores the handler it found and raises the signal
    again. With the default handler that killed the process there and then, so nothing registered for its exit
    ran: a one-worker server left its metrics directory (``hns-metrics-*``, made by ``python -m service`` and
    removed in a ``finally`` that never ran) and exited with -15; every worker of a supervisor left
    multiprocessing's directory of its stream-learning fork server (``pymp-*``, removed by a finalizer at the
    worker's exit). ``configure_logging`` runs in every process uvicorn serves from, the launcher's own and each
    worker's (``uvicorn._subprocess.subprocess_started``), before uvicorn saves the handlers it will restore, so
    the handler put here is the one its second SIGTERM meets. A supervisor's own SIGTERM is uvicorn's (it
    replaces this one) and it already exits with 0."""

    def configure_logging(self) -> None:
        super().configure_logging()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, _exit_on_sigterm)


def die_with_supervisor() -> None:
    """In a worker: be sent SIGTERM (and so drain, then exit) if the supervisor dies, instead of serving
    on as an orphan that nothing restarts or stops."""
    parent = os.environ.get("HNS_SUPERVISOR_PID")
    if parent:
        die_with(int(parent))


def die_with(parent: int, sig: signal.Signals = signal.SIGTERM) -> None:
    """Be sent ``sig`` when the calling thread's parent process ``parent`` dies (Linux's PR_SET_PDEATHSIG;
    elsewhere nothing); at once if it has already."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, sig, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # it died before the call: nothing will send the signal
        os.kill(os.getpid(), sig)


class Supervisor(Multiprocess):
    """See the module's docstring. ``metrics_dir`` is the multiprocess directory (None: no metrics)."""

    def __init__(self, config: Config, sockets: list[socket], metrics_dir: str | Path | None) -> None:
        super().__init__(config, sockets)
        self.metrics_dir = Path(metrics_dir) if metrics_dir else None
        self._serving: set[Process] = set()
        self._started: dict[Process, float] = {}
        os.environ["HNS_SUPERVISOR_PID"] = str(os.getpid())  # the workers leave dead ones to this process

    def keep_subprocess_alive(self) -> None:
        """uvicorn's check of every worker, every half second, with two changes: a worker still starting
        (it has not yet answered that it serves) is given STARTUP_S before a silent health check kills
        it, and each worker replaced is accounted for (:meth:`lost`)."""
        if self.should_exit.is_set():
            return
        for idx, process in enumerate(self.processes):
            serving = process in self._serving
            answer = process._healthcheck(self.config.timeout_worker_healthcheck if serving else 1.0)
            if answer:
                self._serving.add(process)
                continue
            running = process.process.is_alive()
            since = time.monotonic() - self._started.setdefault(process, time.monotonic())
            starting = not serving and since < STARTUP_S
            if running and (answer is False or starting):
                continue  # warming up (compiling, building the default chain): not hung
            process.kill()
            process.join()
            if process.exitcode == STARTUP_FAILURE:  # the app cannot start: every restart would fail alike
                logger.error(f"Child process [{process.pid}] failed to start, stopping the parent process.")
                self.should_exit.set()
                return
            if self.should_exit.is_set():
                return
            self.lost(process, unresponsive=running)
            self._serving.discard(process)
            self._started.pop(process, None)
            replacement = Process(self.config, self.sockets)
            replacement.start()
            self._started[replacement] = time.monotonic()
            self.processes[idx] = replacement
        self.sweep()

    def init_processes(self) -> None:
        super().init_processes()
        now = time.monotonic()
        self._started.update((p, now) for p in self.processes)

    def lost(self, process: Process, *, unresponsive: bool) -> None:
        """A worker replaced: say what it cost, count it, merge its metrics."""
        pid, code = process.pid or 0, process.process.exitcode
        if unresponsive:
            how = (f"killed after not answering uvicorn's health check for "
                   f"{self.config.timeout_worker_healthcheck} s")
        elif code is not None and code < 0:
            how = f"ended by signal {signal.Signals(-code).name}"
        else:
            how = f"exited with code {code}"
        n = 0
        if self.metrics_dir is not None:
            try:
                n = metric_files.in_flight(self.metrics_dir, pid)
                metric_files.add_to_counter(self.metrics_dir, *DEATHS, 1,
                                            {"reason": "unresponsive" if unresponsive else "died"})
                metric_files.add_to_counter(self.metrics_dir, *LOST, n)
            except Exception:  # accounting must never stop the supervisor
                log.exception("could not count worker %d's death in the metrics", pid)
        cost = f"with {n} request(s) in flight: their clients got no answer" if n else "with no request in flight"
        fields = {"worker_pid": pid, "requests_lost": n, "reason": "unresponsive" if unresponsive else "died"}
        log.error("worker %d %s %s; a new worker replaces it", pid, how, cost, extra={"access": fields})

    def sweep(self) -> None:
        """Merge the metric files of every process that is not a current worker."""
        if self.metrics_dir is None:
            return
        try:
            metric_files.merge_dead(self.metrics_dir, [p.pid for p in self.processes if p.pid])
        except Exception:
            log.exception("could not merge the metric files of departed workers")

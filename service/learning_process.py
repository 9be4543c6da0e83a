"""The start of a worker's stream-learning process (``Streams`` in ``service/routes/stream.py``): it runs at the
lowest priority and ends when its worker does.

* **Priority.** Relearning steps are background work: a stream answers with its current model while the next
  one is learnt. The live frames must not wait for them, so the process asks for ``SCHED_IDLE`` (Linux: it
  runs only on a core nothing else wants), else for nice 19.
* **Ending with the worker.** The process is a child of multiprocessing's fork server, not of the worker, and
  a process pool's worker waits on its task queue for ever: a worker killed (``kill -9``, the OOM killer, the
  supervisor for a silent health check) or ending without its pool's shutdown left both processes, ~300 MB
  of resident memory, running until the pod ended. A thread here waits for the worker's exit (a pidfd where
  the kernel has them, else a check every :data:`POLL_S`) and then ends the process; the fork server, whose
  last client this process is, then ends too.

Nothing here imports the web framework or numpy: the fork server's child imports this module first.
"""

from __future__ import annotations

import os
import select
import threading
import time

#: How often the worker's life is checked where no pidfd can be had (s).
POLL_S = 0.5


def init(worker_pid: int) -> None:
    """``initializer`` of the worker's one-process pool: lowest priority, and gone when ``worker_pid`` is."""
    lower_priority()
    threading.Thread(target=_end_with, args=(worker_pid,), name="end-with-worker", daemon=True).start()


def lower_priority() -> str:
    """SCHED_IDLE where the platform has it, else nice 19; returns which (for the tests)."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # type: ignore[attr-defined]
        return "SCHED_IDLE"
    except (AttributeError, OSError):
        pass
    try:
        os.nice(19 - os.nice(0))
        return "nice 19"
    except OSError:  # not permitted: the process runs at the worker's priority
        return "unchanged"


def _end_with(worker_pid: int) -> None:
    _wait_for_exit(worker_pid)
    os._exit(0)  # no cleanup to wait for: a step in flight is the dead worker's


def _wait_for_exit(pid: int) -> None:
    try:
        fd = os.pidfd_open(pid)  # type: ignore[attr-defined]
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        poll = select.poll()
        poll.register(fd, select.POLLIN)  # readable once the process has exited
        while not poll.poll(None):
            pass
        return
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        except PermissionError:  # alive, someone else's (cannot be ours, but do not end on it)
            pass
        time.sleep(POLL_S)

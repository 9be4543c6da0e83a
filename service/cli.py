"""The ``hns`` command: ``hns batch`` pushes a folder of recordings through the analysis; ``hns stream``
(service/stream_cli.py) sends live frames, from a file replayed or Lab Streaming Layer, through the
fixed-lag processing.

What it does is :data:`DESCRIPTION` (the text ``hns batch --help`` shows). How:

* :func:`discover` pairs every input with its output and its problem file, and refuses an input
  whose output or problem file another input already claims (``x.csv`` and ``x.problem.csv`` with
  ``--format json`` would both write ``x.problem.json``).
* Here, :func:`_local` runs on worker processes (which ignore SIGINT: the command stops them).
* On servers, :class:`Dispatcher` gives each file to the server with the fewest files in flight
  among those that answer; a connection that fails marks its server down (the file goes to another),
  and a down server is probed (``GET /readyz``) every ``--probe-interval`` seconds until it answers.
* Ctrl-C (SIGINT) stops within a second: nothing more is sent, requests in flight are abandoned,
  worker processes are terminated, and the summary says what was written, failed and left undone.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .interrupts import Terminated, on_sigterm

__all__ = ["main", "discover", "Job", "output_formats", "Dispatcher", "DESCRIPTION"]

DESCRIPTION = """\
Analyse files or folders of recordings: one output per input file, written under --out.

INPUT is a file, or a folder searched recursively for the formats hns reads (by their
extensions; a file named on the command line is always tried). A folder's tree is mirrored
under --out. Each input gets <name><suffix> of --format, or <name>.problem.json (the problem
the service would answer) when it fails. No two inputs may write one path: an input whose
output or problem file another input already claims is refused.

Without --server the analysis runs here on --jobs processes, through the same calls as the
service, so the outputs are the service's bytes. With --server (repeatable) the files are sent
to the servers, --jobs at a time, each to the server with the fewest files in flight. A server
that cannot be reached is marked down and its file goes to another; a down server is probed
every --probe-interval seconds and used again once it answers. A 503 (busy) is retried after
its Retry-After until --timeout.

Outputs that exist are skipped unless --overwrite. A progress bar and then a summary of what
failed and why go to stderr. Ctrl-C stops within a second: nothing more is sent, and the
summary says what was written and what was not done; SIGTERM (kill, timeout, a job
scheduler) stops it the same way. Its worker processes end with it, also when it is killed.

Exit status: 0 when every file has its output, 1 when some failed, 2 for a usage error,
130 when interrupted (Ctrl-C), 143 when terminated (SIGTERM)."""

#: A file's connection failures (each marks a server down) before the file fails.
MAX_CONNECTION_FAILURES = 6
#: When every server has been down this long (s), the files still waiting fail instead of waiting.
ALL_DOWN_GIVE_UP_S = 30.0
#: How long a probe (GET /readyz) may take, s.
PROBE_TIMEOUT_S = 2.0
#: The main loop wakes this often (s) to notice Ctrl-C.
TICK_S = 0.1


@dataclass(frozen=True)
class Job:
    source: Path
    output: Path

    @property
    def problem_path(self) -> Path:
        return self.output.with_suffix(".problem.json")


def output_formats() -> dict[str, dict[str, Any]]:
    """What ``--format`` offers, by name: the JSON answer's result and every table format (name,
    media type, suffix), from the service's registry of answers."""
    from service.encoders import outputs

    return {o["name"]: o for o in outputs() if o["kind"] != "batch"}


def discover(inputs: Sequence[str], out: Path, fmt: str) -> tuple[list[Job], list[str]]:
    """Every input file with its output path; and what was wrong with the inputs (missing paths, an
    input whose output or problem file another input's output or problem file already is). ``fmt``
    names an output format (its suffix names the outputs)."""
    from hns_core.readers import EXTENSIONS

    extensions = set(EXTENSIONS)
    suffix = output_formats()[fmt]["suffix"]
    jobs: list[Job] = []
    errors: list[str] = []
    claimed: dict[Path, tuple[Path, str]] = {}  # every path a job may write -> (its input, what it is)
    out_resolved = out.resolve()
    for raw in inputs:
        path = Path(raw)
        if path.is_dir():
            named = sorted(p for p in path.rglob("*") if p.suffix.lower() in extensions and not p.is_dir()
                           and not any(part.startswith(".") for part in p.relative_to(path).parts)
                           and out_resolved not in p.resolve().parents)
            # a broken link or a pipe named like a recording was left out without a word (and the batch said
            # every file had its output): it is said, as a file that cannot be read is
            errors += [f"{p}: {_not_a_file(p)} (it is not analysed)" for p in named if not p.is_file()]
            pairs = [(p, out / p.relative_to(path).with_suffix(suffix)) for p in named if p.is_file()]
        elif path.is_file():
            pairs = [(path, out / path.with_suffix(suffix).name)]
        else:
            errors.append(f"{raw}: {_not_a_file(path) if os.path.lexists(path) else 'no such file or folder'}")
            continue
        for source, output in pairs:
            job, src = Job(source, output), source.resolve()
            mine = {job.output: "output", job.problem_path: "problem file"}
            owners = {claimed[p][0] for p in mine if p in claimed}
            if owners == {src}:
                continue  # the same file named twice (a file and its folder)
            clash = next(((p, what) for p, what in mine.items() if p in claimed), None)
            if clash is not None:
                other, theirs = claimed[clash[0]]
                errors.append(f"{source}: its {clash[1]} {clash[0]} would overwrite the {theirs} of {other}; "
                              "rename one of them (it is not analysed)")
                continue
            for p, what in mine.items():
                claimed[p] = (src, what)
            jobs.append(job)
    return jobs, errors


def _not_a_file(path: Path) -> str:
    if path.is_symlink() and not path.exists():
        return f"a broken symbolic link (to {os.readlink(path)})"
    return "not a regular file (a pipe, a socket or a device)"


def _unreadable(name: str, e: OSError) -> bytes:
    """The problem of an input that cannot be read (no permission, removed since it was found, an I/O error):
    the input's, not a crash of the tool's."""
    detail = f"{name}: the file cannot be read: {e.strerror or e}"
    return json.dumps({"title": "Unreadable file", "detail": detail, "file": name}).encode()


# --- the work: here (in worker processes) or on servers ------------------------------------------

def _local(source: str, options_json: str | None, fmt: str) -> tuple[bool, bytes]:
    """One file analysed here, as the service would: (ok, output bytes or problem JSON)."""
    from hns_core.analysis import AnalysisOptions, analyse_recording
    from hns_core.errors import InputError
    from hns_core.readers import read_file
    from service.encoders import dumps, result_dict, table_for
    from service.file_settings import FileSettingsProblem, with_file_settings
    from service.locations import file_errors, summary
    from service.problems import problem_body
    from service.routes.files import _options  # the options field's own parsing and refusals

    name = Path(source).name
    try:
        data = Path(source).read_bytes()
    except OSError as e:
        return False, _unreadable(name, e)
    opts = _options(options_json)
    try:  # as the file endpoint does (routes/files.py _outcome): the file's own settings honoured
        options = AnalysisOptions.create(**opts.core_values())
        recording = read_file(data, name, time_unit=options.mapping.time_unit)
        recording, options = with_file_settings(recording, opts, options)
        analysis = analyse_recording(recording, options)
    except InputError as e:
        errors = file_errors(e, name)
        return False, dumps({**problem_body(e, summary(e, errors), errors), "file": name})
    except FileSettingsProblem as p:
        return False, dumps(p.problem)
    if output_formats()[fmt]["kind"] == "answer":
        return True, dumps(result_dict(analysis))
    return True, table_for(fmt).encode(analysis, name)


def _worker_start(parent: int) -> None:
    """Worker processes leave Ctrl-C to the command, which terminates them, and end when it does, however
    it ends: a pool's process waits on its task queue for ever, so a command killed (SIGKILL, the OOM killer)
    left them running, ~290 MB each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # (not the command's own, which a fork inherits)
    from .supervisor import die_with

    die_with(parent)


@dataclass
class _Server:
    url: str
    up: bool = True
    in_flight: int = 0
    probing: bool = False
    next_probe: float = 0.0
    interval: float = 5.0
    down_since: float | None = None
    why: str = ""
    sent: int = 0


@dataclass
class Dispatcher:
    """Which server gets the next file: the one with the fewest files in flight among those that
    answer; a server whose connection fails is down until a probe (``GET /readyz``) answers.

    ``say`` prints a line (a server going down or coming back); ``stop`` ends everything (Ctrl-C)."""

    urls: Sequence[str]
    probe_interval: float = 5.0
    say: Any = print
    stop: threading.Event = field(default_factory=threading.Event)
    give_up_s: float = ALL_DOWN_GIVE_UP_S

    def __post_init__(self) -> None:
        self._servers = [_Server(u.rstrip("/"), interval=self.probe_interval) for u in self.urls]
        self._cond = threading.Condition()

    @property
    def servers(self) -> list[_Server]:
        return self._servers

    def acquire(self) -> tuple[_Server | None, str]:
        """A server to send a file to (its in-flight count taken), or (None, why) when stopped or when every
        server has been down for :data:`ALL_DOWN_GIVE_UP_S`. Probes the down servers that are due on the way."""
        while True:
            with self._cond:
                if self.stop.is_set():
                    return None, "interrupted"
                now = time.monotonic()
                due = next((s for s in self._servers if not s.up and not s.probing and s.next_probe <= now), None)
                if due is None:
                    up = [s for s in self._servers if s.up]
                    if up:
                        chosen = min(up, key=lambda s: (s.in_flight, s.sent))
                        chosen.in_flight += 1
                        chosen.sent += 1
                        return chosen, ""
                    downs = [s.down_since for s in self._servers if s.down_since is not None]
                    if downs and now - max(downs) > self.give_up_s and not any(s.probing for s in self._servers):
                        return None, ("no server answers: " + "; ".join(f"{s.url}: {s.why}" for s in self._servers))
                    wake = min((s.next_probe for s in self._servers if not s.up), default=now + TICK_S)
                    self._cond.wait(max(0.0, min(wake - now, TICK_S)))
                    continue
                due.probing = True
            ok = self._probe(due.url)
            with self._cond:
                due.probing = False
                if ok:
                    due.up, due.down_since, due.interval = True, None, self.probe_interval
                    self.say(f"hns batch: {due.url} answers again: files go to it too")
                else:
                    due.next_probe = time.monotonic() + due.interval
                self._cond.notify_all()

    def release(self, server: _Server) -> None:
        with self._cond:
            server.in_flight -= 1
            self._cond.notify_all()

    def down(self, server: _Server, why: str) -> None:
        """The server could not be reached: no file goes to it until a probe answers."""
        with self._cond:
            if server.up:
                server.up, server.down_since, server.why = False, time.monotonic(), why
                server.next_probe = time.monotonic() + server.interval
                others = sum(1 for s in self._servers if s.up)
                self.say(f"hns batch: {server.url} is down ({why}): "
                         + (f"its files go to the {others} other server(s); " if others else "")
                         + f"probing it every {server.interval:g} s")
            self._cond.notify_all()

    def _probe(self, url: str) -> bool:
        import httpx

        if self.stop.is_set():
            return False
        try:
            return httpx.get(url + "/readyz", timeout=PROBE_TIMEOUT_S).status_code == 200
        except httpx.HTTPError:
            return False


def _remote(job: Job, dispatcher: Dispatcher, options_json: str | None, fmt: str, timeout: float
            ) -> tuple[bool, bytes] | None:
    """One file sent to the servers: (ok, output bytes or problem JSON), or None when interrupted before it
    was answered. A connection that fails marks its server down and the file goes to another; a 503 is
    retried after its Retry-After for as long as ``timeout`` allows."""
    import httpx
    import orjson

    name = job.source.name
    try:
        data = job.source.read_bytes()
    except OSError as e:
        return False, _unreadable(name, e)
    form = {"options": options_json} if options_json else {}
    deadline = time.monotonic() + timeout
    failures: list[str] = []
    while True:
        server, why = dispatcher.acquire()
        if server is None:
            if why == "interrupted":
                return None
            return False, orjson.dumps({"title": "Unreachable servers", "detail": why, "file": name})
        try:
            if dispatcher.stop.is_set():
                return None
            r = httpx.post(server.url + "/v1/inverse-dynamics/files", files={"files": (name, data)}, data=form,
                           headers={"accept": output_formats()[fmt]["media_type"]},
                           timeout=httpx.Timeout(timeout, connect=10.0))
        except (httpx.ConnectError, httpx.ConnectTimeout, httpx.RemoteProtocolError, httpx.ReadError,
                httpx.WriteError) as e:
            dispatcher.down(server, f"{type(e).__name__}: {e}")
            failures.append(f"{server.url}: {type(e).__name__}: {e}")
            if len(failures) >= MAX_CONNECTION_FAILURES:
                return False, orjson.dumps({"title": "Unreachable servers", "file": name,
                                            "detail": "; ".join(failures)})
            continue
        except httpx.HTTPError as e:
            return False, orjson.dumps({"title": "No answer", "detail": f"{server.url}: {type(e).__name__}: {e} "
                                        f"(--timeout {timeout:g} s)", "file": name})
        finally:
            dispatcher.release(server)
        if r.status_code == 503:
            wait = _retry_after(r.headers.get("retry-after"))
            if time.monotonic() + wait > deadline:
                return False, orjson.dumps({"title": "Busy", "detail": f"{server.url} stayed busy for {timeout:g} s",
                                            "file": name})
            if dispatcher.stop.wait(wait):
                return None
            continue
        if r.status_code != 200:
            return False, r.content
        if output_formats()[fmt]["kind"] != "answer":
            return True, r.content
        outcome = r.json()["files"][0]
        if outcome["status"] != "ok":
            return False, orjson.dumps(outcome["problem"])
        return True, orjson.dumps(outcome["result"])


def _retry_after(value: str | None) -> float:
    try:
        return min(max(float(value or 1), 0.1), 60.0)
    except ValueError:
        return 1.0


# --- the command --------------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hns", description="hns: head-neck-spine inverse dynamics.")
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("batch", help="analyse files or folders of recordings", description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("inputs", nargs="+", metavar="INPUT", help="files, or folders (searched recursively)")
    b.add_argument("--out", required=True, type=Path, metavar="DIR", help="where the outputs go")
    b.add_argument("--options", metavar="JSON", help="the file endpoint's options, as JSON or @file.json")
    b.add_argument("--jobs", type=int, default=0, metavar="N",
                   help="files at a time (default: the CPUs here, 2 per server with --server)")
    b.add_argument("--server", action="append", default=[], metavar="URL",
                   help="an hns service to send the files to (repeat to spread over several)")
    formats = output_formats()
    default = next(name for name, o in formats.items() if o["default"])
    b.add_argument("--format", choices=list(formats), default=default,
                   help="the outputs: " + ", ".join(f"{name} ({o['label']})" for name, o in formats.items())
                   + f" (default {default})")
    b.add_argument("--overwrite", action="store_true", help="redo files whose output exists")
    b.add_argument("--timeout", type=float, default=600.0, metavar="S",
                   help="seconds to wait for a server's answer, and for a busy server (default 600)")
    b.add_argument("--probe-interval", type=float, default=5.0, metavar="S",
                   help="seconds between probes of a server that is down (default 5)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    from .stream_cli import add_parser

    add_parser(sub)
    return ap


@dataclass
class _Tally:
    done: int = 0
    failures: list[tuple[Job, str]] = field(default_factory=list)
    finished: set[Job] = field(default_factory=set)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "stream":
        from .stream_cli import run

        return run(args)
    options = args.options
    if options is not None and options.startswith("@"):
        options = Path(options[1:]).read_text(encoding="utf-8")
    if options is not None:
        from service.problems import Problem
        from service.routes.files import _options
        try:
            _options(options)
        except Problem as p:
            print(f"hns batch: --options: {p.detail}", file=sys.stderr)
            return 2
    jobs, errors = discover(args.inputs, args.out, args.format)
    for e in errors:
        print(f"hns batch: {e}", file=sys.stderr)
    if errors and not jobs:
        return 2
    todo = [j for j in jobs if args.overwrite or not j.output.exists()]
    skipped = len(jobs) - len(todo)
    workers = max(1, args.jobs or (2 * len(args.server) if args.server else (os.cpu_count() or 1)))
    bar = _bar(len(todo), args.no_progress)
    tally = _Tally()
    results: queue.Queue[tuple[Job, tuple[bool, bytes] | None]] = queue.Queue()
    interrupted: str | None = None  # how: "Ctrl-C" or "SIGTERM"
    stop = threading.Event()
    pool: concurrent.futures.ProcessPoolExecutor | None = None
    # SIGTERM's default ended the command alone: its worker processes went on waiting for work for ever
    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        if args.server:
            _start_remote(todo, args, options, workers, results, stop, bar)
        else:
            pool = _start_local(todo, options, args.format, workers, results)
        while len(tally.finished) < len(todo):
            try:
                job, outcome = results.get(timeout=TICK_S)
            except queue.Empty:
                continue
            _record(job, outcome, tally)
            bar.update(1)
        if pool is not None:
            pool.shutdown()
    except KeyboardInterrupt as e:
        interrupted = "SIGTERM" if isinstance(e, Terminated) else "Ctrl-C"
        stop.set()
        if pool is not None:
            _terminate(pool)
    bar.close()
    _summary(args, tally, skipped, len(todo), interrupted, len(errors))
    if interrupted:
        return 143 if interrupted == "SIGTERM" else 130
    return 1 if tally.failures or errors else 0


def _start_local(todo: list[Job], options: str | None, fmt: str, workers: int,
                 results: queue.Queue[Any]) -> concurrent.futures.ProcessPoolExecutor:
    pool = concurrent.futures.ProcessPoolExecutor(workers, initializer=_worker_start, initargs=(os.getpid(),))
    for job in todo:
        future = pool.submit(_local, str(job.source), options, fmt)
        future.add_done_callback(lambda f, job=job: results.put((job, _result_of(f))))
    return pool


def _result_of(future: concurrent.futures.Future[tuple[bool, bytes]]) -> tuple[bool, bytes] | None:
    if future.cancelled():
        return None
    try:
        return future.result()
    except BrokenProcessPool:
        return None  # terminated (Ctrl-C)
    except Exception as e:  # a crash of the tool itself, reported per file
        return False, json.dumps({"title": "Internal error", "detail": repr(e)}).encode()


def _terminate(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Stop the worker processes now: nothing more is computed or written."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(timeout=0.5)


def _start_remote(todo: list[Job], args: argparse.Namespace, options: str | None, workers: int,
                  results: queue.Queue[Any], stop: threading.Event, bar: Any) -> Dispatcher:
    """Daemon threads, so that Ctrl-C leaves the requests in flight behind instead of waiting for them."""
    dispatcher = Dispatcher(args.server, probe_interval=args.probe_interval, stop=stop,
                            say=lambda m: bar.write(m, file=sys.stderr),
                            give_up_s=min(ALL_DOWN_GIVE_UP_S, args.timeout))
    waiting: queue.Queue[Job] = queue.Queue()
    for job in todo:
        waiting.put(job)

    def work() -> None:
        while not stop.is_set():
            try:
                job = waiting.get_nowait()
            except queue.Empty:
                return
            try:
                outcome = _remote(job, dispatcher, options, args.format, args.timeout)
            except Exception as e:  # a crash of the tool itself, reported per file
                outcome = False, json.dumps({"title": "Internal error", "detail": repr(e)}).encode()
            if not stop.is_set():
                results.put((job, outcome))

    for i in range(min(workers, len(todo))):
        threading.Thread(target=work, name=f"hns-batch-{i}", daemon=True).start()
    return dispatcher


def _record(job: Job, outcome: tuple[bool, bytes] | None, tally: _Tally) -> None:
    tally.finished.add(job)
    if outcome is None:
        return
    ok, payload = outcome
    job.output.parent.mkdir(parents=True, exist_ok=True)
    if ok:
        _write(job.output, payload)
        if job.problem_path.exists():
            job.problem_path.unlink()
        tally.done += 1
    else:
        _write(job.problem_path, payload)
        tally.failures.append((job, _reason(payload)))


def _summary(args: argparse.Namespace, tally: _Tally, skipped: int, total: int, interrupted: str | None,
             refused: int = 0) -> None:
    undone = total - tally.done - len(tally.failures)
    head = f"hns batch: interrupted ({interrupted}): " if interrupted else "hns batch: "
    tail = f", {undone} not done (nothing more was sent or computed)" if interrupted else ""
    inputs = f", {refused} input(s) not analysed (said above)" if refused else ""
    print(f"{head}{tally.done} written, {skipped} skipped (output exists; --overwrite to redo), "
          f"{len(tally.failures)} failed{tail}{inputs}, in {args.out}", file=sys.stderr)
    for job, why in tally.failures:
        print(f"  FAILED {job.source}: {why}  (see {job.problem_path})", file=sys.stderr)


def _write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".partial")
    tmp.write_bytes(data)
    tmp.replace(path)  # never a half-written output


def _reason(payload: bytes) -> str:
    try:
        p: dict[str, Any] = json.loads(payload)
    except ValueError:
        return payload[:200].decode("utf-8", "replace")
    return str(p.get("detail") or p.get("title") or p)


def _bar(total: int, off: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="file", disable=off or total == 0, file=sys.stderr, dynamic_ncols=True)


if __name__ == "__main__":
    sys.exit(main())

"""`hns batch` on real folders (issue 18, item 8): a server that is down is routed around and probed again;
Ctrl-C stops within a second, sends nothing more and prints the summary; no two inputs write one path.

The servers here are small HTTP servers in the test process that answer like hns's file endpoint with a
body naming themselves (what is tested is where the files go and when, not the forces: the other batch
tests hold the bytes to the service's); each records the time of every request it receives.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from tests.conftest import free_port
from tests.service.test_files_api import generic_csv

HNS = str(Path(sys.executable).with_name("hns"))


class FakeHns:
    """An HTTP server on ``port`` that answers GET /readyz and POST /v1/inverse-dynamics/files (after
    ``delay`` s) with ``name``; ``posts`` holds the monotonic time of every POST received."""

    def __init__(self, name: str, port: int | None = None, delay: float = 0.0) -> None:
        self.name, self.delay, self.posts = name, delay, []
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def do_GET(self) -> None:
                self._answer(200, b"ready")

            def do_POST(self) -> None:
                fake.posts.append(time.monotonic())
                self.rfile.read(int(self.headers.get("content-length", 0)))
                end = time.monotonic() + fake.delay
                while time.monotonic() < end and not fake.closing:
                    time.sleep(0.02)
                self._answer(200, f"time_s\n0\n# from {fake.name}\n".encode())

            def _answer(self, status: int, body: bytes) -> None:
                try:
                    self.send_response(status)
                    self.send_header("content-type", "text/csv")
                    self.send_header("content-length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                except OSError:
                    pass

        self.closing = False
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.httpd = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.closing = True
        self.httpd.shutdown()
        self.httpd.server_close()


def trials(root: Path, n: int) -> Path:
    root.mkdir(parents=True)
    for i in range(n):
        (root / f"t{i:02d}.csv").write_bytes(generic_csv())
    return root


def written_by(out: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for p in out.glob("*.csv"):
        who = p.read_text().rsplit("# from ", 1)[1].strip()
        counts[who] = counts.get(who, 0) + 1
    return counts


def test_a_server_that_is_down_is_routed_around_and_used_again_once_it_answers(tmp_path) -> None:
    up = FakeHns("up", delay=0.2)
    later_port = free_port()  # nothing listens there yet
    later: list[FakeHns] = []
    def start_later() -> None:  # once the batch is under way (its first files went to the other server)
        deadline = time.monotonic() + 60
        while len(up.posts) < 4 and time.monotonic() < deadline:
            time.sleep(0.02)
        later.append(FakeHns("later", port=later_port))

    timer = threading.Thread(target=start_later, daemon=True)
    timer.start()
    try:
        p = subprocess.run([HNS, "batch", str(trials(tmp_path / "in", 24)), "--out", str(tmp_path / "out"),
                            "--server", f"http://127.0.0.1:{later_port}", "--server", up.url, "--jobs", "2",
                            "--probe-interval", "0.5", "--no-progress"], capture_output=True, text=True, timeout=120)
    finally:
        timer.join(timeout=60)
        up.close()
        for f in later:
            f.close()
    assert p.returncode == 0, p.stderr
    counts = written_by(tmp_path / "out")
    assert sum(counts.values()) == 24, (counts, p.stderr)
    assert f"http://127.0.0.1:{later_port} is down (ConnectError" in p.stderr
    assert "its files go to the 1 other server(s); probing it every 0.5 s" in p.stderr
    assert f"http://127.0.0.1:{later_port} answers again" in p.stderr
    assert counts.get("later", 0) >= 1 and counts["up"] >= 1, counts  # probed, and used again


def test_when_every_server_is_down_the_files_fail_with_the_reason(tmp_path) -> None:
    dead = f"http://127.0.0.1:{free_port()}"
    p = subprocess.run([HNS, "batch", str(trials(tmp_path / "in", 3)), "--out", str(tmp_path / "out"),
                        "--server", dead, "--timeout", "2", "--probe-interval", "0.5", "--no-progress"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert "0 written" in p.stderr and "3 failed" in p.stderr
    problem = json.loads((tmp_path / "out" / "t00.problem.json").read_text())
    assert problem["title"] == "Unreachable servers" and dead in problem["detail"]


def _interrupt(cmd: list[str], ready, timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``cmd``, wait until ``ready()``, send SIGINT (what Ctrl-C sends); returns the finished process and
    the seconds from the signal to its exit."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "never ready"
        time.sleep(0.05)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err), time.monotonic() - sent


def test_ctrl_c_stops_within_a_second_sends_nothing_more_and_prints_the_summary(tmp_path) -> None:
    slow = FakeHns("slow", delay=30.0)  # holds every request for 30 s
    try:
        cmd = [HNS, "batch", str(trials(tmp_path / "in", 10)), "--out", str(tmp_path / "out"), "--server", slow.url,
               "--jobs", "2", "--no-progress"]
        p, took = _interrupt(cmd, lambda: len(slow.posts) >= 2)
        signalled = time.monotonic() - took
        time.sleep(1.0)
        late = [t for t in slow.posts if t > signalled]
    finally:
        slow.close()
    print(f"Ctrl-C to exit: {took:.2f} s")
    assert p.returncode == 130, p.stderr
    assert took < 1.5, took  # the requests in flight would have held it 30 s
    assert not late, late  # nothing sent after the signal
    assert len(slow.posts) == 2
    assert "interrupted (Ctrl-C): 0 written" in p.stderr and "10 not done" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def _children(pid: int) -> list[int]:
    """The live (not zombie) processes whose parent is ``pid``."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                state, ppid = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[:2]
            except (OSError, ValueError):
                continue
            if int(ppid) == pid and state != "Z":
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _local_batch_computing(tmp_path: Path) -> subprocess.Popen:
    """A local batch of six long files on 2 worker processes, both in the middle of their first files."""
    root = tmp_path / "in"
    root.mkdir()
    rows = [b"time_s,trunk_deg,neck_deg,head_deg"] + [f"{i / 200:.4f},{i % 7},{i % 5},{i % 3}".encode()
                                                      for i in range(400_000)]
    for i in range(6):
        (root / f"long{i}.csv").write_bytes(b"\n".join(rows) + b"\n")
    cmd = [HNS, "batch", str(root), "--out", str(tmp_path / "out"), "--jobs", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # the only one
    try:
        deadline = time.monotonic() + 60
        while len(_children(proc.pid)) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.5)  # the workers are in the middle of their first files
        # bounded: --jobs 2 workers (and at most multiprocessing's helper), none of which starts more
        assert len(_children(proc.pid)) <= 3, _children(proc.pid)
        assert all(not _children(pid) for pid in _children(proc.pid))
    except BaseException:
        for pid in _children(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.communicate()
        raise
    return proc


@pytest.mark.parametrize(("sig", "status", "how"), [(signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 143, "SIGTERM")])
def test_ctrl_c_or_sigterm_stops_a_local_batch_and_its_worker_processes(tmp_path, sig, status, how) -> None:
    """Locally the workers compute; Ctrl-C terminates them, writes nothing more, and prints the summary.
    SIGTERM (kill, timeout, a job scheduler) does the same: its default ended the command alone, and its two
    worker processes (~290 MB each) waited for work for ever."""
    proc = _local_batch_computing(tmp_path)
    workers = _children(proc.pid)
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        for pid in workers:  # (left running by a failure: not by this test)
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    took = time.monotonic() - sent
    print(f"{how} to exit (local): {took:.2f} s")
    assert proc.returncode == status, err
    assert took < 1.5, took
    assert f"interrupted ({how})" in err and "not done" in err and "Traceback" not in err, err
    time.sleep(0.3)
    assert not [pid for pid in workers if _alive(pid)]
    assert not list((tmp_path / "out").glob("*.csv")) if (tmp_path / "out").exists() else True


def test_a_killed_batch_takes_its_worker_processes_with_it(tmp_path) -> None:
    """SIGKILL (or the OOM killer) of the command: its workers end too (they were left waiting on their task
    queue, reparented to init, for ever)."""
    proc = _local_batch_computing(tmp_path)
    workers = _children(proc.pid)
    proc.kill()
    proc.wait(timeout=30)  # (not its pipes: a worker left running would hold them open)
    proc.stdout.close()
    proc.stderr.close()
    deadline = time.monotonic() + 10
    while [pid for pid in workers if _alive(pid)] and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [pid for pid in workers if _alive(pid)]
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == []


def test_two_inputs_never_write_one_path(tmp_path) -> None:
    """x.csv's problem file and x.problem.csv's JSON output are both x.problem.json: the second is refused."""
    root = tmp_path / "in"
    root.mkdir()
    (root / "x.csv").write_bytes(b"time,trunk,neck,head\n0,1,2,3\n0.1,1,abc,3\n")  # fails: x.problem.json
    (root / "x.problem.csv").write_bytes(generic_csv())                          # would write x.problem.json
    p = subprocess.run([HNS, "batch", str(root), "--out", str(tmp_path / "out"), "--format", "json",
                        "--options", '{"angle_unit": "deg"}', "--no-progress"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 1, p.stderr
    assert "x.problem.csv: its output" in p.stderr and "would overwrite the problem file of" in p.stderr, p.stderr
    assert "not analysed" in p.stderr
    problem = json.loads((tmp_path / "out" / "x.problem.json").read_text())
    assert problem["errors"][0]["line"] == 3  # x.csv's problem, not overwritten by the other's answer
    # the other order of discovery gives the same refusal, the other way round
    p = subprocess.run([HNS, "batch", str(root / "x.problem.csv"), str(root / "x.csv"), "--out",
                        str(tmp_path / "out2"), "--format", "json", "--no-progress"], capture_output=True, text=True,
                       timeout=300)
    assert "x.csv: its problem file" in p.stderr and "would overwrite the output of" in p.stderr, p.stderr


def test_a_broken_link_or_a_pipe_named_like_a_recording_is_said_not_skipped(tmp_path) -> None:
    """A folder's broken symbolic link (a moved data drive) or pipe with a recording's name was left out without
    a word: "1 written, 0 failed", exit 0, as if every recording had its output. Each is now named, counted in
    the summary, and the exit status is 1."""
    root = tmp_path / "in"
    root.mkdir()
    (root / "good.csv").write_bytes(generic_csv())
    (root / "moved.csv").symlink_to(tmp_path / "elsewhere" / "moved.csv")
    os.mkfifo(root / "pipe.csv")
    p = subprocess.run([HNS, "batch", str(root), "--out", str(tmp_path / "out"), "--options",
                        '{"angle_unit": "deg"}', "--no-progress"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    assert f"{root / 'moved.csv'}: a broken symbolic link (to {tmp_path / 'elsewhere' / 'moved.csv'})" in p.stderr
    assert f"{root / 'pipe.csv'}: not a regular file" in p.stderr
    assert "1 written, 0 skipped (output exists; --overwrite to redo), 0 failed, 2 input(s) not analysed" in p.stderr
    assert (tmp_path / "out" / "good.csv").exists()
    named = subprocess.run([HNS, "batch", str(root / "moved.csv"), "--out", str(tmp_path / "out2"), "--no-progress"],
                           capture_output=True, text=True, timeout=300)
    assert named.returncode == 2 and "moved.csv: a broken symbolic link" in named.stderr, named.stderr


def test_an_input_that_cannot_be_read_is_its_own_problem_not_an_internal_error(tmp_path) -> None:
    """A file that cannot be read (no permission, removed since it was found: here a folder) was reported as
    "Internal error: PermissionError(13, ...)", a crash of the tool; it is the input's problem, said plainly."""
    from service.cli import _local

    gone = tmp_path / "gone.csv"
    gone.mkdir()
    ok, payload = _local(str(gone), None, "csv")
    problem = json.loads(payload)
    assert not ok and problem["title"] == "Unreadable file" and problem["file"] == "gone.csv"
    assert problem["detail"] == "gone.csv: the file cannot be read: Is a directory"


def test_the_help_is_plain_text() -> None:
    p = subprocess.run([HNS, "batch", "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "``" not in p.stdout and "::" not in p.stdout
    assert "--probe-interval" in p.stdout and "Ctrl-C stops within a second" in p.stdout


def test_a_port_nobody_listens_on_is_refused_fast() -> None:
    """The premise of the tests above: a free port refuses connections at once."""
    port = free_port()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=2)

"""``teleop demo`` and the sites under the signals and situations a new user meets (issue 13,
part 7): SIGTERM/SIGHUP stop the demo with its summary and leave no ``teleop-demo-*`` folder;
SIGKILL leaves no child running (PR_SET_PDEATHSIG) and the next demo removes the folder (its
lock is free once the demo and its children are gone); a child killed during the run is a fault
(exit 1, not 2); ``--wait-peer`` interrupted stops without READY; a site alone says once that it
waits and that it never coupled."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from teleopnet.demo_supervise import TMP_PREFIX, clean_stale_tmp

from .conftest import unique_session

ROOT = Path(__file__).resolve().parents[2]


def pids_of(session: str) -> list[int]:
    """Processes whose command line names ``session`` (the demo's children)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if session.encode() in cmd:
            out.append(int(d.name))
    return out


class Cmd:
    """A command whose stdout and stderr lines are collected by threads."""

    def __init__(self, argv: list[str], tmp: Path) -> None:
        (tmp / "tmpdir").mkdir(exist_ok=True)
        self.tmpdir = tmp / "tmpdir"
        env = {**os.environ, "TMPDIR": str(self.tmpdir)}
        self.p = subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                                  cwd=tmp, env=env)
        self.out: list[str] = []
        self.err: list[str] = []
        self._t = [threading.Thread(target=self._read, args=(s, buf), daemon=True)
                   for s, buf in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for t in self._t:
            t.start()

    @staticmethod
    def _read(stream: Any, buf: list[str]) -> None:
        for line in stream:
            buf.append(line.rstrip("\n"))

    def wait_line(self, needle: str, where: str = "out", timeout_s: float = 60.0) -> None:
        buf = self.out if where == "out" else self.err
        t_end = time.monotonic() + timeout_s
        while not any(needle in ln for ln in buf):
            if self.p.poll() is not None or time.monotonic() > t_end:
                self.kill()
                pytest.fail(f"no {needle!r} on std{where}: {self.out[-5:]} {self.err[-5:]}")
            time.sleep(0.05)

    def wait(self, timeout_s: float = 60.0) -> int:
        try:
            rc = self.p.wait(timeout_s)
        finally:
            self.kill()
        for t in self._t:
            t.join(5)
        return rc

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(10)


def folders(tmpdir: Path) -> list[Path]:
    return sorted(tmpdir.glob(f"{TMP_PREFIX}*"))


def wait_gone(session: str, timeout_s: float = 20.0) -> list[int]:
    t_end = time.monotonic() + timeout_s
    while (left := pids_of(session)) and time.monotonic() < t_end:
        time.sleep(0.1)
    for pid in left:  # never leave anything behind, even when the test fails
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


@pytest.fixture
def session(request: pytest.FixtureRequest) -> Any:
    """A unique session name; whatever still runs under it at the end is killed."""
    name = unique_session(request.node.name.split("[")[0][5:15].replace("_", "-"))
    yield name
    wait_gone(name, timeout_s=0.0)


def start_demo(tmp: Path, session: str, *extra: str) -> Cmd:
    d = Cmd(["teleopnet.cli", "demo", "--no-dash", "--session", session, *extra], tmp)
    d.wait_line("(Ctrl-C stops)")  # the run started: all three processes READY
    return d


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_stop_with_summary_and_leave_nothing(tmp_path: Path, session: str,
                                                                 sig: signal.Signals) -> None:
    key = tmp_path / "teleop.key"
    key.write_text("0123456789abcdef0123456789abcdef\n")
    key.chmod(0o644)  # readable by others: the demo passes on the warning
    d = start_demo(tmp_path, session, "--key-file", str(key))
    live = folders(d.tmpdir)
    assert len(live) == 1
    assert clean_stale_tmp(d.tmpdir) == []  # a running demo's folder is never taken
    d.p.send_signal(sig)
    rc = d.wait()
    left = wait_gone(session)
    assert rc == 0, d.err
    assert any(ln.startswith("teleop demo: pd+d on push-release") for ln in d.out), d.out
    assert any(ln.startswith("local→remote") for ln in d.out), d.out
    assert folders(d.tmpdir) == []
    assert left == []
    warn = [ln for ln in d.err if "readable by other users" in ln]
    assert len(warn) == 1 and warn[0].startswith("teleop demo: warning: --key-file"), d.err


def test_sigkill_leaves_no_child_and_the_next_demo_removes_the_folder(tmp_path: Path,
                                                                      session: str) -> None:
    d = start_demo(tmp_path, session)
    children = [pid for pid in pids_of(session) if pid != d.p.pid]
    assert len(children) == 3  # remote, proxy, local
    d.p.kill()
    d.wait()
    assert wait_gone(session) == []  # PR_SET_PDEATHSIG: SIGTERM to each child
    stale = folders(d.tmpdir)
    assert len(stale) == 1  # a SIGKILLed process cannot clean up ...
    # ... the next demo does (run_demo calls this). A child whose command line is already gone
    # from /proc (the kernel drops its memory before its files) may still hold the lock for a
    # few ms: the folder is taken once the last child has closed it.
    removed: list[Path] = []
    t_end = time.monotonic() + 5.0
    while not removed and time.monotonic() < t_end:
        removed = clean_stale_tmp(d.tmpdir)
        if not removed:
            time.sleep(0.05)
    assert removed == stale
    assert folders(d.tmpdir) == []


def test_a_child_killed_during_the_run_is_a_fault_exit_1(tmp_path: Path, session: str) -> None:
    d = start_demo(tmp_path, session)
    remote = [pid for pid in pids_of(session)
              if b"sites.remote" in Path(f"/proc/{pid}/cmdline").read_bytes()]
    assert len(remote) == 1
    os.kill(remote[0], signal.SIGKILL)
    rc = d.wait()
    left = wait_gone(session)
    assert rc == 1, d.err
    err = [ln for ln in d.err if "error:" in ln]
    assert len(err) == 1 and "teleop-remote stopped with status -9 during the run" in err[0]
    assert any(ln.startswith("local→remote") for ln in d.out)  # the others' summary
    assert folders(d.tmpdir) == [] and left == []


def test_wait_peer_interrupted_stops_without_ready(tmp_path: Path, session: str) -> None:
    c = Cmd(["sites.local", "--session", session, "--wait-peer", "30", "--telemetry-hz", "0"],
            tmp_path)
    c.wait_line("waiting up to 30 s for the remote", where="err")
    c.p.send_signal(signal.SIGINT)
    rc = c.wait(30)
    assert rc == 0, c.err
    assert not any(ln.startswith("READY") for ln in c.out)
    assert not any("starting anyway" in ln for ln in c.err), c.err
    summary = json.loads(c.out[-1])
    assert summary["ticks"] == 0 and summary["stop_signal"] == signal.SIGINT


def test_a_site_alone_says_it_waits_and_never_coupled(tmp_path: Path, session: str) -> None:
    c = Cmd(["sites.local", "--session", session, "--duration", "1.5", "--telemetry-hz", "0"],
            tmp_path)
    rc = c.wait(60)
    assert rc == 0, c.err
    waiting = [ln for ln in c.err if "waiting for the remote" in ln]
    assert len(waiting) == 1, c.err
    summary = json.loads(c.out[-1])
    assert summary["coupled"] is False and "never coupled" in summary["warning"]
    assert any("warning: never coupled" in ln for ln in c.err)

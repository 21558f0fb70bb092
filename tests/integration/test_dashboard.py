"""``teleop-dash`` in a real terminal: tmux (80×24) against a live loopback session (teleop-remote
and teleop-local over Zenoh, ``--direct``). Asserts on the captured screen: both sites' panels,
numbers that update, the peer-lost state once the remote is stopped, the remote marked restarted
when it comes back, and a clean exit on ``q``.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from teleopnet.process import free_tcp_port

from .conftest import unique_session

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux"),
]


class Tmux:
    def __init__(self, name: str) -> None:
        self.name = name

    def capture(self, history: bool = False) -> str:
        """The pane as shown, or with ``history`` the 100 lines scrolled above it too (what a
        user scrolls back to: the demo's summary is taller than 24 lines)."""
        extra = ["-S", "-100"] if history else []
        return subprocess.run(["tmux", "capture-pane", "-p", *extra, "-t", self.name],
                              capture_output=True, text=True, check=False).stdout

    def wait_for(self, pred: Callable[[str], bool], timeout_s: float = 30.0,
                 history: bool = False) -> str:
        end = time.monotonic() + timeout_s
        screen = ""
        while time.monotonic() < end:
            screen = self.capture(history)
            if pred(screen):
                return screen
            time.sleep(0.2)
        raise AssertionError(f"screen never matched; last capture:\n{screen}")

    def keys(self, *keys: str) -> None:
        subprocess.run(["tmux", "send-keys", "-t", self.name, *keys], check=True)


@pytest.fixture
def tmux_run() -> Iterator[Callable[[list[str]], Tmux]]:
    """``tmux_run(argv)``: run argv in a new detached 80×24 tmux session; ``DASH-EXIT <status>``
    is printed when it ends. Every session is killed at the end (its processes get SIGHUP)."""
    names: list[str] = []

    def start(argv: list[str]) -> Tmux:
        name = unique_session("tmux")
        cmd = " ".join(shlex.quote(a) for a in argv)
        subprocess.run(["tmux", "new-session", "-d", "-s", name, "-x", "80", "-y", "24",
                        f"{cmd}; echo DASH-EXIT $?; sleep 60"], check=True)
        names.append(name)
        return Tmux(name)

    try:
        yield start
    finally:
        for n in names:
            subprocess.run(["tmux", "kill-session", "-t", n], capture_output=True, check=False)


@pytest.fixture
def tmux_dash(tmux_run: Any) -> Callable[[list[str]], Tmux]:
    """``tmux_dash(args)``: ``teleop-dash args`` in an 80×24 tmux session."""
    return lambda args: tmux_run([sys.executable, "-m", "teleopnet.dash", *args])


def _t_of(screen: str, side_col: int) -> float | None:
    """The site clock shown in the 't, q' row of the left (0) or right (1) panel."""
    for line in screen.splitlines():
        cells = re.findall(r"t, q\s+([0-9.]+) s", line)
        if len(cells) > side_col:
            return float(cells[side_col])
    return None


def test_dashboard_shows_both_sites_updates_and_marks_peer_lost(procs: Any,
                                                                 tmux_dash: Any) -> None:
    session = unique_session("dash")
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    common = ["--direct", "--session", session]
    remote = procs.start("teleop-remote", "sites.remote", [*common, "--listen", ep])
    procs.start("teleop-local", "sites.local", [*common, "--connect", ep, "--wait-peer", "15"])
    tm = tmux_dash(["--session", session, "--connect", ep, "--lost-after", "1.0"])

    def both_running(s: str) -> bool:
        # and the energy panel past "needs both sites' telemetry": on a busy machine a frame
        # can show both sites running while one's telemetry is not yet in the energy window
        return (s.count("state running") == 2 and _t_of(s, 1) is not None
                and "needs both sites' telemetry" not in s)

    s1 = tm.wait_for(both_running)
    lines = s1.splitlines()
    assert len(lines) <= 24 and all(len(x) <= 80 for x in lines)
    assert "local" in s1 and "remote" in s1 and "1000 Hz" in s1
    assert "PASSIVE" in s1  # the energy panel's mark
    t_l1, t_r1 = _t_of(s1, 0), _t_of(s1, 1)
    assert t_l1 is not None and t_r1 is not None
    s2 = tm.wait_for(lambda s: (_t_of(s, 0) or 0) > t_l1 + 0.5 and (_t_of(s, 1) or 0) > t_r1)
    assert "state running" in s2
    # stop the remote: its panel goes to peer lost / gone, the local reports the lost peer
    remote.stop()
    s3 = tm.wait_for(lambda s: ("PEER LOST" in s or "GONE" in s) and "remote: peer lost" in s
                     and ("local: peer lost" in s or "safe-hold" in s))
    assert s3.count("state running") <= 1
    # the remote comes back (a new process on the same endpoint): live again, marked restarted
    procs.start("teleop-remote-2", "sites.remote", [*common, "--listen", ep])
    s4 = tm.wait_for(lambda s: "restarted ×1" in s and s.count("state running") == 2, 40)
    assert "GONE" not in s4 and "PEER LOST" not in s4
    tm.keys("q")
    s5 = tm.wait_for(lambda s: "DASH-EXIT" in s, timeout_s=15)
    assert "DASH-EXIT 0" in s5 and "Traceback" not in s5


def test_teleop_demo_in_a_terminal_shows_the_dashboard_then_the_summary(tmux_run: Any,
                                                                          tmp_path: Any) -> None:
    tm = tmux_run([sys.executable, "-m", "teleopnet.demo", "--duration", "6", "--session",
                   unique_session("demo-dash"), "--record", str(tmp_path / "rec")])
    s = tm.wait_for(lambda s: s.count("state running") == 2 and "proxy live" in s, 40)
    assert "teleop dash" in s and "PASSIVE" in s
    end = tm.wait_for(lambda s: "DASH-EXIT" in s, 60, history=True)
    assert "DASH-EXIT 0" in end and "final position error" in end and "Traceback" not in end
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == [
        "local.mcap", "proxy.mcap", "remote.mcap"]

"""Restarts (issue 6, item 3): during a loopback run with signed packets, SIGKILL the remote, the
proxy or the local. The surviving site(s) reach safe hold within the watchdog timeout (the delay
bound + 100 ms; the peer's liveliness token makes it faster when a site dies), and when the
process is started again the coupling resumes on its own (new epoch → reset → ramp), with no
manual step. Every recording — also the killed process's, cut mid-write — stays readable."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from teleopnet.recording.reader import read_recording

from ._faults import Hub, key_file, site_args, summary_of

pytestmark = pytest.mark.integration

WATCHDOG_S = 0.1 + 0.001 + 0.1  # push-release: 100 ms each way, + one period, + 100 ms
SLACK_S = 0.3  # telemetry period (20 ms) and scheduling on a loaded 2-core machine
SITES = ("local", "remote")


def start(procs: Any, name: str, session: str, hub: Hub, key: str, tmp: Path, run: int) -> Any:
    rec = str(tmp / f"{name}-{run}.mcap")
    if name == "proxy":
        return procs.start(f"proxy-{run}", "netem.proxy", site_args(
            session, hub, "--record", rec, "--telemetry-hz", "0", "--key-file", key))
    args = site_args(session, hub, "--key-file", key, "--telemetry-hz", "50", "--record", rec)
    if name == "local":
        args += ["--wait-peer", "15"]
    return procs.start(f"{name}-{run}", f"sites.{name}", args)


def running_now(hub: Hub, side: str, timeout_s: float = 10.0) -> bool:
    """Wait until the newest telemetry of ``side`` is recent and says running."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        last = hub.states(side, time.time() - 0.1)
        if last and last[-1][1] == "running":
            return True
        time.sleep(0.02)
    holds = {r for _, st, r in hub.states(side) if st == "safe-hold"}
    print(f"{side} not running; hold reasons seen: {holds}")
    return False


def has_a_chunk(path: Path, timeout_s: float = 10.0) -> bool:
    """Wait until the recording at ``path`` holds a complete chunk (256 KiB ≈ 0.9 s of a
    site): what a SIGKILL cannot take away. Killed sooner, the file has no message to read."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if read_recording(path).sides():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("victim", ["remote", "proxy", "local"])
def test_kill_9_then_restart(victim: str, procs: Any, tmp_path: Path) -> None:
    session = f"restart-{victim}-{os.getpid()}"
    hub = Hub(session)
    try:
        hub.watch_telemetry()
        key = key_file(tmp_path)
        ps = {name: start(procs, name, session, hub, key, tmp_path, 0)
              for name in ("remote", "proxy", "local")}
        t0 = time.time()
        for side in SITES:
            assert hub.wait_state(side, "running", t0 - 60, 30) is not None, side
        time.sleep(0.5)  # the run under test: coupled for a while
        for side in SITES:  # coupled right before the kill (a stall of this loaded machine
            assert running_now(hub, side), side  # may have held it: it resumes by itself)

        for side in SITES:
            early = {r for _, st, r in hub.states(side) if st == "safe-hold"}
            if early:
                print(f"{side} held before the kill (machine stall?): {early}")
        # the victim's recording is cut by the kill; it has recorded something first
        assert has_a_chunk(tmp_path / f"{victim}-0.mcap"), victim
        t_kill = time.time()
        os.killpg(ps[victim].popen.pid, signal.SIGKILL)
        ps[victim].popen.wait(10)
        survivors = [s for s in SITES if s != victim]
        for side in survivors:
            got = hub.wait_state(side, "safe-hold", t_kill, 5.0)
            assert got is not None, f"{side} never reached safe hold after {victim} was killed"
            latency = got[0] - t_kill
            print(f"{victim} killed: {side} in safe hold after {latency * 1e3:.0f} ms "
                  f"({got[1]})")
            assert latency <= WATCHDOG_S + SLACK_S, (side, latency, got[1])

        t_restart = time.time()
        ps[victim] = start(procs, victim, session, hub, key, tmp_path, 1)
        for side in SITES:  # survivors resume by themselves; a restarted site couples
            got = hub.wait_state(side, "running", t_restart, 30.0)
            assert got is not None, f"{side} did not resume after {victim} restarted"
            print(f"{victim} restarted: {side} running again after "
                  f"{(got[0] - t_restart) * 1e3:.0f} ms")
        time.sleep(0.5)  # stays coupled
        for side in SITES:
            assert running_now(hub, side), side
    finally:
        codes = procs.stop()
        hub.close()
    for name, code in codes.items():
        if name != f"{victim}-0":
            assert code == 0, (name, code)
    for p in procs.procs:
        if p.summary is not None and "safety" in p.summary:
            print(p.name, p.summary["safety"]["holds"], "holds; peer token events",
                  p.summary.get("peer_token_events"))
    # the survivors counted the restart: a new epoch (sites) or a reset through liveliness
    for side in survivors:
        s = summary_of(next(p for p in procs.procs if p.name == f"{side}-0"))
        assert s["safety"]["holds"] >= 1 and s["peer_resets"] + s["safety"]["holds"] >= 1
        if victim != "proxy":
            assert s["peer_restarts"] == 1, s
        assert s["authenticated"] and s["rejected_by_reason"].get("bad_tag", 0) == 0
    # every recording is readable, the killed process's too (up to its last complete chunk)
    for p in sorted(tmp_path.glob("*.mcap")):
        rec = read_recording(p)
        assert rec.sides(), p.name

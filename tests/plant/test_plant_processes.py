"""Real processes over real Zenoh: ``teleop-remote --plant external`` with ``teleop-plant``
(MuJoCo) as its arm and ``teleop-local``, all signed with one key: the plant's states drive
the remote, Prop. 10's tracking converges, and when the plant is killed (SIGKILL) the remote
enters the safe hold after its plant watchdog — not before, and not much later than the
telemetry's own pace measured in the same run."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from integration._faults import Hub, key_file, site_args, summary_of
from integration.conftest import Procs

pytestmark = pytest.mark.integration

PLANT_TIMEOUT_S = 0.1
RUN_S = 4.0  # push 2 s, release, settle


def test_remote_runs_on_the_mujoco_plant_and_holds_when_it_dies(tmp_path: Path) -> None:
    session = f"it-plant-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    procs = Procs(tmp_path)
    key = key_file(tmp_path)
    try:
        plant = procs.start("plant", "sites.plant", site_args(
            session, hub, "--side", "remote", "--key-file", key))
        procs.start("remote", "sites.remote", site_args(
            session, hub, "--direct", "--plant", "external", "--plant-timeout-s",
            str(PLANT_TIMEOUT_S), "--key-file", key))
        procs.start("local", "sites.local", site_args(
            session, hub, "--direct", "--key-file", key, "--wait-peer", "15"))
        tel = hub.wait_running("remote", RUN_S)
        assert tel and tel[-1]["state"] == "running", "the remote never ran on its plant"
        errors = [m["error_norm"] for m in tel if m["state"] == "running"]
        assert max(errors) > 0.1  # the push moved the arms apart
        assert errors[-1] < 0.05 * max(errors)  # Prop. 10: the remote tracks the local again
        q0 = [m["q"][0] for m in tel if m["state"] == "running"]
        assert max(q0) - min(q0) > 0.05  # the plant applied the remote's commands: it moved
        walls = [m["wall_unix_s"] for m in tel]
        pace = max(b - a for a, b in zip(walls[-40:], walls[-39:], strict=False))  # baseline
        killed = time.time()
        os.kill(plant.popen.pid, signal.SIGKILL)
        held = hub.wait_state("remote", "safe-hold", killed, timeout_s=10.0)
        assert held is not None, "the remote did not hold after its plant was killed"
        wall, reason = held
        assert "plant" in reason, reason
        assert wall - killed >= PLANT_TIMEOUT_S - pace  # the watchdog's time, not before
        assert wall - killed <= PLANT_TIMEOUT_S + 3 * pace + 0.05
    finally:
        procs.stop()
        left = procs.leftovers()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    remote = summary_of(procs.procs[1])
    assert remote["plant"]["states_accepted"] > 1000
    assert remote["plant"]["states_rejected"] == 0
    assert remote["plant"]["stale_ticks"] > 0
    assert remote["safety"]["state"] == "safe-hold"
    assert remote["authenticated"] is True

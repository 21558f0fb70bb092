"""A plant slower than its site: ``teleop-plant --rate-hz 500`` drives a 1 kHz-configured
``teleop-remote --plant external`` (signed). The site ticks on the plant's states and holds
each for the plant's period (two of its ticks, ``rate_ratio``): it runs on its 1 kHz grid, accepts
every state (none ``range``), its commands all reach the plant on time, and Prop. 10's
tracking converges as with a 1 kHz plant."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from integration._faults import Hub, key_file, site_args, summary_of
from integration.conftest import Procs

pytestmark = pytest.mark.integration

RUN_S = 4.0


def test_a_500_hz_plant_drives_a_1_khz_site(tmp_path: Path) -> None:
    session = f"it-plant-rate-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    procs = Procs(tmp_path)
    key = key_file(tmp_path)
    try:
        plant = procs.start("plant", "sites.plant", site_args(
            session, hub, "--side", "remote", "--rate-hz", "500", "--key-file", key,
            "--duration", str(RUN_S + 2)))
        remote = procs.start("remote", "sites.remote", site_args(
            session, hub, "--direct", "--plant", "external", "--key-file", key,
            "--duration", str(RUN_S + 1)))
        procs.start("local", "sites.local", site_args(
            session, hub, "--direct", "--key-file", key, "--wait-peer", "15",
            "--duration", str(RUN_S)))
        t_end = time.monotonic() + 40
        while time.monotonic() < t_end and remote.popen.poll() is None:
            time.sleep(0.1)
        plant.popen.wait(30)
    finally:
        procs.stop()
        left = procs.leftovers()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    r, p = summary_of(remote), summary_of(plant)
    assert p["rate_hz"] == 500.0
    st = r["plant"]
    assert st["states_rejected"] == 0, st  # a 500 Hz plant beside a 1 kHz site: accepted
    assert st["rate_ratio"] == 2
    assert st["states_accepted"] > 0.9 * 500 * RUN_S
    assert r["ticks"] > 1.8 * st["states_accepted"]  # the site's own 1 kHz grid
    # every tick runs on a fresh state, on its hold (one tick after each fresh one at ratio 2)
    # or on the watchdog: ticks = 2 × held + stale, exactly (±1: the run may end on a fresh
    # tick). Not held ≈ states accepted: on a busy machine two states can arrive between
    # ticks, and the newer one is used
    assert abs(r["ticks"] - 2 * st["held_ticks"] - st["stale_ticks"]) <= 1, (r["ticks"], st)
    assert p["commands_rejected"] == 0 and p["commands_accepted"] > 1000, p
    tel = [m for m in hub.telemetry_of("remote") if m["state"] == "running"]
    errors = [m["error_norm"] for m in tel]
    assert errors and max(errors) > 0.1  # the push moved the arms apart
    assert errors[-1] < 0.05 * max(errors)  # Prop. 10: the remote tracks the local again

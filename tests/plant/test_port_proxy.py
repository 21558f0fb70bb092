"""Passivity on the site–plant port through the project's proxy: real processes over real Zenoh,
``teleop-plant`` (MuJoCo), ``teleop-netem --plant remote`` (5–20 ms each way on the plant link:
12.5 ± 7.5 ms uniform, drawn per message), ``teleop-remote --plant external --plant-via-proxy``
and ``teleop-local`` on ``push-release``. The remote's exit summary carries the port's energy
(``plant.E_port_J``, the telemetry's).

The bounds (tests/plant/test_port_energy.py derives them for the same scenario in process):
the arm starts at rest, so a passive link and plant keep ``E_port ≥ −ε``, ε the quadrature of
the sum, about 1e-3 J on time for this run. Effort mode without TDPA must go below
−:data:`CREATED_J` (100 ε); with TDPA stay above −:data:`TDPA_SLACK_J` (the observer's rest
allowance, ``V_MIN Σ Δt |τ|``, well under it for 4 s at a few N·m); impedance mode, whose port
energy is the plant's own, above −:data:`CREATED_J`.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import pytest
from integration._faults import Hub, site_args, summary_of
from integration.conftest import Procs

pytestmark = pytest.mark.integration

RUN_S = 4.0
CREATED_J = 0.1
TDPA_SLACK_J = 1e-3
PLANT_LINK = ("--plant", "remote", "--plant-delay-ms", "12.5", "--plant-jitter-ms", "7.5")


def _port(tmp: Path, tag: str, *remote_flags: str) -> dict[str, Any]:
    """The remote's ``plant`` summary of one run through the proxy."""
    session = f"it-port-{tag}-{os.getpid()}"
    hub = Hub(session)
    procs = Procs(tmp / tag)
    (tmp / tag).mkdir()
    try:
        common = ["--scenario", "push-release"]
        # all four start at once (each waits for what it needs: the remote for the plant's
        # first state, the local for its peer), then each is waited for: the imports overlap
        procs.start("proxy", "netem.proxy", site_args(session, hub, *common, *PLANT_LINK),
                    wait=False)
        procs.start("plant", "sites.plant", site_args(session, hub, *common, "--side", "remote"),
                    wait=False)
        remote = procs.start("remote", "sites.remote", site_args(
            session, hub, *common, "--plant", "external", "--plant-via-proxy", *remote_flags,
            "--duration", str(RUN_S)), wait=False)
        procs.start("local", "sites.local", site_args(
            session, hub, *common, "--duration", str(RUN_S), "--wait-peer", "15"), wait=False)
        for p in procs.procs:
            p.wait_ready()
        t_end = time.monotonic() + 60
        while remote.popen.poll() is None and time.monotonic() < t_end:
            time.sleep(0.1)
    finally:
        procs.stop()
        left = procs.leftovers()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    summary = summary_of(remote)
    plant = summary["plant"]
    assert plant["states_accepted"] > 1000, plant  # the link carried the plant's states
    # --duration is the site's time: the jittery link bunches the states, so the remote ticks
    # on fewer grid points than it has periods (the others counted as skipped), not longer;
    # its last tick is the first at or past the end, a bunch (≤ 20 ms, the jitter's) after it
    grid, bunch = round(RUN_S * 1000), 20
    passed = summary["ticks"] + summary["skipped_ticks"]
    assert summary["ticks"] < grid <= passed <= grid + bunch, (summary["ticks"], passed)
    assert summary["wall_s"] < RUN_S + 1.0, summary["wall_s"]
    return plant


def test_the_proxied_plant_link_creates_energy_in_effort_mode_unless_tdpa(tmp_path: Path
                                                                          ) -> None:
    effort = _port(tmp_path, "effort")
    assert effort["mode"] == "effort" and effort["tdpa"] is False
    assert effort["E_port_J"] < -CREATED_J, effort
    tdpa = _port(tmp_path, "tdpa", "--plant-tdpa")
    assert tdpa["tdpa"] is True and tdpa["tdpa_dissipated_J"] > 0.0, tdpa
    assert tdpa["E_port_J"] >= -TDPA_SLACK_J, tdpa
    imp = _port(tmp_path, "impedance", "--plant-mode", "impedance", "--plant-stiffness",
                "20", "--plant-damping", "2")
    assert imp["mode"] == "impedance" and imp["E_port_J"] >= -CREATED_J, imp

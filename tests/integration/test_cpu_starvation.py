"""CPU starvation (issue 13, part 3): while a signed direct pair runs, one busy-loop process per
core at the sites' own priority for 10 s (stopped by the test). Late and skipped ticks are
counted, the stall rule keeps every grid point accounted for (ticks + skipped = grid points
to the last deadline), the watchdog holds an arm whose peer's packets stop, motion stays bounded,
and the pair is coupled again afterwards. Run under the normal scheduler and with
``--sched-fifo`` (root: the sites' loops preempt the busy loops); the figures are printed side
by side."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ._faults import Hub, key_file, load_log, site_args, summary_of

pytestmark = pytest.mark.integration

BUSY_S = 10.0
BEFORE_S, AFTER_S = 2.0, 5.0


@pytest.mark.parametrize("fifo", [False, True], ids=["normal", "sched-fifo"])
def test_cpu_starvation_is_counted_bounded_and_recovered(procs: Any, tmp_path: Path,
                                                         fifo: bool) -> None:
    if fifo and os.geteuid() != 0:
        pytest.skip("SCHED_FIFO needs root (or CAP_SYS_NICE)")
    session = f"starve-{int(fifo)}-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    key = key_file(tmp_path)
    common = ["--direct", "--telemetry-hz", "20", "--key-file", key,
              *(["--sched-fifo"] if fifo else [])]
    busy: list[subprocess.Popen[bytes]] = []
    try:
        procs.start("remote", "sites.remote", site_args(
            session, hub, *common, "--log", str(tmp_path / "remote.npz")))
        procs.start("local", "sites.local", site_args(
            session, hub, *common, "--wait-peer", "15", "--log", str(tmp_path / "local.npz")))
        assert hub.wait_state("remote", "running", 0.0, 20.0) is not None
        time.sleep(BEFORE_S)
        t_busy = time.time()
        busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(os.cpu_count() or 2)]
        time.sleep(BUSY_S)
        for b in busy:
            b.kill()
            b.wait(10)
        t_free = time.time()
        time.sleep(AFTER_S)
    finally:
        for b in busy:
            if b.poll() is None:
                b.kill()
                b.wait(10)
        codes = procs.stop()
        hub.close()
    assert codes == {"remote": 0, "local": 0}, codes
    rs, ls = summary_of(procs.procs[0]), summary_of(procs.procs[1])
    states = {side: hub.states(side, t_busy) for side in ("local", "remote")}
    holds_during = {side: sum(1 for w, s, _ in st if s == "safe-hold" and w < t_free + 0.5)
                    for side, st in states.items()}
    rows = []
    for side, s in (("local", ls), ("remote", rs)):
        period_ns = round(1e9 / s["rate_hz"])
        grid = (s["last_deadline_ns"] - s["t0_mono_ns"]) // period_ns + 1
        assert s["ticks"] + s["skipped_ticks"] == grid, (side, s)  # every grid point counted
        assert s["fault"] is None
        lg = load_log(tmp_path / f"{side}.npz")
        vmax = float(np.abs(lg["dq"]).max())
        assert vmax < 10.0  # bounded: below the arm's velocity limit (the hold would stop it)
        rows.append(f"{side}: late {s['late_ticks']}, skipped {s['skipped_ticks']}, stalls "
                    f"{s['stalls']} (longest {s['longest_stall_ms']:.1f} ms), safe holds "
                    f"{s['safety']['holds']} (telemetry samples in hold while starved: "
                    f"{holds_during[side]}), max |dq| {vmax:.2f} rad/s")
    err = float(np.abs(np.array(ls["final_q"]) - np.array(rs["final_q"])).max())
    print(f"{'SCHED_FIFO' if fifo else 'normal'} ({os.cpu_count()} busy loops for {BUSY_S:g} "
          f"s, load {os.getloadavg()[0]:.1f}): " + "; ".join(rows)
          + f"; final |q_l − q_r| {err:.4f} rad")
    # recovered: coupled again and tracking after the starvation
    for side in ("local", "remote"):
        last = [s for w, s, _ in states[side] if w >= t_free + AFTER_S - 1.5]
        assert last and last[-1] == "running", (side, states[side][-5:])
    assert err < 0.05

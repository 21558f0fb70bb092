"""``teleop-plant --sched-fifo``: the plant's loop runs under SCHED_FIFO at its priority, and
Zenoh's threads (made with the session) one below it, as the sites' helper threads; without the
flag every thread keeps the normal scheduler. Read from ``/proc/<pid>/task/*/stat`` (policy and
real-time priority) while the plant runs alone (no site: it publishes and holds). Zenoh's threads
are its runtime's, named after it (``app-0``, ``rx-1``, …); a thread started at import, before
the flag is read (numpy's BLAS pool, idle on a plant's vectors), is left as it is."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from integration._faults import summary_of
from integration.conftest import Procs

pytest.importorskip("mujoco")

pytestmark = pytest.mark.integration

SCHED_FIFO = 1  # the policy's number in /proc/<pid>/task/<tid>/stat


def _threads(pid: int) -> dict[int, tuple[str, int, int]]:
    """tid → (name, policy, real-time priority) of each thread of ``pid``."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        fields = task.joinpath("stat").read_text().rsplit(")", 1)[1].split()
        name = task.joinpath("comm").read_text().strip()
        out[int(task.name)] = (name, int(fields[38]), int(fields[37]))  # stat fields 41, 40
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("fifo", [False, True], ids=["normal", "sched-fifo"])
def test_the_plant_loop_and_zenohs_threads_run_fifo(tmp_path: Path, fifo: bool) -> None:
    if fifo and os.geteuid() != 0:
        pytest.skip("SCHED_FIFO needs root (or CAP_SYS_NICE)")
    procs = Procs(tmp_path)
    try:
        plant = procs.start("plant", "sites.plant", [
            "--session", f"it-plant-fifo-{os.getpid()}-{int(fifo)}", "--side", "remote",
            "--listen", "tcp/127.0.0.1:0", "--duration", "2",
            *(["--sched-fifo"] if fifo else [])])
        threads = _threads(plant.popen.pid)
    finally:
        procs.stop()
        left = procs.leftovers()
    assert not left, f"process groups left running after stop: {left}"
    loop = threads.pop(plant.popen.pid)[1:]  # the main thread runs the loop
    zenoh = [t[1:] for t in threads.values() if t[0] != "python"]
    assert zenoh, f"no Zenoh thread among {threads}"
    if fifo:
        assert loop == (SCHED_FIFO, 50), loop
        assert all(t == (SCHED_FIFO, 49) for t in zenoh), threads
    else:
        assert loop[0] != SCHED_FIFO and all(t[0] != SCHED_FIFO for t in zenoh), threads
    assert summary_of(plant)["sched_fifo"] is fifo

"""docs/plant.md's example driver, which imports nothing from teleopnet, is a plant: run as
the remote's arm (signed) beside a real ``teleop-remote --plant external`` and ``teleop-local``,
its states drive the remote (all accepted) and it accepts the remote's commands (none refused).
The page's layout is then what the project's decoders check."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest
from integration._faults import Hub, key_file, site_args, summary_of
from integration.conftest import Procs

from teleopnet.process import Proc

pytestmark = pytest.mark.integration

DOC = Path(__file__).resolve().parents[2] / "docs" / "plant.md"


def driver_source() -> str:
    m = re.search(r"^```python plant-driver\n(.*?)^```$", DOC.read_text(encoding="utf-8"),
                  re.M | re.S)
    assert m, "docs/plant.md has no ```python plant-driver block"
    return m.group(1)


def test_the_pages_driver_runs_the_remote_arm(tmp_path: Path) -> None:
    session = f"it-plant-driver-{os.getpid()}"
    hub = Hub(session)
    procs = Procs(tmp_path)
    key = key_file(tmp_path)
    script = tmp_path / "driver.py"
    script.write_text(driver_source(), encoding="utf-8")
    try:
        driver = Proc("driver", [sys.executable, str(script), session, "remote", hub.endpoint,
                                 key, "4"], tmp_path / "driver.stderr")
        procs.procs.append(driver)
        driver.wait_ready()
        procs.start("remote", "sites.remote", site_args(
            session, hub, "--direct", "--plant", "external", "--key-file", key,
            "--duration", "2.5"))
        procs.start("local", "sites.local", site_args(
            session, hub, "--direct", "--key-file", key, "--duration", "2.5"))
        driver.popen.wait(30)
        procs.procs[1].popen.wait(30)
    finally:
        procs.stop()
        left = procs.leftovers()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    assert driver.popen.returncode == 0, driver.stderr_tail()
    counts = [x for x in driver.lines if x.startswith("accepted ")]
    assert counts, driver.lines
    accepted, refused = (int(x) for x in counts[-1].split()[1::2])
    remote = summary_of(procs.procs[1])
    assert remote["plant"]["states_accepted"] > 1000, remote["plant"]
    assert remote["plant"]["states_rejected"] == 0, remote["plant"]
    assert accepted > 1000 and refused == 0, (accepted, refused)

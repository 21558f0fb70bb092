"""``teleop demo --plant mujoco``: a ``teleop-plant`` starts beside the sites (and the proxy),
is waited for, runs the arm of ``--plant-side`` and is stopped with the rest; the summary shows
its counts. Run through the command line (``--json``), short."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from integration._faults import key_file

pytestmark = pytest.mark.integration


def demo(tmp: Path, *flags: str) -> tuple[int, dict[str, Any], str]:
    """Exit status, the JSON summary and stderr of one ``teleop demo`` run."""
    env = {**os.environ, "TMPDIR": str(tmp)}
    p = subprocess.run([sys.executable, "-m", "teleopnet.demo", "--json", "--no-dash",
                        "--session", f"plant-demo-{os.getpid()}-{len(flags)}", *flags],
                       capture_output=True, text=True, timeout=120, env=env,
                       stdin=subprocess.DEVNULL)
    lines = [x for x in p.stdout.splitlines() if x.startswith("{")]
    assert lines, f"no summary (status {p.returncode}): {p.stderr[-2000:]}"
    return p.returncode, json.loads(lines[-1]), p.stderr


def test_the_remote_arm_is_a_mujoco_plant_signed(tmp_path: Path) -> None:
    code, s, err = demo(tmp_path, "--plant", "mujoco", "--scenario", "contact",
                        "--duration", "4", "--key-file", key_file(tmp_path))
    assert code == 0, err[-2000:]
    assert set(s["exit_codes"]) == {"teleop-remote", "teleop-plant-remote", "teleop-netem",
                                    "teleop-local"}
    assert all(v == 0 for v in s["exit_codes"].values()), s["exit_codes"]
    plant = s["plants"]["remote"]
    assert plant["commands_accepted"] > 1000 and plant["commands_rejected"] == 0, plant
    assert plant["site"]["states_accepted"] > 1000 and plant["site"]["states_rejected"] == 0
    assert plant["age_p99_ticks"] is not None
    assert "local" not in s["plants"]


def test_both_arms_on_operate_contact(tmp_path: Path) -> None:
    """The showcase's process side (``--view`` adds the station to exactly these)."""
    code, s, err = demo(tmp_path, "--plant", "mujoco", "--plant-side", "both", "--scenario",
                        "operate-contact", "--duration", "3")
    assert code == 0, err[-2000:]
    assert set(s["plants"]) == {"local", "remote"}
    for side in ("local", "remote"):
        p = s["plants"][side]
        assert p["commands_accepted"] > 500 and p["commands_rejected"] == 0, (side, p)
        assert p["site"]["states_accepted"] > 500, (side, p)


def test_a_bad_plant_flag_is_one_line(tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "teleopnet.demo", "--plant", "bullet"],
                       capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "--plant" in p.stderr

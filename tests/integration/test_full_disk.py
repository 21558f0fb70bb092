"""A full disk under ``--record`` (issue 13, part 4): a site records into a small tmpfs (mounted
here; needs root, else skipped) that fills during the run. The control loop runs on (its late
ticks are printed beside a run without recording, as a ratio), the recording stops with one
clear message and a counter in the exit summary, and the file written so far reads back with
``teleop report``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .conftest import unique_session

pytestmark = pytest.mark.integration

DURATION_S = 10.0
TMPFS_SIZE = "384k"  # a site records ~60 kB/s (telemetry off): full after a few seconds


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root (and mount(8))")
    d = tmp_path / "disk"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def run_site(tmp: Path, *extra: str) -> tuple[int, dict[str, Any], list[str]]:
    out = subprocess.run(
        [sys.executable, "-m", "sites.local", "--session", unique_session("disk"), "--duration",
         str(DURATION_S), "--telemetry-hz", "0", *extra],
        capture_output=True, text=True, timeout=120, cwd=tmp)
    return out.returncode, json.loads(out.stdout.splitlines()[-1]), out.stderr.splitlines()


def test_a_full_disk_stops_the_recording_not_the_loop(small_disk: Path, tmp_path: Path) -> None:
    rec = small_disk / "local.mcap"
    rc0, base, _ = run_site(tmp_path)
    rc, s, err = run_site(tmp_path, "--record", str(rec))
    ratio = (s["late_ticks"] + 1) / (base["late_ticks"] + 1)
    print(f"late ticks > 1 ms: {s['late_ticks']} recording into a full disk vs {base['late_ticks']}"
          f" without recording (ratio {ratio:.2f}); skipped {s['skipped_ticks']} vs "
          f"{base['skipped_ticks']}; recorder {s['recorder']}; load {os.getloadavg()[0]:.1f}")
    assert rc0 == 0 and rc == 0, err
    r = s["recorder"]
    assert r["stopped"] and "No space left on device" in r["error"]
    assert r["lost_after_stop"] > 0 and r["written"] > 0
    stopped = [ln for ln in err if "recording stopped" in ln]
    assert len(stopped) == 1 and "No space left on device" in stopped[0], err
    assert s["ticks"] + s["skipped_ticks"] >= DURATION_S * 1000 - 1  # the loop ran its course
    out = subprocess.run([sys.executable, "-m", "teleopnet.cli", "report", str(rec), "--out",
                          str(tmp_path / "report")], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "cut short" in out.stderr and "corrupt" not in out.stderr
    m = json.loads((tmp_path / "report" / "metrics.json").read_text())
    got = m["sites"]["local"]
    assert not got["complete"] and 0 < got["messages"] <= r["written"]  # what was written

"""`teleop sweep` end to end on tiny grids (1-s runs): the same table from every executor,
resume after a kill -9, one-line errors, error rows."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from teleopnet.cli import main
from teleopnet.sweep.table import JOURNAL, NONDETERMINISTIC, read_journal, read_table

ROOT = Path(__file__).resolve().parents[2]
#: lossy: variable delay and bursty loss, so each point's channel seed shapes its metrics
GRID = ["--controller", "p+d", "--scenario", "lossy", "--duration", "1",
        "--grid", "B=0.5:2:2", "--grid", "loss_rate=0:0.2:3"]


def table(out: Path) -> list[dict[str, Any]]:
    rows = read_table(out / "table.parquet")
    return [{k: v for k, v in r.items() if k not in NONDETERMINISTIC} for r in rows]


def sweep(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "teleopnet.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_same_table_with_one_or_two_jobs_and_a_dask_cluster(tmp_path: Path) -> None:
    from dask.distributed import LocalCluster

    assert main(["sweep", *GRID, "--jobs", "1", "--out", str(tmp_path / "j1")]) == 0
    assert main(["sweep", *GRID, "--jobs", "2", "--out", str(tmp_path / "j2")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        assert main(["sweep", *GRID, "--dask", cluster.scheduler_address, "--batch", "2",
                     "--out", str(tmp_path / "dask")]) == 0
    t1 = table(tmp_path / "j1")
    assert len(t1) == 6 and [r["point"] for r in t1] == list(range(6))
    assert len({r["packets.local_to_remote.dropped"] for r in t1}) > 1  # loss and seeds matter
    assert table(tmp_path / "j2") == t1
    assert table(tmp_path / "dask") == t1
    assert (tmp_path / "j1" / "map-B-loss_rate.png").stat().st_size > 0


def test_resume_after_kill_leaves_no_duplicate_and_no_missing_row(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["--controller", "p+d", "--duration", "1", "--grid", "B=0.5:3:6",
            "--grid", "delay_s=0.02:0.2:5", "--jobs", "1", "--no-maps", "--out", str(out)]
    n = 30
    proc = subprocess.Popen([sys.executable, "-m", "teleopnet.cli", "sweep", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        journal = out / JOURNAL
        while proc.poll() is None and time.monotonic() < deadline:
            if journal.exists() and journal.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.02)
        proc.kill()
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -9, "the sweep finished before it could be killed"
    done_at_kill = len(read_journal(out))
    assert 3 <= done_at_kill < n
    with journal.open("a") as f:  # as if the kill had torn the row being written
        f.write('{"point": 29, "key": "{\\"B\\":3.0,')
    res = sweep(*args)
    assert res.returncode == 0, res.stderr
    assert f"{done_at_kill} of {n} points done" in res.stderr
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    assert len(rows) == n and len({r["key"] for r in rows}) == n
    assert sorted(r["point"] for r in table(out)) == list(range(n))


@pytest.mark.parametrize(("args", "needle"), [
    (["--grid", "Kp=1:2:3"], "unknown sweep axis 'Kp' for p+d: its gains are B_l, B_r, K_l, "
                             "K_r (B = B_l = B_r; K = K_l = K_r)"),
    (["--grid", "B=1:2"], "give the number of values"),
    (["--grid", "wave_loss=drop"], "choose one of zero, hold, energy-bounded"),
    (["--grid", "B=-2,-1"], "no point of the sweep can run"),
])
def test_bad_axes_are_one_line_errors(tmp_path: Path, args: list[str], needle: str) -> None:
    res = sweep("--controller", "p+d", *args, "--out", str(tmp_path / "o"))
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert needle in res.stderr


def test_another_sweep_into_the_same_out_is_refused(tmp_path: Path) -> None:
    out = str(tmp_path / "o")
    base = ["--controller", "p+d", "--duration", "0.2", "--jobs", "1", "--no-maps"]
    assert sweep(*base, "--grid", "B=1,2", "--out", out).returncode == 0
    res = sweep(*base, "--grid", "B=1,3", "--out", out)
    assert res.returncode == 2 and "holds another sweep (it differs in axes" in res.stderr


def test_a_point_that_cannot_run_records_its_error_in_its_row(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert main(["sweep", "--controller", "scattering-vtd", "--scenario", "push-release-vtd",
                 "--duration", "0.5", "--grid", "delay_amplitude_s=0.05,0.09",
                 "--grid", "delay_freq_hz=1,2", "--jobs", "1", "--out", str(out)]) == 0
    rows = {(r["delay_amplitude_s"], r["delay_freq_hz"]): r for r in table(out)}
    bad = rows[(0.09, 2.0)]  # 2π·2·0.09 > 1: A4 broken
    assert bad["outcome"] == "error" and "violates A4" in bad["error"] and "\n" not in bad["error"]
    assert rows[(0.05, 1.0)]["outcome"] != "error" and rows[(0.05, 1.0)]["error"] is None

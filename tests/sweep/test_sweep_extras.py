"""``teleop sweep`` without its extra (issue 22): pyarrow (the table) and, with ``--dask``,
dask.distributed are checked before the first point runs, with one line naming the install
command; not after every point has run."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

from teleopnet.cli import main
from teleopnet.sweep import executors
from teleopnet.sweep.table import JOURNAL

GRID = ["--controller", "p+d", "--scenario", "push-release", "--duration", "0.2",
        "--grid", "B=0.5,1.0", "--jobs", "1"]


@pytest.fixture
def points_run(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Record every call that would run points (locally or on a cluster)."""
    calls: list[Any] = []

    def fake(*args: Any, **kw: Any) -> int:
        calls.append(args)
        return 0

    monkeypatch.setattr(executors, "run_local", fake)
    monkeypatch.setattr(executors, "run_dask", fake)
    return calls


@pytest.mark.parametrize(("missing", "flags", "needle"), [
    ("pyarrow", [], "needs pyarrow (to write the table)"),
    ("dask.distributed", ["--dask", "tcp://127.0.0.1:1"], "needs dask (to run --dask)"),
])
def test_a_missing_extra_is_one_line_before_any_point(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        points_run: list[Any], missing: str, flags: list[str], needle: str) -> None:
    monkeypatch.setitem(sys.modules, missing, None)  # `import <missing>`: ImportError
    grid = [a for a in GRID if a not in ("--jobs", "1")] if flags else GRID
    assert main(["sweep", *grid, *flags, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert needle in err[0] and "pip install -e '.[sweep]'" in err[0], err[0]
    assert points_run == []  # no point was run (nor would be)
    assert not (tmp_path / "out" / JOURNAL).exists()


def test_without_dask_only_pyarrow_is_needed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             points_run: list[Any]) -> None:
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    main(["sweep", *GRID, "--no-maps", "--out", str(tmp_path / "out")])
    assert len(points_run) == 1  # the local sweep went ahead

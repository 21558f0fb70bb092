"""``teleop report``: figures and metrics.json from recordings (here: ``teleop sim --record``;
the real-time recordings are covered by tests/integration/test_recording.py)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from teleopnet.cli import main
from teleopnet.report import FIGURES


def _png_size(p: Path) -> tuple[int, int]:
    data = p.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", p
    w, h = struct.unpack(">II", data[16:24])
    return w, h


def _sim(tmp: Path, name: str, controller: str, capsys: pytest.CaptureFixture[str]
         ) -> tuple[Path, dict[str, object]]:
    d = tmp / name
    d.mkdir()
    path = d / "sim.mcap"
    assert main(["sim", "--controller", controller, "--duration", "2", "--record", str(path),
                 "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    return path, metrics


def test_report_writes_figures_and_the_sim_metrics(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path, sim_m = _sim(tmp_path, "a", "scattering", capsys)
    out = tmp_path / "rep"
    assert main(["report", str(path), "--out", str(out)]) == 0
    for name in FIGURES:
        w, h = _png_size(out / f"{name}.png")
        assert w > 300 and h > 200 and (out / f"{name}.png").stat().st_size > 5000
    m = json.loads((out / "metrics.json").read_text())
    for k in sim_m:  # the same metric names as teleop sim --json
        assert k in m, k
    assert m["controller"] == "scattering" and m["proposition"] == sim_m["proposition"]
    # the recording holds q, dq after each tick: one tick of lag at most
    for k in ("rms_position_error", "final_position_error", "max_abs_torque"):
        assert m[k] == pytest.approx(sim_m[k], rel=2e-3, abs=1e-6), k
    assert m["channel_energy_min"] == pytest.approx(sim_m["channel_energy_min"], abs=1e-3)
    assert m["sites"]["local"]["messages"] == m["sites"]["remote"]["messages"] == 2000
    # a sim recording carries no V₂ share (τ_h, τ_e are not kept): the sum is not made up
    ef = m["energy_final"]
    assert ef["V2_without_kappa"] is None and ef["V1_V2_E_without_kappa"] is None
    assert ef["E"] == pytest.approx(sim_m["energy_final"]["E"], abs=1e-3)


def test_report_compares_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, ma = _sim(tmp_path, "a", "scattering", capsys)
    b, mb = _sim(tmp_path, "b", "pd+d", capsys)
    out = tmp_path / "cmp"
    assert main(["report", str(a), str(b), "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    runs = doc["runs"]
    assert len(runs) == 2
    by_ctrl = {r["controller"]: r for r in runs.values()}
    assert by_ctrl["pd+d"]["rms_position_error"] == pytest.approx(mb["rms_position_error"],
                                                                  rel=2e-3)
    assert by_ctrl["scattering"]["rms_position_error"] == pytest.approx(
        ma["rms_position_error"], rel=2e-3)
    assert all((out / f"{n}.png").stat().st_size > 5000 for n in FIGURES)


def test_bad_inputs_are_one_line_errors(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("not a recording")
    txt = tmp_path / "run.npz"
    txt.write_text("x")
    for argv, what in (([str(tmp_path / "missing.mcap")], "no such recording"),
                       ([str(junk)], "not an MCAP recording"),
                       ([str(txt)], "expected an .mcap")):
        assert main(["report", *argv, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("teleop: error:") and what in err and "\n" not in err
    assert main(["sim", "--duration", "1", "--record", str(tmp_path / "x.txt")]) == 2
    assert ".mcap" in capsys.readouterr().err

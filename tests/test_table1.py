"""``teleop table1``: the empirical Table 1 reproduces the tutorial's "position tracking" column
for every scheme and its "variable TD" column for the wave schemes (channel energy), except the
cells named here with the reason. The full table runs once (module fixture, ~30 s on 2 cores)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from teleopnet.cli import main
from teleopnet.laws import REGISTRY, get_law
from teleopnet.table1 import TUTORIAL, render

#: tracking cells that differ, and why: over a lossless constant-delay channel the classical
#: schemes' remote PI integrates exactly the velocity the local sent, so they end aligned; the
#: drift of Remark 1 appears once the delay varies (checked below)
TRACKING_EXCEPTIONS = {"scattering", "scattering-matched"}
#: variable-delay cells of non-wave schemes that differ: claimed for constant delay only, yet
#: stable under this mild variation (a sufficient condition is not a necessary one)
VARIABLE_EXCEPTIONS = {"adaptive", "r-sync", "adaptive-r-sync"}
#: variable-delay cells of wave schemes that differ: the channel stays passive but Remark 14's
#: conclusions are not reached (γ modulates the steady wave of r = λq; see table1's note)
VARIABLE_WAVE_EXCEPTIONS = {"adaptive-scattering"}


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("table1")
    p = subprocess.run(
        [sys.executable, "-m", "teleopnet.cli", "table1", "--json", "--out", str(out)],
        capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout), out


def rows(table: tuple[dict[str, Any], Path]) -> dict[str, dict[str, Any]]:
    return {r["controller"]: r for r in table[0]["rows"]}


def test_every_registered_scheme_has_a_row(table: tuple[dict[str, Any], Path]) -> None:
    assert list(rows(table)) == list(REGISTRY)
    assert set(TUTORIAL) == set(REGISTRY)
    assert sum(r["in_table1"] for r in rows(table).values()) == 11  # the tutorial's 11 rows


def test_position_tracking_column(table: tuple[dict[str, Any], Path]) -> None:
    for name, r in rows(table).items():
        same = r["compared"]["tracking"] == r["tutorial"]["tracking"]
        assert same is (name not in TRACKING_EXCEPTIONS), (name, r["constant"])
    for name in TRACKING_EXCEPTIONS:  # the blank holds once the channel is not ideal
        r = rows(table)[name]
        assert r["empirical"]["tracks_constant"] and not r["empirical"]["tracks_variable"]
        assert r["variable"]["final_position_error"] > 0.02


def test_variable_delay_column_wave_schemes_channel_energy(
        table: tuple[dict[str, Any], Path]) -> None:
    for name, r in rows(table).items():
        wave = get_law(name).has_channel_energy()
        assert r["empirical"]["scattering"] is wave
        if wave:  # E(t) ≥ 0 under variable delay exactly where the tutorial ticks "Var."
            same = r["compared"]["variable"] == r["tutorial"]["variable"]
            assert same is (name not in VARIABLE_WAVE_EXCEPTIONS), name
            assert r["empirical"]["channel_passive_variable"] is r["tutorial"]["variable"]
            assert r["empirical"]["channel_passive_constant"] is True
        else:
            same = r["compared"]["variable"] == r["tutorial"]["variable"]
            assert same is (name not in VARIABLE_EXCEPTIONS), name


def test_constant_delay_column_and_differences_explained(
        table: tuple[dict[str, Any], Path]) -> None:
    t, _ = table
    expected = ({(n, "tracking") for n in TRACKING_EXCEPTIONS}
                | {(n, "variable") for n in VARIABLE_EXCEPTIONS | VARIABLE_WAVE_EXCEPTIONS})
    found = set()
    for name, r in rows(table).items():
        assert r["empirical"]["stable_constant"], name  # every scheme: velocities → 0
        for d in r["differences"]:
            found.add((name, d["column"]))
            assert len(d["why"]) > 40
    assert found == expected
    assert t["differences"] == len(expected)


def test_transient_figures_and_parameter_errors(table: tuple[dict[str, Any], Path]) -> None:
    for r in rows(table).values():
        for run in (r["constant"], r["variable"]):
            assert run["rms_error_push_rad"] > 0 and run["peak_torque_Nm"] > 0
            assert run["energy_absorbed_J"] > 0  # the controllers dissipate the push
    for name in ("adaptive", "adaptive-r-sync", "adaptive-scattering"):
        c = rows(table)[name]["constant"]
        assert c["parameter_error_initial"] > 0.05
        assert abs(c["parameter_error_final"] - c["parameter_error_initial"]) > 1e-3  # (33)
    # scattering-vtd drifts (no position term), so it never settles to |q_l − q_r| < 0.01 rad
    assert rows(table)["scattering-vtd"]["variable"]["settling_time_s"] is None
    assert rows(table)["pd+d"]["constant"]["settling_time_s"] < 1.0


def test_out_dir_has_json_and_png(table: tuple[dict[str, Any], Path]) -> None:
    t, out = table
    written = json.loads((out / "table1.json").read_text())
    assert [r["controller"] for r in written["rows"]] == [r["controller"] for r in t["rows"]]
    assert (out / "table1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_marks_the_differences(table: tuple[dict[str, Any], Path],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    render(table[0])
    out = capsys.readouterr().out
    assert out.count("≠[") == (len(TRACKING_EXCEPTIONS) + len(VARIABLE_EXCEPTIONS)
                               + len(VARIABLE_WAVE_EXCEPTIONS))
    assert "sufficient, not necessary" in out


def test_bad_out_and_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["table1", "--out", str(f), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "is a file; give a directory" in err and "\n" not in err.strip()
    assert main(["table1", "--controller", "nope", "--no-progress"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err

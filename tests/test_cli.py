"""The `teleop` command as a user runs it: listings, sim --json, one-line errors, README
examples."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from teleopnet.laws import REGISTRY

ROOT = Path(__file__).resolve().parents[1]


def teleop(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "teleopnet.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_controllers_lists_every_law_with_its_proposition() -> None:
    out = teleop("controllers")
    assert out.returncode == 0
    lines = out.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == list(REGISTRY)
    assert all("Prop." in ln or "Remark" in ln for ln in lines)


def test_sim_json_is_one_object_with_the_documented_fields() -> None:
    out = teleop("sim", "--controller", "p+d", "--scenario", "push-release-vtd", "--duration", "2",
                 "--seed", "3", "--json")
    assert out.returncode == 0, out.stderr
    m = json.loads(out.stdout)
    assert m["controller"] == "p+d" and m["scenario"] == "push-release-vtd"
    assert m["sim_s"] == pytest.approx(2.0) and m["seed"] == 3
    assert m["tdot_rms_error"] is not None and m["channel_energy_min"] is None


def test_arm_override_runs_sample6() -> None:
    out = teleop("sim", "--controller", "pd+d", "--arm", "sample6", "--duration", "1", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["arms"] == {"local": "sample6", "remote": "sample6"}


def test_violated_condition_warns_on_one_line(tmp_path: Path) -> None:
    f = tmp_path / "weak.toml"
    f.write_text('duration_s = 1.0\n[gains."p+d"]\nB_l = 0.1\nB_r = 0.1\n'
                 '[channel.local_to_remote]\ndelay = { model = "constant", delay_s = 0.1 }\n')
    out = teleop("sim", "--controller", "p+d", "--scenario", str(f), "--json")
    assert out.returncode == 0
    warn = [ln for ln in out.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1 and "does not hold" in warn[0] and "smallest" in warn[0]


@pytest.mark.parametrize(("args", "needle"), [
    (["sim", "--controller", "nope"], "unknown controller 'nope'; choose one of"),
    (["sim", "--scenario", "nope"], "unknown scenario 'nope'"),
    (["sim", "--arm", "missing.urdf"], "cannot load arm 'missing.urdf': no such file"),
    (["sim", "--duration", "-1"], "must be in (0, 3600] simulated seconds"),
    (["sim", "--seed", "x"], "is not an integer"),
    (["sim", "--scenario", "/nonexistent/x.toml"], "not found"),
])
def test_bad_input_is_one_line_not_a_traceback(args: list[str], needle: str) -> None:
    out = teleop(*args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert needle in out.stderr


def test_bad_scenario_file_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[channel.local_to_remote]\ndelay = { model = 'warp' }\n")
    out = teleop("sim", "--scenario", str(f))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "warp" in out.stderr


def readme_commands() -> list[str]:
    """Every `$ teleop ...` line of the ```console blocks of the README and of docs/*.md: every
    README example and every doc example is run by a test."""
    cmds: list[str] = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text(encoding="utf-8")
        for block in re.findall(r"```console\n(.*?)```", text, flags=re.S):
            cmds += [ln[2:].strip() for ln in block.splitlines() if ln.startswith("$ teleop ")]
    return cmds


def test_readme_has_examples() -> None:
    assert len(readme_commands()) >= 3


@pytest.mark.parametrize("cmd", readme_commands())
def test_every_readme_example_runs(cmd: str) -> None:
    argv = shlex.split(cmd)
    assert argv[0] == "teleop"
    out = teleop(*argv[1:], timeout=600)
    assert out.returncode in (0, 1), out.stderr  # `teleop check` exits 1 when a condition fails
    assert "Traceback" not in out.stderr


def test_sim_wave_loss_and_tdpa_flags_reach_both_sites() -> None:
    """--wave-loss / --tdpa override the scenario's [site] table (as on teleop-local/-remote):
    on `lossy`, holding lost waves makes the scattering channel create energy (Remark 5), the
    energy-bounded reconstruction does not."""
    def energy_min(*flags: str) -> float:
        out = teleop("sim", "--controller", "scattering", "--scenario", "lossy", "--duration",
                     "4", "--json", *flags)
        assert out.returncode == 0, out.stderr
        return float(json.loads(out.stdout)["channel_energy_min"])

    assert energy_min("--wave-loss", "hold") < -0.01
    assert energy_min("--wave-loss", "energy-bounded") >= -1e-9
    assert energy_min("--wave-loss", "energy-bounded", "--tdpa") >= -1e-9
    bad = teleop("sim", "--wave-loss", "repeat")
    assert bad.returncode == 2 and "invalid choice" in bad.stderr and "Traceback" not in bad.stderr


def test_sim_table_says_why_a_figure_is_missing() -> None:
    """A law without waves has no channel energy and a constant delay no Ṫ error to score: the
    table says so instead of a bare dash."""
    out = teleop("sim", "--controller", "pd+d", "--scenario", "push-release", "--duration", "1")
    assert out.returncode == 0, out.stderr
    rows = {ln.split("│")[1].strip(): ln.split("│")[2].strip()
            for ln in out.stdout.splitlines() if ln.count("│") >= 3}
    assert rows["min channel energy E(t)"] == "n/a (no wave channel)", rows
    assert rows["Ṫ estimate RMS error"] == "n/a (constant delay)", rows

"""``teleop check``: flags a violating gain set and accepts a conforming one, for every law whose
proposition has a condition; one-line errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest

from teleopnet.cli import main
from teleopnet.laws import REGISTRY
from teleopnet.laws.base import DelayBounds
from teleopnet.lockstep import delay_bounds
from teleopnet.scenario import load_scenario

BOUNDS = delay_bounds(load_scenario("push-release"))
WITH_CONDITION = [n for n, law in REGISTRY.items()
                  if law.conditions(law.GainsT(), DelayBounds(0.1, 0.1, variable=True))]
DAMPING = [n for n in WITH_CONDITION
           if any(c.min_damping is not None
                  for c in REGISTRY[n].conditions(REGISTRY[n].GainsT(), BOUNDS))]


def check(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any]]:
    rc = main(["check", "--json", *argv])
    return rc, json.loads(capsys.readouterr().out)


def test_the_laws_with_conditions() -> None:
    assert set(DAMPING) == {"scattering-tracking", "scattering-symmetric-tracking",
                            "scattering-tracking-vtd", "pd+d", "p+d"}
    assert set(WITH_CONDITION) - set(DAMPING) == {"adaptive", "adaptive-r-sync"}


@pytest.mark.parametrize("name", DAMPING)
def test_damping_condition_flagged_and_accepted(capsys: pytest.CaptureFixture[str],
                                                name: str) -> None:
    rc, rep = check(capsys, "--controller", name)
    assert rc == 0 and rep["holds"]  # the shipped defaults conform
    cond = next(c for c in rep["laws"][0]["conditions"] if c["min_damping"] is not None)
    b_min = cond["min_damping"]
    for factor, ok in ((0.9, False), (1.1, True)):
        b = factor * b_min
        rc, rep = check(capsys, "--controller", name, "--gain", f"B_l={b}", "--gain", f"B_r={b}")
        c = next(c for c in rep["laws"][0]["conditions"] if c["name"] == cond["name"])
        assert c["holds"] is ok and (c["margin"] > 0) is ok, (factor, c)
        assert rc == (0 if ok else 1)


def test_pdd_ordering_conditions_are_printed_only(capsys: pytest.CaptureFixture[str]) -> None:
    """Prop. 10 prints B_r ≥ B_l, K_r ≥ K_l; its proof does not use them: under a variable delay
    they are reported (basis printed) and do not set the verdict; Cor. 11 (constant delay) has
    none."""
    argv = ("--controller", "pd+d", "--gain", "B_l=3", "--gain", "B_r=2.5")
    rc, rep = check(capsys, *argv, "--scenario", "push-release-vtd")
    assert rc == 0 and rep["holds"]
    conds = {c["name"]: c for c in rep["laws"][0]["conditions"]}
    assert conds["B_r>=B_l-printed"]["holds"] is False
    assert conds["B_r>=B_l-printed"]["basis"] == "printed"
    assert conds["Prop.10"]["holds"] is True and conds["Prop.10"]["basis"] == "proof"
    rc, rep = check(capsys, *argv, "--scenario", "push-release")
    names = {c["name"] for c in rep["laws"][0]["conditions"]}
    assert rc == 0 and names == {"Cor.11", "Cor.11-printed"}


def test_pdd_large_kd_with_unequal_stiffness_breaks_the_proof(
        capsys: pytest.CaptureFixture[str]) -> None:
    """With K_l ≠ K_r the proof's K_d cross terms move (K_d/2)(1 − K_l/K_r) from λ_r to λ_l, so
    'any K_d' fails: K_l = 5, K_r = 10, B = 2 holds with K_d = 1 and not with K_d = 10, while the
    printed conditions (orderings included) hold for both."""
    base = ("--controller", "pd+d", "--scenario", "push-release-vtd", "--gain", "K_l=5",
            "--gain", "K_r=10")
    rc, rep = check(capsys, *base, "--gain", "K_d=1")
    assert rc == 0
    rc, rep = check(capsys, *base, "--gain", "K_d=10")
    conds = {c["name"]: c["holds"] for c in rep["laws"][0]["conditions"]}
    assert rc == 1 and conds == {"Prop.10": False, "Prop.10-printed": True,
                                 "B_r>=B_l-printed": True, "K_r>=K_l-printed": True}


@pytest.mark.parametrize(("name", "proof", "printed"), [
    ("scattering-tracking-vtd", "Prop.9", "Prop.9-printed"),
    ("pd+d", "Prop.10", "Prop.10-printed"),
    ("p+d", "Prop.12", "Prop.12-printed"),
])
def test_all_json_shows_both_conditions(capsys: pytest.CaptureFixture[str], name: str,
                                        proof: str, printed: str) -> None:
    """``teleop check --all --json``: Props. 9, 10, 12 carry the printed and the proof's form,
    each with margin and smallest equal damping; the proof's is the stronger."""
    rep = check(capsys, "--all", "--scenario", "lossy")[1]
    law = next(x for x in rep["laws"] if x["controller"] == name)
    conds = {c["name"]: c for c in law["conditions"]}
    a, b = conds[proof], conds[printed]
    assert (a["basis"], b["basis"]) == ("proof", "printed")
    assert a["min_damping"] > b["min_damping"] > 0 and a["margin"] < b["margin"]


def test_verdict_rests_on_the_proof(capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's example: p+d, K = 10, T = 0.2 s each way (T̄ = 0.201 s), B = 1.6 passes the
    printed condition and fails the proof's: exit status 1."""
    sc = ("--scenario", "push-release", "--controller", "p+d")
    # push-release has 0.1 s: scale the gain instead (the condition is in K·T̄): K = 20
    rc, rep = check(capsys, *sc, "--gain", "K_l=20", "--gain", "K_r=20", "--gain", "B_l=1.6",
                    "--gain", "B_r=1.6")
    conds = {c["name"]: c["holds"] for c in rep["laws"][0]["conditions"]}
    assert conds == {"Prop.12": False, "Prop.12-printed": True}
    assert rc == 1 and rep["holds"] is False


def test_delay_bound_includes_the_loss_hold(capsys: pytest.CaptureFixture[str]) -> None:
    """lossy: Gilbert–Elliott, mean burst 4 packets: P(burst > n) = 0.75ⁿ ≤ 0.001 from n = 25,
    so T̄ = 0.151 s (delay bound) + 1 ms (sampling) + 25 ms (hold) per direction; push-release
    has no loss and says its bound assumes none."""
    rep = check(capsys, "--scenario", "lossy", "--controller", "p+d")[1]
    b = rep["delay_bounds"]
    assert b["loss_quantile"] == 0.999
    assert b["loss_hold_l"] == pytest.approx(0.025) and b["T_l"] == pytest.approx(0.177)
    rep = check(capsys, "--scenario", "push-release", "--controller", "p+d")[1]
    assert rep["delay_bounds"]["loss_quantile"] is None
    assert rep["delay_bounds"]["T_l"] == pytest.approx(0.101)
    main(["check", "--scenario", "push-release", "--controller", "p+d"])
    assert "the bound assumes none" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["adaptive", "adaptive-r-sync"])
def test_constant_delay_condition(capsys: pytest.CaptureFixture[str], name: str) -> None:
    assert check(capsys, "--controller", name, "--scenario", "push-release")[0] == 0
    rc, rep = check(capsys, "--controller", name, "--scenario", "push-release-vtd")
    assert rc == 1 and not rep["holds"] and rep["delay_bounds"]["variable"]


def test_text_report_and_all(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["check", "--controller", "p+d", "--gain", "B_l=0.1", "--gain", "B_r=0.1"])
    out = capsys.readouterr()
    assert rc == 1
    assert "VIOLATED" in out.out and "smallest B_l = B_r satisfying it: 1.01 " in out.out
    assert "not met (printed only" in out.out and "satisfying it: 0.7142" in out.out
    assert main(["check", "--all"]) == 0
    out = capsys.readouterr().out
    for name in REGISTRY:
        assert f"\n{name} (" in out
    assert "any positive gains" in out


@pytest.mark.parametrize(("argv", "needle"), [
    (["--controller", "pd+d", "--gain", "bogus=1"],
     "--gain for pd+d.bogus = 1.0: unknown key; allowed: "),
    (["--controller", "pd+d", "--gain", "B_l=-1"],
     "--gain for pd+d.B_l = -1.0: must be > 0 (N·m·s/rad)"),
    (["--all", "--gain", "B_l=1"], "--gain applies to one law"),
    (["--controller", "nope"], "unknown controller 'nope'"),
    (["--scenario", "nope"], "unknown scenario 'nope'"),
])
def test_bad_input_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                            needle: str) -> None:
    assert main(["check", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err


def test_console_script_flag_error() -> None:
    p = subprocess.run([sys.executable, "-m", "teleopnet.cli", "check", "--gain", "B_l"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "write --gain NAME=VALUE" in p.stderr
    assert "Traceback" not in p.stderr


def test_readme_sample_output_is_what_the_command_prints() -> None:
    """The README's `teleop check` sample block: its `$` line, run, prints exactly the lines
    below it (stdout, then the stderr line)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    marker = "$ teleop check --controller p+d --gain K_l=20"
    block = text[text.index(marker):].split("```", 1)[0].rstrip("\n").split("\n")
    cmd, shown = block[0][2:].split(), block[1:]
    p = subprocess.run([sys.executable, "-m", "teleopnet.cli", *cmd[1:]], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1
    assert (p.stdout + p.stderr).rstrip("\n").split("\n") == shown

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


def test_pdd_ordering_conditions(capsys: pytest.CaptureFixture[str]) -> None:
    rc, rep = check(capsys, "--controller", "pd+d", "--gain", "B_l=3", "--gain", "B_r=2.5")
    assert rc == 1
    held = {c["name"]: c["holds"] for c in rep["laws"][0]["conditions"]}
    assert held["B_r>=B_l"] is False and held["K_r>=K_l"] is True


@pytest.mark.parametrize("name", ["adaptive", "adaptive-r-sync"])
def test_constant_delay_condition(capsys: pytest.CaptureFixture[str], name: str) -> None:
    assert check(capsys, "--controller", name, "--scenario", "push-release")[0] == 0
    rc, rep = check(capsys, "--controller", name, "--scenario", "push-release-vtd")
    assert rc == 1 and not rep["holds"] and rep["delay_bounds"]["variable"]


def test_text_report_and_all(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["check", "--controller", "p+d", "--gain", "B_l=0.1", "--gain", "B_r=0.1"])
    out = capsys.readouterr()
    assert rc == 1
    assert "VIOLATED" in out.out and "smallest B_l = B_r satisfying it: 0.7142" in out.out
    assert main(["check", "--all"]) == 0
    out = capsys.readouterr().out
    for name in REGISTRY:
        assert f"\n{name} (" in out
    assert "any positive gains" in out


@pytest.mark.parametrize(("argv", "needle"), [
    (["--controller", "pd+d", "--gain", "bogus=1"], "unknown gain 'bogus'"),
    (["--controller", "pd+d", "--gain", "B_l=-1"], "B_l = -1.0: must be a finite number > 0"),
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

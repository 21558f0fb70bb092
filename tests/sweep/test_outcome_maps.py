"""Outcomes against real runs, and the maps' findings (conservatism, violations)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet.sweep.axes import parse_axis
from teleopnet.sweep.maps import draw_maps, summarize
from teleopnet.sweep.outcome import Assessment, assess, classify
from teleopnet.sweep.plan import build_plan
from teleopnet.sweep.runner import run_point


def one(controller: str, scenario: str, grids: list[str], duration: float) -> dict[str, Any]:
    plan = build_plan(scenario, [controller], grids, duration_s=duration)
    assert len(plan.jobs) == 1
    return run_point(plan.scenario, plan.jobs[0])


@pytest.mark.parametrize(("controller", "scenario", "grids", "outcome"), [
    ("p+d", "push-release", ["B=0.05", "delay_s=0.2"], "diverged"),  # condition off 160-fold
    ("p+d", "push-release", ["B=3", "delay_s=0.05"], "converged"),
    ("scattering", "lossy", ["wave_loss=hold"], "active channel"),  # Remark 5
])
def test_outcome_of_known_runs(controller: str, scenario: str, grids: list[str],
                               outcome: str) -> None:
    row = one(controller, scenario, grids, 4.0)
    assert row["outcome"] == outcome, row.get("error")
    assert row["stable"] == (outcome != "diverged")


def test_a_growing_oscillation_is_diverged_a_steady_one_marginal() -> None:
    """The envelope's fitted rate decides (the former rule, last 1-s peak > 1.5 × the one
    before, called a run growing 20 %/s bounded)."""
    m: dict[str, Any] = {"diverged": None, "channel_energy_min": None}
    t = np.arange(0.0, 12.0, 1e-3)

    def a(env: np.ndarray) -> Assessment:
        v = (env * np.sin(2 * np.pi * t))[:, None]
        z = np.zeros_like(v)
        return assess(v, z, z, z, 1e-3)

    assert classify(m, a(0.2 * np.exp(np.log(1.2) * t / 1.0))).label == "diverged"
    assert classify(m, a(0.5 + 0 * t)).label == "marginal"
    assert classify(m, a(0.5 * np.exp(-0.2 * t))).label == "decaying"
    assert classify(m, a(0.5 * np.exp(-1.0 * t))).label == "converged"
    assert classify({**m, "channel_energy_min": -0.1}, a(0.5 * np.exp(-1.0 * t))).label == (
        "active channel")
    assert classify({**m, "diverged": "stopped"}, a(0.5 * np.exp(-1.0 * t))).label == "diverged"


def test_conditions_printed_and_supported_columns() -> None:
    row = one("pd+d", "push-release", ["B=3", "delay_s=0.05"], 0.2)
    assert row["printed.holds"] is True and row["supported.holds"] is True
    assert 0 < row["printed.margin"] <= 1 and "4·B_l·B_r" in row["printed.text"]
    weak = one("pd+d", "push-release", ["B=0.1", "delay_s=0.3"], 0.2)
    assert weak["printed.holds"] is False and weak["printed.margin"] < 0


def rows_with(outcomes: dict[tuple[float, float], str], holds: set[tuple[float, float]]
              ) -> list[dict[str, Any]]:
    out = []
    for i, ((b, t), o) in enumerate(sorted(outcomes.items())):
        inside = (b, t) in holds
        out.append({"point": i, "key": f"{b},{t}", "B": b, "delay_s": t, "controller": "p+d",
                    "outcome": o, "stable": o != "diverged",
                    "printed.holds": inside, "printed.margin": 0.5 if inside else -0.5,
                    "printed.text": "c", "supported.holds": inside,
                    "supported.margin": 0.5 if inside else -0.5, "supported.text": "c"})
    return out


def test_conservatism_and_a_violation_are_counted(tmp_path: Path) -> None:
    axes = [parse_axis("B=1:2:2"), parse_axis("delay_s=0.1:0.2:2")]
    outcomes = {(1.0, 0.1): "converged", (1.0, 0.2): "diverged", (2.0, 0.1): "converged",
                (2.0, 0.2): "decaying"}
    s = summarize(rows_with(outcomes, holds={(2.0, 0.1), (2.0, 0.2)}), axes)
    p = s["panels"]["p+d"]["printed"]
    assert p["stable_outside_fraction"] == 0.25 and p["violations"] == [] and s["violations"] == 0
    bad = rows_with({**outcomes, (2.0, 0.2): "diverged"}, holds={(2.0, 0.1), (2.0, 0.2)})
    s = summarize(bad, axes)
    assert s["panels"]["p+d"]["printed"]["violations"] == ["2.0,0.2"] and s["violations"] == 2
    assert [p.name for p in draw_maps(bad, axes, tmp_path, summary=s)] == ["map-B-delay_s.png"]


def test_a_random_design_is_drawn_as_points_with_its_boundary(tmp_path: Path) -> None:
    axes = [parse_axis("B=0.1:10:log", random=True), parse_axis("delay_s=0.02:0.5",
                                                                random=True)]
    from teleopnet.sweep.axes import random_points

    rows = []
    for i, p in enumerate(random_points(axes, 30, seed=1)):
        m = (p["B"] - 7.07 * p["delay_s"]) / max(p["B"], 7.07 * p["delay_s"])
        rows.append({"point": i, "key": str(i), **p, "controller": "p+d",
                     "outcome": "converged" if m > 0 else "diverged", "stable": m > 0,
                     "printed.holds": m > 0, "printed.margin": m, "printed.text": "c",
                     "supported.holds": m > 0, "supported.margin": m, "supported.text": "c"})
    s = summarize(rows, axes)
    assert s["violations"] == 0 and s["panels"]["p+d"]["printed"]["stable_outside_fraction"] == 0
    assert [p.name for p in draw_maps(rows, axes, tmp_path)] == ["map-B-delay_s.png"]

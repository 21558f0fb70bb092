"""The maps a reviewer accepts: every study's map rendered at its default size on a small grid
has nothing outside the figure and no legend or note over the data; the condition lines are the
laws' exact boundaries; each sample point is a marker of its outcome; units on the axes and the
colour bar; diverging colour maps only for signed data; plain ticks on log axes."""

from __future__ import annotations

import math
import re
from typing import Any

import matplotlib
import numpy as np
import pytest

from teleopnet.laws import get_law
from teleopnet.lockstep import delay_bounds, make_gains
from teleopnet.sweep.apply import apply_point
from teleopnet.sweep.findings import summarize
from teleopnet.sweep.layout import problems
from teleopnet.sweep.lines import eigen_inertias
from teleopnet.sweep.maps import COLORS, figures
from teleopnet.sweep.plan import Plan, build_plan
from teleopnet.sweep.runner import condition_columns
from teleopnet.sweep.studies import STUDIES

matplotlib.use("Agg")
import matplotlib.pyplot as plt

K = 10.0
OUTS = ("converged", "decaying", "marginal", "diverged")


def small(grids: tuple[str, ...] | list[str], n: int = 3) -> list[str]:
    """The study's axes with n values per range (``NAME=A:B:N[:log]`` → N = n)."""
    return [re.sub(r"^(\w+=[^:,]+:[^:,]+):\d+", rf"\g<1>:{n}", g) for g in grids]


def fake_rows(plan: Plan, metric_sign: float = -1.0) -> list[dict[str, Any]]:
    """One row per point: an outcome in turn, the law's real condition columns, metrics."""
    rows = []
    for j in plan.jobs:
        psc, name = apply_point(plan.scenario, j.point)
        law = get_law(name)
        cols = condition_columns(law.conditions(make_gains(law, psc), delay_bounds(psc)))
        o = OUTS[j.index % len(OUTS)]
        rows.append({"point": j.index, "key": j.key, **j.point, "controller": name,
                     "outcome": o, "stable": o != "diverged", **cols,
                     "channel_energy_min": metric_sign * 0.01 * (j.index % 5),
                     "rms_position_error": 0.09 + 0.001 * (j.index % 7)})
    return rows


def draw(grids: list[str], controllers: list[str], metrics: tuple[str, ...] = (),
         scenario: str = "push-release", title: str = "", duration: float = 6.0,
         rows: list[dict[str, Any]] | None = None) -> list[tuple[str, Any]]:
    plan = build_plan(scenario, controllers, grids, duration_s=duration)
    rows = rows if rows is not None else fake_rows(plan)
    return list(figures(rows, plan.axes, metrics, title, summarize(rows, plan.axes),
                        plan.scenario))


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_each_studys_map_lies_inside_its_figure_with_units(name: str) -> None:
    st = STUDIES[name]
    figs = draw(small(st.grids), list(st.controllers), st.metrics, st.scenario, st.title,
                st.duration_s)
    assert len(figs) == 1 + len(st.metrics)
    for fname, fig in figs:
        assert problems(fig) == [], fname
        assert f"{st.duration_s:g}-s runs" in " ".join(fig.get_suptitle().split())
        for ax in fig.axes:
            if not ax.get_visible() or ax.get_gid() == "empty":
                continue
            labels = [ax.get_ylabel()] if ax.get_gid() == "colorbar" else [ax.get_xlabel(),
                                                                           ax.get_ylabel()]
            assert all(re.search(r"\(.+\)", lab) for lab in labels), (fname, labels)
        plt.close(fig)


def test_a_clipped_legend_or_a_note_on_the_data_is_reported() -> None:
    (_, fig), = draw(["B=0.3:3:3:log", "delay_s=0.05:0.3:3"], ["p+d"])
    assert problems(fig) == []
    leg = fig.legends[0]
    leg.set_loc("center left")
    leg.set_bbox_to_anchor((0.8, 0.5), transform=fig.transFigure)
    assert any("legend" in p and "leaves the figure" in p for p in problems(fig))
    leg.set_bbox_to_anchor((0.2, 0.5), transform=fig.transFigure)
    assert any("legend" in p and "covers the data" in p for p in problems(fig))
    leg.set_visible(False)
    ax = fig.axes[0]
    ax.text(0.5, 0.5, "findings", transform=ax.transAxes, gid="note")
    assert any("findings" in p and "covers the data" in p for p in problems(fig))
    plt.close(fig)


def _lines_of(ax: Any, color: str, style: str) -> list[np.ndarray]:
    out = []
    for ln in ax.get_lines():
        if matplotlib.colors.same_color(ln.get_color(), color) and ln.get_linestyle() == style:
            xy = np.column_stack([ln.get_xdata(), ln.get_ydata()]).astype(float)
            out.append(xy[np.all(np.isfinite(xy), axis=1)])
    return out


def test_condition_lines_are_the_exact_boundaries_and_the_difference_mode_beside() -> None:
    from teleopnet.sweep.difference_mode import critical_damping

    (_, fig), = draw(["B=0.3:3:4:log", "delay_s=0.05:0.3:4"], ["p+d"])
    ax = fig.axes[0]
    dt = 1e-3
    for color, style, ratio in (("black", "-", math.sqrt(0.5)), ("#1f5fbf", "--", 1.0)):
        (xy,) = _lines_of(ax, color, style)
        assert len(xy) > 20
        # printed 4B² > 2T̄²K² → B = K·T̄/√2; proof 4B² > (2T̄)²K² → B = K·T̄
        np.testing.assert_allclose(xy[:, 0], ratio * K * (xy[:, 1] + dt), rtol=1e-6)
    (dm,) = _lines_of(ax, "#8e44ad", ":")
    m = max(eigen_inertias("planar2", (0.3, 0.4)))
    want = [critical_damping(m, K, t + dt) for t in dm[:, 1]]
    np.testing.assert_allclose(dm[:, 0], want, rtol=1e-9)
    plt.close(fig)


def test_every_sample_point_is_a_marker_of_its_outcome() -> None:
    plan = build_plan("push-release", ["p+d"], ["B=0.3:3:4:log", "delay_s=0.05:0.3:3"],
                      duration_s=6.0)
    rows = fake_rows(plan)
    (_, fig), = figures(rows, plan.axes, base=plan.scenario)
    seen = []
    for c in fig.axes[0].collections:
        if c.get_gid() != "outcomes":
            continue
        fc = matplotlib.colors.to_hex(c.get_facecolors()[0])
        seen += [(float(x), float(y), fc) for x, y in np.asarray(c.get_offsets())]
    assert len(seen) == len(rows)
    for r in rows:
        (color,) = [c for x, y, c in seen if math.isclose(x, r["B"], rel_tol=1e-9)
                    and math.isclose(y, r["delay_s"], rel_tol=1e-9)]
        assert color == COLORS[r["outcome"]]
    plt.close(fig)


def _colorbar(fig: Any) -> Any:
    return next((ax for ax in fig.axes if ax.get_gid() == "colorbar"), None)


@pytest.mark.parametrize(("sign", "diverging"), [(-1.0, False), (0.0, None), ("both", True)])
def test_a_diverging_colour_map_only_for_signed_data_and_a_note_for_flat_data(
        sign: Any, diverging: bool | None) -> None:
    plan = build_plan("push-release", ["scattering"], ["delay_amplitude_s=0:0.05:3",
                                                       "delay_freq_hz=0.1:1:3"], duration_s=6.0)
    rows = fake_rows(plan, -1.0 if sign == "both" else sign)
    if sign == "both":
        rows[0]["channel_energy_min"] = 0.015
    _, (_, fig) = figures(rows, plan.axes, ["channel_energy_min"], base=plan.scenario)
    cb = _colorbar(fig)
    if diverging is None:  # all equal: no colour scale, a note saying so
        assert cb is None
        notes = [t.get_text() for ax in fig.axes for t in ax.texts if t.get_gid() == "note"]
        assert any("= 0 at every point" in n for n in notes)
    else:
        assert cb is not None and "(J)" in cb.get_ylabel()
        mesh = next(c for c in fig.axes[0].collections if c.get_gid() == "metric")
        assert (mesh.cmap.name == "RdBu") == diverging
        if diverging:
            assert mesh.norm.vmin == -mesh.norm.vmax
        else:
            assert mesh.norm.vmax == 0.0
    plt.close(fig)


@pytest.mark.parametrize("grid", ["loss_burst=1:16:5:log", "loss_burst=1:16:9:log"])
def test_log_axes_have_plain_ticks_enough_of_them(grid: str) -> None:
    (_, fig), = draw(["loss_rate=0:0.15:3", grid], ["scattering-tracking-vtd"],
                     scenario="lossy")
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    shown = [t.get_text() for t in ax.get_yticklabels()
             if t.get_text() and lo <= t.get_position()[1] <= hi]
    assert len(shown) >= 3 and all("^" not in s and "10" != s for s in shown[:1]), shown
    plt.close(fig)


def test_titles_state_the_fixed_parameters() -> None:
    (_, fig), = draw(["B=0.3:3:3:log", "delay_s=0.05:0.3:3"], ["p+d", "pd+d"], duration=48.0)
    sup = " ".join(fig.get_suptitle().split())
    assert "48-s runs" in sup and "arm planar2" in sup and "T̄ = T + 1 ms" in sup
    titles = [" ".join(ax.get_title().split()) for ax in fig.axes if ax.get_visible()]
    assert any("p+d" in t and "K = 10 N·m/rad" in t and "K_d" not in t for t in titles)
    assert any("pd+d" in t and "K_d = 1 N·m·s/rad" in t for t in titles)
    plt.close(fig)


def test_short_runs_are_counted_where_the_outcome_rests_on_the_run_length() -> None:
    """A diverged run stops early (100 rad/s) or grows plainly: its short span is no doubt on
    its outcome; a marginal or decaying short run's is."""
    from teleopnet.sweep.axes import parse_axis

    axes = [parse_axis("B=1:2:2"), parse_axis("delay_s=0.1:0.2:2")]
    rows = [{"point": i, "key": str(i), "B": b, "delay_s": t, "controller": "p+d",
             "outcome": o, "stable": o != "diverged", "growth.short": True}
            for i, (b, t, o) in enumerate([(1.0, 0.1, "diverged"), (1.0, 0.2, "marginal"),
                                           (2.0, 0.1, "decaying"), (2.0, 0.2, "diverged")])]
    assert summarize(rows, axes)["panels"]["p+d"]["short_runs"] == 2


def test_the_command_draws_its_maps_with_the_sweeps_scenario(tmp_path: Any,
                                                              monkeypatch: Any) -> None:
    """Without the scenario a map has neither the exact lines nor the fixed parameters."""
    from teleopnet.cli import main
    from teleopnet.sweep import maps

    seen: list[Any] = []
    monkeypatch.setattr(maps, "draw_maps", lambda *a, **k: seen.append(k.get("base")) or [])
    assert main(["sweep", "--controller", "p+d", "--duration", "0.05", "--jobs", "1",
                 "--grid", "B=1:2:2", "--grid", "delay_s=0.05:0.1:2",
                 "--out", str(tmp_path / "s")]) == 0
    assert len(seen) == 1 and seen[0].controller == "p+d" and seen[0].duration_s == 0.05

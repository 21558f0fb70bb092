"""Axes and points: parsing, designs, and what a point sets in the scenario and the gains."""

from __future__ import annotations

import pytest

from netem.delay import ConstantDelay, SinusoidDelay
from netem.loss import GilbertElliottLoss
from teleopnet.errors import ConfigError
from teleopnet.scenario import load_scenario
from teleopnet.sweep.apply import apply_point, check_axes
from teleopnet.sweep.axes import grid_points, parse_axis, random_points
from teleopnet.sweep.plan import build_plan


def test_linear_log_and_listed_axes() -> None:
    assert parse_axis("B=0.5:2:4").values == (0.5, 1.0, 1.5, 2.0)
    assert parse_axis("B=0.1:10:3:log").values == (0.1, 1.0, 10.0)
    assert parse_axis("wave_loss=zero,hold").values == ("zero", "hold")
    pts = grid_points([parse_axis("B=1:2:2"), parse_axis("delay_s=0.1,0.2")])
    assert pts == [{"B": 1.0, "delay_s": 0.1}, {"B": 1.0, "delay_s": 0.2},
                   {"B": 2.0, "delay_s": 0.1}, {"B": 2.0, "delay_s": 0.2}]


@pytest.mark.parametrize(("spec", "needle"), [
    ("B", "NAME=START:STOP:N"),
    ("B=1:2", "give the number of values"),
    ("B=1:2:x", "must be an integer"),
    ("B=0:2:3:log", "log axis needs START > 0"),
    ("B=a:2:3", "'a' is not a number"),
    ("B=1,1", "listed twice"),
])
def test_bad_axis_specs_are_one_line_errors(spec: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        parse_axis(spec)


def test_random_design_is_seeded_and_crosses_listed_axes() -> None:
    axes = [parse_axis("B=0.1:10:log", random=True), parse_axis("controller=p+d,pd+d")]
    a, b = random_points(axes, 5, seed=7), random_points(axes, 5, seed=7)
    assert a == b and len(a) == 10
    assert a != random_points(axes, 5, seed=8)
    assert all(0.1 <= p["B"] <= 10 for p in a)
    assert [p["controller"] for p in a[:2]] == ["p+d", "pd+d"] and a[0]["B"] == a[1]["B"]


def test_a_point_sets_gains_delay_loss_policy_and_hand() -> None:
    sc = load_scenario("lossy")  # sinusoid delay with a phase on remote→local, GE loss
    out, law = apply_point(sc, {"controller": "pd+d", "B": 3.0, "K_d": 0.5,
                                "delay_amplitude_s": 0.02, "loss_rate": 0.1,
                                "wave_loss": "hold+tdpa", "human_stiffness": 5.0})
    assert law == "pd+d"
    assert out.gains["pd+d"] == {"B_l": 3.0, "B_r": 3.0, "K_d": 0.5}
    d_l, d_r = out.local_to_remote.delay, out.remote_to_local.delay
    assert isinstance(d_l, SinusoidDelay) and isinstance(d_r, SinusoidDelay)
    assert (d_l.amplitude_s, d_l.mean, d_l.freq_hz) == (0.02, 0.1, 0.5)
    assert d_r.phase_rad == sc.remote_to_local.delay.phase_rad != 0  # type: ignore[attr-defined]
    loss = out.local_to_remote.loss
    assert isinstance(loss, GilbertElliottLoss)
    assert loss.mean_loss_rate() == pytest.approx(0.1)
    assert loss.mean_burst_length() == pytest.approx(4.0)  # lossy's burst kept
    assert out.policy.wave_loss == "hold" and out.policy.tdpa
    assert out.human.stiffness_Nm_rad == 5.0
    const, _ = apply_point(sc, {"delay_s": 0.3})
    assert const.local_to_remote.delay == ConstantDelay(0.3)


def test_unknown_axis_names_the_laws_gains() -> None:
    with pytest.raises(ConfigError) as e:
        check_axes([parse_axis("Kp=1:2:2")], ["p+d"])
    msg = str(e.value)
    assert "unknown sweep axis 'Kp' for p+d" in msg and "B_l, B_r, K_l, K_r" in msg
    assert "B = B_l = B_r" in msg and "delay_s" in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="scattering"):  # B is a gain of p+d, not of every law
        check_axes([parse_axis("K=1:2:2")], ["p+d", "scattering"])


def test_a_value_out_of_range_is_an_error_of_the_point_not_of_the_sweep() -> None:
    plan = build_plan("push-release", ["p+d"], ["B=-1,1"])
    with pytest.raises(ConfigError, match=r"^gains\.p\+d\.B_l = -1\.0: must be > 0 \(N·m·s/rad\)$"):
        apply_point(plan.scenario, plan.jobs[0].point)
    with pytest.raises(ConfigError, match="no point of the sweep can run"):
        build_plan("push-release", ["p+d"], ["B=-2,-1"])


def test_keys_and_seeds_follow_the_point() -> None:
    a = build_plan("lossy", ["p+d"], ["B=1:2:2", "loss_rate=0:0.2:3"])
    b = build_plan("lossy", ["p+d"], ["loss_rate=0:0.2:3", "B=1:2:2"])  # another order
    assert {j.key: j.seed for j in a.jobs} == {j.key: j.seed for j in b.jobs}
    assert len({j.seed for j in a.jobs}) == len(a.jobs)
    c = build_plan("lossy", ["p+d"], ["B=1:2:2", "loss_rate=0:0.2:3"], seed=5)
    assert {j.seed for j in c.jobs}.isdisjoint({j.seed for j in a.jobs})

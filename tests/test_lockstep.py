"""The lockstep simulator: the --json fields, the Ṫ estimate inside a run, the sampling model."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

REQUIRED = {
    "controller", "scenario", "final_velocity_norm", "final_position_error", "rms_position_error",
    "max_abs_torque", "channel_energy_min", "lyapunov_increase_max", "gain_conditions",
    "tdot_rms_error", "sim_s", "wall_s", "realtime_factor",
}


def test_metrics_have_the_documented_fields(sim: Callable[..., Any]) -> None:
    m = sim("pd+d").metrics
    assert REQUIRED <= set(m)
    assert m["tdot_rms_error"] is None  # constant delay
    assert m["sim_s"] == pytest.approx(8.0)


@pytest.mark.parametrize("scenario", ["push-release-vtd", "lossy"])
def test_tdot_estimate_tracks_the_sinusoidal_delay(sim: Callable[..., Any], scenario: str) -> None:
    """Remark 4 inside a run: each site estimates Ṫ from the peer's timestamps only; against the
    profile's true Ṫ (a function of receiver time; it swings ±0.16) the RMS error after 1 s is at
    most 0.02 under ±1 ms jitter (push-release-vtd) and also with 5 % bursty loss (lossy).
    Measured: 0.0064 and 0.0066."""
    res = sim("pd+d", scenario)
    assert res.metrics["tdot_rms_error"] <= 0.02
    swing = np.abs(res.trace.tdot_l_true).max()
    assert 0.14 < swing < 0.2


def test_lossy_scenario_loses_about_five_percent(sim: Callable[..., Any]) -> None:
    p = sim("pd+d", "lossy").metrics["packets"]
    for d in p.values():
        rate = d["dropped"] / d["sent"]
        assert 0.02 < rate < 0.09, rate  # 8000 packets, bursts of 4: a wide binomial band


def test_constant_delay_is_exactly_the_delay_in_ticks(sim: Callable[..., Any]) -> None:
    """A sample sent at tick k reaches the peer's loop at tick k + 100 on a 0.1 s delay: the
    remote's error term uses q_l from exactly 100 ticks earlier."""
    res = sim("p+d")
    tr = res.trace
    # p+d remote: τ_r = −K_r(q_r − q_l(t − T)) − B_r q̇_r  ⇒  recover q_l(t − T) from τ_r
    K, B = 10.0, 2.0
    q_l_delayed = tr.q_r + (tr.tau_r + B * tr.dq_r) / K
    np.testing.assert_allclose(q_l_delayed[200:], tr.q_l[100:-100], atol=1e-9)


def test_diverged_runs_are_cut_short_not_nan(sim: Callable[..., Any]) -> None:
    from teleopnet import lockstep
    from teleopnet.scenario import parse_scenario

    sc = parse_scenario(
        'duration_s = 30.0\n[gains."p+d"]\nK_l = 10.0\nK_r = 10.0\nB_l = 0.05\nB_r = 0.05\n'
        '[human]\nprofile = "hold-release"\noffset_rad = [0.5, 0.5]\nrelease_s = 0.5\n'
        '[channel.local_to_remote]\ndelay = { model = "constant", delay_s = 0.6 }\n'
        '[channel.remote_to_local]\ndelay = { model = "constant", delay_s = 0.6 }\n')
    res = lockstep.run(sc, "p+d")
    assert res.diverged is not None
    assert len(res.trace.t) < 30000
    assert np.isfinite(res.trace.q_l).all()


def test_burst_quantile_of_the_loss_models() -> None:
    """The hold T̄ gains under loss: the burst length at the 99.9 % quantile. Bernoulli p:
    P(burst > n) = pⁿ; Gilbert–Elliott (loss_bad = 1, loss_good = 0): (1 − p_bg)ⁿ; a chain whose
    good state also loses is scored from its worse state: its bursts there last longer."""
    from netem.loss import BernoulliLoss, GilbertElliottLoss, NoLoss
    from teleopnet.lockstep import burst_quantile

    assert burst_quantile(NoLoss()) == 0
    assert burst_quantile(BernoulliLoss(0.1)) == 3  # 0.1³ = 0.001
    assert burst_quantile(BernoulliLoss(0.5)) == 10  # 2⁻¹⁰ < 0.001 < 2⁻⁹
    assert burst_quantile(GilbertElliottLoss.from_rate(0.05, 4.0)) == 25  # 0.75²⁵ < 0.001
    pure = GilbertElliottLoss(0.01, 0.25)
    leaky = GilbertElliottLoss(0.01, 0.25, loss_good=0.6)
    assert burst_quantile(leaky) > burst_quantile(pure)

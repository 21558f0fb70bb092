"""The adaptive laws of §6 beyond their Table-1 claims (``test_claims``): adaptation is what makes
them converge from a wrong model, their parameter estimate is (33), gravity is estimated only
where the module says so, and the adaptive scattering channel stays passive."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.laws import get_law
from teleopnet.laws._adaptive import ParameterEstimate, identifiable_basis
from teleopnet.laws.base import DelayBounds
from teleopnet.scenario import load_scenario

from ._claims import POS_TOL, VEL_TOL

WRONG = "push-release-wrong-model"
E_TOL = 1e-6  # J


def _with_gains(scenario: str, law: str, **gains: float | bool) -> Any:
    sc = load_scenario(scenario)
    table = dict(sc.gains)
    table[law] = {**table.get(law, {}), **gains}
    return sc.with_overrides(gains=table)


def test_prop16_converges_only_because_it_adapts(sim: Callable[..., Any]) -> None:
    """With adaptation switched off (Γ → 0) the 30 %-too-large gravity estimate lifts both arms
    away together after the release (measured 2.3 rad in 6 s, still moving); with (33) they come
    to rest near the release pose (0.2 rad) with e → 0 (Prop. 16)."""
    frozen = lockstep.run(_with_gains(WRONG, "adaptive", Gamma=1e-12), "adaptive")
    adapting = sim("adaptive", WRONG)
    k = 2000  # the release tick (2 s at 1 kHz)

    def travel(res: Any) -> float:
        return float(np.linalg.norm(res.trace.q_l[-1] - res.trace.q_l[k]))

    assert frozen.metrics["final_velocity_norm"] > 10 * VEL_TOL
    assert travel(frozen) > 1.0
    assert travel(adapting) < 0.3
    assert adapting.metrics["final_velocity_norm"] < VEL_TOL


def test_prop16_parameter_error_metrics(sim: Callable[..., Any]) -> None:
    m = sim("adaptive", WRONG).metrics
    assert m["parameter_error_initial"] > 0.1  # 30 % of the identifiable parameters
    assert np.isfinite(m["parameter_error_final"])
    exact = sim("adaptive").metrics  # push-release: θ̂(0) = θ
    assert exact["parameter_error_initial"] < 1e-12
    assert exact["final_position_error"] < POS_TOL


@pytest.mark.parametrize(("name", "drop_J"), [("adaptive", 0.5), ("adaptive-scattering", 1e-5)])
def test_free_motion_lyapunov_decreases(sim: Callable[..., Any], name: str, drop_J: float) -> None:
    """V of the proof falls after the release (measured −2.3 J for adaptive, mostly θ̃ storage;
    −1.6e-4 J for adaptive-scattering, whose arms are nearly synchronised at the release) and
    never rises (V̇ ≤ 0; every term is scored at the same tick, so it holds to rounding)."""
    res = sim(name, WRONG)
    dV = res.trace.dV[~np.isnan(res.trace.dV)]
    assert dV[-1] < -drop_J, dV[-1]
    assert res.metrics["lyapunov_rise_max"] <= 1e-9


def test_gravity_estimated_only_by_prop16() -> None:
    """§6: Prop. 16 has no A2; the r-based schemes keep A2 (Remark 12, see their modules)."""
    assert get_law("adaptive").GRAVITY_COMPENSATED is False
    for name in ("r-sync", "adaptive-r-sync", "adaptive-scattering"):
        assert get_law(name).GRAVITY_COMPENSATED is True
    sc = load_scenario(WRONG)
    law = get_law("adaptive")
    arm_l, arm_r = lockstep.load_arms(sc)
    local, _ = lockstep.build_sites(sc, law, lockstep.make_gains(law, sc), arm_l, arm_r)
    assert local.gravity_compensated is False


@pytest.mark.parametrize("spec", ["planar2", "sample6"])
def test_update_law_is_33(spec: str) -> None:
    """One tick of the estimate: θ̂ ← θ̂ + dt Γ Yᵀ v, and Y θ = M λa + C(q, q̇) λy − g (35)."""
    arm = Arm.load(spec)
    rng = np.random.default_rng(3)
    est = ParameterEstimate(arm, Gamma=0.7, theta0_scale=1.3, lam=2.0, dt_s=1e-3,
                            with_gravity=True)
    np.testing.assert_allclose(est.theta, 1.3 * arm.dynamic_parameters())
    q, dq, y, a, v = (rng.uniform(-1, 1, arm.nq) for _ in range(5))
    Y = est.regressor(q, dq, y, a)
    expect = (arm.mass_matrix(q) @ (2.0 * a) + arm.coriolis_matrix(q, dq) @ (2.0 * y)
              - arm.gravity(q))
    np.testing.assert_allclose(Y @ arm.dynamic_parameters(), expect, atol=1e-9)
    before = est.theta.copy()
    est.update(Y, v)
    np.testing.assert_allclose(est.theta, before + 1e-3 * 0.7 * Y.T @ v, rtol=1e-14)


def test_identifiable_basis_sees_every_torque() -> None:
    """The reported parameter error ignores exactly the combinations no torque depends on."""
    arm = Arm.load("planar2")
    P = identifiable_basis(arm, with_gravity=True)
    assert 0 < P.shape[0] < 20  # a planar arm has far fewer base parameters than 20
    rng = np.random.default_rng(5)
    d = rng.normal(size=20)
    d_null = d - P.T @ (P @ d)  # invisible part
    q, x, y, a = (rng.uniform(-2, 2, 2) for _ in range(4))
    Y = arm.regressor(q, None, x, y, a)
    np.testing.assert_allclose(Y @ d_null, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", ["adaptive", "adaptive-r-sync"])
def test_constant_delay_condition(name: str) -> None:
    law = get_law(name)
    gains = law.GainsT()
    assert all(c.holds for c in law.conditions(gains, DelayBounds(0.1, 0.1, variable=False)))
    assert not all(c.holds for c in law.conditions(gains, DelayBounds(0.15, 0.15, variable=True)))


def test_adaptive_scattering_channel_passive_under_variable_delay(sim: Callable[..., Any]) -> None:
    """Remark 14: with γ the channel energy (25) of the scattered r stays ≥ 0 under variable
    delay and the positions stay close (measured 0.0127 rad at 8 s) — but the arms do not settle
    (0.052 rad/s): the documented limit (module docstring, README, Table 1)."""
    for scenario in (WRONG, WRONG + "-vtd"):
        m = sim("adaptive-scattering", scenario).metrics
        assert m["channel_energy_min"] >= -E_TOL, scenario
        assert m["diverged"] is None
    m = sim("adaptive-scattering", WRONG + "-vtd").metrics
    assert m["final_position_error"] < 0.02
    assert m["final_velocity_norm"] > 10 * VEL_TOL  # the limit; if this fails, update the docs


def test_adaptive_scattering_limit_is_gamma_on_the_steady_wave() -> None:
    """The cause: at rest r = λq ≠ 0 rides a steady wave that γ(t) scales. With γ = 1 the same
    variable-delay run settles (measured 2e-6 rad/s; that channel is not passive in general),
    and without adaptation (Γ → 0) it still does not (0.064 rad/s): γ, not θ̂."""
    no_gamma = lockstep.run(_with_gains(WRONG + "-vtd", "adaptive-scattering", use_gamma=False),
                            "adaptive-scattering")
    assert no_gamma.metrics["final_velocity_norm"] < VEL_TOL
    frozen = lockstep.run(_with_gains(WRONG + "-vtd", "adaptive-scattering", Gamma=1e-9),
                          "adaptive-scattering")
    assert frozen.metrics["final_velocity_norm"] > 10 * VEL_TOL


@pytest.mark.parametrize("name", ["r-sync", "adaptive", "adaptive-r-sync", "adaptive-scattering"])
def test_sim_json_fields(capsys: pytest.CaptureFixture[str], name: str) -> None:
    """``teleop sim --json`` gives the new laws the usual fields; the adaptive ones add the
    parameter errors (identifiable part of θ̂ − θ, both sides)."""
    import json

    from teleopnet.cli import main

    assert main(["sim", "--controller", name, "--scenario", WRONG, "--duration", "1",
                 "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    for key in ("final_velocity_norm", "final_position_error", "rms_position_error",
                "max_abs_torque", "channel_energy_min", "lyapunov_increase_max",
                "gain_conditions", "tdot_rms_error", "sim_s", "wall_s", "realtime_factor"):
        assert key in m
    adaptive = name != "r-sync"
    assert ("parameter_error_initial" in m) is adaptive
    if adaptive:
        # the estimate moved in that second (33): the error changed by more than rounding
        assert m["parameter_error_initial"] > 0.05
        assert abs(m["parameter_error_final"] - m["parameter_error_initial"]) > 1e-6

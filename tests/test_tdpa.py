"""Time-domain passivity approach (teleopnet.tdpa): the passivity observer/controller keeps the
observed energy of the two-port between the arms ≥ 0 on any scheme — here on P+d far outside its
gain condition, which diverges without it — and stays out of the way of a passive run."""

from __future__ import annotations

import numpy as np
import pytest
from laws.test_p_d import LONG_DELAY  # the P+d divergence scenario of the law tests

from teleopnet import lockstep
from teleopnet.errors import ScenarioError
from teleopnet.scenario import parse_scenario
from teleopnet.tdpa import FIELD, PassivityController


def two_port_energy(res: lockstep.SimResult, dt: float) -> np.ndarray:
    """Σ(P_l + P_r) dt with P_l = τ_l·q̇_l, P_r = −τ_r·q̇_r (eq. 1's signs), per tick."""
    tr = res.trace
    return np.cumsum(dt * ((tr.tau_l * tr.dq_l).sum(1) - (tr.tau_r * tr.dq_r).sum(1)))


def run(B: float, tdpa: bool, duration_s: float = 20.0) -> lockstep.SimResult:
    text = LONG_DELAY.format(B=B).replace("duration_s = 20.0", f"duration_s = {duration_s}")
    return lockstep.run(parse_scenario(text + f"\n[site]\ntdpa = {str(tdpa).lower()}\n"))


def test_tdpa_keeps_a_diverging_p_d_loop_passive() -> None:
    bare = run(0.1, tdpa=False)
    assert bare.diverged is not None  # the gain condition is violated ~1250-fold
    assert two_port_energy(bare, 1e-3).min() < -1.0  # the channel created energy
    res = run(0.1, tdpa=True)
    assert res.diverged is None
    E = two_port_energy(res, 1e-3)
    assert E.min() >= -1e-9
    speed = np.maximum(np.abs(res.trace.dq_l).max(1), np.abs(res.trace.dq_r).max(1))
    assert speed.max() < 20.0  # bounded by the energy the human put in


def test_tdpa_is_selectable_and_adds_its_field() -> None:
    sc = parse_scenario(LONG_DELAY.format(B=4.0) + "\n[site]\ntdpa = true\n")
    law = lockstep.get_law("p+d")
    site = lockstep.build_site(sc, law, lockstep.make_gains(law, sc), "local",
                               lockstep.Arm.load("planar2"))
    assert site.tdpa is not None and FIELD in site.sends and FIELD in site.receives
    pkt = site.tick(0.0)
    assert FIELD in pkt.payload and pkt.payload[FIELD].shape == (2,)
    with pytest.raises(ScenarioError, match=r"site\.tdpa"):
        parse_scenario('[site]\ntdpa = "yes"\n')


def test_tdpa_leaves_a_passive_loop_converging() -> None:
    res = run(4.0, tdpa=True, duration_s=12.0)
    assert res.diverged is None
    assert two_port_energy(res, 1e-3).min() >= -1e-9
    assert res.metrics["final_velocity_norm"] < 1e-2
    assert res.metrics["final_position_error"] < 5e-2


def test_controller_damps_exactly_the_excess() -> None:
    pc = PassivityController("local", 2, 1e-3)
    dq = np.array([1.0, -2.0])
    # τ_l·q̇_l < 0 on joint 0: the two-port would release 0.5 mJ there; the peer put in 0.2 mJ
    tau = np.array([-0.5, 0.0])
    out = pc.step(tau, dq, np.array([2e-4, 0.0]))
    assert out[1] == 0.0
    assert pc.E_out[0] == pytest.approx(2e-4) and pc.dissipated_J == pytest.approx(3e-4)
    # nothing in from the peer: the next output is blocked entirely, input still counts
    out = pc.step(np.array([-0.5, -1.0]), dq, np.array([2e-4, 0.0]))
    assert out[0] * dq[0] == pytest.approx(0.0, abs=1e-15)
    assert out[1] == -1.0 and pc.E_in[1] == pytest.approx(2e-3)  # joint 1 absorbs: untouched
    assert pc.observed_J() == pytest.approx(2e-3 - 2e-4)
    # the remote's port has the opposite sign: τ_r·q̇_r > 0 releases energy
    pr = PassivityController("remote", 1, 1e-3)
    assert pr.step(np.array([1.0]), np.array([1.0]), np.array([0.0]))[0] == pytest.approx(0.0)

"""Remark 9 (r-sync) and Remark 12 (adaptive-r-sync): position tracking independent of the
magnitude of the constant delay (the claims on push-release are in ``test_claims``)."""

from __future__ import annotations

import numpy as np
import pytest

from netem.channel import DirectionSpec
from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.laws import get_law
from teleopnet.laws.base import Measurement, PeerView
from teleopnet.scenario import load_scenario

from ._claims import POS_TOL, VEL_TOL

#: law -> (run length s, speed tolerance rad/s): with 0.3 s each way the adaptive version
#: converges slowly (measured: the speed decays with a time constant of ~4 s; 0.0065 rad/s and
#: |e| = 9e-4 rad over 18–20 s), the model-based one fast (4e-7 rad/s over 18–20 s)
LONG_DELAY_RUNS = {"r-sync": (12.0, VEL_TOL), "adaptive-r-sync": (20.0, 10 * VEL_TOL)}


@pytest.mark.parametrize("name", list(LONG_DELAY_RUNS))
def test_tracking_with_a_three_times_longer_delay(name: str) -> None:
    """0.3 s each way instead of 0.1 s, same gains: still |q_l − q_r| → 0 (POS_TOL) and the
    speeds decay."""
    duration, vel_tol = LONG_DELAY_RUNS[name]
    long = DirectionSpec.from_spec({"delay": {"model": "constant", "delay_s": 0.3}}, "test")
    sc = load_scenario("push-release-wrong-model").with_overrides(
        local_to_remote=long, remote_to_local=long, duration_s=duration)
    m = lockstep.run(sc, name).metrics
    assert m["diverged"] is None
    assert m["final_velocity_norm"] < vel_tol, m["final_velocity_norm"]
    assert m["final_position_error"] < POS_TOL, m["final_position_error"]


def test_r_sync_model_terms_make_r_dynamics() -> None:
    """(32): τ_l − K(r_l − r_r) − B_l q̇_l = M λq̇ + C(q, q̇) λq, the term that turns the arm into
    M ṙ + C r = ...; the remote's torque is its mirror."""
    law = get_law("r-sync")
    arm = Arm.load("planar2")
    g = law.GainsT()
    loc, rem = law.Local(g, arm, 1e-3), law.Remote(g, arm, 1e-3)
    q, dq = np.array([0.3, -0.7]), np.array([0.5, 1.2])
    q_p, dq_p = np.array([0.1, 0.2]), np.array([-0.3, 0.4])
    view = PeerView(values={"q": q_p, "dq": dq_p})
    lam = g.lam
    model = arm.mass_matrix(q) @ (lam * dq) + arm.coriolis_matrix(q, dq) @ (lam * q)
    coupling = g.K * ((dq + lam * q) - (dq_p + lam * q_p))
    tau_l, sent = loc.step(Measurement(0.0, q, dq), view)
    tau_r, _ = rem.step(Measurement(0.0, q, dq), view)
    np.testing.assert_allclose(tau_l, coupling + model + g.B_l * dq, atol=1e-12)
    np.testing.assert_allclose(tau_r, -coupling - model - g.B_r * dq, atol=1e-12)
    assert set(sent) == {"q", "dq"}


def test_pure_32_without_damping_still_tracks() -> None:
    """(32) exactly (B_l = B_r = 0): Remark 9's position tracking holds; only the velocities
    decay more slowly than with the default damping (measured 2e-3 rad/s, |e| 1e-4 rad over the
    last second of push-release)."""
    sc = load_scenario("push-release-wrong-model")
    gains = dict(sc.gains)
    gains["r-sync"] = {"B_l": 0.0, "B_r": 0.0}
    m = lockstep.run(sc.with_overrides(gains=gains), "r-sync").metrics
    assert m["diverged"] is None
    assert m["final_position_error"] < POS_TOL
    assert m["final_velocity_norm"] < 5 * VEL_TOL

"""Safe states and limits (teleopnet.safety): watchdog → safe hold → ramped resume; a non-finite
torque is never applied; actuator torques are clipped to the arm's limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.config import decode
from teleopnet.errors import ConfigError
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.safety import RUNNING, SAFE_HOLD, WAITING, SafetyConfig
from teleopnet.scenario import parse_scenario
from teleopnet.site import Site

# both directions go silent between sends at 1 s and 2 s (those packets take 10 s and arrive
# after newer ones: ignored), so each site sees no packet from ~1.1 s to ~2.1 s
OUTAGE = """
duration_s = 6.0
controller = "p+d"
[initial]
q_local = [0.3, 0.4]
[human]
profile = "hold-release"
offset_rad = [0.6, -0.4]
release_s = 4.0
[safety]
watchdog_timeout_s = 0.25
resume_ramp_s = 0.5
[channel.local_to_remote]
delay = { model = "steps", steps = [[0.0, 0.1], [1.0, 10.0], [2.0, 0.1]] }
order = "arrival"
[channel.remote_to_local]
delay = { model = "steps", steps = [[0.0, 0.1], [1.0, 10.0], [2.0, 0.1]] }
order = "arrival"
"""


def test_watchdog_holds_within_the_timeout_and_resumes_without_a_jolt() -> None:
    res = lockstep.run(parse_scenario(OUTAGE))
    tr = res.trace
    for hold in (tr.hold_l, tr.hold_r):
        edges = tr.t[np.flatnonzero(np.diff(hold.astype(int))) + 1]
        assert len(edges) == 2
        start, end = edges
        assert start == pytest.approx(1.1 + 0.25, abs=2e-3)  # last packet at 1.1 s + watchdog
        assert end == pytest.approx(2.1, abs=2e-3)  # the first fresh packet
    # the remote damps to rest during the hold
    k0, k1 = int(1.9 / 1e-3), int(2.1 / 1e-3)
    assert np.abs(tr.dq_r[k0:k1]).max() < 0.05
    # the resume ramp: no torque step larger than a few mN·m per tick
    k = int(2.1 / 1e-3)
    assert np.abs(np.diff(tr.tau_r[k - 5:k + 600], axis=0)).max() < 0.02
    assert res.diverged is None and res.metrics["final_position_error"] < 1e-3


def site(side: str = "remote", **cfg: object) -> Site:
    law = get_law("p+d")
    return Site(side, law, law.GainsT(), Arm.load("planar2"), 1e-3,  # type: ignore[arg-type]
                np.array([0.3, 0.4]), safety=SafetyConfig(**cfg),  # type: ignore[arg-type]
                delay_bound_s=0.1)


def test_states_waiting_running_hold() -> None:
    s = site()
    assert s.safety is not None and s.safety.timeout_s == pytest.approx(0.2)
    s.tick(0.0)
    assert s.safety.state == WAITING
    s.tick(0.001, [Packet(0, 0.0, {"q": np.array([0.3, 0.4])})])
    assert s.safety.state == RUNNING
    for k in range(2, 205):
        s.tick(k * 1e-3)
    assert s.safety.state == SAFE_HOLD and "no valid packet" in s.safety.reason


def test_a_non_finite_torque_is_never_applied() -> None:
    s = site()
    s.tick(0.0, [Packet(0, 0.0, {"q": np.array([0.3, 0.4])})])
    q_before = s.q.copy()
    s.tick(0.001, [Packet(1, 0.001, {"q": np.array([np.nan, 0.4])})])  # poisons ε_r
    assert s.safety is not None and s.safety.state == SAFE_HOLD
    assert "non-finite" in s.safety.reason and s.safety.nonfinite == 1
    assert np.isfinite(s.tau).all() and np.isfinite(s.q).all()
    np.testing.assert_allclose(s.q, q_before, atol=1e-6)


def test_actuator_torque_is_clipped_to_the_limits() -> None:
    s = site(torque_limit_Nm=(0.5, 0.5))
    s.tick(0.0, [Packet(0, 0.0, {"q": np.array([2.0, -2.0])})])  # a large error: big torque
    for k in range(1, 600):
        s.tick(k * 1e-3, [Packet(k, k * 1e-3, {"q": np.array([2.0, -2.0])})])
    assert np.abs(s.u).max() <= 0.5 + 1e-12 and s.safety is not None
    assert s.safety.clipped_ticks > 0


def test_bad_safety_values() -> None:
    with pytest.raises(ConfigError,
                       match=r"^safety\.watchdog_timeout_s = -1\.0: must be >= 0 \(s\)$"):
        decode(SafetyConfig, {"watchdog_timeout_s": -1.0}, "safety")
    with pytest.raises(ConfigError, match=r"^safety\.velocity_limit_rad_s\[0\] = nan: must be a "
                                          r"finite number > 0 \(rad/s\)$"):
        decode(SafetyConfig, {"velocity_limit_rad_s": [math.nan]}, "safety")
    with pytest.raises(ConfigError, match=r"^safety\.hold_damping = true: must be a number"):
        decode(SafetyConfig, {"hold_damping": True}, "safety")
    assert decode(SafetyConfig, {}, "safety") == SafetyConfig()
    with pytest.raises(ConfigError, match="2 joints"):
        site(torque_limit_Nm=(1.0,))


def test_limits_come_from_the_urdf_through_pinocchio_and_can_be_overridden() -> None:
    arm = Arm.load("sample6")
    law = get_law("p+d")
    s = Site("remote", law, law.GainsT(), arm, 1e-3, np.zeros(arm.nq),
             safety=SafetyConfig(), delay_bound_s=0.1)
    assert s.safety is not None
    want_tau = np.where(arm.model.effortLimit > 0, arm.model.effortLimit, np.inf)
    want_v = np.where(arm.model.velocityLimit > 0, arm.model.velocityLimit, np.inf)
    np.testing.assert_array_equal(s.safety.tau_max, want_tau)
    np.testing.assert_array_equal(s.safety.v_max, want_v)
    o = Site("remote", law, law.GainsT(), arm, 1e-3, np.zeros(arm.nq),
             safety=SafetyConfig(torque_limit_Nm=(1.0,) * arm.nq,
                                 velocity_limit_rad_s=(0.5,) * arm.nq))
    assert o.safety is not None and (o.safety.tau_max == 1.0).all()
    assert (o.safety.v_max == 0.5).all()


def test_a_joint_over_its_velocity_limit_enters_safe_hold() -> None:
    s = site(velocity_limit_rad_s=(0.1, 0.1))
    s.tick(0.0, [Packet(0, 0.0, {"q": np.array([0.3, 0.4])})])
    s.dq = np.array([0.0, 0.5])
    s.tick(0.001, [Packet(1, 0.001, {"q": np.array([0.3, 0.4])})])
    assert s.safety is not None and s.safety.state == SAFE_HOLD
    assert "joint 1 speed" in s.safety.reason


def test_real_time_sites_run_the_watchdog_by_default() -> None:
    from teleopnet.rt_site import build_site

    sc, _, s = build_site("remote", "push-release", None, None, None)
    assert sc.safety is not None and s.safety is not None  # push-release has no [safety]
    assert s.safety.timeout_s == pytest.approx(0.1 + 1e-3 + 0.1)  # delay bound + 100 ms

"""The operator hand (teleopnet.operator.hand): the joint and Cartesian couplings against
hand-computed values and a Pinocchio-independent model of planar2, smoothing (no torque steps when
set-points jump at 30 Hz), stale and disengaged set-points let go, the energy the hand supplies
stays within the bound of its caps, the operator profile and [operator] table of scenarios."""

from __future__ import annotations

import math
from dataclasses import replace

import msgspec
import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.config import decode
from teleopnet.errors import ConfigError, ScenarioError
from teleopnet.laws import get_law
from teleopnet.operator.hand import LIMITS, OperatorHand, OperatorSpec
from teleopnet.operator.messages import Setpoint
from teleopnet.scenario import load_scenario, parse_scenario
from teleopnet.site import Site

ARM = Arm.load("planar2")
Q = np.array([0.3, 0.4])
L1, L2 = 0.40, 0.30  # planar2.urdf


def fk(q: np.ndarray) -> np.ndarray:
    """planar2's end effector, written from its URDF (no Pinocchio): joints about +y, positive
    q turns +x towards −z."""
    a, b = q[0], q[0] + q[1]
    return np.array([L1 * math.cos(a) + L2 * math.cos(b), 0.0,
                     -(L1 * math.sin(a) + L2 * math.sin(b))])


def settle(hand: OperatorHand, q: np.ndarray, dq: np.ndarray, seconds: float = 3.0
           ) -> np.ndarray | None:
    """Tick the hand at 1 kHz with the arm held at (q, dq), its set-point kept fresh; the last
    torque (the filter has converged: e^{-60} after 3 s at τ = 0.05 s)."""
    sp = hand._sp
    assert sp is not None
    tau = None
    for k in range(round(seconds * 1000)):
        t = k * 1e-3
        hand.offer(sp, t)
        tau = hand.torque(t, q, dq)
    return tau


def test_joint_coupling_values() -> None:
    spec = OperatorSpec(stiffness_Nm_rad=20.0, damping_Nms_rad=2.0, max_torque_Nm=10.0)
    hand = OperatorHand(spec, ARM, Q)
    hand.offer(Setpoint("joint", (0.5, 0.3), True), 0.0)
    dq = np.array([0.1, -0.2])
    tau = settle(hand, Q, dq)
    # K (q* − q) − B q̇ = 20·(0.2, −0.1) − 2·(0.1, −0.2) = (3.8, −1.6)
    assert tau is not None and np.allclose(tau, [3.8, -1.6], atol=1e-9)
    assert hand.applied and hand.mode == "joint" and hand.force is None
    assert np.allclose(hand.target, [0.5, 0.3], atol=1e-9)


def test_joint_coupling_caps_spring_first() -> None:
    spec = OperatorSpec(stiffness_Nm_rad=20.0, damping_Nms_rad=2.0, max_torque_Nm=10.0)
    hand = OperatorHand(spec, ARM, Q)
    hand.offer(Setpoint("joint", (0.3 + 3.0, 0.4 + 4.0), True), 0.0)
    tau = settle(hand, Q, np.zeros(2), seconds=6.0)
    # the spring 20·(3, 4) = (60, 80), |.| = 100, scaled to 10 N·m along (0.6, 0.8)
    assert tau is not None and np.allclose(tau, [6.0, 8.0], atol=1e-9)
    # moving: the damping gets no room once the spring uses the whole cap
    tau = settle(hand, Q, np.array([1.0, 0.0]), seconds=0.01)
    assert tau is not None and np.allclose(tau, [6.0, 8.0], atol=1e-6)


def test_cartesian_coupling_matches_an_independent_model() -> None:
    """τ_h = Jᵀ(K_c (x* − x) − B_c ẋ): the spring part is −∇_q ½K_c|x* − fk(q)|², the damping
    part −B_c Jᵀ J q̇ with J q̇ = d fk(q + s q̇)/ds, both by central differences of the URDF's
    kinematics written by hand."""
    spec = OperatorSpec(stiffness_N_m=100.0, damping_Ns_m=10.0, max_force_N=50.0)
    hand = OperatorHand(spec, ARM, Q)
    x_star = fk(Q) + np.array([0.03, 0.0, -0.04])
    hand.offer(Setpoint("cartesian", tuple(x_star), True), 0.0)
    h = 1e-6

    def potential(q: np.ndarray) -> float:
        e = x_star - fk(q)
        return 0.5 * 100.0 * float(e @ e)

    grad = np.array([(potential(Q + h * u) - potential(Q - h * u)) / (2 * h)
                     for u in np.eye(2)])
    tau0 = settle(hand, Q, np.zeros(2))
    assert tau0 is not None and np.allclose(tau0, -grad, rtol=1e-6, atol=1e-8)
    assert np.allclose(hand.force, 100.0 * (x_star - fk(Q)), atol=1e-9)  # F before Jᵀ
    dq = np.array([0.2, -0.5])
    xdot = (fk(Q + h * dq) - fk(Q - h * dq)) / (2 * h)
    jac = np.column_stack([(fk(Q + h * u) - fk(Q - h * u)) / (2 * h) for u in np.eye(2)])
    tau = settle(hand, Q, dq, seconds=0.01)
    assert tau is not None
    assert np.allclose(tau, -grad - 10.0 * jac.T @ xdot, rtol=1e-6, atol=1e-8)
    # the force cap: |F| ≤ max_force_N, spring first, direction kept
    far = OperatorHand(msgspec.structs.replace(spec, max_force_N=2.0), ARM, Q)
    far.offer(Setpoint("cartesian", tuple(x_star), True), 0.0)
    settle(far, Q, dq)
    e = x_star - fk(Q)
    assert far.force is not None and np.allclose(far.force, 2.0 * e / np.linalg.norm(e),
                                                 atol=1e-9)


def test_taking_hold_does_not_yank() -> None:
    """The filter starts where the arm is: the first torque is the damping alone."""
    hand = OperatorHand(OperatorSpec(), ARM, Q)
    hand.offer(Setpoint("cartesian", (0.0, 0.0, 0.0), True), 0.0)
    dq = np.array([0.1, 0.0])
    tau = hand.torque(0.0, Q, dq)
    J = ARM.ee_jacobian(Q)
    assert tau is not None and np.allclose(tau, J.T @ (-10.0 * (J @ dq)))
    assert np.allclose(hand.target, ARM.ee_position(Q))


def operate_site(spec: OperatorSpec | None = None) -> Site:
    sc = load_scenario("operate")
    if spec is not None:
        sc = replace(sc, operator=spec)
    law = get_law("pd+d")
    site = lockstep.build_site(sc, law, lockstep.make_gains(law, sc), "local",
                               Arm.load("planar2"))
    assert isinstance(site.human, OperatorHand)
    return site


@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_set_points_jumping_at_30_hz_give_no_torque_steps(mode: str) -> None:
    """Set-points jump by 0.2 rad / 0.05 m every 33 ms: an unsmoothed coupling would step by
    K·jump = 4 N·m / 5 N at once; the smoothed one moves by at most a few % of that per tick."""
    site = operate_site()
    hand = site.human
    assert isinstance(hand, OperatorHand)
    rng = np.random.default_rng(3)
    x0 = ARM.ee_position(site.q)
    jump = 0.2 if mode == "joint" else 0.05
    base = site.q.copy() if mode == "joint" else x0
    steps, taus = [], []
    prev = None
    for k in range(3000):
        t = k * 1e-3
        if k % 33 == 0:
            off = rng.choice([-1.0, 1.0], size=base.shape) * jump
            if mode == "cartesian":
                off[1] = 0.0
            hand.offer(Setpoint(mode, tuple(base + off), True, k, t), t)
        site.tick(t)
        tau = site.tau_ext.copy()
        taus.append(tau)
        if prev is not None:
            steps.append(float(np.abs(tau - prev).max()))
        prev = tau
    assert hand.holds == 1 and hand.applied_ticks == 3000
    unsmoothed = (20.0 if mode == "joint" else 100.0 * 0.7) * jump  # K·jump (Cartesian: ×|J|)
    assert max(steps) < 0.03 * unsmoothed, max(steps)
    # and the hand does move the arm (the set-points are followed)
    assert float(np.abs(np.array(taus)).max()) > 0.1 * unsmoothed


def test_stale_and_disengaged_set_points_let_go() -> None:
    spec = OperatorSpec(stale_after_s=0.2)
    hand = OperatorHand(spec, ARM, Q)
    dq = np.zeros(2)
    assert hand.torque(0.0, Q, dq) is None and not hand.stale  # nothing offered yet
    hand.offer(Setpoint("joint", (0.5, 0.4), True), 0.0)
    held = [hand.torque(k * 1e-3, Q, dq) for k in range(201)]
    assert all(t is not None for t in held) and held[-1] is not None and held[-1][0] > 0.1
    assert hand.torque(0.2011, Q, dq) is None  # 201 ms after its arrival: stale
    assert hand.stale and not hand.applied and hand.stale_releases == 1
    # a fresh set-point takes hold again, where the arm is
    hand.offer(Setpoint("joint", (0.5, 0.4), True, 1), 0.3)
    tau = hand.torque(0.3, Q, dq)
    assert tau is not None and np.allclose(tau, 0.0) and hand.holds == 2
    hand.offer(Setpoint("joint", (), False, 2), 0.31)  # let go
    assert hand.torque(0.31, Q, dq) is None and not hand.stale and not hand.applied


@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_energy_supplied_is_bounded_by_the_caps(mode: str) -> None:
    """A long stream of random set-points (random rates 30–100 Hz, wild targets, let-gos and
    pauses longer than the stale bound) on a real local site: the energy the hand supplies,
    ∫q̇ᵀτ_h = −E_h, stays below ∫f_s·ẏ (the spring force's work on the smoothed target: the
    module's argument, per hold, Φ ≥ 0 and the damping dissipates), which is below F_max × the
    target's path length ≤ F_max·v_max·T."""
    spec = OperatorSpec(max_force_N=15.0, max_torque_Nm=6.0)
    site = operate_site(spec)
    hand = site.human
    assert isinstance(hand, OperatorHand)
    rng = np.random.default_rng(11)
    if mode == "joint":
        K, cap, vmax = spec.stiffness_Nm_rad, spec.max_torque_Nm, spec.max_speed_rad_s
    else:
        K, cap, vmax = spec.stiffness_N_m, spec.max_force_N, spec.max_speed_m_s
    path = work_bound = signed_bound = 0.0
    prev_y = None
    t_next = 0.0
    k = 0
    T = 20.0
    while k * 1e-3 < T:
        t = k * 1e-3
        now = site.q if mode == "joint" else ARM.ee_position(site.q)
        if t >= t_next:
            scale = rng.choice([0.05, 0.5, 5.0, 1e3])
            target = now + rng.normal(size=now.shape[0]) * scale
            engaged = rng.random() > 0.1
            hand.offer(Setpoint(mode, tuple(target), bool(engaged), k, t), t)
            t_next = t + (rng.uniform(1 / 100, 1 / 30) if rng.random() > 0.02
                          else rng.uniform(0.25, 1.0))  # now and then a pause: stale
        site.tick(t)
        y = hand.target
        if y is not None and prev_y is not None:
            dy = float(np.linalg.norm(y - prev_y))
            path += dy
            f_s = K * (y - now)
            nf = float(np.linalg.norm(f_s))
            if nf > cap:
                f_s *= cap / nf
            work_bound += min(nf, cap) * dy  # |f_s| |Δy|
            signed_bound += float(f_s @ (y - prev_y))  # f_s·Δy
        prev_y = y
        k += 1
    supplied = -site.E_ext_J
    print(f"{mode}: supplied {supplied:.3f} J <= sum f_s.dy {signed_bound:.3f} J <= sum |f_s||dy| "
          f"{work_bound:.3f} J <= cap x path "
          f"{cap * path:.3f} J <= cap x v_max x T {cap * vmax * T:.1f} J")
    assert hand.holds > 10 and hand.stale_releases > 0
    assert supplied <= signed_bound * 1.01 + 1e-3, (supplied, signed_bound)
    assert work_bound <= cap * path <= cap * vmax * T
    assert supplied > 1.0  # the stream does push the arm around (J)


def test_operator_spec_validation() -> None:
    assert LIMITS == {  # the caps as they were before the schema (a wider one is a hammer)
        "stiffness_Nm_rad": (0.0, 200.0), "damping_Nms_rad": (0.0, 50.0),
        "stiffness_N_m": (0.0, 2000.0), "damping_Ns_m": (0.0, 200.0), "max_force_N": (0.0, 200.0),
        "max_torque_Nm": (0.0, 100.0), "max_speed_m_s": (0.0, 10.0),
        "max_speed_rad_s": (0.0, 20.0), "smoothing_s": (0.005, 1.0), "stale_after_s": (0.01, 2.0),
    }
    for name, (lo, hi) in LIMITS.items():
        for bad in (hi * 2 + 1, lo - 1):
            with pytest.raises(ConfigError, match=f"^operator.{name} = ") as ei:
                decode(OperatorSpec, {name: bad}, "operator")
            assert f": must be in [{lo:g}, {hi:g}] (" in str(ei.value)
            assert "\n" not in str(ei.value)
        assert getattr(decode(OperatorSpec, {name: hi}, "operator"), name) == hi
    with pytest.raises(ConfigError, match=r"^operator\.max_force_N = nan: must be a finite number"):
        decode(OperatorSpec, {"max_force_N": math.nan}, "operator")
    with pytest.raises(ConfigError, match=r"^operator\.stiffness_N_m = true: must be a number"):
        decode(OperatorSpec, {"stiffness_N_m": True}, "operator")


def test_offer_checks_the_set_point() -> None:
    hand = OperatorHand(OperatorSpec(), ARM, Q)
    with pytest.raises(ConfigError, match="needs 3 values"):
        hand.offer(Setpoint("cartesian", (0.1, 0.2), True), 0.0)
    with pytest.raises(ConfigError, match="mode 'polar'"):
        hand.offer(Setpoint("polar", (0.1, 0.2), True), 0.0)
    with pytest.raises(ConfigError, match="finite"):
        hand.offer(Setpoint("joint", (0.1, math.inf), True), 0.0)
    assert hand.torque(0.0, Q, np.zeros(2)) is None  # none of them was taken


def test_shipped_operator_scenarios_and_profile() -> None:
    for name, env in (("operate", "free"), ("operate-contact", "joint-wall")):
        sc = load_scenario(name)
        assert sc.human.profile == "operator" and sc.environment.kind == env
        assert sc.controller == "pd+d"
        assert sc.local_to_remote == sc.remote_to_local
    # in the simulator nobody publishes set-points: the hand applies nothing
    res = lockstep.run(load_scenario("operate").with_overrides(duration_s=1.0))
    assert np.abs(res.trace.q_l - res.trace.q_l[0]).max() < 1e-9
    assert np.abs(res.trace.q_r - res.trace.q_r[0]).max() < 1e-9


@pytest.mark.parametrize(("text", "msg"), [
    ('[human]\nprofile = "operator"\n[operator]\nmax_force_N = 1e4\n',
     "operator.max_force_N = 10000.0: must be in [0, 200] (N)"),
    ('[human]\nprofile = "operator"\n[operator]\nstiffnes_N_m = 1.0\n',
     "operator.stiffnes_N_m = 1.0: unknown key; allowed: damping_Nms_rad, "),
    ('[human]\nprofile = "operator"\n[operator]\nsmoothing_s = "fast"\n',
     'operator.smoothing_s = "fast": must be a number, got str (s)'),
    ('[human]\nprofile = "step"\n[operator]\nmax_force_N = 10.0\n',
     "[operator] is only used with [human] profile = \"operator\""),
    ('[human]\nprofile = "operater"\n', 'human.profile = "operater": must be one of: '),
])
def test_bad_operator_table_is_one_line(text: str, msg: str) -> None:
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(text)
    assert msg in str(ei.value) and "\n" not in str(ei.value)

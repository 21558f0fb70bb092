"""P+d (Prop. 12): its sufficient condition matters — far outside it the loop diverges (and the
simulator stops early with the reason), inside it the same delay converges.

K = 10 N·m/rad and 0.5 s each way (T̄ = 0.501 s with the sampling period): the proof's
condition ``4 B_l B_r > (T̄_l + T̄_r)² K_l K_r`` needs B > 5.01 N·m·s/rad, the printed
``4 B_l B_r > (T̄_l² + T̄_r²) K_l K_r`` only B > 3.54. B = 0.1 violates both by far, B = 5.5
satisfies both. (Much larger dampings run into the sampled-data limit instead: a damping torque
held for a period is unstable once B·dt·λ_max(M⁻¹) > 2, e.g. B ≈ 15 on planar2 at 1 kHz.)"""

from __future__ import annotations

from teleopnet import lockstep
from teleopnet.laws import get_law
from teleopnet.laws.base import DelayBounds
from teleopnet.scenario import parse_scenario

LONG_DELAY = """
name = "p+d-long-delay"
duration_s = 20.0
controller = "p+d"
[initial]
q_local = [0.3, 0.4]
[human]
profile = "hold-release"
offset_rad = [0.6, -0.4]
release_s = 1.0
[gains."p+d"]
K_l = 10.0
K_r = 10.0
B_l = {B}
B_r = {B}
[channel.local_to_remote]
delay = {{ model = "constant", delay_s = 0.5 }}
[channel.remote_to_local]
delay = {{ model = "constant", delay_s = 0.5 }}
"""


def test_violating_gains_diverge_with_a_clear_early_stop() -> None:
    res = lockstep.run(parse_scenario(LONG_DELAY.format(B=0.1)))
    assert res.metrics["gain_conditions"] == {"Prop.12": False, "Prop.12-printed": False}
    assert res.diverged is not None and "exceeds" in res.diverged
    assert res.metrics["sim_s"] < 20.0  # stopped early, not run to a NaN
    assert all(v is None or v == v for v in res.metrics.values() if isinstance(v, float))


def test_conforming_gains_converge_on_the_same_delay() -> None:
    res = lockstep.run(parse_scenario(LONG_DELAY.format(B=5.5)))
    assert res.metrics["gain_conditions"] == {"Prop.12": True, "Prop.12-printed": True}
    assert res.diverged is None
    assert res.metrics["final_velocity_norm"] < 1e-3
    assert res.metrics["final_position_error"] < 1e-3


def test_condition_and_smallest_damping() -> None:
    """Both forms, their margins and smallest equal dampings; the issue's example (K = 10,
    T̄ = 0.2 s each way, B = 1.6) passes the printed form and fails the proof's."""
    law = get_law("p+d")
    g = law.GainsT.from_mapping({"K_l": 10.0, "K_r": 10.0, "B_l": 1.0, "B_r": 1.0})
    proof, printed = law.conditions(g, DelayBounds(0.1, 0.1))
    assert (proof.basis, printed.basis) == ("proof", "printed")
    assert printed.holds and not proof.holds  # 4 > 0.02·100 = 2, but not > 0.04·100 = 4
    assert abs(proof.margin - (4.0 - 4.0)) < 1e-12
    proof, printed = law.conditions(g, DelayBounds(0.2, 0.2))
    assert not printed.holds and abs(printed.margin - (4.0 - 8.0)) < 1e-12
    assert abs(printed.min_damping - (8.0 / 4.0) ** 0.5) < 1e-12
    assert abs(proof.margin - (4.0 - 16.0)) < 1e-12 and abs(proof.min_damping - 2.0) < 1e-12
    g = law.GainsT.from_mapping({"K_l": 10.0, "K_r": 10.0, "B_l": 1.6, "B_r": 1.6})
    proof, printed = law.conditions(g, DelayBounds(0.2, 0.2))
    assert printed.holds and not proof.holds


def test_proof_condition_is_exactly_where_positive_lambdas_exist() -> None:
    """On a grid of gains and delays, the proof's condition holds exactly when the λ's of the
    proof's last line are both positive for some α (the dissipation's max-min search)."""
    law = get_law("p+d")
    for B_l in (0.5, 1.0, 2.0):
        for B_r in (0.7, 1.5, 3.0):
            for K_r in (5.0, 10.0, 20.0):
                for T in ((0.05, 0.2), (0.1, 0.1), (0.3, 0.02)):
                    g = law.GainsT.from_mapping({"K_l": 10.0, "K_r": K_r, "B_l": B_l,
                                                 "B_r": B_r})
                    b = DelayBounds(*T)
                    proof = law.conditions(g, b)[0]
                    d = law.dissipation(g, b)
                    assert d is not None
                    if abs(proof.margin) > 0.02 * proof.rhs:  # the α grid resolves it
                        assert proof.holds == d.feasible, (B_l, B_r, K_r, T, proof.margin)

"""P+d (Prop. 12): its sufficient condition matters — far outside it the loop diverges (and the
simulator stops early with the reason), inside it the same delay converges.

K = 10 N·m/rad and 0.5 s each way: the condition needs B > 3.54 N·m·s/rad; B = 0.1 violates it
by a factor of ~1250 in 4·B_l·B_r, B = 4 satisfies it. (Much larger dampings run into the
sampled-data limit instead: a damping torque held for a period is unstable once
B·dt·λ_max(M⁻¹) > 2, e.g. B ≈ 15 on planar2 at 1 kHz.)"""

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
    assert res.metrics["gain_conditions"] == {"Prop.12": False}
    assert res.diverged is not None and "exceeds" in res.diverged
    assert res.metrics["sim_s"] < 20.0  # stopped early, not run to a NaN
    assert all(v is None or v == v for v in res.metrics.values() if isinstance(v, float))


def test_conforming_gains_converge_on_the_same_delay() -> None:
    res = lockstep.run(parse_scenario(LONG_DELAY.format(B=4.0)))
    assert res.metrics["gain_conditions"] == {"Prop.12": True}
    assert res.diverged is None
    assert res.metrics["final_velocity_norm"] < 1e-3
    assert res.metrics["final_position_error"] < 1e-3


def test_condition_and_smallest_damping() -> None:
    law = get_law("p+d")
    g = law.GainsT.from_mapping({"K_l": 10.0, "K_r": 10.0, "B_l": 1.0, "B_r": 1.0})
    (c,) = law.conditions(g, DelayBounds(0.1, 0.1))
    assert c.holds  # 4 > 0.02·100 = 2
    (c,) = law.conditions(g, DelayBounds(0.2, 0.2))
    assert not c.holds and abs(c.margin - (4.0 - 8.0)) < 1e-12
    assert abs(c.min_damping - (8.0 / 4.0) ** 0.5) < 1e-12

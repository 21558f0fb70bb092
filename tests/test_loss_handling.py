"""Packet loss without creating energy (issue 6, item 2), in the lockstep simulator: under 20 %
bursty loss (Gilbert–Elliott) and a variable delay, the wave schemes with ``zero`` or
``energy-bounded`` handling keep the channel energy (25) ≥ −tolerance, while ``hold`` (Remark 5)
goes clearly negative on the same channel and seed. Reordered and duplicated packets are used
at most once."""

from __future__ import annotations

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.scenario import parse_scenario
from teleopnet.site import ReceivePolicy, Site

TOL_J = 1e-9

CHANNEL = """
name = "bursty-20"
duration_s = 4.0
seed = {seed}
[initial]
q_local = [0.3, 0.4]
q_remote = [0.3, 0.4]
[human]
profile = "hold-release"
stiffness_Nm_rad = 20.0
damping_Nms_rad = 2.0
offset_rad = [0.6, -0.4]
release_s = 2.0
[channel.local_to_remote]
delay = {{ model = "sinusoid", mean_s = 0.1, amplitude_s = 0.05, freq_hz = 0.5, jitter_s = 0.002 }}
loss = {{ model = "gilbert-elliott", rate = 0.2, mean_burst = 4.0 }}
order = "{order}"
duplicate_p = {dup}
[channel.remote_to_local]
loss = {{ model = "gilbert-elliott", rate = 0.2, mean_burst = 4.0 }}
order = "{order}"
duplicate_p = {dup}
[channel.remote_to_local.delay]
model = "sinusoid"
mean_s = 0.1
amplitude_s = 0.05
freq_hz = 0.5
phase_rad = 1.5707963
jitter_s = 0.002
[site]
wave_loss = "{wave_loss}"
"""


def run(controller: str, wave_loss: str, order: str = "fifo", dup: float = 0.0,
        seed: int = 1) -> lockstep.SimResult:
    sc = parse_scenario(CHANNEL.format(wave_loss=wave_loss, order=order, dup=dup, seed=seed))
    return lockstep.run(sc, controller)


def e_min(res: lockstep.SimResult) -> float:
    return float(res.trace.E.min())


@pytest.mark.parametrize("controller", ["scattering", "scattering-tracking"])
def test_zero_and_energy_bounded_stay_passive_and_hold_does_not(controller: str) -> None:
    runs = {wl: run(controller, wl) for wl in ("zero", "energy-bounded", "hold")}
    for wl, res in runs.items():
        assert res.diverged is None, wl
        lost = res.metrics["packets"]["local_to_remote"]["dropped"]
        assert 0.15 < lost / res.metrics["packets"]["local_to_remote"]["sent"] < 0.25
    assert e_min(runs["zero"]) >= -TOL_J
    assert e_min(runs["energy-bounded"]) >= -TOL_J
    assert e_min(runs["hold"]) < -0.01  # repeating the last wave creates energy (Remark 5)


def test_variable_delay_laws_stay_passive_with_energy_bounded() -> None:
    for controller in ("scattering-vtd", "scattering-tracking-vtd"):
        for wl in ("zero", "energy-bounded"):
            res = run(controller, wl)
            assert res.diverged is None and e_min(res) >= -TOL_J, (controller, wl)


def test_reordered_and_duplicated_packets_are_used_once() -> None:
    """With arrival-order reordering and 20 % duplicates, energy-bounded stays passive: a
    duplicate never credits its wave energy twice."""
    for seed in (1, 2):
        res = run("scattering", "energy-bounded", order="arrival", dup=0.2, seed=seed)
        assert res.diverged is None
        assert res.metrics["packets"]["local_to_remote"]["duplicated"] > 100
        assert e_min(res) >= -TOL_J


def test_a_duplicate_wave_is_credited_once() -> None:
    """Unit level: one received wave pays for one period of output; its duplicate (or a replay
    of it) adds nothing, so at the next tick without a fresh packet the held wave is zero."""
    law = get_law("scattering")
    s = Site("remote", law, law.GainsT(), Arm.load("planar2"), 1e-3, np.zeros(2),
             policy=ReceivePolicy(wave_loss="energy-bounded"))
    w = Packet(0, 0.0, {"s_plus": np.array([1.0, -1.0])})
    s.tick(0.0, [w, w])
    assert s.received == 1 and s.ignored_old == 1
    np.testing.assert_array_equal(s.view.values["s_plus"], [1.0, -1.0])
    s.tick(0.001, [w])  # a late duplicate: ignored, no credit
    assert s.ignored_old == 2 and s.waves_scaled_ticks == 1
    np.testing.assert_array_equal(s.view.values["s_plus"], [0.0, 0.0])
    # two distinct packets in one tick: the older is never applied but its energy arrived,
    # so the newer can be held for one more period
    a, b = (Packet(k, k * 1e-3, {"s_plus": np.array([1.0, -1.0])}) for k in (1, 2))
    s.tick(0.002, [a, b])
    s.tick(0.003)
    np.testing.assert_array_equal(s.view.values["s_plus"], [1.0, -1.0])
    s.tick(0.004)
    np.testing.assert_array_equal(s.view.values["s_plus"], [0.0, 0.0])


def test_a_bad_wave_loss_value_is_one_line() -> None:
    from teleopnet.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r'site\.wave_loss = "repeat": must be one of: '
                                            r"energy-bounded, hold, zero") as ei:
        parse_scenario('[site]\nwave_loss = "repeat"\n')
    assert "\n" not in str(ei.value)

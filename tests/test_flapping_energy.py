"""The channel energy (25) under a flapping link and under jitter, in-process (issue 13, part 1):
two Sites driven tick by tick (the scenario of tests/integration/test_partitions.py: a
sine-moving human, scattering-tracking, watchdog 0.1 s) with a channel that drops everything for
0.5 s every second for 10 s (longer than the watchdog: a safe hold, a resume ramp, again), or
that delivers packets in clumps of three (no loss: what a loaded host or a TCP link does).

E(t) = local E_port_J − remote E_port_J, tick by tick: the two ports' energies are sums of
½(|s_out|² − |s_in|²) over the waves each site sent and applied, whatever torque the safety
layer applied, so holds and ramps cannot make it negative; a wave *applied more often than it
was received* can. The control case (``hold``, Remark 5) goes negative on the same channel."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.safety import SAFE_HOLD
from teleopnet.scenario import parse_scenario

TOL_J = 1e-9
LEAD_S, PERIOD_S, DOWN_S, FLAPS = 3.0, 1.0, 0.5, 10

SCENARIO = """name = "flap"
duration_s = {duration}
controller = "scattering-tracking"
[human]
profile = "sine"
amplitude_rad = [0.4, 0.3]
freq_hz = 0.4
[site]
wave_loss = "{wave_loss}"
[safety]
watchdog_timeout_s = 0.1
"""

#: (tick, t_s) → whether the channel delivers what it holds at this tick (both directions);
#: ``None``: the link is down, what is sent now is lost
Channel = Callable[[int, float], "bool | None"]


def flapping(k: int, t: float) -> bool | None:
    x = t - LEAD_S
    return None if 0.0 <= x < PERIOD_S * FLAPS and x % PERIOD_S < DOWN_S else True


def clumps(k: int, t: float) -> bool | None:
    return k % 3 == 0  # every third tick: three packets at once, no loss


def run(controller: str, wave_loss: str, channel: Channel, duration_s: float
        ) -> tuple[np.ndarray, int, int]:
    """→ (E(t) per tick, safe-hold entries local, remote)."""
    sc = parse_scenario(SCENARIO.format(duration=duration_s, wave_loss=wave_loss))
    law = get_law(controller)
    gains = lockstep.make_gains(law, sc)
    arm_l, arm_r = lockstep.load_arms(sc)
    sc = sc.for_dof(arm_l.nq)
    local, remote = lockstep.build_sites(sc, law, gains, arm_l, arm_r)
    to_l: list[Packet] = []
    to_r: list[Packet] = []
    N = round(sc.duration_s / sc.dt_s)
    E = np.zeros(N)
    holds = [0, 0]
    held = [False, False]
    for k in range(N):
        t = k * sc.dt_s
        up = channel(k, t)
        arrived_l, arrived_r = (to_l, to_r) if up else ([], [])
        pkt_l = local.tick(t, arrived_l)
        pkt_r = remote.tick(t, arrived_r)
        if up:
            to_l, to_r = [], []
        if up is not None:
            to_r.append(pkt_l)
            to_l.append(pkt_r)
        E[k] = local.E_port_J - remote.E_port_J
        for i, s in enumerate((local, remote)):
            h = s.safety is not None and s.safety.state == SAFE_HOLD
            holds[i] += h and not held[i]
            held[i] = h
    return E, holds[0], holds[1]


@pytest.mark.parametrize("controller", ["scattering", "scattering-tracking",
                                        "scattering-tracking-vtd"])
@pytest.mark.parametrize("wave_loss", ["zero", "energy-bounded"])
def test_flapping_link_keeps_the_channel_passive(controller: str, wave_loss: str) -> None:
    E, holds_l, holds_r = run(controller, wave_loss, flapping, LEAD_S + FLAPS * PERIOD_S + 1.0)
    assert holds_l == FLAPS and holds_r == FLAPS  # every outage: a hold, a resume ramp
    assert E.min() >= -TOL_J, E.min()


def test_flapping_link_with_hold_is_not_passive() -> None:
    """The control case: repeating the last wave through each outage creates energy."""
    E, _, _ = run("scattering-tracking", "hold", flapping, LEAD_S + FLAPS * PERIOD_S + 1.0)
    assert E.min() < -0.01


@pytest.mark.parametrize("controller", ["scattering", "scattering-tracking"])
def test_clumped_arrivals_energy_bounded_keeps_the_channel_passive(controller: str) -> None:
    """``energy-bounded`` repeats a wave between clumps only within the received energy."""
    E, _, _ = run(controller, "energy-bounded", clumps, 6.0)
    assert E.min() >= -TOL_J, E.min()


@pytest.mark.parametrize("controller", ["scattering", "scattering-tracking"])
def test_clumped_arrivals_with_zero_are_the_sampled_varying_delay(controller: str) -> None:
    """``zero`` holds the newest wave for up to ``wave_hold_s`` (the receiver's sample-and-hold
    of ``s(t − T(t))``) and drops the older ones of a clump unapplied: the wave stream is
    stretched as by a growing delay, which the constant-delay schemes (Props. 4–7) do not cover,
    so the channel may create a little energy (−5e-4 J for scattering-tracking here). This is the
    same sampling that shows Prop. 8's point on ``push-release-vtd`` (−0.18 J for ``scattering``);
    kept as the faithful default, with ``energy-bounded`` (or TDPA) the passive choice for jittery
    links."""
    E, _, _ = run(controller, "zero", clumps, 6.0)
    assert E.min() < -1e-5, E.min()

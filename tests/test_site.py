"""The site's receive path: newest sender time wins, waves lost after wave_hold_s become zero
(or are held), A2 and eq. (1)'s signs."""

from __future__ import annotations

import numpy as np
import pytest

from teleopnet.arm import Arm
from teleopnet.config import decode
from teleopnet.errors import ConfigError
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.site import ReceivePolicy, Site


def make(side: str = "remote", law: str = "scattering", **policy: object) -> Site:
    L = get_law(law)
    return Site(side, L, L.GainsT(), Arm.load("planar2"), 1e-3, np.array([0.3, 0.4]),  # type: ignore[arg-type]
                policy=ReceivePolicy(**policy))  # type: ignore[arg-type]


def wave(seq: int, t: float, v: float) -> Packet:
    return Packet(seq, t, {"s_plus": np.array([v, v])})


def test_newest_sender_time_wins_and_old_packets_are_ignored() -> None:
    s = make()
    s.tick(0.010, [wave(5, 0.005, 1.0), wave(3, 0.003, 9.0)])
    assert s.view.values["s_plus"][0] == 1.0
    s.tick(0.011, [wave(4, 0.004, 7.0)])  # reordered: older than the newest
    assert s.view.values["s_plus"][0] == 1.0 and s.ignored_old == 2


@pytest.mark.parametrize(("policy", "expect"), [("zero", 0.0), ("hold", 1.0)])
def test_a_wave_older_than_wave_hold_s_is_lost(policy: str, expect: float) -> None:
    s = make(wave_loss=policy, wave_hold_s=0.004)
    s.tick(0.010, [wave(1, 0.0, 1.0)])
    for k in range(1, 4):
        s.tick(0.010 + k * 1e-3)
        assert s.view.values["s_plus"][0] == 1.0  # within the hold window
    s.tick(0.0151)
    assert s.view.values["s_plus"][0] == expect and s.waves_lost_ticks == 1
    s.tick(0.016, [wave(2, 0.006, 2.0)])  # the stream resumes
    assert s.view.values["s_plus"][0] == 2.0


def test_positions_are_held_not_zeroed() -> None:
    s = make("remote", "p+d")
    s.tick(0.010, [Packet(1, 0.0, {"q": np.array([1.0, 2.0])})])
    s.tick(1.0)
    assert s.view.values["q"].tolist() == [1.0, 2.0]


def test_before_the_first_packet_the_coupling_is_at_rest() -> None:
    s = make("local", "p+d")
    s.tick(0.0)
    assert s.view.values["q"].tolist() == [0.3, 0.4] and not s.view.received
    np.testing.assert_allclose(s.tau, 0.0)


def test_a2_and_signs_hold_an_arm_still_against_gravity() -> None:
    for side in ("local", "remote"):
        s = make(side, "p+d")
        for k in range(500):
            s.tick(k * 1e-3)
        np.testing.assert_allclose(s.q, [0.3, 0.4], atol=1e-12)


def test_bad_policy_values() -> None:
    with pytest.raises(ConfigError, match=r'^site\.wave_loss = "maybe": must be one of: '):
        decode(ReceivePolicy, {"wave_loss": "maybe"}, "site")
    with pytest.raises(ConfigError, match=r"^site\.wave_hold_s = 0\.0: must be > 0 \(s\)$"):
        decode(ReceivePolicy, {"wave_hold_s": 0.0}, "site")
    with pytest.raises(ConfigError, match=r"^site\.delay_rate\.stale_s = -1: must be > 0 \(s\)$"):
        decode(ReceivePolicy, {"delay_rate": {"stale_s": -1}}, "site")
    assert decode(ReceivePolicy, {}, "site") == ReceivePolicy()

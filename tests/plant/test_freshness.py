"""Freshness across restarts at the plant: a recorded command stream, replayed into a freshly
started ``PlantCore`` (a new run: a new receiver nonce), is refused (``stale_nonce``) and never
applied; the plant's states are signed over the site's nonce it was given and carry its own."""

from __future__ import annotations

import numpy as np

from teleopnet.arm import Arm
from teleopnet.auth import Authenticator, new_nonce
from teleopnet.plant.core import PlantCore
from teleopnet.plant.messages import PlantDecoder, PlantStateMessage, encode_command
from teleopnet.plant.mujoco_arm import MujocoArm

KEY = Authenticator(b"0123456789abcdef0123456789abcdef")
EP = 1_700_000_000_000_000_000


def core() -> PlantCore:
    sim = MujocoArm(Arm.load("planar2"), 1e-3)
    sim.set_state(np.array([0.3, 0.4]), np.zeros(2))
    return PlantCore(sim, "s", "remote", EP, auth=KEY)


def test_a_recorded_command_stream_is_refused_by_a_restarted_plant() -> None:
    first = core()
    site_nonce = new_nonce()
    first.site_nonce = site_nonce
    recorded = [encode_command("s", "remote", EP, k, k * 1e-3, k, (5.0, 0.0), auth=KEY,
                               nonce=first.nonce) for k in range(10)]
    for data in recorded:
        first.tick([data])
    assert first.status == "running" and first.dec.stats.accepted == 10
    # the site reads the plant's states over its own nonce, and the plant's nonce in them
    dec = PlantDecoder(PlantStateMessage, "s", "remote", 2, auth=KEY, nonce=site_nonce)
    dec.decode(first.state())
    assert dec.peer_nonce == first.nonce
    again = core()  # the plant restarted: a new nonce
    assert again.nonce != first.nonce
    for data in recorded:
        again.tick([data])
    assert again.status == "waiting" and again.dec.stats.accepted == 0
    assert again.dec.stats.rejected_by_reason == {"stale_nonce": 10}
    assert np.abs(again.tau).max() < 1e-9  # the hold's damping only: the arm is at rest

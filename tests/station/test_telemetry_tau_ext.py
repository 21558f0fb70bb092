"""The site telemetry carries ``tau_ext`` (τ_h at the local, τ_e at the remote) of the last
tick: handed off by reference on the loop, converted in the telemetry thread."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from teleopnet import lockstep, transport
from teleopnet.channels import SCHEMAS
from teleopnet.rt_clock import RtClock
from teleopnet.rt_site import build_site
from teleopnet.telemetry import LoopTap, SiteTelemetry
from teleopnet.wire import Decoder
from tests.fakes import FakeNs


@pytest.mark.parametrize(("side", "scenario"), [("local", "push-release"),
                                                ("remote", "contact")])
def test_snapshot_carries_the_last_ticks_tau_ext(zsession: Any, side: str,
                                                 scenario: str) -> None:
    session = f"tau-ext-{side}"
    sc, law, site = build_site(side, scenario, "pd+d", None, None)
    if side == "remote":  # put the remote arm into the joint-0 wall of `contact`
        site.q = site.q.copy()
        site.q[0] = sc.environment.position_rad + 0.01
    fake = FakeNs()
    clock = RtClock(sc.rate_hz, clock_ns=fake, sleep=fake.sleep)
    dec = Decoder(session=session, expect_side=transport.peer_of(side), fields=site.receives,
                  n=site.n)
    tel = SiteTelemetry(zsession, session, side, law, site.gains, lockstep.delay_bounds(sc),
                        hz=50)
    tap = LoopTap(site, clock, dec, telemetry=tel, telemetry_hz=1000)  # a snapshot a tick
    clock.start()
    tap.start({"side": side, "session": session, "scenario": sc.name})
    try:
        for _ in range(tap.every):
            t = clock.wait()
            site.tick(t, [])
            tap.after_tick(t)
        snap = tap.latest
        assert snap is not None
        assert np.abs(site.tau_ext).max() > 0.1  # the hand pushes / the wall pushes back
        assert snap[4] is site.tau_ext  # a reference on the loop; the thread converts it
        m = tel.build(snap)
        np.testing.assert_array_equal(m.tau_ext, site.tau_ext)
        assert "tau_ext" in SCHEMAS["telemetry"][1]["properties"]
    finally:
        tap.stop()

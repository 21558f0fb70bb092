"""The live station with an external plant: the status shows each site–plant port's energy,
the energy plot carries it, and the plant's measured contact torque (the remote's telemetry
``tau_ext``) draws the contact arrow while the feedback's force draws the felt arrow."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from teleopnet import transport
from teleopnet.dash import Dashboard
from teleopnet.operator.messages import Feedback, encode_feedback
from teleopnet.station.live import LiveFeed, LiveStation
from teleopnet.station.scene import Scene

SESSION = "live-plant-test"




def _tel(side: str, tau_ext: list[float], plant: dict[str, Any] | None) -> bytes:
    return json.dumps({
        "kind": "site", "side": side, "pid": 1, "state": "running", "t_s": 1.0,
        "q": [0.4, 0.3], "dq": [0.0, 0.0], "tau": [0.0, 0.0], "tau_ext": tau_ext,
        "error_norm": 0.01, "loop": {"late_ticks": 0, "cpu_percent": 30.0},
        "channel": {"delay_s": 0.05, "tdot": 0.0},
        "energy": {"kinetic_J": 0.0, "E_ext_J": 0.0, "E_port_J": 0.0, "beta_r": 1.0,
                   "has_channel_energy": False},
        "gain_conditions": {"(10)": True}, "alerts": [], "plant": plant}).encode()


PLANT = {"mode": "effort", "tdpa": True, "status": "running", "E_port_J": 0.125,
         "E_plant_J": 0.124, "tdpa_dissipated_J": 0.5, "tdpa_active_ticks": 12,
         "stale_ticks": 0}


def test_the_station_shows_the_plant_port_and_its_contact(zsession: Any, server: Any,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    monkeypatch.setattr(server, "get_clients", lambda: {1: object()})  # a page is open
    scene = Scene(server, "planar2", "planar2", None)
    feed = LiveFeed(zsession, SESSION)
    st = LiveStation(server, scene, feed, Dashboard(SESSION), hz=50)
    pubs = {s: zsession.declare_publisher(transport.telemetry_key(SESSION, s))
            for s in ("local", "remote")}
    fbp = zsession.declare_publisher(transport.feedback_key(SESSION))
    try:
        fb = Feedback(mode="joint", engaged=True, stale=False, tau_h=(1.0, 0.5),
                      force=(3.0, 0.0, 0.0), q=(0.4, 0.3), dq=(0.0, 0.0), x=(0.0, 0.0, 0.0),
                      target=(0.6, -0.2), seq=1, t_s=1.0, epoch=7)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            pubs["local"].put(_tel("local", [1.0, 0.5], None))
            pubs["remote"].put(_tel("remote", [6.0, 0.0], PLANT))  # the plant's contact
            fbp.put(encode_feedback(fb, SESSION))
            time.sleep(0.05)
            st.update(time.monotonic())
            if feed.feedback is not None and st.contact_N > 0:
                break
        assert st.felt_N == pytest.approx(3.0)  # the felt arrow: the feedback's force
        assert st.contact_N > 1.0 and scene.contact.visible  # the plant's contact torque
        st._next_status = st._next_plot = 0.0
        st.update(time.monotonic())
        text = st.status.content
        assert "plant remote: effort + TDPA · port 0.125 J" in text, text
        assert "plant local" not in text  # the local runs its arm in-process
        assert st.plots.series["E_plant_port"][-1] == pytest.approx(0.125)
    finally:
        transport.close_quietly(fbp, *pubs.values())
        feed.close()

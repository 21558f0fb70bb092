"""The live station's update path over a real Zenoh session on loopback: telemetry and operator
feedback into the rings, one ``update`` → the scene, the arrows and the status (no browser)."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest

from teleopnet import transport
from teleopnet.dash import Dashboard
from teleopnet.operator.messages import Feedback, encode_feedback
from teleopnet.station.live import LiveFeed, LiveStation
from teleopnet.station.scene import Scene

SESSION = "live-test"




def _tel(side: str, q: list[float], tau_ext: list[float]) -> bytes:
    return json.dumps({
        "kind": "site", "side": side, "pid": 1, "state": "running", "t_s": 1.0, "q": q,
        "dq": [0.0, 0.0], "tau": [0.0, 0.0], "tau_ext": tau_ext, "error_norm": 0.01,
        "loop": {"late_ticks": 0, "cpu_percent": 30.0},
        "channel": {"delay_s": 0.05, "tdot": 0.0},
        "energy": {"kinetic_J": 0.0, "E_ext_J": 0.0, "E_port_J": 0.0, "beta_r": 1.0,
                   "has_channel_energy": False},
        "gain_conditions": {"(10)": True}, "alerts": []}).encode()


def test_one_update_draws_what_the_session_says(zsession: Any, server: Any,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(server, "get_clients", lambda: {1: object()})  # a page is open
    scene = Scene(server, "planar2", "planar2", None)
    feed = LiveFeed(zsession, SESSION)
    st = LiveStation(server, scene, feed, Dashboard(SESSION), hz=50)
    pubs = {s: zsession.declare_publisher(transport.telemetry_key(SESSION, s))
            for s in ("local", "remote")}
    fbp = zsession.declare_publisher(transport.feedback_key(SESSION))
    try:
        q_l, q_r = [0.5, -0.2], [0.45, -0.1]
        fb = Feedback(mode="joint", engaged=True, stale=False, tau_h=(1.0, 0.5),
                      force=(4.0, 0.0, 0.0), q=tuple(q_l), dq=(0.0, 0.0), x=(0.0, 0.0, 0.0),
                      target=(0.6, -0.2), seq=1, t_s=1.0, epoch=7)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            pubs["local"].put(_tel("local", [0.0, 0.0], [1.0, 0.5]))
            pubs["remote"].put(_tel("remote", q_r, [8.0, 0.0]))
            fbp.put(encode_feedback(fb, SESSION))
            time.sleep(0.05)
            st.update(time.monotonic())
            if feed.feedback is not None and st.contact_N > 0:
                break
        # the local from the feedback (fresher than its telemetry), the remote from telemetry
        np.testing.assert_allclose(scene.local.q, q_l)
        np.testing.assert_allclose(scene.remote.q, q_r)
        assert st.felt_N == pytest.approx(4.0)  # |force| of the feedback
        assert st.contact_N > 1.0 and scene.contact.visible  # from the remote's tau_ext
        assert scene.setpoint.visible  # the feedback's target (another operator's)
        st._next_status = 0.0
        st.update(time.monotonic())
        assert "running" in st.status.content and "PASSIVE" in st.status.content
    finally:
        transport.close_quietly(fbp, *pubs.values())
        feed.close()


def test_malformed_feedback_is_counted_never_drawn(zsession: Any, server: Any) -> None:
    scene = Scene(server, "planar2", "planar2", None)
    feed = LiveFeed(zsession, SESSION)
    fbp = zsession.declare_publisher(transport.feedback_key(SESSION))
    try:
        end = time.monotonic() + 10
        while feed.feedback_rejected == 0 and time.monotonic() < end:
            fbp.put(b"\x81\xa1v\x01")  # msgpack, not a feedback
            time.sleep(0.05)
            feed.poll(Dashboard(SESSION), time.monotonic())
        assert feed.feedback_rejected > 0 and feed.feedback is None
        assert not scene.felt.visible
    finally:
        transport.close_quietly(fbp)
        feed.close()

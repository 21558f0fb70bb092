"""Telemetry built off the loop (LoopTap → SiteTelemetry over a real Zenoh session on loopback)
and the dashboard's model and screen (teleopnet.dash) fed with those messages."""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

import pytest
from rich.cells import cell_len

from teleopnet import lockstep, transport
from teleopnet.dash import Dashboard, render, sparkline
from teleopnet.packet import Packet
from teleopnet.rt_clock import RtClock
from teleopnet.rt_site import build_site
from teleopnet.telemetry import LoopTap, SiteTelemetry
from teleopnet.wire import Decoder
from tests.fakes import FakeNs


class Collector:
    def __init__(self) -> None:
        self.msgs: list[dict[str, Any]] = []
        self.cv = threading.Condition()

    def __call__(self, sample: Any) -> None:
        with self.cv:
            self.msgs.append(json.loads(sample.payload.to_bytes()))
            self.cv.notify_all()

    def wait(self, pred: Any, timeout: float = 10.0) -> dict[str, Any]:
        end = time.monotonic() + timeout
        with self.cv:
            while True:
                for m in reversed(self.msgs):
                    if pred(m):
                        return m
                left = end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching telemetry among {len(self.msgs)}")
                self.cv.wait(left)


def _site_with_tap(zs: Any, session: str, side: str, controller: str = "pd+d"
                   ) -> tuple[Any, LoopTap, FakeNs, RtClock]:
    sc, law, site = build_site(side, "push-release", controller, None, None)
    fake = FakeNs()
    clock = RtClock(sc.rate_hz, clock_ns=fake, sleep=fake.sleep)
    dec = Decoder(session=session, expect_side=transport.peer_of(side), fields=site.receives,
                  n=site.n)
    tel = SiteTelemetry(zs, session, side, law, site.gains, lockstep.delay_bounds(sc), hz=50)
    tap = LoopTap(site, clock, dec, telemetry=tel, telemetry_hz=50)
    clock.start()
    tap.start({"side": side, "session": session, "scenario": sc.name})
    return site, tap, fake, clock


def _tick(site: Any, tap: LoopTap, clock: RtClock, arrived: list[Packet]) -> float:
    t = clock.wait()
    site.tick(t, arrived)
    tap.after_tick(t)
    return t


def test_snapshot_is_a_decimated_handoff_and_telemetry_carries_the_site(zsession: Any) -> None:
    session = "tel-test-1"
    got = Collector()
    sub = zsession.declare_subscriber(transport.telemetry_key(session, "local"), got)
    site, tap, _fake, clock = _site_with_tap(zsession, session, "local")
    try:
        assert tap.every == 20  # 1 kHz / 50 Hz
        for _ in range(19):
            _tick(site, tap, clock, [])
        assert tap.latest is None  # nothing handed off between decimation points
        _tick(site, tap, clock, [])
        first = tap.latest
        assert first is not None and first[0] == pytest.approx(0.019)
        # the peer's packets, sent 80 ms before they arrive (the peer's clock starts 2 s later)
        peer_t0_unix = tap.t0_unix_ns + 2_000_000_000
        pub = zsession.declare_publisher(transport.telemetry_key(session, "remote"))
        pub.put(json.dumps({"t0_unix_ns": peer_t0_unix, "pid": 1,
                            "channel": {"delay_max_s": 0.08}}).encode())
        t_end = time.monotonic() + 5
        while not tel_peer(tap) and time.monotonic() < t_end:
            time.sleep(0.01)
        for k in range(400):
            t = clock.ticks * 1e-3
            pk = Packet(k, t - 2.0 - 0.08, {"q": site.q * 0 + 0.3, "dq": site.dq * 0})
            _tick(site, tap, clock, [pk])
            if k % 20 == 0:
                time.sleep(0.03)  # let the publisher thread run (a real loop sleeps too)
        m = got.wait(lambda m: m["channel"]["delay_s"] is not None and m["t_s"] > 0.3)
        assert m["kind"] == "site" and m["side"] == "local" and m["state"] == "running"
        assert m["channel"]["delay_s"] == pytest.approx(0.08, abs=2e-3)  # clock offset removed
        assert m["channel"]["delay_raw_s"] == pytest.approx(2.08, abs=2e-3)
        assert m["error_norm"] == pytest.approx(
            math.dist(m["q"], [0.3] * len(m["q"])), rel=1e-6)
        assert m["loop"]["rate_hz"] == pytest.approx(1000.0)
        assert m["gain_conditions"] and all(m["gain_conditions"].values())
        assert not [a for a in m["alerts"] if "gain condition" in a]
        pub.undeclare()
    finally:
        tap.stop()
        transport.close_quietly(sub)


def test_gain_verdicts_follow_the_measured_delay_bound(zsession: Any) -> None:
    """The verdicts are evaluated again when the measured bound changes (they are cached per
    bound): PD+d's condition holds for a 10 ms delay and fails once a 1 s delay is measured."""
    site, tap, _fake, clock = _site_with_tap(zsession, "tel-test-3", "local")
    tap.stop()  # build() called here, not by the thread
    tel = tap.telemetry
    assert tel is not None
    verdicts = []
    for delay in (0.01, 1.0):  # each way: the peer reports the same bound for its direction
        tel.peer_info = {"t0_unix_ns": tap.t0_unix_ns, "delay_max_s": delay}
        for k in range(100):
            t = clock.ticks * 1e-3
            _tick(site, tap, clock, [Packet(k, t - delay, {"q": site.q.copy(),
                                                           "dq": site.dq * 0})])
        assert tap.latest is not None
        m = tel.build(tap.latest)
        verdicts.append((all(m.gain_conditions.values()),
                         any("gain condition" in a for a in m.alerts)))
    assert verdicts == [(True, False), (False, True)]


def tel_peer(tap: LoopTap) -> bool:
    return tap.telemetry is not None and "t0_unix_ns" in tap.telemetry.peer_info


def test_alerts_gain_condition_for_measured_delay_and_peer_lost(zsession: Any) -> None:
    session = "tel-test-2"
    got = Collector()
    sub = zsession.declare_subscriber(transport.telemetry_key(session, "remote"), got)
    site, tap, _fake, clock = _site_with_tap(zsession, session, "remote")
    try:
        pub = zsession.declare_publisher(transport.telemetry_key(session, "local"))
        pub.put(json.dumps({"t0_unix_ns": tap.t0_unix_ns, "pid": 2,
                            "channel": {"delay_max_s": 1.0}}).encode())
        t_end = time.monotonic() + 5
        while not tel_peer(tap) and time.monotonic() < t_end:
            time.sleep(0.01)
        # a 1 s delay: PD+d's 4 B_l B_r > (T̄_l² + T̄_r²) K_l K_r fails for the default gains
        for k in range(1600):
            t = clock.ticks * 1e-3
            arrived = [Packet(k, t - 1.0, {"q": site.q.copy(), "dq": site.dq * 0})] \
                if k < 1000 else []  # then the peer goes silent
            _tick(site, tap, clock, arrived)
            if k % 20 == 0:
                time.sleep(0.02)
        m = got.wait(lambda m: any("gain condition" in a for a in m["alerts"]))
        assert not all(m["gain_conditions"].values())
        lost = got.wait(lambda m: any(a.startswith("peer lost") for a in m["alerts"]))
        assert lost["t_s"] > 1.5
        pub.undeclare()
    finally:
        tap.stop()
        transport.close_quietly(sub)


# -- the dashboard's model and screen ------------------------------------------------------

def _msg(side: str, *, pid: int = 10, t: float = 1.0, state: str = "running",
         E_port: float = 0.0, conds: dict[str, bool] | None = None,
         alerts: list[str] | None = None, has_E: bool = True) -> dict[str, Any]:
    return {"kind": "site", "side": side, "session": "s", "controller": "scattering",
            "pid": pid, "t0_unix_ns": 0, "t_s": t, "q": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            "dq": [0.0] * 6, "tau": [0.0] * 6, "error_norm": 0.01 * t,
            "loop": {"rate_hz": 1000.0, "ticks": int(t * 1000), "jitter_max_us": 50.0,
                     "late_ticks": 3, "late_ticks_1s": 0, "skipped_ticks": 0,
                     "cpu_percent": 20.0},
            "channel": {"delay_s": 0.05 + 0.001 * t, "delay_raw_s": 1.0, "delay_max_s": 0.06,
                        "tdot": 0.01, "gamma": 0.995, "received": 900, "rejected": 0,
                        "loss": 0.01},
            "energy": {"kinetic_J": 0.5, "E_ext_J": 0.1, "E_port_J": E_port, "beta_r": 1.0,
                       "has_channel_energy": has_E},
            "gain_conditions": conds or {}, "state": state, "state_reason": "",
            "alerts": alerts or []}


def _screen(d: Dashboard, now: float, w: int = 80, h: int = 24) -> list[str]:
    from rich.console import Console

    con = Console(width=w, height=h, record=True, color_system=None, force_terminal=False)
    con.print(render(d, now, w, h))
    return con.export_text().rstrip("\n").split("\n")


def test_dashboard_fits_80x24_and_shows_both_sites() -> None:
    d = Dashboard("s")
    d.on_telemetry("local", _msg("local", E_port=0.3), now=100.0)
    d.on_telemetry("remote", _msg("remote", E_port=0.1), now=100.0)
    d.on_telemetry("proxy", {"kind": "proxy", "pid": 3, "directions": {
        "remote_to_local": {"delay_s": 0.05}, "local_to_remote": {"delay_s": 0.05}}}, 100.0)
    for k in range(30):
        d.sample(100.0 + k * 0.01)
    lines = _screen(d, 100.3)
    assert len(lines) <= 24 and max(cell_len(x) for x in lines) <= 80
    text = "\n".join(lines)
    assert "local" in text and "remote" in text and "running" in text
    assert "proxy 50.0" in text  # ground truth beside the estimate
    assert "PASSIVE" in text and "NOT PASSIVE" not in text  # E = 0.3 − 0.1 ≥ 0
    assert "E(t) 0.2 J" in text
    # V₁ 1 J, V₂ − κ 0.2 J, E 0.2 J: their sum, under its own name (A1's κ is not known)
    assert "V₂−κ 0.2 J" in text and "V₁+V₂+E−κ 1.4 J" in text and " V 1.4" not in text


def test_dashboard_marks_not_passive_silent_gone_and_restart() -> None:
    d = Dashboard("s", lost_after_s=1.0)
    d.on_telemetry("local", _msg("local", E_port=0.0), now=0.0)
    d.on_telemetry("remote", _msg("remote", E_port=0.5), now=0.0)
    e0 = d.energy(0.0)
    assert e0 is not None and not e0["passive"]  # E = −0.5 J
    assert "NOT PASSIVE" in "\n".join(_screen(d, 0.1))
    d2 = Dashboard("s", lost_after_s=1.0)
    d2.on_telemetry("local", _msg("local", has_E=False, conds={"Prop.10": False}), now=0.0)
    d2.on_telemetry("remote", _msg("remote", has_E=False, conds={"Prop.10": True}), now=0.0)
    e = d2.energy(0.0)
    assert e is not None and not e["passive"] and "Prop.10" in e["why"]
    # the remote stops: silent after 1 s, gone when its liveliness token goes
    d.on_telemetry("local", _msg("local", t=3.0, state="safe-hold",
                                 alerts=["peer lost: no packet for 2.0 s"]), now=2.0)
    assert d.status("remote", 2.0) == "silent"
    text = "\n".join(_screen(d, 2.0))
    assert "PEER LOST" in text and "safe-hold" in text and "peer lost" in text
    d.on_alive("remote", False)
    assert d.status("remote", 2.0) == "gone" and "GONE" in "\n".join(_screen(d, 2.0))
    # restarted: new pid, fresh trend lines
    d.on_alive("remote", True)
    d.views["remote"].hist_err.extend([0.1, 0.2])
    d.on_telemetry("remote", _msg("remote", pid=99), now=2.1)
    assert d.status("remote", 2.1) == "live" and d.views["remote"].restarts == 1
    assert not d.views["remote"].hist_err


@pytest.mark.parametrize("w,h", [(80, 24), (60, 20), (120, 40)])
def test_dashboard_renders_at_any_size_even_empty(w: int, h: int) -> None:
    d = Dashboard("s")
    lines = _screen(d, 0.0, w, h)
    assert "waiting" in "\n".join(lines)
    assert max(cell_len(x) for x in lines) <= max(40, w)


def test_sparkline_scales_and_shows_gaps() -> None:
    s = sparkline([0.0, 1.0, None, 0.5], 6)
    assert len(s) == 6 and s[2] == "▁" and s[3] == "█" and s[4] == " "
    assert sparkline([], 4) == "    "

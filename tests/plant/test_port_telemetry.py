"""The site–plant port in the telemetry: the ``plant`` object of a site with an external plant
(keys and types as docs/protocol.md's table, read by the protocol test's page reader), null with
the in-process arm, shown by the dashboard and the station's status."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.dash import Dashboard, plant_port_text, render
from teleopnet.envelope import PROCESS_EPOCH
from teleopnet.plant.core import PlantCore
from teleopnet.plant.external import external_site, plant_tick
from teleopnet.plant.mujoco_arm import MujocoArm
from teleopnet.rt_clock import RtClock
from teleopnet.rt_site import build_site
from teleopnet.station.plots import status_html
from teleopnet.telemetry import LoopTap, SiteTelemetry
from teleopnet.telemetry_schema import ENCODER
from teleopnet.wire import Decoder
from tests.fakes import FakeNs
from tests.integration.test_protocol_doc import check_object, constants


def _telemetry(zs: Any, external: bool, tdpa: bool = True) -> dict[str, Any]:
    """One telemetry message of the remote of push-release after 200 ticks, its arm a MuJoCo
    plant on time (``external``) or in-process, as the JSON the site publishes."""
    session = f"port-tel-{int(external)}"
    _, _, local = build_site("local", "push-release", None, None, None)
    sc, law, remote = build_site("remote", "push-release", None, None, None)
    tick = remote.tick
    if external:
        flags = SimpleNamespace(plant_mode="effort", plant_stiffness=0.0, plant_damping=0.0,
                                plant_timeout_s=None, plant_tdpa=tdpa)
        clock = external_site(remote, session, "remote", None, flags)
        sim = MujocoArm(remote.arm, remote.dt_s)
        sim.set_state(remote.q, remote.dq)
        plant = PlantCore(sim, session, "remote", PROCESS_EPOCH + 1)
        commands: list[bytes] = []
        remote.arm.put = commands.append
        tick = plant_tick(remote, clock, remote.arm, remote.tick)
        clock.seen = True
        state = plant.state()
    fake = FakeNs()
    rt = RtClock(sc.rate_hz, clock_ns=fake, sleep=fake.sleep)
    dec = Decoder(session=session, expect_side="local", fields=remote.receives, n=remote.n)
    tel = SiteTelemetry(zs, session, "remote", law, remote.gains, lockstep.delay_bounds(sc),
                        hz=50)
    tap = LoopTap(remote, rt, dec, telemetry=tel, telemetry_hz=50)
    rt.start()
    tap.start({"side": "remote", "session": session, "scenario": sc.name})
    tap.stop()  # build() called here, not by the thread
    pkt: list[Any] = []
    for _ in range(200):
        t = rt.wait()
        out = [local.tick(t, [])]
        if external:
            clock.state = clock.decoder.decode(state)
        tick(t, pkt, None)
        pkt = out
        if external:
            state = plant.tick(commands)
            commands.clear()
        tap.after_tick(t)
    assert tap.latest is not None
    return json.loads(ENCODER.encode(tel.build(tap.latest)))


def test_an_external_plants_port_is_in_the_telemetry_as_the_page_says(zsession: Any) -> None:
    m = _telemetry(zsession, True)
    check_object(m, "### Site telemetry", "site telemetry")
    pl = m["plant"]
    check_object(pl, "`plant`:", "plant")
    assert list(pl) == constants()["telemetry"]["plant"]  # the page's order
    assert pl["mode"] == "effort" and pl["tdpa"] is True and pl["status"] == "running"
    assert pl["E_port_J"] >= 0.0 and pl["tdpa_dissipated_J"] >= 0.0
    # on time, the site's and the plant's measures agree to their quadrature (1e-3 J here)
    assert pl["E_port_J"] == pytest.approx(pl["E_plant_J"], abs=1e-3)
    assert pl["stale_ticks"] == 0


def test_the_in_process_arm_has_no_plant_object(zsession: Any) -> None:
    m = _telemetry(zsession, False)
    check_object(m, "### Site telemetry", "site telemetry")
    assert m["plant"] is None


def test_nonfinite_floats_are_null(zsession: Any) -> None:
    """The telemetry's JSON is standard: msgspec writes a non-finite float as null."""
    m = _telemetry(zsession, False)
    assert "NaN" not in json.dumps(m) and m["channel"]["delay_s"] is None
    assert json.loads(ENCODER.encode({"x": np.float64("nan"), "v": np.array([np.inf])})) == {
        "x": None, "v": [None]}


def test_the_dashboard_and_the_station_show_the_port(zsession: Any) -> None:
    m = _telemetry(zsession, True)
    line = plant_port_text(m)
    assert line is not None and line.startswith("effort + TDPA · port ")
    assert plant_port_text({**m, "plant": None}) is None
    created = dict(m, plant=dict(m["plant"], E_port_J=-0.5))
    assert (plant_port_text(created) or "").endswith("ENERGY CREATED")
    d = Dashboard("port-tel-1")
    d.on_telemetry("remote", m, 100.0)
    from rich.console import Console

    con = Console(width=100, record=True)
    con.print(render(d, 100.0, 100, 30))
    assert "plant remote" in con.export_text()
    assert "plant remote: effort + TDPA" in status_html(d, 100.0, [
        f"plant remote: {line}"])


def test_the_plants_contact_torque_is_the_telemetrys_tau_ext(zsession: Any,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """A plant that measures an external torque (state ``tau_ext``, a MuJoCo contact): the
    remote's telemetry ``tau_ext`` carries it (the station's contact arrow reads it)."""
    push = np.array([2.5, -0.75])
    monkeypatch.setattr(MujocoArm, "external_torque", lambda self: push.copy())
    m = _telemetry(zsession, True)
    assert m["tau_ext"] == pytest.approx(push.tolist())

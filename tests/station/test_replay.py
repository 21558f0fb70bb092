"""Replay reading: a ``teleop sim --record`` file and the real-time sites' files on one frame
grid; the time slider seeks the pose shown."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from teleopnet import lockstep
from teleopnet.errors import ConfigError
from teleopnet.recording.convert import record_trace
from teleopnet.scenario import load_scenario
from teleopnet.station.replay import FRAME_HZ, ReplayPlayer, load_replay
from teleopnet.station.scene import Scene


@pytest.fixture(scope="module")
def sim_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = load_scenario("contact").with_overrides(duration_s=3.0)
    res = lockstep.run(sc, "pd+d")
    p = tmp_path_factory.mktemp("rec") / "sim.mcap"
    record_trace(p, res, sc)
    return p


def test_a_sim_recording_replays_on_the_frame_grid(sim_file: Path) -> None:
    d = load_replay([sim_file])
    assert d.scenario == "contact" and d.arms == {"local": "planar2", "remote": "planar2"}
    assert d.duration_s == pytest.approx(3.0, abs=2.0 / FRAME_HZ)
    assert np.diff(d.t) == pytest.approx(1.0 / FRAME_HZ)
    ql, qr = d.q["local"], d.q["remote"]
    assert ql.shape == (d.t.size, 2) and np.isfinite(ql).all() and np.isfinite(qr).all()
    # the hand pushes joint 0 toward the wall at 0.5 rad: the pose changes over the run
    assert ql[d.frame(2.0), 0] - ql[0, 0] > 0.1
    assert d.series["error"].max() > 0.05  # the remote stops at the wall, the local does not
    assert d.frame(-1.0) == 0 and d.frame(1e9) == d.t.size - 1


def test_files_of_two_runs_are_refused(sim_file: Path, tmp_path: Path) -> None:
    other = tmp_path / "b" / "sim.mcap"
    other.parent.mkdir()
    shutil.copy(sim_file, other)
    with pytest.raises(ConfigError, match="one run"):
        load_replay([sim_file, other])
    with pytest.raises(ConfigError, match="give the recordings"):
        load_replay([])


def test_the_time_slider_seeks_the_pose(server: Any, sim_file: Path) -> None:
    d = load_replay([sim_file])
    sc = Scene(server, "planar2", "planar2", None)
    player = ReplayPlayer(server, sc, d, autoplay=False)
    q0 = sc.local.q.copy()
    np.testing.assert_allclose(q0, d.q["local"][0])
    player.time.value = 2.0  # the server moving it (playback): no seek
    np.testing.assert_allclose(sc.local.q, q0)
    player._seek(SimpleNamespace(client=object(), client_id=1, target=player.time))
    np.testing.assert_allclose(sc.local.q, d.q["local"][d.frame(2.0)])
    np.testing.assert_allclose(sc.remote.q, d.q["remote"][d.frame(2.0)])
    assert not np.allclose(sc.local.q, q0)


class _FakeNs:
    def __init__(self, ns: int) -> None:
        self.ns = ns

    def __call__(self) -> int:
        return self.ns

    def sleep(self, s: float) -> None:
        self.ns += round(s * 1e9)


def _site_recording(path: Path, side: str, ticks: int) -> None:
    """A real-time site's --record file, written by the site's own LoopTap + McapRecorder on a
    fake clock (the remote in the wall of `contact`: τ_e ≠ 0)."""
    from teleopnet import transport
    from teleopnet.recording.writer import McapRecorder
    from teleopnet.rt_clock import RtClock
    from teleopnet.rt_site import build_site
    from teleopnet.telemetry import LoopTap
    from teleopnet.wire import Decoder

    sc, law, site = build_site(side, "contact", "pd+d", None, None)
    if side == "remote":
        site.q = site.q.copy()
        site.q[0] = 0.55  # 50 mrad into the wall at 0.5 rad
    fake = _FakeNs(10**12)
    clock = RtClock(sc.rate_hz, clock_ns=fake, sleep=fake.sleep)
    dec = Decoder(session="rec", expect_side=transport.peer_of(side), fields=site.receives,
                  n=site.n)
    tap = LoopTap(site, clock, dec, recorder=McapRecorder(path))
    clock.start()
    tap.start({"side": side, "session": "rec", "controller": law.name, "scenario": sc.name,
               "rate_hz": sc.rate_hz, "dt_s": sc.dt_s, "n": site.n, "arm": sc.arm_remote,
               "has_channel_energy": law.has_channel_energy(), "beta_r": 1.0})
    for _ in range(ticks):
        t = clock.wait()
        site.tick(t, [])
        tap.after_tick(t)
    tap.finish({"side": side})


def test_real_time_site_recordings_replay_with_the_contact_torque(tmp_path: Path) -> None:
    run = tmp_path / "a"
    run.mkdir()
    for side in ("local", "remote"):
        _site_recording(run / f"{side}.mcap", side, 400)
    d = load_replay(sorted(run.glob("*.mcap")))
    assert set(d.q) == {"local", "remote"} and d.scenario == "contact"
    te = d.tau_ext["remote"]
    assert te.shape == (d.t.size, 2)
    assert np.abs(te[0]).max() > 1.0  # the wall pushes back at the start

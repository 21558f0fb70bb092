"""Faults of the plant boundary with real processes over real Zenoh, all signed with one key:
``teleop-plant`` (MuJoCo) as the remote's arm, ``teleop-remote --plant external`` and
``teleop-local`` (``push-release``, ``--direct``). The plant's death itself (SIGKILL → the
remote's safe hold within its watchdog) is ``test_plant_processes.py``; here:

- the plant killed, then started again (a new process: a new epoch and a new nonce): the remote
  accepts the new run (``plant_restarts`` ≥ 1), leaves its hold and runs, and its arm — which
  the new plant starts at the scenario's initial position, away from the local's — tracks the
  local again (Prop. 10);
- the remote killed: the plant's commands stop, it holds (``status`` ``hold`` in its states)
  after its ``--hold-timeout-s``, not before and not later than the timeout plus a margin
  measured in the same run, and the hold's damping brings the arm to rest;
- (in-process, no Zenoh) the plant's states lost while its commands still flow: the site,
  in its safe hold on the watchdog, sends no command (it would answer no state: its hold
  torque on a frozen ``q``, ``q̇`` is a constant torque the plant would apply for as long as the
  states stay away), so the plant holds after its timeout and the arm comes to rest.

The test's own Zenoh peer (``integration._faults.Hub``) reads the remote's telemetry and, for
the second test, the plant's states themselves (decoded and verified by
``teleopnet.plant.messages.PlantDecoder``: the test's clock at each arrival)."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from integration._faults import Hub, key_file, site_args, summary_of
from integration.conftest import Procs

from teleopnet import transport
from teleopnet.auth import Authenticator
from teleopnet.envelope import PROCESS_EPOCH
from teleopnet.plant.core import PlantCore
from teleopnet.plant.external import external_site, plant_tick
from teleopnet.plant.messages import PlantDecoder, PlantMessageError, PlantStateMessage
from teleopnet.plant.mujoco_arm import MujocoArm
from teleopnet.rt_site import build_site

PLANT_TIMEOUT_S = 0.1  # the remote's plant watchdog
HOLD_TIMEOUT_S = 0.1  # the plant's hold timeout (test 2)
PERIOD_S = 0.001  # push-release's rate: the plant's and the sites' period
READY_WAIT_S = 30.0
TRACK_S = 3.0  # the window after the resume in which the remote must track the local again
#: the remote's plant mode: the passive one (docs/plant.md), whose spring-damper closed at the
#: plant keeps the arm damped however late the site's commands come on a busy machine (effort
#: without TDPA puts the law's own damping a round trip late, and oscillates under load)
IMPEDANCE = ("--plant-mode", "impedance", "--plant-stiffness", "20", "--plant-damping", "2")


def _start_sites(procs: Procs, session: str, hub: Hub, key: str, *plant_flags: str) -> Any:
    """The plant, the remote on it and the local (each waited for); returns the plant."""
    plant = procs.start("plant", "sites.plant", site_args(
        session, hub, "--side", "remote", "--key-file", key, *plant_flags))
    procs.start("remote", "sites.remote", site_args(
        session, hub, "--direct", "--plant", "external", "--plant-timeout-s",
        str(PLANT_TIMEOUT_S), "--key-file", key, *IMPEDANCE))
    procs.start("local", "sites.local", site_args(
        session, hub, "--direct", "--key-file", key, "--wait-peer", "15"))
    return plant


@pytest.mark.integration
def test_a_restarted_plant_is_accepted_and_the_arm_tracks_again(tmp_path: Path) -> None:
    session = f"it-plant-restart-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    procs = Procs(tmp_path)
    key = key_file(tmp_path)
    try:
        plant = _start_sites(procs, session, hub, key)
        # past the push (2 s): the local is away from q0
        tel = hub.wait_running("remote", 3.0, READY_WAIT_S)
        assert tel and tel[-1]["state"] == "running", "the remote never ran on its plant"
        killed = time.time()
        os.kill(plant.popen.pid, signal.SIGKILL)
        held = hub.wait_state("remote", "safe-hold", killed, timeout_s=10.0)
        assert held is not None and "plant" in held[1], held
        time.sleep(0.3)  # the hold lasts: nothing but the plant's return may end it
        assert hub.states("remote", killed)[-1][1] == "safe-hold"
        restarted = time.time()
        procs.start("plant2", "sites.plant", site_args(
            session, hub, "--side", "remote", "--key-file", key))
        back = hub.wait_state("remote", "running", restarted, timeout_s=15.0)
        assert back is not None, "the remote did not resume on the restarted plant"
        # 3 s of running on the new plant (it converges in about 1 s)
        after = hub.wait_running("remote", 0.0, READY_WAIT_S, back[0] + TRACK_S)
        assert after, "no telemetry after the resume"
        tel = [m for m in hub.telemetry_of("remote")
               if back[0] <= m["wall_unix_s"] <= back[0] + TRACK_S]
    finally:
        procs.stop()
        left = procs.leftovers()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    running = [m for m in tel if m["state"] == "running"]
    errors = [m["error_norm"] for m in running if m["error_norm"] is not None]
    moved = float(np.linalg.norm(np.subtract(running[-1]["q"], running[0]["q"])))
    print(f"restart: resumed {back[0] - restarted:.2f} s after the new plant started; error "
          f"{errors[0]:.3f} rad at the resume, max {max(errors):.3f}, last {errors[-1]:.2e}; "
          f"the remote arm moved {moved:.3f} rad since")
    assert tel[-1]["state"] == "running"
    # the new plant starts at the initial position: the arms are apart, then track again
    assert max(errors) > 0.05
    assert errors[-1] < 0.1 * max(errors)
    # and the remote's arm took a share of closing the gap (pd+d couples both ways: the
    # local moves too; measured about a quarter here), not the local alone: the new plant
    # applied the remote's commands (0 when it refuses them)
    assert moved > 0.1 * errors[0]
    remote = summary_of(procs.procs[1])
    print(f"remote plant summary {remote['plant']}")
    assert remote["plant"]["plant_restarts"] >= 1
    assert remote["plant"]["states_rejected"] == 0
    assert remote["authenticated"] is True
    # (its summary's safety state is the one it exited in: the plant, stopped first, may have
    # put it in its watchdog's hold before its own stop came; the telemetry above is the check)
    new_plant = summary_of(procs.procs[3])
    by = new_plant["commands_rejected_by_reason"]
    print(f"new plant: {new_plant['commands_accepted']} commands accepted, refused {by}")
    assert new_plant["commands_accepted"] > 1000
    # none refused: while it holds without states the remote sends no command (none over the
    # killed plant's nonce), and from the new plant's first state on it signs over the new one
    assert new_plant["commands_rejected"] == 0, by


class _StateTap:
    """The plant's states as the test's peer receives them: (test's monotonic clock, state)."""

    def __init__(self, hub: Hub, key: str) -> None:
        self.dec = PlantDecoder(PlantStateMessage, hub.session_name, "remote", 2,
                                auth=Authenticator.from_file(key))  # over any site nonce
        self.lock = threading.Lock()
        self.got: list[tuple[float, PlantStateMessage]] = []
        self.sub = hub.zs.declare_subscriber(
            transport.plant_state_key(hub.session_name, "remote"), self._on)

    def _on(self, sample: Any) -> None:
        now = time.monotonic()
        try:
            st = self.dec.decode(sample.payload.to_bytes())
        except PlantMessageError:
            return  # counted in dec.stats
        with self.lock:
            self.got.append((now, st))

    def since(self, t: float) -> list[tuple[float, PlantStateMessage]]:
        with self.lock:
            return [x for x in self.got if x[0] >= t]

    def close(self) -> None:
        transport.close_quietly(self.sub)


@pytest.mark.integration
def test_the_plant_holds_when_its_site_dies(tmp_path: Path) -> None:
    session = f"it-plant-sitekill-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    procs = Procs(tmp_path)
    key = key_file(tmp_path)
    tap = _StateTap(hub, key)
    try:
        _start_sites(procs, session, hub, key, "--hold-timeout-s", str(HOLD_TIMEOUT_S))
        tel = hub.wait_running("remote", 0.2, READY_WAIT_S)  # early in the push: the arm moves
        assert tel and tel[-1]["state"] == "running", "the remote never ran on its plant"
        t_base = time.monotonic()
        time.sleep(0.5)  # half a second of the plant's states: their pace here, now
        base = tap.since(t_base)
        killed = time.monotonic()
        os.kill(procs.procs[1].popen.pid, signal.SIGKILL)
        t_end = killed + 10.0
        while time.monotonic() < t_end:
            after = tap.since(killed)
            if any(st.status == "hold" for _, st in after) and after[-1][0] > killed + 3.0:
                break
            time.sleep(0.05)
        after = tap.since(killed)
    finally:
        procs.stop()
        left = procs.leftovers()
        tap.close()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    assert len(base) > 250, f"{len(base)} plant states in 0.5 s"
    assert all(st.status == "running" for _, st in base)
    gaps = np.diff([t for t, _ in base])
    pace = float(gaps.max())  # the worst arrival gap: the plant's and the link's scheduling
    hold = next((i for i, (_, st) in enumerate(after) if st.status == "hold"), None)
    assert hold is not None, "the plant never held after its site was killed"
    t_hold, st_hold = after[hold]
    delay = t_hold - killed
    # the plant holds at its first tick more than hold_ticks after the last command arrived
    # (at most a period before the kill): the timeout plus one period, plus the worst gap
    # its states showed in the same run (the plant's wake-up and the delivery)
    bound = HOLD_TIMEOUT_S + PERIOD_S + pace + PERIOD_S
    print(f"site kill: plant hold after {delay * 1e3:.1f} ms (timeout "
          f"{HOLD_TIMEOUT_S * 1e3:.0f} ms, bound {bound * 1e3:.1f} ms; worst state gap "
          f"before {pace * 1e3:.2f} ms, p50 {np.median(gaps) * 1e3:.2f} ms); seq "
          f"{st_hold.seq - after[0][1].seq} ticks after the first state after the kill")
    assert all(st.status == "running" for _, st in after[:hold])
    assert delay >= HOLD_TIMEOUT_S - PERIOD_S - pace  # not before its timeout
    assert delay <= bound
    # (no bound on the plant's seq here: this process may receive the states in a burst after
    # the kill — one fresh-clone run saw 290 seqs in 102 ms — so the arrival of the state
    # before the kill does not say which tick the plant was at; the wall-clock bound above,
    # read on the plant's own states, is the claim)
    # the hold's damping brings the arm to rest, and it holds from then on
    speed0 = float(np.abs(st_hold.dq).max())
    last = after[-1][1]
    speed = float(np.abs(last.dq).max())
    print(f"|dq| at the hold {speed0:.3f} rad/s, {after[-1][0] - t_hold:.1f} s later "
          f"{speed:.2e} rad/s")
    assert speed0 > 0.05  # it was moving when the commands stopped
    assert all(st.status == "hold" for _, st in after[hold:])
    assert speed < 1e-3
    assert tap.dec.stats.rejected == 0


class _Link:
    """PlantClock's view of a PlantLink: the state samples that arrived."""

    def __init__(self) -> None:
        self.samples: deque[bytes] = deque()
        self.arrived = threading.Event()


def test_lost_states_stop_the_commands_and_the_plant_holds() -> None:
    _, _, remote = build_site("remote", "push-release", None, None, None)
    clock = external_site(remote, "s", "remote", None, SimpleNamespace(
        plant_mode="effort", plant_stiffness=0.0, plant_damping=0.0,
        plant_timeout_s=PLANT_TIMEOUT_S, plant_tdpa=False))
    arm = remote.arm
    sim = MujocoArm(arm, remote.dt_s)
    sim.set_state(remote.q, np.array([1.0, -0.5]))  # moving
    hold_ticks = round(HOLD_TIMEOUT_S / PERIOD_S)
    plant = PlantCore(sim, "s", "remote", PROCESS_EPOCH + 1, hold_ticks=hold_ticks)
    link = _Link()
    clock.link = link  # type: ignore[assignment]
    clock.seen = True
    commands: list[bytes] = []
    arm.put = commands.append
    tick = plant_tick(remote, clock, arm, remote.tick)
    lost_at, ticks = 500, 3000
    state, status, sent = plant.state(), [], []
    for k in range(ticks):
        if k < lost_at:  # then the states stop reaching the site; its commands would not
            link.samples.append(state)
        clock.state = clock._take()  # the site's tick: on a state, else on its watchdog
        tick(k * remote.dt_s, [], None)
        sent.append(len(commands))
        state = plant.tick(commands)
        commands.clear()
        status.append(plant.status)
    speed = float(np.abs(sim.dq).max())
    first_hold = status.index("hold") if "hold" in status else None
    print(f"lost states: the site sent {sum(sent[lost_at:])} commands after the loss; the "
          f"plant held {None if first_hold is None else first_hold - lost_at} ticks after "
          f"it; |dq| {speed:.2e} rad/s {ticks - lost_at} ticks after it")
    assert all(sent[:lost_at])  # a command per state while they arrive
    assert remote.safety is not None and remote.safety.state == "safe-hold"
    assert sum(sent[lost_at:]) == 0  # none on the watchdog's ticks
    assert first_hold is not None and first_hold - lost_at <= hold_ticks + 2
    assert speed < 1e-3  # the plant's hold damped the arm to rest

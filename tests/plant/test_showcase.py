"""The showcase of the plant boundary: ``teleop demo --plant mujoco --scenario operate-contact``
(signed), with the test as the operator. The demo starts ``teleop-remote --plant external``,
its ``teleop-plant`` (MuJoCo, with the scenario's wall on joint 0 at 0.5 rad as MuJoCo
geometry), ``teleop-netem`` (50 ms each way) and ``teleop-local``; its remote also connects to
the test's Zenoh peer (``integration._faults.Hub``), which reads the remote's telemetry and the
local's feedback, and publishes the operator's set-points (signed over the local's nonce,
``teleopnet.transport.NonceWatch``, as ``teleopnet.operator.circle`` does).

The operator, at 50 Hz: free motion first (a joint set-point short of the wall), then a push
through the wall (joint 0 to 0.9 rad, 0.4 rad beyond it), then it lets go. Claims:

- the remote's arm stops at MuJoCo's wall: its ``q₀`` in the telemetry never passes 0.5 rad by
  more than :data:`PENETRATION_RAD` (derived below);
- the plant reports the contact torque: the remote's telemetry ``tau_ext`` (the plant's
  measured ``τ_e``; with ``--plant external`` the site adds no spring wall of its own) is
  zero in free motion and over 1 N·m at the end of the push;
- the operator feels it: the feedback's force at the end of the push is well above (> 3×, and
  > 2 N) its free-motion value at the start of the same run."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from integration._faults import Hub, key_file
from integration.conftest import Procs

from teleopnet import transport
from teleopnet.auth import NO_NONCE, Authenticator
from teleopnet.operator.messages import Feedback, Setpoint, decode_feedback, encode_setpoint
from teleopnet.process import Proc

pytestmark = pytest.mark.integration

SCENARIO = "operate-contact"
WALL_RAD = 0.5  # operate-contact's joint-wall on joint 0, upper side
FREE_TARGET = (0.4, 0.4)  # short of the wall (the arms start at (0.3, 0.4))
PUSH_TARGET = (0.9, 0.4)  # 0.4 rad through the wall
PHASES_S = (1.5, 3.0)  # free motion, then the push
RATE_HZ = 50.0
#: how far past the wall the remote's q₀ may be seen. MuJoCo's contact is a soft constraint
#: with a time constant of two plant periods (2 ms at 1 kHz, critically damped): arriving at
#: speed v it penetrates at most about v·2 ms, and at rest under the push 1e-4 rad
#: (tests/plant/test_contact.py). The operator's set-point moves at most
#: ``max_speed_rad_s`` = 3 rad/s, and the arms follow it no faster than that (the printed
#: approach speed): 3 rad/s · 2 ms + 1e-4 rad ≈ 6e-3 rad, rounded up.
PENETRATION_RAD = 0.01
WAIT_S = 40.0


class _Operator:
    """The test's operator on the hub's session: the local's feedback (test's monotonic clock,
    message) and signed set-points."""

    def __init__(self, hub: Hub, key: str) -> None:
        self.session = hub.session_name
        self.auth = Authenticator.from_file(key)
        self.lock = threading.Lock()
        self.feedback: list[tuple[float, Feedback]] = []
        self.bad = 0
        self.watch = transport.NonceWatch(hub.zs, self.session)
        self.sub = hub.zs.declare_subscriber(transport.feedback_key(self.session), self._on)
        self.pub = hub.zs.declare_publisher(transport.setpoint_key(self.session),
                                            **transport.OPERATOR_QOS)
        self.epoch, self.seq = time.time_ns(), 0

    def _on(self, sample: Any) -> None:
        now = time.monotonic()
        try:
            fb = decode_feedback(sample.payload.to_bytes(), self.session, self.auth)
        except Exception:
            self.bad += 1
            return
        with self.lock:
            self.feedback.append((now, fb))

    def send(self, target: tuple[float, ...], engaged: bool = True) -> None:
        sp = Setpoint("joint", target, engaged, self.seq, time.monotonic(), self.epoch)
        self.pub.put(encode_setpoint(sp, self.session, self.auth, self.watch.nonce))
        self.seq += 1

    def hold_target(self, target: tuple[float, ...], seconds: float) -> None:
        t0, k = time.monotonic(), 0
        while time.monotonic() - t0 < seconds:
            self.send(target)
            k += 1
            time.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))

    def window(self, a: float, b: float) -> list[Feedback]:
        with self.lock:
            return [fb for t, fb in self.feedback if a <= t < b]

    def close(self) -> None:
        self.watch.close()
        transport.close_quietly(self.sub, self.pub)


def _wait(what: str, ok: Any, timeout_s: float = WAIT_S) -> None:
    t_end = time.monotonic() + timeout_s
    while not ok():
        assert time.monotonic() < t_end, f"{what} within {timeout_s:g} s"
        time.sleep(0.02)


def _telemetry(hub: Hub, side: str, a_unix: float, b_unix: float) -> list[dict[str, Any]]:
    return [m for m in hub.telemetry_of(side, a_unix) if m["wall_unix_s"] < b_unix]


def test_the_remote_presses_on_the_mujoco_wall_and_the_operator_feels_it(
        tmp_path: Path) -> None:
    session = f"it-showcase-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    key = key_file(tmp_path)
    op = _Operator(hub, key)
    procs = Procs(tmp_path)
    marks: dict[str, tuple[float, float]] = {}  # phase → (monotonic, unix) at its start
    try:
        demo = Proc("demo", [
            sys.executable, "-m", "teleopnet.demo", "--json",
            "--no-dash", "--plant", "mujoco", "--scenario", SCENARIO, "--session", session,
            "--key-file", key, "--connect", hub.endpoint, "--duration", "60"],
            tmp_path / "demo.stderr", env={**os.environ, "TMPDIR": str(tmp_path)})
        procs.procs.append(demo)
        _wait("the local's feedback (the demo running)", lambda: bool(op.window(0, 1e18)))
        _wait("the local's nonce token", lambda: op.watch.nonce != NO_NONCE)
        for name, target, dur in (("free", FREE_TARGET, PHASES_S[0]),
                                  ("push", PUSH_TARGET, PHASES_S[1])):
            marks[name] = (time.monotonic(), time.time())
            op.hold_target(target, dur)
        marks["release"] = (time.monotonic(), time.time())
        for _ in range(3):
            op.send((), engaged=False)  # let go
        time.sleep(0.3)
    finally:
        codes = procs.stop()
        left = procs.leftovers()
        op.close()
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    assert demo.summary is not None, f"the demo printed no summary: {demo.stderr_tail()}"
    s = demo.summary
    assert codes == {"demo": 0} and all(v == 0 for v in s["exit_codes"].values()), (
        codes, s["exit_codes"], demo.stderr_tail())
    plant = s["plants"]["remote"]  # the remote's arm was the MuJoCo plant, signed
    assert plant["commands_accepted"] > 2000 and plant["commands_rejected"] == 0, plant
    assert plant["site"]["states_accepted"] > 2000, plant
    assert plant["site"]["states_rejected"] == 0, plant
    assert op.bad == 0

    (m_free, u_free), (m_push, u_push), (m_rel, u_rel) = (
        marks["free"], marks["push"], marks["release"])
    # the remote stops at MuJoCo's wall
    tel_push = _telemetry(hub, "remote", u_push, u_rel)
    # 40 Hz, less what a loaded machine leaves the telemetry thread (off the 1 kHz path)
    assert len(tel_push) > 20, f"{len(tel_push)} remote telemetry messages in the push"
    q0 = np.array([m["q"][0] for m in tel_push])
    v0 = float(np.abs([m["dq"][0] for m in tel_push]).max())
    tel_free = _telemetry(hub, "remote", u_free + 0.5, u_push)
    tau_free = float(np.abs([m["tau_ext"][0] for m in tel_free]).max())
    tail = [m for m in tel_push if m["wall_unix_s"] >= u_rel - 1.0]
    assert len(tail) >= 5, f"{len(tail)} remote telemetry messages in the push's last second"
    tau_push = float(np.median([abs(m["tau_ext"][0]) for m in tail]))
    # the operator pushed the local through the wall's position; it felt the contact
    fb_free = op.window(m_free + 0.5, m_push)  # past the smoothing and the first delays
    fb_push = op.window(m_rel - 1.0, m_rel)
    assert len(fb_free) > 20 and len(fb_push) > 20, (len(fb_free), len(fb_push))
    f_free = float(np.median([np.linalg.norm(fb.force) for fb in fb_free]))
    f_push = float(np.median([np.linalg.norm(fb.force) for fb in fb_push]))
    q_local = float(np.median([fb.q[0] for fb in fb_push]))
    print(f"showcase: remote q0 max {q0.max():.4f} rad (wall {WALL_RAD}, bound "
          f"+{PENETRATION_RAD}), approach speed max {v0:.2f} rad/s; local q0 {q_local:.3f} "
          f"rad at the end of the push; contact torque (plant tau_ext) {tau_push:.2f} N·m at "
          f"the end of the push, {tau_free:.2e} in free motion; felt force {f_push:.2f} N at "
          f"the end of the push vs {f_free:.2f} N in free motion; plant {plant}")
    assert all(fb.engaged and fb.mode == "joint" for fb in fb_push)
    assert q0.max() > WALL_RAD - 0.02  # it reached the wall
    assert q0.max() <= WALL_RAD + PENETRATION_RAD  # and did not pass it
    assert q_local > WALL_RAD + 0.05  # the hand pulled the local beyond it
    assert tau_free == 0.0  # free motion: MuJoCo measures no contact
    assert tau_push > 1.0
    assert f_push > 2.0 and f_push > 3.0 * f_free

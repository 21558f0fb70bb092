"""The hand as an input over real Zenoh (issue 9): teleop-remote, teleop-netem and teleop-local on
``operate`` / ``operate-contact`` with signed messages, and a scripted operator in the test (plus,
on ``operate``, the example driver ``python -m teleopnet.operator.circle`` first).

The script, after the first feedback: 1.5 s of Cartesian set-points at the end effector of
q = (0.45, 0.3) rad, then 3 s of joint set-points (0.9, 0.6) rad (on operate-contact that is
0.4 rad through the wall at q₀ = 0.5), both at 50 Hz; then it lets go, a rogue publishes unsigned
set-points toward (−1, −1) rad for 0.5 s, and the sites run 3.5 s more.

Claims (and tolerances): the operator moved the local arm (> 0.2 rad) and, pd+d, the remote
follows: |q_l − q_r| < 1e-3 rad at the end (3.5 s after the operator stopped); the feedback is
published at ≥ ~100 Hz (count over the run ≥ 80 % of 100 Hz: the thread targets 125 Hz, the
machine is shared), signed, with the right content (mode, engaged, target toward the set-point,
q as the site's); the unsigned set-points are counted and never applied; on operate-contact the
remote's log shows the wall's torque (> 1 N·m; exactly 0 in free motion) and the felt force at
the end of the push is larger than in free motion (> 3×, > 2 N)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet import transport
from teleopnet.arm import Arm
from teleopnet.auth import Authenticator, load_key
from teleopnet.loop_gap import LoopGap
from teleopnet.operator.messages import Feedback, Setpoint, decode_feedback, encode_setpoint

from ._faults import Hub, key_file, load_log, site_args, summary_of
from .conftest import Procs

pytestmark = pytest.mark.integration

Q_CART = np.array([0.45, 0.3])  # the Cartesian phase goes to this arm's end effector
JOINT_TARGET = (0.9, 0.6)  # then the joint phase pushes here
PHASES_S = (1.5, 3.0)  # Cartesian, then joint
ROGUE_S = 0.5
SETTLE_S = 3.5
RATE_HZ = 50.0


@dataclass
class Run:
    summaries: dict[str, dict[str, Any]]
    codes: dict[str, int]
    feedback: list[tuple[float, Feedback]]  # (test's monotonic clock, message)
    rejected_feedback: int
    marks: dict[str, float]  # test's monotonic clock: phase starts
    remote_log: dict[str, Any]
    circle_out: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


_RUNS: dict[str, Run] = {}


def _run(scenario: str, tmp: Path) -> Run:
    session = f"it-operator-{scenario}-{os.getpid()}"
    tmp.mkdir()
    procs = Procs(tmp)
    hub = Hub(session)
    key = key_file(tmp)
    auth = Authenticator(load_key(key))
    got: list[tuple[float, Feedback]] = []
    bad = [0]
    lock = threading.Lock()

    def on_feedback(s: Any) -> None:
        try:
            fb = decode_feedback(s.payload.to_bytes(), session, auth)
        except Exception:
            bad[0] += 1
            return
        with lock:
            got.append((time.monotonic(), fb))

    sub = hub.zs.declare_subscriber(transport.feedback_key(session), on_feedback)
    pub = hub.zs.declare_publisher(transport.setpoint_key(session), **transport.OPERATOR_QOS)
    watch = transport.NonceWatch(hub.zs, session)  # signed set-points: over the local's nonce
    marks: dict[str, float] = {}
    circle_out = ""
    try:
        common = ["--scenario", scenario, "--key-file", key]
        procs.start("remote", "sites.remote",
                    site_args(session, hub, *common, "--log", str(tmp / "remote.npz")))
        procs.start("proxy", "netem.proxy", site_args(session, hub, "--scenario", scenario,
                                                      "--telemetry-hz", "0"))
        procs.start("local", "sites.local", site_args(session, hub, *common, "--wait-peer", "15"))
        t_end = time.monotonic() + 30
        while not got and time.monotonic() < t_end:  # the local's feedback: it runs
            time.sleep(0.02)
        assert got, "no feedback from the local site within 30 s"
        t_end = time.monotonic() + 10
        while watch.nonce == bytes(16) and time.monotonic() < t_end:
            time.sleep(0.02)
        if scenario == "operate":  # the example driver first (its epoch is older than ours)
            out = subprocess.run(
                [sys.executable, "-m", "teleopnet.operator.circle", "--session", session,
                 "--connect", hub.endpoint, "--duration", "1.5", "--key-file", key],
                capture_output=True, text=True, timeout=60)
            assert out.returncode == 0, out.stderr
            circle_out = out.stdout
        epoch, seq = time.time_ns(), 0
        x_cart = tuple(Arm.load("planar2").ee_position(Q_CART).tolist())
        for name, mode, target, dur in (("cartesian", "cartesian", x_cart, PHASES_S[0]),
                                        ("joint", "joint", JOINT_TARGET, PHASES_S[1])):
            marks[name] = t0 = time.monotonic()
            k = 0
            while time.monotonic() - t0 < dur:
                pub.put(encode_setpoint(Setpoint(mode, target, True, seq, time.monotonic(),
                                                 epoch), session, auth, watch.nonce))
                seq += 1
                k += 1
                time.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
        marks["release"] = time.monotonic()
        for _ in range(3):
            pub.put(encode_setpoint(Setpoint("joint", (), False, seq, time.monotonic(), epoch),
                                    session, auth, watch.nonce))
            seq += 1
        rogue = 0
        while time.monotonic() - marks["release"] < ROGUE_S:  # unsigned, newer epoch
            pub.put(encode_setpoint(Setpoint("joint", (-1.0, -1.0), True, rogue,
                                             time.monotonic(), time.time_ns()), session))
            rogue += 1
            time.sleep(1 / RATE_HZ)
        marks["rogue_end"] = time.monotonic()
        time.sleep(SETTLE_S)  # the run under test: the arms settle without an operator
        marks["stop"] = time.monotonic()
    finally:
        codes = procs.stop()
        left = procs.leftovers()
        watch.close()
        transport.close_quietly(sub, pub)
        hub.close()
    assert not left, f"process groups left running after stop: {left}"
    summaries = {p.name: summary_of(p) for p in procs.procs}
    return Run(summaries, codes, list(got), bad[0], marks, load_log(tmp / "remote.npz"),
               circle_out, {"rogue": rogue})


@pytest.fixture(scope="module")
def operated(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``operated(scenario) -> Run``: one run per scenario per module (several claims each)."""
    def get(scenario: str) -> Run:
        if scenario not in _RUNS:
            _RUNS[scenario] = _run(scenario, tmp_path_factory.mktemp("operator") / scenario)
        return _RUNS[scenario]
    return get


def _window(run: Run, a: str, b: str) -> list[Feedback]:
    return [fb for t, fb in run.feedback if run.marks[a] <= t < run.marks[b]]


def test_operator_drives_the_local_and_the_remote_follows(operated: Any) -> None:
    r = operated("operate")
    assert r.codes == {"remote": 0, "proxy": 0, "local": 0}
    loc, rem = r.summaries["local"], r.summaries["remote"]
    q_l, q_r = np.array(loc["final_q"]), np.array(rem["final_q"])
    err = float(np.abs(q_l - q_r).max())
    print(f"operate: final q_l {q_l}, q_r {q_r}, |q_l - q_r| = {err:.2e} rad "
          f"{SETTLE_S} s after the operator stopped; operator summary {loc['operator']}")
    assert float(np.abs(q_l - np.array([0.3, 0.4])).max()) > 0.2  # the operator moved it
    assert err < 1e-3
    op = loc["operator"]
    assert op["holds"] >= 2 and op["applied_ticks"] > 0  # the circle's hold, then ours
    # the example driver ran first and printed the felt force
    lines = [x for x in r.circle_out.splitlines() if x.startswith("t=")]
    assert lines and all("|F|=" in x for x in lines), r.circle_out


def test_unsigned_set_points_counted_and_never_applied(operated: Any) -> None:
    r = operated("operate")
    op = r.summaries["local"]["operator"]
    by = op["setpoints_rejected_by_reason"]
    print(f"rogue sent {r.extra['rogue']} unsigned set-points; local rejected {by}")
    assert sum(by.get(k, 0) for k in ("unsigned", "bad_tag")) >= 0.5 * r.extra["rogue"]
    # never applied: the hand stayed off the arm while they came, and the arm did not go there
    during = _window(r, "release", "rogue_end")
    assert during and not any(fb.engaged for fb in during[3:])
    assert float(np.abs(np.array(r.summaries["local"]["final_q"]) + 1.0).min()) > 0.5


def test_feedback_published_and_content(operated: Any) -> None:
    r = operated("operate")
    assert r.rejected_feedback == 0
    span = r.marks["stop"] - r.marks["cartesian"]
    fbs = _window(r, "cartesian", "stop")
    rate = len(fbs) / span
    print(f"feedback: {len(fbs)} messages in {span:.2f} s = {rate:.1f} Hz "
          f"(local sent {r.summaries['local']['operator']['feedback_sent']})")
    # 125 Hz, less what this machine took: the thread gets at least 80 % of its rate times
    # the share of its ticks the local's loop got to run (the rest were stalls, skipped)
    loc = r.summaries["local"]
    ran = loc["ticks"] / (loc["ticks"] + loc["skipped_ticks"])
    assert rate >= 0.8 * 125.0 * ran, (rate, ran)
    wakes = r.summaries["local"]["operator"]["feedback_wakes"]  # in the loop's idle gap
    assert wakes["in_gap"] > 0 and LoopGap.share_in_gap(wakes) >= 0.8, wakes
    seqs = [fb.seq for fb in fbs]
    assert seqs == sorted(seqs) and len({fb.epoch for fb in fbs}) == 1
    cart = _window(r, "cartesian", "joint")[20:]  # past the first 0.2 s (delays, filter)
    assert cart and all(fb.mode == "cartesian" and fb.engaged and not fb.stale
                        and len(fb.target) == 3 for fb in cart)
    x_cart = Arm.load("planar2").ee_position(Q_CART)
    assert np.allclose(cart[-1].target, x_cart, atol=0.01)
    assert np.allclose(cart[-1].x, x_cart, atol=0.03)  # free motion: the arm got there
    assert max(float(np.linalg.norm(fb.force)) for fb in cart) > 0.5
    joint = _window(r, "joint", "release")[20:]
    assert joint and all(fb.mode == "joint" and fb.engaged and len(fb.target) == 2
                         for fb in joint)
    assert np.allclose(joint[-1].target, JOINT_TARGET, atol=0.01)
    assert np.allclose(joint[-1].q, JOINT_TARGET, atol=0.02)
    assert max(float(np.linalg.norm(fb.tau_h)) for fb in joint) > 0.5
    after = _window(r, "rogue_end", "stop")
    assert after and not any(fb.engaged for fb in after)
    assert all(fb.force == (0.0, 0.0, 0.0) for fb in after)


def _felt(r: Run) -> float:
    """Median |F| over the last second of the push (joint mode: (Jᵀ)⁺ τ_h)."""
    end = r.marks["release"]
    fs = [float(np.linalg.norm(fb.force)) for t, fb in r.feedback if end - 1.0 <= t < end]
    assert len(fs) > 10
    return float(np.median(fs))


def test_contact_force_at_the_remote_and_in_the_feedback(operated: Any) -> None:
    free, contact = operated("operate"), operated("operate-contact")
    assert contact.codes == {"remote": 0, "proxy": 0, "local": 0}
    tau_e_free = float(np.abs(free.remote_log["tau_ext"]).max())
    tau_e = float(np.abs(contact.remote_log["tau_ext"][:, 0]).max())
    q_r0 = float(contact.remote_log["q"][:, 0].max())
    f_free, f_contact = _felt(free), _felt(contact)
    print(f"contact torque at the remote max {tau_e:.2f} N·m (free motion {tau_e_free:.2f}); "
          f"remote q0 max {q_r0:.3f} rad (wall at 0.5); felt force at the end of the push "
          f"{f_contact:.2f} N in contact vs {f_free:.2f} N in free motion")
    assert tau_e_free == 0.0 and tau_e > 1.0
    assert q_r0 < 0.52  # the wall held
    assert f_contact > 2.0 and f_contact > 3.0 * f_free

"""Conformance of ``teleop-ros2`` against zenoh-ros2-sdk, an independent implementation of
rmw_zenoh's protocol, both ways, through a Zenoh router (mode router, in this process, on a free
loopback port), with real sites (``teleop-remote`` and ``teleop-local`` on ``operate``, direct).

The SDK is given a local folder of ``.msg`` files (written from rosbags' definitions) so it never
clones message repositories; it computes the type hashes itself from those files.

One run, several claims:
- the SDK receives the bridge's JointState of both sites (joint names, q of the right length)
  and its graph discovery lists the bridge's six topics with their types, on the domain of
  ``ROS_DOMAIN_ID`` (the bridge's environment); it reads the session's status
  (DiagnosticArray): both sites running, the law, a delay estimate;
- the SDK's JointState set-points (joints named in the other order) and then its PoseStamped
  set-points are forwarded, and the real local site applies them: the arm goes to the joint
  target, then its end effector toward the Cartesian one; the felt force arrives as
  WrenchStamped while the hand holds the arm;
- bad samples published beside them with plain Zenoh (no attachment, a wrong type hash, NaN,
  a missing joint) are counted by reason in the bridge's summary and never reach the site.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("zenoh_ros2_sdk")

import zenoh

from teleopnet import transport
from teleopnet.arm import Arm
from teleopnet.process import Proc, free_tcp_port, stop_all
from teleopnet.ros2 import messages, names
from teleopnet.ros2.attachment import encode_attachment

pytestmark = pytest.mark.integration

DOMAIN = 17
NS = "/teleop"
JOINT_TARGET = {"joint2": 0.6, "joint1": 0.9}  # sent in this order; the arm's is joint1, joint2
Q_CART = np.array([0.45, 0.3])
PHASE_S = 2.5
RATE_HZ = 50.0


@dataclass
class Run:
    joint_states: dict[str, list[tuple[float, Any]]]
    wrenches: list[tuple[float, Any]]
    statuses: list[tuple[float, Any]]
    topics: dict[str, list[str]]
    marks: dict[str, float]
    summaries: dict[str, Any]
    codes: dict[str, int]
    bad_sent: dict[str, int] = field(default_factory=dict)


def _router(port: int) -> zenoh.Session:
    cfg = transport.zenoh_config([f"tcp/127.0.0.1:{port}"], mode="router")
    return transport.open_session(cfg)


def _start(procs: list[Proc], tmp: Path, name: str, argv: list[str],
           env: dict[str, str] | None = None) -> Proc:
    p = Proc(name, [sys.executable, "-m", *argv], tmp / f"{name}.stderr", env=env)
    procs.append(p)
    p.wait_ready()
    return p


def _bad_samples(zs: zenoh.Session, sent: dict[str, int]) -> None:
    """Each bad case five times, on the joint set-point topic, with plain Zenoh."""
    fq = names.qualify(NS, "operator/joint_setpoint")
    h = messages.type_hash(messages.JOINT_STATE)
    key = names.topic_key(DOMAIN, fq, messages.JOINT_STATE, h)
    att = encode_attachment(0, time.time_ns(), bytes(16))
    good = messages.joint_state(0, ["joint1", "joint2"], [0.0, 0.0])
    cases = {
        "no_attachment": (key, good, None),
        "type_hash": (key.rsplit("/", 1)[0] + "/RIHS01_" + "ab" * 32, good, att),
        "non_finite": (key, messages.joint_state(0, ["joint1", "joint2"], [math.nan, 0.0]), att),
        "missing_joint": (key, messages.joint_state(0, ["joint1"], [-1.0]), att),
        "cdr": (key, good[:-7], att),
    }
    for reason, (k, payload, a) in cases.items():
        for _ in range(5):
            zs.put(k, payload, attachment=a)
            sent[reason] = sent.get(reason, 0) + 1
            time.sleep(0.01)


#: the bridge's topics and their types, as graph discovery must list them
WANT = {f"{NS}/local/joint_states": messages.JOINT_STATE,
        f"{NS}/remote/joint_states": messages.JOINT_STATE,
        f"{NS}/operator/wrench": messages.WRENCH_STAMPED,
        f"{NS}/operator/joint_setpoint": messages.JOINT_STATE,
        f"{NS}/operator/pose_setpoint": messages.POSE_STAMPED,
        f"{NS}/status": messages.DIAGNOSTIC_ARRAY}


def _discover(get_topics: Any, port: int, timeout_s: float = 15.0) -> dict[str, list[str]]:
    """The SDK's graph discovery, asked again (as ``ros2 topic list`` spins) until it lists
    :data:`WANT` or ``timeout_s`` passed: one liveliness query can come back before every
    token's reply (seen here once in a few runs)."""
    t_end = time.monotonic() + timeout_s
    while True:
        topics = dict(get_topics(domain_id=DOMAIN, router_port=port, timeout=2.0))
        if all(t in topics.get(k, []) for k, t in WANT.items()) or time.monotonic() > t_end:
            return topics
        time.sleep(0.2)


def _run(tmp: Path) -> Run:
    from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber, get_topic_names_and_types
    from zenoh_ros2_sdk.message_registry import get_registry
    from zenoh_ros2_sdk.session import ZenohSession

    session = f"it-ros2-{os.getpid()}"
    port = free_tcp_port()
    router = _router(port)
    endpoint = f"tcp/127.0.0.1:{port}"
    get_registry(str(messages.write_msg_files(tmp / "msg")))  # the SDK's offline folder
    procs: list[Proc] = []
    got: dict[str, list[tuple[float, Any]]] = {"local": [], "remote": []}
    wrenches: list[tuple[float, Any]] = []
    statuses: list[tuple[float, Any]] = []
    lock = threading.Lock()
    marks: dict[str, float] = {}
    bad: dict[str, int] = {}
    sdk: list[Any] = []
    raw = transport.open_session(transport.zenoh_config(connect=[endpoint]))
    try:
        site = ["--session", session, "--connect", endpoint, "--scenario", "operate", "--direct"]
        _start(procs, tmp, "remote", ["sites.remote", *site])
        _start(procs, tmp, "local", ["sites.local", *site, "--wait-peer", "15"])
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
        _start(procs, tmp, "bridge", ["teleopnet.ros2.bridge", "--session", session,
                                      "--router", endpoint, "--namespace", NS], env=env)

        def on(side: str) -> Any:
            def cb(msg: Any) -> None:
                with lock:
                    got[side].append((time.monotonic(), msg))
            return cb

        def on_wrench(msg: Any) -> None:
            with lock:
                wrenches.append((time.monotonic(), msg))

        for side in ("local", "remote"):
            sdk.append(ROS2Subscriber(f"{NS}/{side}/joint_states", messages.JOINT_STATE,
                                      on(side), domain_id=DOMAIN, router_port=port))
        sdk.append(ROS2Subscriber(f"{NS}/operator/wrench", messages.WRENCH_STAMPED, on_wrench,
                                  domain_id=DOMAIN, router_port=port))

        def on_status(msg: Any) -> None:
            with lock:
                statuses.append((time.monotonic(), msg))

        sdk.append(ROS2Subscriber(f"{NS}/status", messages.DIAGNOSTIC_ARRAY, on_status,
                                  domain_id=DOMAIN, router_port=port))
        t_end = time.monotonic() + 30
        while not (got["local"] and got["remote"]) and time.monotonic() < t_end:
            time.sleep(0.05)
        assert got["local"] and got["remote"], "no JointState from the bridge within 30 s"
        topics = _discover(get_topic_names_and_types, port)
        jpub = ROS2Publisher(f"{NS}/operator/joint_setpoint", messages.JOINT_STATE,
                             domain_id=DOMAIN, router_port=port)
        ppub = ROS2Publisher(f"{NS}/operator/pose_setpoint", messages.POSE_STAMPED,
                             domain_id=DOMAIN, router_port=port)
        sdk += [jpub, ppub]
        _phases(jpub, ppub, raw, marks, bad)
        time.sleep(0.5)
    finally:
        for s in sdk:
            s.close()
        codes = stop_all(list(reversed(procs)))
        if ZenohSession._instance is not None:
            ZenohSession._instance.close()
        transport.close_quietly(raw, router)
    summaries = {p.name: p.summary for p in procs}
    return Run(got, wrenches, statuses, topics, marks, summaries, codes, bad)


def _phases(jpub: Any, ppub: Any, raw: zenoh.Session, marks: dict[str, float],
            bad: dict[str, int]) -> None:
    """Joint set-points, the bad samples, then Cartesian set-points, at 50 Hz each."""
    from zenoh_ros2_sdk.session import ZenohSession

    store = ZenohSession.get_instance().store
    types = store.types
    time_t, header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]
    x = Arm.load("planar2").ee_position(Q_CART)
    point = types["geometry_msgs/msg/Point"](x=float(x[0]), y=float(x[1]), z=float(x[2]))
    pose = types["geometry_msgs/msg/Pose"](
        position=point, orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                          w=1.0))
    for phase in ("joint", "cartesian"):
        marks[phase] = t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < PHASE_S:
            hdr = header(stamp=time_t(sec=0, nanosec=0), frame_id="world")
            if phase == "joint":
                jpub.publish(header=hdr, name=list(JOINT_TARGET),
                             position=np.array(list(JOINT_TARGET.values())),
                             velocity=np.array([]), effort=np.array([]))
            else:
                ppub.publish(header=hdr, pose=pose)
            k += 1
            if phase == "joint" and k == 25:
                _bad_samples(raw, bad)
            time.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
    marks["end"] = time.monotonic()


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    yield _run(tmp_path_factory.mktemp("ros2"))


def _at(series: list[tuple[float, Any]], t: float) -> Any:
    """The last message received before ``t``."""
    before = [m for tm, m in series if tm < t]
    assert before, f"nothing received before t={t}"
    return before[-1]


def test_sdk_receives_joint_states_and_lists_the_topics(run: Run) -> None:
    assert run.codes == {"bridge": 0, "local": 0, "remote": 0}
    for side in ("local", "remote"):
        msgs = [m for _, m in run.joint_states[side]]
        print(f"{side}: {len(msgs)} JointState received by zenoh-ros2-sdk")
        assert len(msgs) > 10
        m = msgs[-1]
        assert list(m.name) == ["joint1", "joint2"]
        assert len(m.position) == len(m.velocity) == len(m.effort) == 2
    print("topics seen by zenoh-ros2-sdk:", run.topics)
    for topic, t in WANT.items():
        assert t in run.topics.get(topic, []), (topic, run.topics)


def test_sdk_set_points_are_applied_by_the_local_site(run: Run) -> None:
    js = run.joint_states["local"]
    target = np.array([JOINT_TARGET["joint1"], JOINT_TARGET["joint2"]])
    q0 = np.array(_at(js, run.marks["joint"]).position)
    q1 = np.array(_at(js, run.marks["cartesian"]).position)
    print(f"joint phase: q {q0} -> {q1}, target {target}")
    assert np.linalg.norm(q1 - target) < 0.5 * np.linalg.norm(q0 - target)
    arm = Arm.load("planar2")
    x_target = arm.ee_position(Q_CART)
    x0, x1 = (arm.ee_position(np.array(_at(js, run.marks[k]).position))
              for k in ("cartesian", "end"))
    print(f"Cartesian phase: x {x0} -> {x1}, target {x_target}")
    assert np.linalg.norm(x1 - x_target) < 0.5 * np.linalg.norm(x0 - x_target)
    held = [m for t, m in run.wrenches if run.marks["joint"] + 0.5 < t < run.marks["end"]]
    forces = [math.hypot(m.wrench.force.x, m.wrench.force.y, m.wrench.force.z) for m in held]
    print(f"{len(held)} WrenchStamped while held, max |F| = {max(forces, default=0):.2f} N")
    assert held and max(forces) > 0.1


def test_bad_samples_counted_and_never_forwarded(run: Run) -> None:
    br, loc = run.summaries["bridge"], run.summaries["local"]
    by = br["setpoints_rejected_by_reason"]
    print(f"sent {run.bad_sent}; bridge rejected {by}; forwarded "
          f"{br['setpoints_forwarded']}; bridge CPU {br['cpu_percent']:.1f} %, published "
          f"{br['published']}")
    for reason, n in run.bad_sent.items():
        assert 1 <= by.get(reason, 0) <= n, (reason, by)
    assert sum(by.values()) == br["setpoints_rejected"]
    assert br["setpoints_forwarded"] > 0
    op = loc["operator"]
    assert op["setpoints_rejected"] == 0  # nothing bad reached the site
    assert op["setpoints_accepted"] <= br["setpoints_forwarded"] + 1  # + the let-go


def test_sdk_receives_the_session_status(run: Run) -> None:
    """The DiagnosticArray (teleopnet.ros2.status), read by the independent implementation:
    one status per site, both running during the set-point phases, with the law's name and a
    delay estimate."""
    msgs = [m for t, m in run.statuses if run.marks["joint"] < t < run.marks["end"]]
    print(f"{len(run.statuses)} DiagnosticArray received, {len(msgs)} during the phases")
    assert msgs
    last = msgs[-1]
    assert [s.name.rsplit("/", 1)[1] for s in last.status] == ["local", "remote"]
    for s in last.status:
        v = {kv.key: kv.value for kv in s.values}
        print(s.name, s.level, s.message, v)
        assert (s.level, s.message, v["state"]) == (0, "running", "running")
        # the clock-corrected estimate: finite, near zero on loopback (either sign)
        assert v["controller"] and abs(float(v["delay_s"])) < 0.5

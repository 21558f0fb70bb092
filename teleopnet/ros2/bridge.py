"""``teleop-ros2``: the sites of one session seen from ROS 2, through rmw_zenoh's conventions.

One ROS 2 node (``--node-name``, default ``teleop_bridge``, in ``--namespace``, default
``/teleop``, on ``ROS_DOMAIN_ID`` or ``--domain-id``), on one Zenoh session that reaches both the
teleoperation peers (``--connect``/``--listen``) and the ROS 2 router (``--router``, default
``tcp/localhost:7447``, where ``rmw_zenohd`` listens):

=============================  ======  ==========================  ==========================
topic (in the namespace)       dir.    type                        from / to
=============================  ======  ==========================  ==========================
``local/joint_states``         pub     ``sensor_msgs/JointState``  the local site's telemetry
``remote/joint_states``        pub     ``sensor_msgs/JointState``  the remote site's telemetry
``operator/wrench``            pub     ``geometry_msgs/WrenchStamped``  the operator feedback
``status``                     pub     ``diagnostic_msgs/DiagnosticArray``  both sites' state
``operator/joint_setpoint``    sub     ``sensor_msgs/JointState``  joint-mode set-points
``operator/pose_setpoint``     sub     ``geometry_msgs/PoseStamped``  Cartesian set-points
=============================  ======  ==========================  ==========================

Why the arms' state comes from the telemetry and not from the operator feedback: the telemetry
is published by *both* sites, always, and carries the three fields of a JointState — ``q`` (rad),
``dq`` (rad/s) and ``tau``, the joint torque the control law applies (N·m: a ros2_control robot's
commanded effort) — at ``--telemetry-hz`` (40 Hz by default: what ``ros2 topic echo``, RViz and a
recorder need). The feedback exists only at a local site with ``[human] profile = "operator"``
and its torque is the hand's coupling torque τ_h alone, not the joint effort; it is the source of
the felt force (``force``, N, at the end effector in the arm model's world frame, the protocol's
field unchanged), published as a WrenchStamped with zero torque.

Status: at ``--status-hz`` (default 2) one DiagnosticArray with one DiagnosticStatus per site,
from its newest telemetry: running/waiting/safe-hold, the law, the delay estimate, the energy
terms (``teleopnet.ros2.status``).

The loop drains what arrived at ``--poll-hz`` from ring channels (``try_recv``): no Python
runs in Zenoh's threads, where a callback per sample would cost more than the polls.

Set-points: the newest accepted ROS 2 message of each poll becomes one operator set-point
(``teleopnet.operator.messages``, engaged, signed with ``--key-file``); a rejected one is
counted by reason (``teleopnet.ros2.inbound``) and never forwarded. A ROS 2 driver lets go by
stopping: the local site's stale bound (0.2 s) releases the hand. On exit the bridge sends one
let-go set-point.

Nothing here touches the sites' 1 kHz path: the bridge is a process of its own that reads what
the sites already publish for watchers and publishes set-points as any operator does.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import msgspec
import zenoh

from teleopnet import transport
from teleopnet.argtypes import OneLineParser, nonneg_float, positive_float, run_seconds
from teleopnet.auth import NO_NONCE
from teleopnet.errors import TeleopError
from teleopnet.operator.messages import Setpoint, decode_feedback, encode_setpoint
from teleopnet.process import StopFlag, add_zenoh_arguments, emit_summary, run_main
from teleopnet.ros2 import cdr, messages, names, status
from teleopnet.ros2.inbound import Inbound
from teleopnet.ros2.node import Node, Publisher

__all__ = ["DEFAULT_ROUTER", "ArmTelemetry", "build_parser", "config_of",
           "joint_state_of_telemetry", "main"]

PROG = "teleop-ros2"
DEFAULT_ROUTER = "tcp/localhost:7447"
SIDES = ("local", "remote")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description="Show the sites of a session to ROS 2 (rmw_zenoh): "
                      "joint states, felt force, status, set-points from ROS 2. 'teleop-ros2 "
                      "plant --help': a ros2_control robot as a site's external plant.")
    add_zenoh_arguments(p)
    add_graph_arguments(p, "/teleop", "teleop_bridge")
    p.add_argument("--scenario", default="operate", help="the sites' scenario: the arms' "
                   "joint names (default operate)")
    p.add_argument("--arm", help="the arm of both sites instead (planar2, sample6, a .urdf)")
    p.add_argument("--frame-id", default="world", help="frame of the arm model's world: "
                   "PoseStamped set-points must be in it; the wrench is given in it")
    p.add_argument("--key-file", metavar="FILE", help="the sites' key: sign the set-points "
                   "and verify the feedback")
    p.add_argument("--poll-hz", type=positive_float, default=200.0, metavar="HZ",
                   help="how often the bridge drains what arrived (default 200)")
    p.add_argument("--status-hz", type=nonneg_float, default=2.0, metavar="HZ",
                   help="how often the session's status (DiagnosticArray) is published "
                        "(default 2; 0: never)")
    p.add_argument("--duration", type=run_seconds, default=None, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C)")
    p.add_argument("--summary-json", metavar="PATH", help="also write the exit summary here")
    return p


def _joint_names(args: argparse.Namespace) -> dict[str, tuple[str, ...]]:
    from teleopnet.arm import Arm
    from teleopnet.scenario import load_scenario

    if args.arm:
        specs = {s: args.arm for s in SIDES}
    else:
        sc = load_scenario(args.scenario)
        specs = {"local": sc.arm_local, "remote": sc.arm_remote}
    return {s: tuple(list(Arm.load(spec).model.names)[1:]) for s, spec in specs.items()}


@dataclass
class Counts:
    """What the bridge did, for the exit summary."""

    published: dict[str, int] = field(default_factory=dict)
    telemetry_rejected: int = 0
    feedback_rejected: int = 0
    setpoints_forwarded: int = 0
    put_errors: int = 0


class ArmTelemetry(msgspec.Struct, gc=False):
    """The fields of a site telemetry sample a JointState needs (``docs/protocol.md``, Site
    telemetry; the others are skipped unread). A joint value the site could not give is
    ``null`` (its JSON rule for a float that is not finite): NaN in the JointState."""

    q: list[float | None]
    dq: list[float | None]
    tau: list[float | None]
    wall_unix_s: float


_ARM_TELEMETRY = msgspec.json.Decoder(ArmTelemetry)


def _joint_values(v: list[float | None]) -> list[float]:
    """``v`` with NaN for each ``null``."""
    return [math.nan if x is None else x for x in v] if None in v else cast("list[float]", v)


def joint_state_of_telemetry(data: bytes, joints: Sequence[str]) -> tuple[ArmTelemetry, bytes]:
    """(the arm's fields, the JointState CDR) of one site telemetry sample: ``q``, ``dq``,
    ``tau`` by the arm's ``joints``, stamped with its ``wall_unix_s``; ValueError when it is
    not one. Only these four fields are decoded (``msgspec``) and the CDR is the hand path's
    (``teleopnet.ros2.cdr``): this runs at the telemetry's rate per side."""
    tel = _ARM_TELEMETRY.decode(data)  # msgspec's DecodeError is a ValueError
    n = len(joints)
    q, dq, tau = tel.q, tel.dq, tel.tau
    if len(q) != n or len(dq) != n or len(tau) != n:
        raise ValueError("dimension")
    stamp_ns = tel.wall_unix_s * 1e9
    if not math.isfinite(stamp_ns):  # msgspec refuses JSON numbers past a double, not 1e300
        raise ValueError(f"wall_unix_s {tel.wall_unix_s} is out of range")
    stamp = round(stamp_ns)
    try:  # one pack: the values as decoded (msgspec gives floats or None)
        write = cdr.joint_state_writer("", tuple(joints), (n, n, n))  # cached in cdr
        return tel, write(stamp, cast("list[float]", q), cast("list[float]", dq),
                          cast("list[float]", tau))
    except struct.error:  # a null (NaN in the message), or the stamp past an int32 second
        pass
    return tel, cdr.joint_state(stamp, joints, _joint_values(q), _joint_values(dq),
                                _joint_values(tau))


def _telemetry_object(data: bytes) -> dict[str, Any] | None:
    """A telemetry sample as the JSON object the status reads (None if it is not one)."""
    try:
        tel = json.loads(data)
    except ValueError:
        return None
    return tel if isinstance(tel, dict) else None


class Bridge:
    """The node, the teleop subscriptions and publishers, and one :meth:`poll` step."""

    def __init__(self, zs: zenoh.Session, args: argparse.Namespace, session: str,
                 joints: dict[str, tuple[str, ...]], domain: int) -> None:
        self.session = session
        self.joints = joints
        self.frame_id = args.frame_id
        self.auth: Any = None
        if args.key_file:
            from teleopnet.auth import Authenticator

            self.auth = Authenticator.from_file(args.key_file)
        self.counts = Counts()
        self.inbound = Inbound(joints["local"], args.frame_id)
        self.epoch, self.seq = time.time_ns(), 0
        self.forwarded_any = False
        self.node = Node(zs, args.node_name, args.namespace, domain)
        self.js: dict[str, Publisher] = {s: self.node.publisher(f"{s}/joint_states",
                                                                messages.JOINT_STATE)
                                         for s in SIDES}
        self.js_name = {s: f"{s}/joint_states" for s in SIDES}  # the summary's names
        self.wrench = self.node.publisher("operator/wrench", messages.WRENCH_STAMPED)
        self.status = self.node.publisher("status", messages.DIAGNOSTIC_ARRAY)
        self.status_period_ns = round(1e9 / args.status_hz) if args.status_hz > 0 else 0
        self.next_status_ns = 0
        #: each side's newest telemetry (its bytes: the status parses them at its own rate)
        #: and when it arrived (monotonic ns)
        self.tel_newest: dict[str, tuple[bytes, int]] = {}
        self.ros_in = [self.node.subscription("operator/joint_setpoint", messages.JOINT_STATE),
                       self.node.subscription("operator/pose_setpoint", messages.POSE_STAMPED)]
        ring = zenoh.handlers.RingChannel
        self.tel = {s: zs.declare_subscriber(transport.telemetry_key(session, s), ring(2))
                    for s in SIDES}
        self.fb = zs.declare_subscriber(transport.feedback_key(session), ring(2))
        # what each poll calls, bound once: it runs at --poll-hz, mostly finding nothing
        self._tel_recv = tuple((s, self.tel[s].try_recv) for s in SIDES)
        self._fb_recv = self.fb.try_recv
        self._ros_recv = tuple((rs, rs.sub.try_recv) for rs in self.ros_in)  # rings
        self.sp = zs.declare_publisher(transport.setpoint_key(session), **transport.OPERATOR_QOS)
        # signed set-points go over the local site's receiver nonce (its liveliness token)
        self.watch = transport.NonceWatch(zs, session) if self.auth is not None else None

    def poll(self) -> None:
        """Publish what arrived since the last poll, and the status when it is due."""
        for side, recv in self._tel_recv:
            s = _newest(recv)
            if s is not None:
                self._joint_state(side, s.payload.to_bytes())
        s = _newest(self._fb_recv)
        if s is not None:
            self._wrench(s.payload.to_bytes())
        newest = None
        for rs, recv in self._ros_recv:
            sample = recv()
            while sample is not None:
                newest = self.inbound.accept(rs, sample) or newest
                sample = recv()
        if newest is not None:
            self._setpoint(newest[0], newest[1], True)
        if self.status_period_ns:
            now = time.monotonic_ns()
            if now >= self.next_status_ns:
                self.next_status_ns = now + self.status_period_ns
                self._put(self.status, self.status_cdr(time.time_ns(), now), "status")

    def status_cdr(self, wall_ns: int, now_ns: int) -> bytes:
        """The session's status (``teleopnet.ros2.status``) as of ``now_ns`` (monotonic)."""
        out = []
        for side in SIDES:
            data, at = self.tel_newest.get(side, (None, 0))
            tel = None if data is None else _telemetry_object(data)
            age = None if tel is None else (now_ns - at) / 1e9
            out.append(status.site_status(self.session, side, tel, age))
        return messages.diagnostic_array(wall_ns, out)

    def _joint_state(self, side: str, data: bytes) -> None:
        try:
            _, js = joint_state_of_telemetry(data, self.joints[side])
        except ValueError:
            self.counts.telemetry_rejected += 1
            return
        self.tel_newest[side] = (data, time.monotonic_ns())
        self._put(self.js[side], js, self.js_name[side])

    def _wrench(self, data: bytes) -> None:
        try:
            fb = decode_feedback(data, self.session, self.auth)
        except TeleopError:
            self.counts.feedback_rejected += 1
            return
        self._put(self.wrench, cdr.wrench_stamped(time.time_ns(), self.frame_id, fb.force),
                  "operator/wrench")

    def _put(self, pub: Publisher, payload: bytes, name: str) -> None:
        try:
            pub.put(payload)
        except zenoh.ZError:
            self.counts.put_errors += 1
            return
        published = self.counts.published
        published[name] = published.get(name, 0) + 1

    def _setpoint(self, mode: str, target: tuple[float, ...], engaged: bool) -> None:
        sp = Setpoint(mode, target, engaged, self.seq, time.monotonic(), self.epoch)
        self.seq += 1
        try:
            nonce = NO_NONCE if self.watch is None else self.watch.nonce
            self.sp.put(encode_setpoint(sp, self.session, self.auth, nonce))
        except zenoh.ZError:
            self.counts.put_errors += 1
            return
        if engaged:
            self.counts.setpoints_forwarded += 1
            self.forwarded_any = True

    def close(self) -> None:
        if self.forwarded_any:  # let go, as any operator does when it stops
            self._setpoint("joint", (), False)
        if self.watch is not None:
            self.watch.close()
        transport.close_quietly(*self.tel.values(), self.fb, self.sp)
        self.node.close()

    def summary(self) -> dict[str, Any]:
        c, inb = self.counts, self.inbound
        return {"published": dict(c.published), "telemetry_rejected": c.telemetry_rejected,
                "feedback_rejected": c.feedback_rejected, "put_errors": c.put_errors,
                "setpoints_accepted": inb.accepted, "setpoints_forwarded": c.setpoints_forwarded,
                "setpoints_rejected": sum(inb.rejected.values()),
                "setpoints_rejected_by_reason": dict(inb.rejected)}


def _newest(recv: Any) -> Any:
    """The newest of what ``recv`` (a ring's ``try_recv``) holds, or None."""
    s = last = recv()
    while s is not None:
        last = s
        s = recv()
    return last


def add_graph_arguments(p: argparse.ArgumentParser, namespace: str, node_name: str) -> None:
    """The flags that place a bridge in a ROS 2 graph: --router (read by :func:`config_of`),
    --namespace, --node-name, --domain-id (``names.domain_id``)."""
    p.add_argument("--router", default=DEFAULT_ROUTER, metavar="ENDPOINT",
                   help=f"the ROS 2 Zenoh router to connect to (default {DEFAULT_ROUTER}: "
                        "rmw_zenohd's); 'none' for no router")
    p.add_argument("--namespace", default=namespace, help="ROS namespace of the topics "
                   f"(default {namespace})")
    p.add_argument("--node-name", default=node_name, help=f"ROS node name (default {node_name})")
    p.add_argument("--domain-id", default=None, help="ROS domain id (default: ROS_DOMAIN_ID, "
                   "else 0)")


def config_of(args: argparse.Namespace) -> Any:
    """The Zenoh configuration of a bridge: the teleoperation peers' endpoints and the ROS 2
    router (``--router``, unless ``none``)."""
    connect = list(args.connect)
    if args.router != "none":
        connect.append(transport.check_endpoint(args.router, "--router"))
    return transport.zenoh_config(args.listen, connect, args.zenoh_config)


def _loop(bridge: Bridge, stop: StopFlag, poll_hz: float, duration_s: float | None) -> None:
    """:meth:`Bridge.poll` then a sleep of one period, until ``stop`` or ``duration_s``."""
    period = 1.0 / poll_hz
    poll, sleep = bridge.poll, time.sleep
    if duration_s is None:
        while not stop.set:
            poll()
            sleep(period)
        return
    t_end = time.monotonic() + duration_s
    while not stop.set and time.monotonic() < t_end:
        poll()
        sleep(period)


def _run(args: argparse.Namespace, stop: StopFlag) -> int:
    session = transport.check_session_name(args.session)
    domain = names.domain_id(args.domain_id)
    ns = names.namespace(args.namespace)
    joints = _joint_names(args)
    messages.store()  # the ros2 extra is there (one-line error otherwise)
    cfg = config_of(args)
    zs = transport.open_session(cfg)
    bridge: Bridge | None = None
    wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
    try:
        bridge = Bridge(zs, args, session, joints, domain)
        print(f"READY ros2 {session} domain {domain} namespace {ns}", flush=True)
        _loop(bridge, stop, args.poll_hz, args.duration)
    except zenoh.ZError as e:
        raise transport.TransportError(f"cannot declare the bridge's keys: {e}") from None
    finally:
        wall = max(time.monotonic() - wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
        if bridge is not None:
            bridge.close()
        transport.close_quietly(zs)
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    summary = {"side": "ros2", "session": session, "domain_id": domain, "namespace": ns,
               "node": args.node_name, "router": args.router, "wall_s": wall,
               "cpu_percent": cpu, "stop_signal": stop.signal,
               **(bridge.summary() if bridge is not None else {})}
    return 0 if emit_summary(PROG, summary, args.summary_json) else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``teleop-ros2``; returns the exit status. ``teleop-ros2 plant ...`` is
    the plant bridge (``teleopnet.ros2.plant_bridge``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["plant"]:
        from teleopnet.ros2 import plant_bridge

        return plant_bridge.main(args[1:])
    return run_main(PROG, build_parser(), _run, args)


if __name__ == "__main__":
    raise SystemExit(main())


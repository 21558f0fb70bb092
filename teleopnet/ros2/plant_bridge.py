"""``teleop-ros2 plant``: a ros2_control robot as a site's external plant (``--plant external``).

One ROS 2 node (``--node-name``, default ``teleop_plant_bridge``, in ``--namespace``, default
``/``, the robot's) on one Zenoh session that reaches the teleoperation peers and the ROS 2
router, between two interfaces a ros2_control robot already has and the plant boundary of
``teleopnet.plant`` (``docs/plant.md``):

- it subscribes the robot's ``joint_states`` (``sensor_msgs/JointState``, what
  ``joint_state_broadcaster`` publishes) and, for each accepted one, publishes one plant state
  on ``teleop/<session>/<side>/plant/state`` (``teleopnet.plant.messages.encode_state``): its
  own epoch, ``seq`` + 1, ``t`` the header stamp (s since the first accepted one), ``dt`` the
  configured rate's period, ``q``/``q̇``/``τ`` the message's ``position``/``velocity``/``effort``
  taken by ``name`` in the site URDF's joint order (``τ`` the last torque sent when the robot
  publishes no effort), ``gcomp`` ``--gravity-compensated``, ``status`` as a plant's;
- it takes the site's plant commands and publishes ``std_msgs/Float64MultiArray`` on
  ``<controller>/commands`` (``--controller``, default ``effort_controller``: an effort
  ``ForwardCommandController``), in ``--command-joints`` order (default the URDF's), with
  rmw_zenoh's best effort, depth 1, volatile, express QoS (``teleopnet.ros2.node``). Effort
  commands are forwarded when they arrive; impedance commands are closed here: at each
  accepted JointState the bridge publishes ``τ = K(q_d − q) + B(q̇_d − q̇) + τ_ff``
  (``teleopnet.plant.command.command_torque``) on that JointState's ``q``, ``q̇``;
- safe behaviour: before the first command and when the commands stopped for
  ``--hold-timeout-s`` it publishes, at each JointState, the hold ``g(q) − B_hold q̇`` (``g``
  left out with ``--gravity-compensated``): damping to rest with gravity compensated, as
  ``teleop-plant`` holds. Not zeros: a ForwardCommandController keeps its last command forever,
  so the bridge must overwrite it, and zero effort drops an arm whose controller does not
  compensate gravity. On exit it publishes ``g(q)`` of the last state (zeros with
  ``--gravity-compensated``): a static hold the controller then keeps.

Bad input: a JointState whose names do not map onto the URDF's joints is a one-line error at
start when the first message shows it (exit status 2), and after that one counted refusal per
message (``joint_states_rejected_by_reason``: ``missing_joint``, ``unknown_joint``,
``dimension``, ``non_finite`` and the subscription's ``type``, ``type_hash``,
``no_attachment``, ``bad_attachment``, ``too_large``, ``cdr``), never used. Commands are
checked by ``teleopnet.plant.messages.PlantDecoder`` and counted by reason.

At the robot's rate the JointStates are read and the efforts written by the hand CDR path
(``teleopnet.ros2.cdr``: rosbags' bytes and refusals, without its message objects).

Signed (``--key-file``): commands must be signed over this bridge's nonce (each state carries
it) and states are signed over the site's nonce (its liveliness token, followed with
``teleopnet.transport.NonceWatch``); until that is known no state is published
(``states_unsent``). The ROS 2 side carries no signature (``docs/ros2.md``, Security).
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh

from teleopnet.argtypes import OneLineParser, rate_hz, run_seconds
from teleopnet.auth import NO_NONCE, new_nonce
from teleopnet.errors import ConfigError, WireError
from teleopnet.plant.command import command_torque
from teleopnet.plant.flags import add_plant_process_arguments
from teleopnet.plant.messages import (
    PlantCommandMessage,
    PlantDecoder,
    PlantMessageError,
    encode_state,
)
from teleopnet.process import StopFlag, add_zenoh_arguments, emit_summary, run_main
from teleopnet.ros2 import cdr as cdr_hand
from teleopnet.ros2 import messages, names
from teleopnet.ros2.cdr import JointStateValues
from teleopnet.ros2.messages import Ros2InputError

if TYPE_CHECKING:
    from teleopnet.arm import Arm
    from teleopnet.auth import Authenticator

__all__ = ["JointMap", "PlantBridgeCore", "build_parser", "main"]

PROG = "teleop-ros2 plant"
DEFAULT_CONTROLLER = "effort_controller"
#: the reasons a JointState is refused at the start with a one-line error (the robot's joints
#: are not the URDF's: no message will ever map)
START_ERRORS = ("missing_joint", "unknown_joint", "dimension")


def build_parser() -> OneLineParser:
    from teleopnet.ros2.bridge import add_graph_arguments

    p = OneLineParser(prog=PROG, description=(
        "A ros2_control robot as a site's external plant: /joint_states in, plant states out; "
        "plant commands in, Float64MultiArray efforts on /<controller>/commands out."))
    add_zenoh_arguments(p)
    add_graph_arguments(p, "/", "teleop_plant_bridge")
    p.add_argument("--side", choices=("local", "remote"), default="remote",
                   help="whose arm the robot is (default remote)")
    p.add_argument("--scenario", default="push-release", help="the site's scenario: the arm "
                   "and its rate (default push-release)")
    p.add_argument("--arm", help="the site's arm instead (planar2, sample6, a .urdf)")
    p.add_argument("--rate-hz", type=rate_hz, help="the robot's joint_states rate, which must "
                   "be the site's (default the scenario's)")
    p.add_argument("--joint-states", default="joint_states", metavar="TOPIC",
                   help="the robot's JointState topic (default joint_states)")
    p.add_argument("--controller", default=DEFAULT_CONTROLLER, metavar="NAME",
                   help="the effort controller: efforts go to /<NAME>/commands (default "
                        f"{DEFAULT_CONTROLLER})")
    p.add_argument("--command-joints", metavar="J1,J2,...", help="the controller's joint "
                   "order (its 'joints' parameter; default the URDF's order)")
    add_plant_process_arguments(p)
    p.add_argument("--duration", type=run_seconds, default=None, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C)")
    p.add_argument("--summary-json", metavar="PATH", help="also write the exit summary here")
    return p


class JointMap:
    """A JointState's entries in the URDF's joint order, by ``name`` (cached: a robot's
    broadcaster sends the same names each time)."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = tuple(joints)
        self._names: tuple[str, ...] | None = None
        self._index: list[int] = []

    def index(self, msg_names: Sequence[str]) -> list[int]:
        """For each URDF joint, its position in ``msg_names``; :class:`Ros2InputError`
        (``unknown_joint``, ``missing_joint``) when they do not map one-to-one."""
        key = tuple(msg_names)
        if key == self._names:
            return self._index
        pos = {n: i for i, n in enumerate(key)}
        unknown = [n for n in key if n not in self.joints]
        if unknown or len(pos) != len(key):
            what = repr(unknown[0]) if unknown else "a joint twice"
            raise Ros2InputError("unknown_joint", f"the robot's JointState names {what}; the "
                                                  f"URDF's joints are {', '.join(self.joints)}")
        missing = [j for j in self.joints if j not in pos]
        if missing:
            raise Ros2InputError("missing_joint", f"the robot's JointState lacks joint "
                                                  f"{missing[0]!r} (the URDF's joints are "
                                                  f"{', '.join(self.joints)})")
        self._names, self._index = key, [pos[j] for j in self.joints]
        return self._index

    def take(self, msg: JointStateValues) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(q, q̇, τ or None) of JointState ``msg`` in the URDF's order."""
        idx = self.index(msg.name)
        n = len(msg.name)
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        if len(pos) != n or len(vel) != n or len(eff) not in (0, n):
            raise Ros2InputError("dimension", f"JointState with {n} names, {len(pos)} "
                                              f"positions, {len(vel)} velocities and "
                                              f"{len(eff)} efforts (a plant state needs q and "
                                              "q̇ per joint)")
        # idx takes each entry once (index() checked the names map one-to-one), so checking
        # the message's values is checking the state's; in Python: cheaper than numpy's calls
        # for an arm's few joints
        isfinite = math.isfinite
        if not (all(map(isfinite, pos)) and all(map(isfinite, vel))
                and all(map(isfinite, eff))):
            raise Ros2InputError("non_finite", "JointState with a NaN or infinite value")
        q = np.array([pos[i] for i in idx], dtype=np.float64)
        dq = np.array([vel[i] for i in idx], dtype=np.float64)
        tau = np.array([eff[i] for i in idx], dtype=np.float64) if len(eff) else None
        return q, dq, tau


def command_order(joints: Sequence[str], spec: str | None) -> list[int]:
    """For each entry of the controller's command, the URDF joint it drives (``spec``: the
    ``--command-joints`` list; None: the URDF's order)."""
    if spec is None:
        return list(range(len(joints)))
    order = [s.strip() for s in spec.split(",")]
    if sorted(order) != sorted(joints):
        raise ConfigError(f"--command-joints {spec!r}: give each of the URDF's joints once "
                          f"({', '.join(joints)}), in the controller's order")
    return [list(joints).index(j) for j in order]


class PlantBridgeCore:
    """The bridge without the transport (module doc): :meth:`on_joint_state` and
    :meth:`on_command` return what to publish; counts for the summary."""

    def __init__(self, arm: Arm, session: str, side: str, epoch: int, dt_s: float, *,
                 auth: Authenticator | None = None, gcomp: bool = False,
                 hold_s: float = 0.05, hold_damping: float = 2.0,
                 command_joints: str | None = None) -> None:
        self.arm = arm
        self.joints = tuple(list(arm.model.names)[1:])
        self.n = len(self.joints)
        self.map = JointMap(self.joints)
        self.out_order = command_order(self.joints, command_joints)
        self.session, self.side, self.epoch, self.dt_s = session, side, epoch, dt_s
        self.auth, self.gcomp = auth, gcomp
        self.hold_ns = round(hold_s * 1e9)
        self.hold_damping = hold_damping
        self.nonce = new_nonce()  #: this run's receiver nonce: commands are signed over it
        self.site_nonce = NO_NONCE  #: the site's, which the states are signed over
        self.dec = PlantDecoder(PlantCommandMessage, session, side, self.n, auth=auth,
                                nonce=self.nonce if auth is not None else None)
        self.q: np.ndarray | None = None
        self.dq: np.ndarray | None = None
        self.tau = np.zeros(self.n)  # the last torque sent to the controller (URDF order)
        self.newest: Any = None
        self.newest_ns = 0
        self.status = "waiting"
        self.seq = -1  # the seq of the newest state
        self.stamp0_ns: int | None = None
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        self.first: dict[str, str] = {}
        self.command_first: dict[str, str] = {}
        self.holds = 0
        self.unsent = 0

    def refuse(self, e: WireError) -> None:
        self.rejected[e.reason] += 1
        self.first.setdefault(e.reason, str(e))

    def _hold_torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        tau = -self.hold_damping * dq
        if not self.gcomp:
            tau = tau + self.arm.gravity(q)
        return tau

    def out(self, tau: np.ndarray) -> np.ndarray:
        """``tau`` (URDF order) in the controller's order; remembered as the last sent."""
        self.tau = tau
        return tau[self.out_order]

    def on_command(self, data: bytes, now_ns: int) -> np.ndarray | None:
        """A command sample: the torque to publish now (controller order), or None (refused,
        older than the newest, or an impedance before the first joint state)."""
        dec = self.dec
        try:
            cmd = dec.decode(data)
        except PlantMessageError as e:
            self.command_first.setdefault(e.reason, str(e))
            return None
        newest = self.newest
        if not (newest is None or dec.new_epoch or cmd.seq > newest.seq):
            return None
        self.newest, self.newest_ns = cmd, now_ns
        self.status = "running"
        if cmd.mode == "effort":
            return self.out(np.array(cmd.tau, dtype=np.float64))
        if self.q is None or self.dq is None:
            return None
        return self.out(command_torque(cmd, self.q, self.dq))

    def on_joint_state(self, cdr: bytes, now_ns: int) -> tuple[bytes | None, np.ndarray | None]:
        """An accepted JointState's CDR: (the plant state to publish or None before the site's
        nonce is known, the torque to publish now or None); :class:`Ros2InputError` if the
        message cannot be used (the caller counts it)."""
        msg = cdr_hand.decode_joint_state(cdr)
        q, dq, tau_meas = self.map.take(msg)
        self.q, self.dq = q, dq
        stamp = msg.stamp_ns
        if self.stamp0_ns is None:
            self.stamp0_ns = stamp
        self.accepted += 1
        send: np.ndarray | None = None
        cmd = self.newest
        if cmd is not None and now_ns - self.newest_ns > self.hold_ns:
            if self.status == "running":
                self.holds += 1
            self.status = "hold"
        if self.status == "running":
            if cmd.mode == "impedance":
                send = self.out(command_torque(cmd, q, dq))
        else:  # waiting or hold: the safe behaviour (module doc)
            send = self.out(self._hold_torque(q, dq))
        self.seq += 1
        tau = tau_meas if tau_meas is not None else self.tau
        if self.auth is not None and self.site_nonce == NO_NONCE:
            self.unsent += 1
            return None, send
        state = encode_state(self.session, self.side, self.epoch, self.seq,
                             max(0.0, (stamp - self.stamp0_ns) / 1e9), self.dt_s, q, dq, tau,
                             (), self.gcomp, self.status, self.auth, plant_nonce=self.nonce,
                             nonce=self.site_nonce)
        return state, send

    def exit_torque(self) -> np.ndarray | None:
        """What to leave the controller with (module doc), None before any joint state."""
        if self.q is None:
            return None
        return self.out(np.zeros(self.n) if self.gcomp else self.arm.gravity(self.q))

    def summary(self) -> dict[str, Any]:
        st = self.dec.stats.as_dict()
        return {"joint_states_accepted": self.accepted,
                "joint_states_rejected": sum(self.rejected.values()),
                "joint_states_rejected_by_reason": dict(self.rejected),
                "states_published": self.seq + 1 - self.unsent, "states_unsent": self.unsent,
                "commands_accepted": st["accepted"], "commands_rejected": st["rejected"],
                "commands_rejected_by_reason": st["rejected_by_reason"],
                "site_restarts": st["peer_restarts"], "holds": self.holds,
                "status": self.status, "gravity_compensated": self.gcomp,
                "authenticated": self.auth is not None}


def _build(args: argparse.Namespace) -> PlantBridgeCore:
    from teleopnet.auth import Authenticator
    from teleopnet.envelope import PROCESS_EPOCH
    from teleopnet.rt_site import build_site

    sc, _, site = build_site(args.side, args.scenario, None, args.arm, args.rate_hz)
    auth = Authenticator.from_file(args.key_file) if args.key_file else None
    return PlantBridgeCore(site.arm, args.session, args.side, PROCESS_EPOCH, sc.dt_s,
                           auth=auth, gcomp=args.gravity_compensated,
                           hold_s=args.hold_timeout_s, hold_damping=args.hold_damping,
                           command_joints=args.command_joints)


def _loop(core: PlantBridgeCore, js: Any, cmds: deque[bytes], wake: threading.Event,
          put_state: Any, put_effort: Any, watch: Any, stop: StopFlag,
          t_end: float | None) -> None:
    """Wake at each sample: commands first (the newest goes out at once), then each joint
    state (one plant state each, and the hold or the impedance torque)."""
    first_js = True
    decode_first: set[str] = set()
    while not stop.set and (t_end is None or time.monotonic() < t_end):
        wake.wait(0.05)
        wake.clear()
        now = time.monotonic_ns()
        if watch is not None:
            core.site_nonce = watch.nonce
        send = None
        while cmds:
            send = core.on_command(cmds.popleft(), now)
            if send is not None:
                put_effort(send)
        for sample in js.drain():
            try:
                state, tau = core.on_joint_state(js.check(sample), now)
            except WireError as e:
                if first_js and e.reason in START_ERRORS:
                    raise ConfigError(f"{e} (fix the robot's joint names or give the site's "
                                      "--arm/--scenario)") from None
                core.refuse(e)
                continue
            first_js = False
            if state is not None:
                put_state(state)
            if tau is not None:
                put_effort(tau)
        for reason, line in core.command_first.items():
            if reason not in decode_first:
                decode_first.add(reason)
                print(f"{PROG}: refused a command ({reason}): {line}", file=sys.stderr)


def _run(args: argparse.Namespace, stop: StopFlag) -> int:
    from teleopnet import transport
    from teleopnet.ros2.bridge import config_of
    from teleopnet.ros2.node import Node

    session = transport.check_session_name(args.session)
    domain = names.domain_id(args.domain_id)
    names.qualify(args.namespace, f"{args.controller}/commands")  # one-line error if bad
    names.qualify(args.namespace, args.joint_states)
    messages.store()  # the ros2 extra is there (one-line error otherwise)
    core = _build(args)
    zs = transport.open_session(config_of(args))
    node: Node | None = None
    ents: list[Any] = []
    watch: Any = None
    effort_pub: Any = None
    counts = {"efforts_published": 0, "put_errors": 0}
    wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
    try:
        wake = threading.Event()
        cmds: deque[bytes] = deque(maxlen=64)

        def on_command(sample: Any) -> None:  # (Zenoh thread) keep the bytes, wake the loop
            cmds.append(sample.payload.to_bytes())
            wake.set()

        node = Node(zs, args.node_name, args.namespace, domain)
        js = node.subscription(args.joint_states, messages.JOINT_STATE, ring=16, wake=wake)
        effort_pub = node.publisher(f"{args.controller}/commands",
                                    messages.FLOAT64_MULTI_ARRAY)
        state_pub = zs.declare_publisher(transport.plant_state_key(session, args.side),
                                         **transport.CONTROL_QOS)
        ents += [state_pub, zs.declare_subscriber(
            transport.plant_command_key(session, args.side), on_command)]
        if core.auth is not None:
            watch = transport.NonceWatch(zs, session, args.side)

        def put_effort(tau: np.ndarray) -> None:
            try:
                effort_pub.put(cdr_hand.float64_multi_array(tau))
                counts["efforts_published"] += 1
            except zenoh.ZError:
                counts["put_errors"] += 1

        print(f"READY ros2-plant {args.side} {session} domain {domain} controller "
              f"{args.controller}", flush=True)
        wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        _loop(core, js, cmds, wake, state_pub.put, put_effort, watch, stop, t_end)
        last = core.exit_torque()
        if last is not None:
            put_effort(last)
    except zenoh.ZError as e:
        raise transport.TransportError(f"cannot declare the plant bridge's keys: {e}"
                                       ) from None
    finally:
        wall = max(time.monotonic() - wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
        if watch is not None:
            watch.close()
        transport.close_quietly(*ents)
        if node is not None:
            node.close()
        transport.close_quietly(zs)
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    summary = {"side": "ros2-plant", "plant_side": args.side, "session": session,
               "domain_id": domain, "controller": args.controller, "wall_s": wall,
               "cpu_percent": cpu, "stop_signal": stop.signal, **counts, **core.summary(),
               "first_refusals": dict(core.first)}
    return 0 if emit_summary(PROG, summary, args.summary_json) else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``teleop-ros2 plant``; returns the exit status."""
    return run_main(PROG, build_parser(), _run, argv)


if __name__ == "__main__":
    raise SystemExit(main())

"""``teleop-plant``: the arm of one side as an external plant, simulated by MuJoCo.

It loads the side's arm as its site does (``--scenario``, ``--arm``: ``planar2``, ``sample6``
or a URDF; the scenario's initial position) into MuJoCo (``teleopnet.plant.mujoco_arm``: the
same ``M`` and ``g``, RK4 at the period; the remote's in the scenario's environment as MuJoCo
geometry: the wall, the plane, the boxes), prints ``READY plant <side> <session>``, publishes
its first state and then, on the absolute schedule of ``teleopnet.rt_clock.RtClock``
(``--rate-hz``, default the scenario's), each tick:

1. drains the command subscriber (keep-latest ring; each command validated, counted by reason
   when refused, ``teleopnet.plant.messages``) and keeps the newest;
2. computes the torque (``teleopnet.plant.command``): the newest command's impedance or effort,
   or its hold — damping with gravity compensated — before the first command and when none
   arrived for ``--hold-timeout-s``;
3. steps MuJoCo one period with that torque held;
4. publishes the new state on ``teleop/<session>/<side>/plant/state``.

With ``--key-file`` the states are signed over the site's receiver nonce (its liveliness token
``teleop/<session>/<side>/nonce/<epoch>/<hex>``, followed with history); until the plant has
seen one it publishes nothing (a state over no nonce would be refused: ``states_unsent``). The
commands must be signed over the plant's own nonce of this run, which each state carries.

A command answers a state (its ``ref``): the state it was computed from is the one this tick
steps from when it arrived within the period (command age 0 ticks), so the plant's step is the
in-process arm's step with the same torque. ``--gravity-compensated``: the plant adds ``g(q)``
itself (as a Franka does; MuJoCo alone does not) and says so in its states.

SIGINT/SIGTERM stop it; it prints one JSON summary line (``--summary-json``): ticks, commands
accepted and refused by reason, command age (in plant ticks), holds, the loop's jitter. Exit
status 0, 1 on a fault, 2 on a bad flag (one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.argtypes import OneLineParser, rate_hz, run_seconds
from teleopnet.errors import TeleopError
from teleopnet.plant.flags import add_plant_process_arguments
from teleopnet.process import StopFlag, add_zenoh_arguments, emit_summary, run_main

PROG = "teleop-plant"
#: the plant's Zenoh runtime (``ZENOH_RUNTIME``, unless the environment gives one): every Zenoh
#: task on one worker thread. One publisher and one subscriber at the plant's rate need no more,
#: and a received command then wakes one thread instead of being handed between Zenoh's pools
#: (the plant's CPU beyond a bare loop's was mostly those wake-ups, ``teleop bench rt --cases
#: plant``)
ZENOH_RUNTIME = ("(app: (worker_threads: 1, max_blocking_threads: 1), rx: (handover: app), "
                 "tx: (handover: app), acc: (handover: app), net: (handover: app))")


def build_parser() -> OneLineParser:
    p = OneLineParser(prog=PROG, description=(
        "One side's arm as an external plant simulated by MuJoCo: publishes the arm's state "
        "every tick and applies the site's newest command (teleop-local/teleop-remote "
        "--plant external)."))
    p.add_argument("--side", choices=("local", "remote"), default="remote",
                   help="whose arm this is (default: remote)")
    p.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or .toml path: the arm and its initial position "
                        "(default: push-release)")
    p.add_argument("--arm", help="the arm: planar2, sample6 or a .urdf path (default: the "
                                 "scenario's)")
    p.add_argument("--rate-hz", type=rate_hz, help="plant rate (default: the scenario's)")
    add_zenoh_arguments(p)
    add_plant_process_arguments(p)
    p.add_argument("--duration", type=run_seconds, metavar="S",
                   help="run this many seconds, then exit (default: until SIGINT/SIGTERM)")
    p.add_argument("--sched-fifo", action="store_true",
                   help="run the loop, and Zenoh's threads one priority below it, under "
                        "SCHED_FIFO (needs root or CAP_SYS_NICE): the commands' age tail on a "
                        "busy machine")
    p.add_argument("--fifo-priority", type=int, default=50, help=argparse.SUPPRESS)
    p.add_argument("--summary-json", metavar="PATH", help="also write the exit summary there")
    return p


@dataclass
class _Plant:
    """What the loop runs, built from the flags before any Zenoh entity exists."""

    args: argparse.Namespace
    core: Any  # teleopnet.plant.core.PlantCore
    clock: Any  # teleopnet.rt_clock.RtClock
    n_ticks: int | None
    unsent: int = 0  # states not published: the site's nonce was not known yet
    sched_fifo: bool = False  # the loop runs under SCHED_FIFO (--sched-fifo, and permitted)


def _build(args: argparse.Namespace) -> _Plant:
    from teleopnet import transport
    from teleopnet.auth import Authenticator
    from teleopnet.envelope import PROCESS_EPOCH
    from teleopnet.errors import ConfigError
    from teleopnet.lockstep import initial_positions
    from teleopnet.plant.core import PlantCore
    from teleopnet.rt_clock import RtClock, set_timer_slack
    from teleopnet.rt_site import build_site

    try:
        from teleopnet.plant.mujoco_arm import MujocoArm
    except ImportError as e:
        raise ConfigError(f"MuJoCo is not installed ({e.name}): pip install "
                          "'teleopnet[plant]'") from None
    session = transport.check_session_name(args.session)
    auth = Authenticator.from_file(args.key_file) if args.key_file else None
    sc, _, site = build_site(args.side, args.scenario, None, args.arm, args.rate_hz)
    q_l, q_r = initial_positions(sc, site.n)
    # the remote's world: the scenario's environment (wall, plane, boxes) as MuJoCo geometry
    env = sc.environment if args.side == "remote" else None
    sim = MujocoArm(site.arm, sc.dt_s, gravity_compensated=args.gravity_compensated,
                    environment=env)
    sim.set_state(q_l if args.side == "local" else q_r, np.zeros(site.n))
    set_timer_slack(1)
    core = PlantCore(sim, session, args.side, PROCESS_EPOCH, auth=auth,
                     hold_ticks=max(1, round(args.hold_timeout_s * sc.rate_hz)),
                     hold_damping=args.hold_damping)
    n_ticks = round(args.duration * sc.rate_hz) if args.duration else None
    return _Plant(args, core, RtClock(sc.rate_hz), n_ticks)


def _loop(p: _Plant, sub: Any, put: Any, stop: StopFlag, watch: Any = None) -> None:
    """The plant's ticks (module doc, steps 1–4) until a stop or the duration; ``watch``
    (signed mode): the site's nonce (``teleopnet.transport.NonceWatch``)."""
    core, clock, n_ticks = p.core, p.clock, p.n_ticks
    samples: list[bytes] = []
    reported: set[str] = set()
    if watch is not None:
        core.site_nonce = watch.nonce
    if core.ready():
        put(core.state())
    else:
        p.unsent += 1
    clock.start()
    k = 0
    while not stop.set and (n_ticks is None or k < n_ticks):
        clock.wait()
        samples.clear()
        s = sub.try_recv()
        while s is not None:
            samples.append(s.payload.to_bytes())
            s = sub.try_recv()
        if watch is not None:  # one attribute read: the site's newest run
            core.site_nonce = watch.nonce
        data = core.tick(samples)
        if core.ready():
            put(data)
        else:
            p.unsent += 1
        k += 1
        if len(core.first_refusal) > len(reported):  # a new reason: say it once
            for reason, line in core.first_refusal.items():
                if reason not in reported:
                    reported.add(reason)
                    print(f"{PROG}: refused a command ({reason}): {line}", file=sys.stderr)


def _summary(p: _Plant, stop: StopFlag, wall: float, cpu: float, fault: str | None
             ) -> dict[str, Any]:
    core = p.core
    st = core.dec.stats.as_dict()
    return {"prog": PROG, "side": core.side, "session": core.session, "arm": core.sim.name,
            "rate_hz": 1.0 / core.sim.dt_s, "integrator": "RK4",
            "gravity_compensated": core.sim.gravity_compensated, "wall_s": wall,
            "cpu_percent": cpu, **p.clock.summary(), "states_sent": core.seq + 1 - p.unsent,
            "states_unsent": p.unsent,
            "commands_accepted": st["accepted"], "commands_rejected": st["rejected"],
            "commands_rejected_by_reason": st["rejected_by_reason"],
            "site_restarts": st["peer_restarts"], **core.age_summary(), "holds": core.holds,
            "status": core.status, "final_q": core.sim.q.tolist(),
            "authenticated": core.auth is not None, "sched_fifo": p.sched_fifo,
            "stop_signal": stop.signal, "fault": fault}


def _run(args: argparse.Namespace, stop: StopFlag) -> int:
    from teleopnet import transport
    from teleopnet.rt_clock import try_sched_fifo

    p = _build(args)
    os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)  # read when the first session opens
    if args.sched_fifo:  # Zenoh's threads, made with the session, inherit it: one below the
        try_sched_fifo(max(1, args.fifo_priority - 1))  # loop's, as the sites' helper threads
    zs = transport.open_session(transport.zenoh_config(args.listen, args.connect,
                                                       args.zenoh_config))
    pub = sub = watch = None
    fault: str | None = None
    wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
    try:
        import zenoh

        session, side = p.core.session, p.core.side
        pub = zs.declare_publisher(transport.plant_state_key(session, side),
                                   **transport.CONTROL_QOS)
        sub = zs.declare_subscriber(transport.plant_command_key(session, side),
                                    zenoh.handlers.RingChannel(64))
        if p.core.auth is not None:  # the states are signed over the site's nonce
            watch = transport.NonceWatch(zs, session, side)
        if args.sched_fifo:
            note = try_sched_fifo(args.fifo_priority)
            p.sched_fifo = note is None
            if note:
                print(f"{PROG}: warning: {note}", file=sys.stderr)
        print(f"READY plant {side} {session}", flush=True)
        wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
        _loop(p, sub, pub.put, stop, watch)
    except TeleopError as e:
        fault = str(e)
    finally:
        wall = max(time.monotonic() - wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
        if watch is not None:
            watch.close()
        transport.close_quietly(sub, pub, zs)
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    if fault:
        print(f"{PROG}: error: {fault}", file=sys.stderr)
    if not emit_summary(PROG, _summary(p, stop, wall, cpu, fault), args.summary_json):
        return 1
    return 1 if fault else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``teleop-plant``; returns the exit status."""
    return run_main(PROG, build_parser(), _run, argv)


if __name__ == "__main__":
    raise SystemExit(main())

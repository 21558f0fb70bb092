"""The real-time loop shared by ``teleop-local`` and ``teleop-remote``.

A site process builds its :class:`~teleopnet.site.Site` from a scenario and flags (the same
objects the lockstep simulator runs), opens a Zenoh session, declares its control publisher and
ring-buffered subscriber (:class:`~teleopnet.transport.SiteLink`), prints ``READY <side>
<session>`` on stdout, and ticks on the absolute schedule of :class:`~teleopnet.rt_clock.RtClock`:

1. ``t = clock.wait()``: sleep to the tick's deadline; ``t`` is the site's clock ``f(t)``
   (seconds since its first deadline, see ``rt_clock`` for the stall rule);
2. *receive*: drain the ring with ``try_recv`` (never blocks), decode and validate every sample
   (``wire.Decoder``; a rejected packet is counted by reason and dropped, the first of each reason
   is reported once on stderr);
3. ``site.tick(t, arrived, send)``: receive → control → *send*: encode and publish the packet as
   soon as the law has computed it → actuate → integrate one period (publishing before the
   integration keeps its ~50 µs out of the one-way latency; the packet is the same);
4. after the put, the tick's bookkeeping (telemetry tap, operator snapshot, the decimated log)
   and the peer's liveliness events: a token gone for the monitor's grace (the peer process is
   gone) puts the site in safe hold from the next tick.

Each tick also reads one attribute of the :class:`~teleopnet.transport.SideGuard` (below,
set from a Zenoh callback) right after the wake-up.

One site per side per session: before it declares its liveliness token
(``teleop/<session>/<side>/alive/<host>/<start-ns>/<pid>/<zid>``) a site waits for the Zenoh
peer mesh to settle and queries the tokens of its own side; where another ``teleop-<side>`` is
live on the session it exits with status 3 and one line naming that one's host, pid and start
time. Of two that started at the same moment (both passed the check), the newer start keeps the
session (the peer already follows the newest epoch, ``transport.keeps_session``): the other one
stops at once (no more packets), says so on stderr, prints its summary and exits with status 3.

Nothing else runs in the loop but a few float operations and, every ``log_every`` ticks, one row
of the decimated log. SIGINT/SIGTERM set a flag the loop checks every tick; the process then
undeclares its entities, closes the Zenoh session, writes ``--log PATH.npz`` (decimated state,
Ṫ estimate, channel-port energy, and every accepted packet's ``seq, t_send, t_recv``) and prints
one JSON summary line on stdout (also written to ``--summary-json PATH``). Exit status: 0 when
stopped or at the end of ``--duration``, 1 on a fault (the arm diverged, the session failed),
2 on a bad flag, scenario or endpoint (one line on stderr), 3 when another site of this side
holds the session (:data:`EXIT_SESSION_TAKEN`: refused at start, or displaced at run time).
"""

from __future__ import annotations

import argparse
import gc
import json
import resource
import sys
import time
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from teleopnet.argtypes import (
    OneLineParser,
    finite_float,
    rate_hz,
    run_seconds,
    telemetry_hz,
    wait_seconds,
)
from teleopnet.errors import ConfigError, TeleopError, WireError
from teleopnet.plant.flags import add_plant_arguments
from teleopnet.process import StopFlag, add_safety_arguments, add_zenoh_arguments, emit_summary
from teleopnet.rt_site import build_site

SIDES = ("local", "remote")
DIVERGED_SPEED_RAD_S = 100.0  # as the lockstep simulator
RX_LOG_MAX = 1 << 21  # accepted packets kept in the log (~35 min at 1 kHz)
EXIT_SESSION_TAKEN = 3  # another site of this side holds the session (module doc)


# -- command line ---------------------------------------------------------------------------

def build_parser(side: str) -> OneLineParser:
    peer = "remote" if side == "local" else "local"
    p = OneLineParser(
        prog=f"teleop-{side}",
        description=f"The {side} site of a bilateral teleoperator: its arm and its half of the "
                    "control law at a fixed rate, exchanging packets with the "
                    f"{peer} site over Zenoh (through teleop-netem, or --direct).",
    )
    p.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or path to a .toml file (default: push-release)")
    p.add_argument("--controller", help="control law (see `teleop controllers`)")
    p.add_argument("--arm", help=f"the {side} arm: planar2, sample6 or a .urdf path")
    add_zenoh_arguments(p)
    p.add_argument("--direct", action="store_true",
                   help=f"no proxy: subscribe to the {peer} site's output directly")
    p.add_argument("--duration", type=run_seconds, metavar="S",
                   help="run this many seconds, then exit (default: until SIGINT/SIGTERM)")
    p.add_argument("--rate-hz", type=rate_hz, help="control rate (default: the scenario's)")
    p.add_argument("--phase-offset-s", type=finite_float, metavar="S",
                   help="tick phase on the monotonic clock's period grid (default: "
                        + ("0" if side == "local" else "half a period") + ")")
    p.add_argument("--sched-fifo", action="store_true",
                   help="run the loop thread under SCHED_FIFO (needs root or CAP_SYS_NICE)")
    p.add_argument("--fifo-priority", type=int, default=50, help=argparse.SUPPRESS)
    p.add_argument("--wait-peer", type=wait_seconds, default=0.0, metavar="S",
                   help="before the first tick, wait up to S seconds for a subscriber of this "
                        "site's output (the proxy or the peer); READY is printed after it")
    p.add_argument("--log", metavar="PATH.npz",
                   help="write a decimated log of the run on exit (for `teleop demo`)")
    p.add_argument("--log-every", type=int, default=10, metavar="TICKS",
                   help="decimation of --log (default: 10, i.e. 100 Hz at 1 kHz)")
    p.add_argument("--summary-json", metavar="PATH", help="also write the exit summary there")
    p.add_argument("--record", metavar="PATH.mcap",
                   help="record every tick (and the telemetry) to an MCAP file (teleop report "
                        "reads it; Foxglove opens it)")
    p.add_argument("--telemetry-hz", type=telemetry_hz, default=40.0, metavar="HZ",
                   help="decimated telemetry on teleop/<session>/<side>/telemetry for teleop "
                        "dash (default: 40; 0: off)")
    add_safety_arguments(p)
    add_plant_arguments(p)
    return p


class Recorder:
    """The decimated log: preallocated rows, grown (rarely) by doubling."""

    def __init__(self, n: int, rows: int) -> None:
        rows = max(16, rows)
        self.n = n
        self.i = 0
        self.t = np.zeros(rows)
        self.q = np.zeros((rows, n))
        self.dq = np.zeros((rows, n))
        self.tau = np.zeros((rows, n))
        self.tau_ext = np.zeros((rows, n))
        self.tdot = np.zeros(rows)
        self.gamma = np.zeros(rows)
        self.E_port = np.zeros(rows)
        self.peer_t = np.full(rows, np.nan)
        self.rx_seq = array("q")
        self.rx_t_send = array("d")
        self.rx_t_recv = array("d")

    def _grow(self) -> None:
        for name in ("t", "q", "dq", "tau", "tau_ext", "tdot", "gamma", "E_port", "peer_t"):
            a = getattr(self, name)
            b = np.zeros((2 * a.shape[0], *a.shape[1:]))
            b[: a.shape[0]] = a
            setattr(self, name, b)

    def row(self, t: float, site: Any) -> None:
        if self.i == self.t.shape[0]:
            self._grow()
        i = self.i
        self.t[i] = t
        self.q[i] = site.q
        self.dq[i] = site.dq
        self.tau[i] = site.tau
        self.tau_ext[i] = site.tau_ext
        est = site.estimator
        self.tdot[i] = est.tdot()
        self.gamma[i] = est.gamma()
        self.E_port[i] = site.E_port_J
        if site.newest is not None:
            self.peer_t[i] = site.newest.t_send_s
        self.i = i + 1

    def save(self, path: str, meta: dict[str, Any]) -> None:
        k = self.i
        np.savez(
            path, meta=np.array(json.dumps(meta)), t=self.t[:k], q=self.q[:k], dq=self.dq[:k],
            tau=self.tau[:k], tau_ext=self.tau_ext[:k], tdot=self.tdot[:k],
            gamma=self.gamma[:k], E_port=self.E_port[:k], peer_t=self.peer_t[:k],
            rx_seq=np.array(self.rx_seq, dtype=np.int64),
            rx_t_send=np.array(self.rx_t_send, dtype=np.float64),
            rx_t_recv=np.array(self.rx_t_recv, dtype=np.float64),
        )


class _StoppedBeforeStart(Exception):
    """SIGINT/SIGTERM while waiting for the peer (``--wait-peer``): exit without starting."""


def _make_tap(side: str, session_name: str, zs: Any, site: Any, law: Any, sc: Any, clock: Any,
              dec: Any, record_path: Path | None, telemetry_hz: float) -> Any:
    """The loop's telemetry/recording hook (``teleopnet.telemetry.LoopTap``), or None."""
    if record_path is None and telemetry_hz <= 0:
        return None
    from teleopnet import lockstep
    from teleopnet.recording.writer import McapRecorder
    from teleopnet.telemetry import LoopTap, SiteTelemetry

    # the background threads must not hold the interpreter lock for the default 5 ms when
    # the loop wakes up: switch every 100 µs
    sys.setswitchinterval(1e-4)
    tel = (SiteTelemetry(zs, session_name, side, law, site.gains, lockstep.delay_bounds(sc),
                         hz=telemetry_hz) if telemetry_hz > 0 else None)
    rec = (McapRecorder(record_path, label=f"teleop-{side}", loop_clock=clock)
           if record_path is not None else None)
    return LoopTap(site, clock, dec, recorder=rec, telemetry=tel,
                   telemetry_hz=telemetry_hz or 40.0)


def _make_operator_link(prog: str, session_name: str, zs: Any, site: Any, auth: Any,
                        clock: Any, nonce: bytes | None) -> Any:
    """The set-point subscriber and feedback thread (``teleopnet.operator.link``) when the
    local site's hand is the operator (``[human] profile = "operator"``), else None."""
    from teleopnet.operator.hand import OperatorHand
    from teleopnet.operator.link import OperatorLink

    if not isinstance(site.human, OperatorHand):
        return None
    sys.setswitchinterval(1e-4)  # as for the telemetry thread
    link = OperatorLink(zs, session_name, site, site.human, auth=auth, prog=prog, clock=clock,
                        nonce=nonce)
    link.start()
    return link


def safety_summary(site: Any) -> dict[str, Any] | None:
    sm = site.safety
    if sm is None:
        return None
    return {"state": sm.state, "reason": sm.reason, "holds": sm.holds,
            "watchdog_timeout_s": sm.timeout_s, "clipped_ticks": sm.clipped_ticks,
            "nonfinite": sm.nonfinite}


def _knows_nonce(alive: Any, nonce: bytes | None) -> bool:
    """Signed packets: whether the peer's receiver nonce is known (else they are refused)."""
    from teleopnet.auth import NO_NONCE

    return nonce is None or alive.peer_nonce != NO_NONCE


def _matched(pub: Any) -> bool:
    ms = pub.matching_status
    return bool(getattr(ms, "matching", ms))


def run(side: str, argv: Sequence[str] | None = None) -> int:
    """Entry point of ``teleop-<side>``; returns the exit status."""
    prog = f"teleop-{side}"
    args = build_parser(side).parse_args(argv)
    stop = StopFlag()
    stop.install()
    try:
        return _run(side, args, stop)
    except TeleopError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2


@dataclass
class _SiteRun:
    """What one site process runs, built from its flags before any Zenoh entity exists (a bad
    flag, scenario or key is one line before anything starts)."""

    prog: str
    side: str
    peer: str
    session_name: str
    auth: Any  # teleopnet.auth.Authenticator with --key-file, else None
    nonce: bytes | None  # this run's receiver nonce (signed runs): the peer signs over it
    sc: Any  # the scenario
    law: Any
    site: Any  # teleopnet.site.Site
    clock: Any  # teleopnet.rt_clock.RtClock
    cfg: Any  # the Zenoh configuration
    dec: Any  # teleopnet.wire.Decoder of the peer's packets
    rec: Recorder  # the decimated log (--log)
    logging: bool
    log_every: int
    n_ticks: int | None  # --duration in ticks (the site's own clock: one tick per period)
    #: --duration in the site's time, s, with an external plant: its ticks follow the plant's
    #: states (one per newest state), so a link that bunches them makes fewer ticks than periods
    end_s: float | None
    record_path: Path | None
    timer_slack: bool
    busy: Any  # teleopnet.rt_clock.Histogram, per tick: wake → packet published (µs)


@dataclass
class _Entities:
    """The Zenoh session and what the site declares on it, and its background threads: each
    None until made, closed by :meth:`close` whatever was made."""

    zs: Any
    me: Any  # transport.SiteId of this process
    guard: Any = None  # transport.SideGuard: one site per side
    link: Any = None  # transport.SiteLink: the control publisher and ring-buffered subscriber
    alive: Any = None  # transport.Liveliness: this site's token, the peer's watched
    tap: Any = None  # teleopnet.telemetry.LoopTap (telemetry, --record)
    oplink: Any = None  # the operator's set-points and feedback (local site, operator hand)
    plant: Any = None  # teleopnet.plant.external.PlantLink (--plant external)
    fifo_note: str | None = None  # why SCHED_FIFO was not applied
    wait_note: str | None = None  # --wait-peer ran out
    wall0: float = field(default_factory=time.monotonic)  # reset when the loop starts
    ru0: Any = field(default_factory=lambda: resource.getrusage(resource.RUSAGE_SELF))

    def close(self) -> None:
        from teleopnet import transport

        if self.tap is not None:
            self.tap.stop()
        if self.oplink is not None:
            self.oplink.close()
        if self.alive is not None:
            self.alive.close()
        if self.guard is not None:
            self.guard.close()
        if self.link is not None:
            self.link.close()
        if self.plant is not None:
            self.plant.close()
        transport.close_quietly(self.zs)


@dataclass
class _LoopEnd:
    """How the loop ended: the ticks it ran (each published its packet), a fault, or the
    line saying another site of this side displaced this one."""

    sent: int = 0
    fault: str | None = None
    displaced: str | None = None


def _run(side: str, args: argparse.Namespace, stop: StopFlag) -> int:
    from teleopnet import transport
    from teleopnet.wire import PROCESS_EPOCH

    r = _build(side, args)
    zs = transport.open_session(r.cfg)
    ents = _Entities(zs, transport.SiteId.this_process(zs, PROCESS_EPOCH))  # start = epoch
    conflict: str | None = None  # refused at start: another site of this side is live
    fault: str | None = None
    end = _LoopEnd()
    try:
        _declare(r, args, ents, stop)
        end = _loop(r, ents, stop)
    except transport.SiteConflict as e:
        conflict = str(e)
    except TeleopError as e:
        fault = str(e)
    except _StoppedBeforeStart:
        pass
    finally:
        wall = max(time.monotonic() - ents.wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
        ents.close()
    if conflict:  # refused at start: nothing ran, no summary
        print(f"{r.prog}: error: {conflict}", file=sys.stderr)
        return EXIT_SESSION_TAKEN
    fault = end.displaced or end.fault or fault
    ru0 = ents.ru0
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    if fault:
        print(f"{r.prog}: error: {fault}", file=sys.stderr)
    summary = _summary(r, args, ents, stop, end, fault, wall, cpu)
    return _write_outputs(r, args, ents, summary, end, fault)


def _build(side: str, args: argparse.Namespace) -> _SiteRun:
    """The site, its clock, decoder and log from the flags; nothing is declared yet."""
    from teleopnet import transport
    from teleopnet.auth import Authenticator, key_file_warning, new_nonce
    from teleopnet.rt_clock import Histogram, RtClock, set_timer_slack
    from teleopnet.wire import Decoder

    prog = f"teleop-{side}"
    peer = transport.peer_of(side)
    session_name = transport.check_session_name(args.session)
    if args.log_every < 1:
        raise ConfigError(f"--log-every {args.log_every}: must be >= 1")
    auth = Authenticator.from_file(args.key_file) if args.key_file else None
    nonce = new_nonce() if auth is not None else None  # this run's: the peer signs over it
    if args.key_file and (kw := key_file_warning(args.key_file)):
        print(f"{prog}: warning: {kw}", file=sys.stderr)
    sc, law, site = build_site(side, args.scenario, args.controller, args.arm, args.rate_hz,
                               tdpa=args.tdpa, wave_loss=args.wave_loss)
    dt = sc.dt_s
    phase = args.phase_offset_s if args.phase_offset_s is not None else (
        0.0 if side == "local" else dt / 2)
    clock: Any = RtClock(sc.rate_hz, phase_offset_s=phase)
    if args.plant == "external":  # the plant's states drive the ticks (teleopnet.plant)
        from teleopnet.plant.external import external_site

        clock = external_site(site, session_name, side, auth, args, nonce)
    cfg = transport.zenoh_config(args.listen, args.connect, args.zenoh_config)
    n_ticks = round(args.duration * sc.rate_hz) if args.duration else None
    end_s = None
    if args.plant == "external" and args.duration:
        n_ticks, end_s = None, args.duration - 0.5 * dt  # the tick at t covers [t, t + dt)
    dec = Decoder(session=session_name, expect_side=peer, fields=site.receives, n=site.n,
                  auth=auth, nonce=nonce, min_interval_s=0.95 * dt)
    logging = args.log is not None
    prealloc = min(round((args.duration or 60) * sc.rate_hz), 600 * round(sc.rate_hz))  # grows
    rec = Recorder(site.n, (prealloc // args.log_every) + 2 if logging else 16)
    timer_slack = set_timer_slack(1)
    record_path = None
    if args.record:
        from teleopnet.recording.writer import check_record_path

        record_path = check_record_path(args.record)
    return _SiteRun(prog, side, peer, session_name, auth, nonce, sc, law, site, clock, cfg, dec,
                    rec, logging, args.log_every, n_ticks, end_s, record_path, timer_slack,
                    Histogram())


def _declare(r: _SiteRun, args: argparse.Namespace, ents: _Entities, stop: StopFlag) -> None:
    """One site per side checked, then the link, the liveliness token, the telemetry and the
    operator link declared; ``READY`` printed. Raises :class:`_StoppedBeforeStart` on a stop
    signal meanwhile, ``transport.SiteConflict`` when another site of this side is live."""
    from teleopnet import transport
    from teleopnet.rt_clock import try_sched_fifo
    from teleopnet.wire import PROCESS_EPOCH

    prog, side, peer, session_name, zs = r.prog, r.side, r.peer, r.session_name, ents.zs
    # one site per side: check before declaring any token of ours (the nonce token too: a
    # newer nonce would make the peer sign over it, i.e. cut the running site off). The
    # check's point is the session's open plus the mesh's settling (SideGuard.wait_mesh):
    # zenoh.open returns once the --connect endpoints are connected, but another site of
    # this side is reached through gossip a few ms later and a peer does not forward
    # another peer's tokens, so a query right after open would miss it. Not after
    # --wait-peer's wait: the peer waits for our nonce token, which must come after this.
    ents.guard = guard = transport.SideGuard(zs, session_name, side, ents.me)
    guard.check_start(lambda: stop.set)
    if stop.set:
        raise _StoppedBeforeStart
    ents.link = link = transport.SiteLink(zs, session_name, side, direct=args.direct)
    assert link.pub is not None and link.sub is not None
    ents.alive = transport.Liveliness(zs, session_name, side, watch=peer, nonce=r.nonce,
                                      epoch=PROCESS_EPOCH, site=ents.me)
    if args.plant == "external":
        from teleopnet.plant.external import attach

        ents.plant = attach(zs, session_name, side, r.clock, r.site.arm)
    guard.arm()  # from now on a newer site of this side displaces this one
    if args.wait_peer > 0:
        _wait_for_peer(r, args.wait_peer, ents, stop)
    if args.sched_fifo:  # the telemetry (and recorder) threads created next inherit
        # FIFO one below the loop: a normal-priority Python thread preempted by other
        # processes while it holds the GIL would stall the loop (measured: p99 jitter)
        try_sched_fifo(max(1, args.fifo_priority - 1))
    ents.tap = _make_tap(side, session_name, zs, r.site, r.law, r.sc, r.clock, r.dec,
                         r.record_path, args.telemetry_hz)
    ents.oplink = _make_operator_link(prog, session_name, zs, r.site, r.auth, r.clock, r.nonce)
    if args.sched_fifo:
        ents.fifo_note = try_sched_fifo(args.fifo_priority)
        if ents.fifo_note:
            print(f"{prog}: warning: {ents.fifo_note}", file=sys.stderr)
    if stop.set:  # a signal while waiting for the peer: stop without starting
        raise _StoppedBeforeStart
    if not _matched(link.pub) and not ents.wait_note:  # nobody receives our packets: say it once
        print(f"{prog}: waiting for the {peer} (no subscriber of {link.pub_key} yet); "
              f"the arms stay uncoupled until its first packet arrives", file=sys.stderr)
    if r.site.waves and r.sc.wave_loss_source == "real-time default":  # not the simulator's
        print(f"{prog}: wave_loss {r.site.policy.wave_loss} (the real-time sites' default; "
              "the scenario does not set [site] wave_loss; --wave-loss chooses)",
              file=sys.stderr)
    print(f"READY {side} {session_name}", flush=True)
    ents.wall0 = time.monotonic()
    ents.ru0 = resource.getrusage(resource.RUSAGE_SELF)


def _wait_for_peer(r: _SiteRun, wait_s: float, ents: _Entities, stop: StopFlag) -> None:
    """``--wait-peer``: up to ``wait_s`` for a subscriber of this site's output (and, signed,
    the peer's nonce); running out is a warning (``wait_note``), not an error."""
    pub, link = ents.link.pub, ents.link
    t_end = time.monotonic() + wait_s
    if not _matched(pub):
        print(f"{r.prog}: waiting up to {wait_s:g} s for the {r.peer} (a subscriber "
              f"of {link.pub_key})", file=sys.stderr, flush=True)
    while not (_matched(pub) and _knows_nonce(ents.alive, r.nonce)) \
            and time.monotonic() < t_end and not stop.set:
        time.sleep(0.01)
    if not _matched(pub) and not stop.set:  # (stopped while waiting: no READY, below)
        ents.wait_note = (f"no subscriber of {link.pub_key} after {wait_s:g} s; "
                          "starting anyway")
        print(f"{r.prog}: warning: {ents.wait_note}", file=sys.stderr)


def _run_meta(r: _SiteRun) -> dict[str, Any]:
    """The recording's ``run`` metadata (``teleopnet.recording.writer``)."""
    sc, law, site = r.sc, r.law, r.site
    return {"side": r.side, "session": r.session_name, "controller": law.name,
            "scenario": sc.name, "rate_hz": sc.rate_hz, "dt_s": sc.dt_s, "n": site.n,
            "arm": sc.arm_local if r.side == "local" else sc.arm_remote,
            "has_channel_energy": law.has_channel_energy(),
            "beta_r": law.beta_r(site.gains), "sends": list(site.sends)}


def _sender(r: _SiteRun, ents: _Entities) -> Callable[[Any], None]:
    """``send(out)``, which ``Site.tick`` calls as soon as the law has computed the packet:
    encode, sign (``--key-file``), publish, and time the tick's wake → published."""
    from teleopnet.wire import PROCESS_EPOCH, encode

    session_name, side, clock = r.session_name, r.side, r.clock
    put = ents.link.pub.put
    sign = r.auth.sign if r.auth is not None else None
    live = ents.alive  # peer_nonce: kept current by a Zenoh callback (the peer's newest run)
    busy_add, mono_ns = r.busy.add, time.monotonic_ns

    def send(out: Any) -> None:
        data = encode(out, session_name, side)
        put(data if sign is None else sign(data, PROCESS_EPOCH, out.seq, live.peer_nonce))
        busy_add(mono_ns() - clock.wake_ns)  # wake → published: the sender's share of
        # the one-way latency

    return send


def _displaced(r: _SiteRun, guard: Any, t: float) -> str:
    """The line of a site displaced by a newer one of its side (module doc)."""
    return (f"displaced at t={t:.3f} s: another {r.side} site is on session "
            f"{r.session_name!r}, {guard.displaced_by.describe()}; the newer start keeps the "
            f"session (the {r.peer} follows the newest run): stopping")


def _peer_restarted(r: _SiteRun, t: float) -> None:
    """(a new epoch in the peer's packets) Safe hold, then resume through the ramp."""
    r.site.reset_peer(t, f"the {r.peer} restarted")
    if r.site.peer_resets <= 5:
        print(f"{r.prog}: the {r.peer} restarted (t={t:.3f} s): safe hold, "
              "resuming through the ramp", file=sys.stderr)


def _peer_gone(r: _SiteRun, t: float) -> None:
    """(the peer's liveliness token dropped for the monitor's grace) Safe hold from the next
    tick: the peer's process is gone."""
    gone = f"the {r.peer} process is gone (its liveliness token was dropped)"
    r.site.reset_peer(t, gone)
    if r.site.peer_resets <= 5:  # a rare event: one line (the first few)
        print(f"{r.prog}: safe hold at t={t:.3f} s: {gone}", file=sys.stderr)


class _TickHooks(NamedTuple):
    """What the loop calls each tick besides the clock and the decoder, bound once before
    the first tick (``None``: that part is off in this run)."""

    tick: Callable[..., Any]  # Site.tick (behind the plant's state with --plant external)
    send: Callable[[Any], None]  # encode, sign, publish (:func:`_sender`)
    after_tick: Callable[[float], Any] | None  # the telemetry tap / recorder, after the put
    op_poll: Callable[[float], Any] | None  # the operator's newest set-point, for the hand
    op_after: Callable[[float], Any] | None  # the operator feedback's snapshot
    peer_gone: Callable[[float], bool]  # the peer's liveliness token gone for the grace
    side_guard: Any  # transport.SideGuard: displaced_by, set once by a Zenoh callback


def _tick_hooks(r: _SiteRun, ents: _Entities) -> _TickHooks:
    """The loop's per-tick callables, bound here so that the tick itself looks up nothing
    (the plant wraps ``Site.tick`` here, before the clock starts)."""
    site, tap, oplink = r.site, ents.tap, ents.oplink
    tick = site.tick
    if ents.plant is not None:  # the plant's state in front of each tick
        from teleopnet.plant.external import plant_tick

        tick = plant_tick(site, r.clock, site.arm, tick)
    assert ents.guard is not None
    return _TickHooks(tick, _sender(r, ents),
                      tap.after_tick if tap is not None else None,
                      oplink.poll if oplink is not None else None,
                      oplink.after_tick if oplink is not None else None,
                      ents.alive.poll_gone, ents.guard)


def _start_ticking(r: _SiteRun, ents: _Entities) -> None:
    """Right before the first tick: freeze what was built out of the cyclic collector's
    reach, start the clock's grid, then the telemetry tap / recorder (its run metadata)."""
    # everything built so far (Pinocchio models, Zenoh entities, the modules: ~30 000
    # objects) leaves the cyclic collector's generations: a full collection, which the
    # telemetry's or the recorder's allocations can trigger, then costs µs, not ~35 ms
    gc.freeze()
    r.clock.start()
    if ents.tap is not None:
        ents.tap.start(_run_meta(r))


def _diverged(t: float) -> str:
    """The fault of an arm whose joint speed left :data:`DIVERGED_SPEED_RAD_S` at ``t``."""
    return f"diverged at t={t:.3f} s: joint speed exceeds {DIVERGED_SPEED_RAD_S:g} rad/s; stopping"


def _rejected_once(prog: str, dec: Any, e: WireError) -> None:
    """A rejected packet: its reason's first one is reported on stderr (all are counted)."""
    if dec.stats.rejected_by_reason[e.reason] == 1:
        print(f"{prog}: rejected a packet ({e.reason}): {e}", file=sys.stderr)


def _loop(r: _SiteRun, ents: _Entities, stop: StopFlag) -> _LoopEnd:
    """The 1 kHz loop (module doc, steps 1–4) until a stop, the duration, a fault or a
    displacement. Keep it lean: every name the tick uses is a local bound here, once."""
    prog, site, clock, dec, rec = r.prog, r.site, r.clock, r.dec, r.rec
    logging, n_ticks, end_s, every = r.logging, r.n_ticks, r.end_s, r.log_every
    tick, send, after_tick, op_poll, op_after, peer_gone, side_guard = _tick_hooks(r, ents)
    sent = k = 0
    fault: str | None = None
    displaced: str | None = None
    arrived: list[Any] = []
    try_recv, decode, vmax2 = ents.link.sub.try_recv, dec.decode, DIVERGED_SPEED_RAD_S**2
    rx_log = rec.rx_seq
    rx_seq, rx_ts, rx_tr = rec.rx_seq.append, rec.rx_t_send.append, rec.rx_t_recv.append
    _start_ticking(r, ents)
    try:
        while not stop.set:
            t = clock.wait()
            if side_guard.displaced_by is not None:  # (one attribute read) another site of
                # this side keeps the session: stop commanding before this tick's packet
                displaced = _displaced(r, side_guard, t)
                break
            arrived.clear()
            s = try_recv()
            while s is not None:
                try:
                    pkt = decode(s.payload.to_bytes(), t)
                except WireError as e:
                    _rejected_once(prog, dec, e)  # (a rejection only)
                else:
                    if dec.new_epoch:  # the peer restarted: drop its previous run's packets
                        arrived.clear()
                        _peer_restarted(r, t)
                    arrived.append(pkt)
                    if logging and len(rx_log) < RX_LOG_MAX:
                        rx_seq(pkt.seq)
                        rx_ts(pkt.t_send_s)
                        rx_tr(t)
                s = try_recv()
            if op_poll is not None:  # the operator's newest set-point, for the hand
                op_poll(t)
            tick(t, arrived, send)  # publishes from inside, before integrating the arm
            sent += 1
            if after_tick is not None:  # after the put
                after_tick(t)
            if op_after is not None:  # the feedback thread's snapshot
                op_after(t)
            if logging and k % every == 0:
                rec.row(t, site)
            k += 1
            # after the put (its ~10 µs out of the one-way latency): the peer's liveliness token
            if peer_gone(t):  # gone for the monitor's grace: its process is gone; next tick holds
                _peer_gone(r, t)
            dq = site.dq
            if not float(dq.dot(dq)) < vmax2:
                fault = _diverged(t)
                break
            if n_ticks is not None and k >= n_ticks:
                break
            if end_s is not None and t >= end_s:
                break
    except TeleopError as e:
        fault = str(e)
    return _LoopEnd(sent, fault, displaced)


def _summary(r: _SiteRun, args: argparse.Namespace, ents: _Entities, stop: StopFlag,
             end: _LoopEnd, fault: str | None, wall: float, cpu: float) -> dict[str, Any]:
    """The exit summary (one JSON line on stdout, ``--summary-json``); warns once on stderr
    when the site never coupled."""
    site, sc, clock, dec, auth = r.site, r.sc, r.clock, r.dec, r.auth
    alive, guard = ents.alive, ents.guard
    dt = sc.dt_s
    summary: dict[str, Any] = {
        "side": r.side,
        "session": r.session_name,
        "controller": r.law.name,
        "scenario": sc.name,
        "rate_hz": sc.rate_hz,
        "direct": bool(args.direct),
        "wall_s": wall,
        "cpu_percent": cpu,
        **clock.summary(),
        **{f"tick_busy_{k}": v for k, v in r.busy.summary().items()},
        # the arm's time: the ticks run (a stall freezes the in-process arm, RtClock), or with
        # an external plant, which moves on its own, the grid points run or passed
        "sim_s": (clock.ticks + (clock.skipped_ticks if args.plant == "external" else 0)) * dt,
        "sent": end.sent,
        "seq_next": site.seq,  # the packets sent were numbered 0 .. seq_next − 1 (one per tick run)
        "received": dec.stats.accepted,
        "rejected": dec.stats.rejected,
        "rejected_by_reason": dict(dec.stats.rejected_by_reason),
        "rx_seq": dec.seq_summary(),  # the peer's first/newest seq received, missing (wire.py)
        "ignored_old": site.ignored_old,
        "waves_lost_ticks": site.waves_lost_ticks,
        "waves_scaled_ticks": site.waves_scaled_ticks,
        "wave_loss": site.policy.wave_loss,
        "wave_loss_source": sc.wave_loss_source,  # scenario, flag or real-time default
        "authenticated": auth is not None,
        "peer_restarts": dec.stats.restarts,
        "peer_resets": site.peer_resets,
        "peer_alive": alive.peer_alive if alive is not None else None,
        "peer_token_events": ({"put": alive.puts, "delete": alive.deletes}
                              if alive is not None else None),
        "peer_nonces_seen": alive.peer_nonces_seen if alive is not None and auth else None,
        "safety": safety_summary(site),
        "tdpa": ({"dissipated_J": site.tdpa.dissipated_J, "active_ticks": site.tdpa.active_ticks,
                  "observed_J": site.tdpa.observed_J()} if site.tdpa is not None else None),
        "final_q": site.q.tolist(),
        "t0_mono_ns": clock.t0_ns,
        "last_deadline_ns": clock.deadline_ns if clock.ticks else None,  # the grid's last point
        "timer_slack_1ns": r.timer_slack,
        "sched_fifo": bool(args.sched_fifo) and ents.fifo_note is None,
        "stop_signal": stop.signal,
        "fault": fault,
        "displaced_by": (guard.displaced_by.describe()
                         if end.displaced and guard is not None and guard.displaced_by else None),
    }
    if ents.oplink is not None:
        summary["operator"] = ents.oplink.summary()
    if ents.plant is not None:
        summary["plant"] = r.clock.plant_summary()
    if ents.tap is not None and ents.tap.telemetry is not None:
        summary["telemetry"] = ents.tap.telemetry.summary()
    summary["coupled"] = dec.stats.accepted > 0  # False: the peer never reached us
    wait_note = ents.wait_note
    if not summary["coupled"] and clock.ticks > 0:  # e.g. teleop-local without its remote
        reasons = ", ".join(sorted(dec.stats.rejected_by_reason))
        why = f" ({dec.stats.rejected} rejected: {reasons})" if dec.stats.rejected else ""
        never = (f"never coupled: no valid packet from the {r.peer} in {clock.ticks * dt:.1f} s"
                 f"{why}")
        print(f"{r.prog}: warning: {never}", file=sys.stderr)
        wait_note = f"{wait_note}; {never}" if wait_note else never
    if wait_note:
        summary["warning"] = wait_note
    return summary


def _write_outputs(r: _SiteRun, args: argparse.Namespace, ents: _Entities,
                   summary: dict[str, Any], end: _LoopEnd, fault: str | None) -> int:
    """``--log``, the recording's summary, the exit summary; returns the exit status."""
    if args.log is not None:
        meta = {k2: summary[k2] for k2 in ("side", "session", "controller", "scenario", "rate_hz",
                                           "t0_mono_ns", "ticks", "skipped_ticks")}
        meta.update(dt_s=r.sc.dt_s, n=r.site.n, log_every=args.log_every,
                    has_channel_energy=r.law.has_channel_energy(), sends=list(r.site.sends))
        try:
            r.rec.save(args.log, meta)
        except OSError as e:
            print(f"{r.prog}: error: cannot write --log {args.log!r}: {e.strerror or e}",
                  file=sys.stderr)
            return 1
    tap = ents.tap
    if tap is not None and tap.recorder is not None:
        summary["recorder"] = tap.finish(dict(summary))
        summary["record"] = str(r.record_path)
    if not emit_summary(r.prog, summary, args.summary_json):
        return 1
    if end.displaced:
        return EXIT_SESSION_TAKEN
    return 1 if fault else 0

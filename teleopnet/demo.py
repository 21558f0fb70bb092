"""``teleop demo``: remote, proxy and local on loopback, a progress display, and a summary.

The command checks every input first (one line before any process starts), then runs the three
processes (:mod:`teleopnet.demo_supervise`: remote listening on a Zenoh endpoint, printed so other
peers — a dashboard, a recorder, a test — can join with ``--connect``; proxy and local connected
to it) for ``--duration`` seconds (default: until Ctrl-C), stops them, and prints the summary
computed from what they wrote on exit (:mod:`teleopnet.demo_analysis`; the tables:
:mod:`teleopnet.demo_print`; ``--json``: one JSON object). While it runs, a terminal shows a status
line or the live dashboard (``teleop dash``), and ``--view`` starts the operator station.
``--plant mujoco`` runs the arm of ``--plant-side`` (default the remote's) as a ``teleop-plant``
beside them (MuJoCo, with the scenario's environment as geometry; its counts in the summary).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleopnet.demo_analysis import analyze
from teleopnet.demo_print import print_summary
from teleopnet.demo_supervise import (
    DemoOptions,
    DemoTmp,
    clean_stale_tmp,
    common_args,
    proxy_args,
    run_processes,
)
from teleopnet.errors import ConfigError, TeleopError
from teleopnet.process import Proc, add_safety_arguments, connectable, die_with_parent

__all__ = ["DemoResult", "add_parser", "cmd_demo", "run_demo", "validate"]


# -- the demo -------------------------------------------------------------------------------

@dataclass
class DemoResult:
    """A finished demo: its summary (``--json``), exit statuses, endpoint and log folder."""

    summary: dict[str, Any]
    exit_codes: dict[str, int]
    endpoint: str
    log_dir: Path
    fault: str | None = None  # a process stopped on its own during the run (exit status 1)


def _check_out_dir(path: str, flag: str) -> Path:
    """``path`` exists as a directory or can be made: else a one-line ConfigError (nothing is
    created here)."""
    from teleopnet.argtypes import check_output_dir

    return check_output_dir(path, flag)


def validate(o: DemoOptions) -> tuple[Any, Any, dict[str, Any]]:
    """Load the scenario, law and impairment specs here, so a bad value is one line before
    any process starts. Returns (scenario, law, specs by direction)."""
    from teleopnet.arm import Arm
    from teleopnet.laws import get_law
    from teleopnet.netem_cli import build_parser as proxy_parser
    from teleopnet.netem_cli import direction_specs
    from teleopnet.scenario import load_scenario
    from teleopnet.transport import check_endpoint, check_session_name

    check_session_name(o.session)
    if o.key_file:
        from teleopnet.auth import key_file_warning, load_key

        load_key(o.key_file)  # a missing or empty key: one line before anything starts
        if kw := key_file_warning(o.key_file):  # the sites warn on stderr, which we keep
            print(f"teleop demo: warning: {kw}", file=sys.stderr)
    for e in o.listen:
        check_endpoint(e, "--listen")
    for e in o.connect:
        check_endpoint(e, "--connect")
    from teleopnet.transport import zenoh_config

    zenoh_config(o.listen, o.connect, o.zenoh_config)  # a missing or unparsable file: one line
    for d, flag in ((o.log_dir, "--log-dir"), (o.record_dir, "--record")):
        if d:
            _check_out_dir(d, flag)
    sc = load_scenario(o.scenario)
    law = get_law(o.controller or sc.controller)
    if o.arm:
        Arm.load(o.arm)
    if o.rate_hz is not None:
        sc = sc.with_overrides(rate_hz=o.rate_hz)
    if o.plant is not None:
        _check_plant(o, sc)
    pargs = proxy_parser().parse_args(common_args(o) + proxy_args(o))
    specs, _, _ = direction_specs(pargs)
    return sc, law, specs


def _check_plant(o: DemoOptions, sc: Any) -> None:
    """``--plant mujoco``: MuJoCo importable and the plants' models buildable (one line)."""
    from teleopnet.arm import Arm

    try:
        from teleopnet.plant.mujoco_arm import MujocoArm
    except ImportError as e:
        raise ConfigError(f"--plant mujoco: MuJoCo is not installed ({e.name}): pip install "
                          "'teleopnet[plant]'") from None
    for side in o.plant_sides():
        arm = Arm.load(o.arm or (sc.arm_local if side == "local" else sc.arm_remote))
        MujocoArm(arm, sc.dt_s, environment=sc.environment if side == "remote" else None)


def run_demo(o: DemoOptions, on_tick: Callable[[float, list[Proc]], bool] | None = None,
             on_endpoint: Callable[[str], None] | None = None) -> DemoResult:
    """Start remote, proxy and local; run; stop; analyse. ``on_tick(elapsed_s, procs)`` is
    called ~5 times a second and returns False to stop early."""
    sc, law, specs = validate(o)
    clean_stale_tmp()  # the folders of demos killed with SIGKILL
    from teleopnet.argtypes import make_output_dir

    rec_dir = make_output_dir(o.record_dir, "--record") if o.record_dir else None
    tmp: DemoTmp | None = None
    if o.log_dir:
        log_dir = make_output_dir(o.log_dir, "--log-dir")
    else:
        tmp = DemoTmp()
        log_dir = tmp.path
    try:
        run = run_processes(o, log_dir, rec_dir, () if tmp is None else (tmp.lock_fd,),
                            on_tick, on_endpoint)
        logs = run.logs
        summary = analyze(logs["local"], logs["remote"], logs["ground_truth"],
                          {p.name: p.summary for p in run.procs}, specs,
                          law.has_channel_energy())
    finally:
        if tmp is not None:
            tmp.cleanup()
    summary.update(scenario=sc.name, controller=law.name, session=o.session,
                   endpoint=run.endpoint, exit_codes=run.codes, fault=run.fault)
    return DemoResult(summary, run.codes, run.endpoint, log_dir, run.fault)


# -- command line ---------------------------------------------------------------------------

def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop demo`` on the ``teleop`` command's subparsers."""
    from teleopnet.argtypes import nonneg_float, rate_hz, run_seconds, tcp_port

    d = subparsers.add_parser(
        "demo", help="run remote, proxy and local on loopback and print a summary",
        description="Start teleop-remote, teleop-netem and teleop-local on this host over Zenoh "
                    "(no zenohd), run, stop cleanly and print a summary.")
    d.add_argument("--scenario",
                   help="shipped scenario name or .toml path (default: push-release; with "
                        "--view: operate)")
    d.add_argument("--controller", help="control law (see `teleop controllers`)")
    d.add_argument("--arm", help="arm for both sides: planar2, sample6 or a .urdf path")
    d.add_argument("--duration", type=run_seconds, metavar="S",
                   help="seconds to run (default: until Ctrl-C)")
    d.add_argument("--session", default="demo", help="session name (default: demo)")
    d.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint the remote listens on, for other peers to join (default: a "
                        "free port on tcp/127.0.0.1)")
    d.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="also connect to this Zenoh peer or router (repeatable)")
    d.add_argument("--zenoh-config", metavar="FILE.json5", help="Zenoh configuration file for all "
                                                                "three processes")
    d.add_argument("--delay-ms", type=nonneg_float, help="override the scenario's delay (both "
                                                         "directions)")
    d.add_argument("--jitter-ms", type=nonneg_float, help="uniform jitter with --delay-ms")
    d.add_argument("--loss", type=nonneg_float, metavar="P", help="Bernoulli loss (both "
                                                                 "directions)")
    d.add_argument("--seed", type=int, help="impairment seed")
    d.add_argument("--rate-hz", type=rate_hz, help="control rate of both sites")
    d.add_argument("--sched-fifo", action="store_true",
                   help="sites', proxy's and plants' loops under SCHED_FIFO")
    d.add_argument("--log-dir", metavar="DIR", help="keep the logs and ground truth there")
    d.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    d.add_argument("--record", metavar="DIR",
                   help="record the three processes to DIR/local.mcap, remote.mcap, proxy.mcap "
                        "(see teleop report)")
    add_safety_arguments(d)  # --key-file, --tdpa, --wave-loss: passed to both sites
    d.add_argument("--plant", choices=("internal", "mujoco"), default="internal",
                   help="who runs the arms: internal (each site's own Pinocchio arm, the "
                        "default) or mujoco (a teleop-plant process beside the sites, MuJoCo "
                        "with the scenario's environment; see --plant-side)")
    d.add_argument("--plant-side", choices=("remote", "local", "both"), default="remote",
                   help="with --plant mujoco: whose arm is the plant (default: remote)")
    d.add_argument("--no-dash", action="store_true",
                   help="no live dashboard (default: teleop dash runs while the demo does, "
                        "when stdout is a terminal)")
    d.add_argument("--view", action="store_true",
                   help="also start the operator station (teleop view) and print its URL; "
                        "runs until Ctrl-C unless --duration is given")
    d.add_argument("--view-port", type=tcp_port, default=None, metavar="PORT",
                   help="port of the station's page with --view; in use: an error (default: "
                        "8080, or the next free one when 8080 is taken; 0: any free)")
    d.set_defaults(func=cmd_demo)
    return d


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo from parsed arguments; 0 if every process exited cleanly."""
    o = _options(args)
    stop = _StopSignals()
    quiet = bool(args.json)
    from rich.console import Console

    console = Console(stderr=quiet)
    terminal = not quiet and console.is_terminal
    dash = _DashChild(o.session) if (terminal and not args.no_dash
                                     and not args.view) else None  # the page has the status
    status = console.status("starting remote, proxy and local ...") \
        if terminal and dash is None else None
    view = (_ViewChild(o.session, args.scenario, args.view_port, to_stderr=quiet)
            if args.view else None)
    progress = _Progress(o, console, quiet, stop, status, dash, view)
    try:
        with status if status is not None else contextlib.nullcontext():
            res = run_demo(o, on_tick=progress.on_tick, on_endpoint=progress.on_endpoint)
    except DemoInterrupted as e:
        print(f"teleop demo: stopped by {e} while starting; nothing was run", file=sys.stderr)
        return 130
    finally:
        stop.started = True  # no DemoInterrupted from here on
        if view is not None:
            view.stop()
        if dash is not None:
            dash.stop()
    try:
        if args.json:
            print(json.dumps(res.summary), flush=True)
        else:
            print_summary(console, res.summary)
    except OSError:  # SIGHUP: the terminal is gone
        pass
    finally:
        stop.restore()
    return _exit_status(res)


def _options(args: argparse.Namespace) -> DemoOptions:
    """The demo's options from its flags (``--view``: the station's scenario, its port checked
    before anything starts)."""
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: must be >= 0")
    if args.scenario is None:  # the station's scenario is one whose hand is the operator
        args.scenario = "operate" if args.view else "push-release"
    if args.view and args.view_port is not None:  # asked for: free, or one line before we start
        from teleopnet.station.live import check_port

        check_port(VIEW_HOST, args.view_port, "--view-port")
    return DemoOptions(scenario=args.scenario, controller=args.controller, arm=args.arm,
                       duration_s=args.duration, session=args.session, listen=args.listen,
                       connect=args.connect, zenoh_config=args.zenoh_config,
                       delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss,
                       seed=args.seed, rate_hz=args.rate_hz, sched_fifo=args.sched_fifo,
                       log_dir=args.log_dir, record_dir=args.record, key_file=args.key_file,
                       tdpa=args.tdpa, wave_loss=args.wave_loss,
                       plant=None if args.plant == "internal" else args.plant,
                       plant_side=args.plant_side)


def _exit_status(res: DemoResult) -> int:
    """1 (with one line) after a fault or a process that did not exit cleanly, else 0."""
    if res.fault:
        print(f"teleop demo: error: {res.fault}", file=sys.stderr)
        return 1
    bad = {k: v for k, v in res.exit_codes.items() if v != 0}
    if bad:
        print(f"teleop demo: warning: not every process exited cleanly: {bad}", file=sys.stderr)
        return 1
    return 0


#: the address the station of ``--view`` serves its page on (teleop view's default)
VIEW_HOST = "127.0.0.1"

#: the signals that stop a demo cleanly (with its summary)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class DemoInterrupted(TeleopError):
    """A stop signal arrived while the processes were starting."""


class _StopSignals:
    """SIGINT (Ctrl-C), SIGTERM, SIGHUP: stop the processes cleanly, print the summary and
    remove the private folder; while they are still starting (``started`` False), abandon the
    start. The handlers are installed on construction; :meth:`restore` puts the old ones back."""

    def __init__(self) -> None:
        self.flag = False
        self.started = False
        self._old = {sig: signal.signal(sig, self._on_signal) for sig in STOP_SIGNALS}

    def _on_signal(self, signum: int, frame: Any) -> None:
        first = not self.flag
        self.flag = True
        if first and not self.started:
            raise DemoInterrupted(signal.Signals(signum).name)

    def restore(self) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


class _Progress:
    """What the demo shows while it runs: the endpoint line, then the live dashboard, the
    status line (a terminal) or a line when the run starts and every 5 s (not a terminal)."""

    def __init__(self, o: DemoOptions, console: Any, quiet: bool, stop: _StopSignals,
                 status: Any, dash: _DashChild | None, view: _ViewChild | None) -> None:
        self.o, self.console, self.quiet, self.stop = o, console, quiet, stop
        self.status, self.dash, self.view = status, dash, view
        self.endpoint = ""
        self.last_print = -math.inf

    def on_endpoint(self, ep: str) -> None:
        self.endpoint = ep
        if not self.quiet:
            self.console.print(f"teleop demo: remote listening on [bold]{ep}[/] — other peers "
                               f"can join with --connect {connectable(ep)} (session "
                               f"{self.o.session!r})")

    def on_tick(self, el: float, procs: list[Proc]) -> bool:
        self.stop.started = True  # from here a stop signal ends the run with its summary
        if self.stop.flag:
            return False
        if self.view is not None and self.view.popen is None:
            self.view.start(self.endpoint)
        dash = self.dash
        if dash is not None:
            if dash.popen is None:
                dash.start(self.endpoint)
            elif dash.popen.poll() is not None:  # q in the dashboard: stop the demo
                return False
            return True
        left = "" if self.o.duration_s is None else f" of {self.o.duration_s:g} s"
        text = f"running {el:5.1f} s{left} — {', '.join(p.name for p in procs)} (Ctrl-C stops)"
        if self.status is not None:
            self.status.update(text)
        elif not self.quiet and el - self.last_print >= 5.0:
            self.last_print = el
            print(text, flush=True)
        return True


class _DashChild:
    """``teleop dash`` as a child on the demo's terminal (its own process: the dashboard's
    rendering never shares an interpreter with anything else)."""

    def __init__(self, session: str) -> None:
        self.session = session
        self.popen: subprocess.Popen[bytes] | None = None

    def start(self, endpoint: str) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "teleopnet.dash", "--session", self.session, "--connect",
             connectable(endpoint)], preexec_fn=die_with_parent)

    def stop(self) -> None:
        p = self.popen
        if p is None:
            return
        for sig, timeout in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
            if p.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout)


class _ViewChild(_DashChild):
    """``teleop view`` beside the demo's processes (``--view``): it prints its URL on the
    demo's stdout; its own process, stopped with the demo."""

    def __init__(self, session: str, scenario: str, port: int | None,
                 to_stderr: bool = False) -> None:
        super().__init__(session)
        self.scenario = scenario
        self.port = port
        self.to_stderr = to_stderr  # --json: stdout carries the summary only

    def start(self, endpoint: str) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "teleopnet.station.cli", "--session", self.session,
             "--connect", connectable(endpoint), "--scenario", self.scenario,
             *([] if self.port is None else ["--port", str(self.port)]),
             "--host", VIEW_HOST], preexec_fn=die_with_parent,
            stdin=subprocess.DEVNULL, stdout=sys.stderr if self.to_stderr else None)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m teleopnet.demo``: the demo without the ``teleop`` command."""
    from teleopnet.argtypes import OneLineParser

    p = OneLineParser(prog="teleop")
    sub = p.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = p.parse_args(["demo", *(argv if argv is not None else sys.argv[1:])])
    try:
        return cmd_demo(args)
    except TeleopError as e:
        print(f"teleop demo: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

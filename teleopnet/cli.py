"""The ``teleop`` command: ``controllers``, ``scenarios``, ``sim``, ``bench``.

Every user error (bad flag value, scenario, arm, file) ends in one line on stderr naming the
problem and the fix, and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from teleopnet.argtypes import OneLineParser, nonneg_int, sim_seconds, soak_minutes
from teleopnet.errors import TeleopError


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="teleop",
        description="Passivity-based bilateral teleoperation: laws, simulator and runtime.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    c = sub.add_parser("controllers", help="list the control laws and where each comes from",
                       description="List the built-in laws, the laws installed distributions "
                                   "declare (entry point group teleopnet.laws) and any "
                                   "module:Class given, each with where it comes from.")
    c.add_argument("spec", nargs="*", metavar="MODULE:CLASS",
                   help="also load and list these laws (checks that they resolve)")
    sub.add_parser("scenarios", help="list the shipped scenarios")

    s = sub.add_parser("sim", help="run a scenario in the deterministic lockstep simulator")
    s.add_argument("--controller", help="control law (see `teleop controllers`)")
    s.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or path to a .toml file (default: push-release)")
    s.add_argument("--arm", help="arm for both sides: planar2, sample6 or a .urdf path")
    s.add_argument("--duration", type=sim_seconds, help="simulated seconds")
    s.add_argument("--seed", type=nonneg_int, help="random seed of the channel impairments")
    s.add_argument("--json", action="store_true", help="print the run's metrics as one JSON object")
    s.add_argument("--wave-loss", choices=("zero", "hold", "energy-bounded"),
                   help="what a lost scattering wave becomes (default: the scenario's [site])")
    s.add_argument("--tdpa", action="store_true",
                   help="time-domain passivity observer and controller on both sites")
    s.add_argument("--record", metavar="FILE.mcap",
                   help="record both sites' per-tick channels (as the real-time sites do; see "
                        "teleop report)")

    import importlib

    for module in PLUGINS:
        importlib.import_module(module).add_parser(sub)

    b = sub.add_parser("bench", help="benchmarks that print figures")
    b.add_argument("what", choices=["sim", "rt", "soak"],
                   help="sim: lockstep real-time factor; rt: local + proxy + remote in real "
                        "time (jitter, late ticks, CPU, added latency vs bare Zenoh, proxy "
                        "release error), normal scheduler and SCHED_FIFO; soak: a long run "
                        "with recording and the dashboard (RSS, fds, tick grid drift, counter "
                        "consistency, recording size)")
    b.add_argument("--minutes", type=soak_minutes, default=2.0, metavar="M",
                   help="soak: minutes to run (default 2)")
    b.add_argument("--duration", type=sim_seconds,
                   help="sim: simulated seconds per case (default 5); rt: seconds per run "
                        "(default 30)")
    b.add_argument("--sched", choices=["both", "normal", "fifo"], default="both",
                   help="rt: which scheduler(s) to run the sites' loops under (default: both)")
    b.add_argument("--json", action="store_true", help="sim, rt, soak: print the figures as "
                                                       "one JSON object")
    b.add_argument("--cases", metavar="LIST",
                   help="rt: the cases to run, comma-separated from rt, plant, ros2 (default: "
                        "all)")
    b.add_argument("--pairs", type=int, metavar="N",
                   help="rt: run N teleoperator pairs at once (N sessions, a proxy each, one "
                        "Zenoh network) instead of the scheduler cases")
    return p


#: modules adding subcommands: each has ``add_parser(subparsers)`` that registers its command
#: and sets ``func=handler`` (``handler(args) -> int``) with ``set_defaults``
PLUGINS: list[str] = [
    "teleopnet.demo",        # teleop demo
    "teleopnet.gain_check",  # teleop check
    "teleopnet.table1",      # teleop table1
    "teleopnet.report",      # teleop report
    "teleopnet.dash",        # teleop dash
    "teleopnet.station.cli", # teleop view
    "teleopnet.sweep.cli",   # teleop sweep
]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # `teleop demo --bogus`: the subcommand's usage, not the top-level one
        sub = _subparser(parser, args.command)
        (sub or parser).error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        handler = getattr(args, "func", None) or COMMANDS[args.command]
        return int(handler(args) or 0)
    except TeleopError as e:
        print(f"teleop: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("teleop: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `teleop sim --json | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            found = action.choices.get(name)
            return found if isinstance(found, argparse.ArgumentParser) else None
    return None


def cmd_controllers(args: argparse.Namespace) -> int:
    from teleopnet.laws.registry import available, resolve_source

    for spec in getattr(args, "spec", None) or []:
        resolve_source(spec)  # a bad one: its one-line error
    laws = available()
    width = max(len(n) for n in laws)
    ow = max(len(s.origin) for s in laws.values())
    for name, src in laws.items():
        law = src.law
        print(f"{name:<{width}}  {src.origin:<{ow}}  {law.proposition:<20}  {law.summary}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from teleopnet.scenario import load_scenario, shipped_names

    names = shipped_names()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {load_scenario(name).description}")
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    from teleopnet import lockstep
    from teleopnet.laws import get_law
    from teleopnet.scenario import load_scenario

    sc = load_scenario(args.scenario)
    if args.arm:
        sc = sc.with_overrides(arm_local=args.arm, arm_remote=args.arm)
    sc = sc.with_overrides(duration_s=args.duration, seed=args.seed)
    sc = sc.with_site_policy(tdpa=args.tdpa, wave_loss=args.wave_loss)
    law = get_law(args.controller or sc.controller)
    if args.record:
        from teleopnet.recording.writer import check_record_path

        check_record_path(args.record)
    res = lockstep.run(sc, law.name)
    if args.record:
        from teleopnet.recording.convert import record_trace

        record_trace(args.record, res, sc)
    from teleopnet.gain_check import warnings

    for line in warnings(law, res.conditions):
        print(line, file=sys.stderr)
    if res.diverged:
        print(f"warning: {law.name} on {sc.name}: {res.diverged} (run stopped)", file=sys.stderr)
    m = {**res.metrics, "energy_final": res.energy_final}
    if args.json:
        print(json.dumps(m))
    else:
        _print_summary(m)
    return 0


def _print_summary(m: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    from teleopnet.energy import SHOWN_SUM

    t = Table(title=f"{m['controller']} ({m['proposition']}) on {m['scenario']}", show_header=False)
    t.add_column("metric")
    t.add_column("value", justify="right")

    def fmt(v: Any, unit: str = "", none: str = "—") -> str:
        if v is None:
            return none
        if isinstance(v, float):
            return f"{v:.4g}{unit}"
        return str(v)

    rows = [
        ("final velocity norm (last 1 s max)", fmt(m["final_velocity_norm"], " rad/s")),
        ("final position error |q_l − q_r| (last 1 s max)", fmt(m["final_position_error"], " rad")),
        ("RMS position error", fmt(m["rms_position_error"], " rad")),
        ("max |torque|", fmt(m["max_abs_torque"], " N·m")),
        ("min channel energy E(t)", fmt(m["channel_energy_min"], " J", "n/a (no wave channel)")),
        ("max V(t) − V(0) (V₃ in, κ cancels)", fmt(m["lyapunov_increase_max"], " J")),
        (f"{SHOWN_SUM} at the end (κ, V₃ left out)",
         fmt((m.get("energy_final") or {}).get("V1_V2_E_without_kappa"), " J")),
        ("Ṫ estimate RMS error", fmt(m["tdot_rms_error"], "", "n/a (constant delay)")),
        ("gain conditions", ", ".join(f"{k}: {'ok' if v else 'VIOLATED'}"
                                      for k, v in m["gain_conditions"].items()) or "none needed"),
        ("diverged", m["diverged"] or "no"),
        ("simulated / wall", f"{m['sim_s']:.2f} s / {m['wall_s']:.2f} s "
                             f"({m['realtime_factor']:.1f}× real time)"),
    ]
    for r in rows:
        t.add_row(*r)
    Console().print(t)


def cmd_bench(args: argparse.Namespace) -> int:
    from teleopnet.bench import bench_rt, bench_sim

    if args.what == "soak":
        from teleopnet.soak import cmd_soak

        return cmd_soak(args.minutes, args.json)
    if args.what == "rt":
        modes = {"both": (False, True), "normal": (False,), "fifo": (True,)}[args.sched]
        if args.pairs is not None:
            from teleopnet.bench import bench_pairs

            if not 1 <= args.pairs <= 8:
                print(f"teleop bench rt: error: --pairs {args.pairs}: choose 1 to 8",
                      file=sys.stderr)
                return 2
            out = bench_pairs(args.pairs, args.duration or 20.0, modes[0], json_out=args.json)
            bad = [p for p in out["per_pair"]
                   if "error" in p or set(p["exit_codes"].values()) != {0}]
            if bad:
                print(f"teleop bench rt: warning: not every pair ran cleanly: {bad}",
                      file=sys.stderr)
                return 1
            return 0
        from teleopnet.bench import CASES, parse_cases

        cases = parse_cases(args.cases) if args.cases is not None else CASES
        out = bench_rt(args.duration or 30.0, modes, json_out=args.json, cases=cases)
        bad = [c["exit_codes"] for c in out["cases"] if set(c["exit_codes"].values()) != {0}]
        if bad:
            print(f"teleop bench rt: warning: not every process exited cleanly: {bad}",
                  file=sys.stderr)
            return 1
        return 0
    bench_sim(args.duration or 5.0, json_out=args.json)
    return 0


COMMANDS = {
    "controllers": cmd_controllers,
    "scenarios": cmd_scenarios,
    "sim": cmd_sim,
    "bench": cmd_bench,
}

if __name__ == "__main__":
    raise SystemExit(main())

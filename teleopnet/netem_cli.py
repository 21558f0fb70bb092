"""The command line of ``teleop-netem``: its parser and the per-direction impairment specs its
flags make. In the library so that ``teleop demo`` checks the proxy's flags (one line) before it
starts any process."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from netem.channel import DirectionSpec
from teleopnet.argtypes import OneLineParser, nonneg_float, run_seconds, telemetry_hz
from teleopnet.errors import ConfigError
from teleopnet.process import add_zenoh_arguments

__all__ = ["build_parser", "direction_specs"]


def build_parser() -> OneLineParser:
    p = OneLineParser(
        prog="teleop-netem",
        description="Zenoh proxy between teleop-local and teleop-remote imposing per-direction "
                    "delay, loss and duplication (the scenario's [channel] tables, or flags).",
    )
    p.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or .toml path whose [channel] tables to apply "
                        "(default: push-release)")
    add_zenoh_arguments(p)
    p.add_argument("--delay-ms", type=nonneg_float,
                   help="override both directions: constant delay (with --jitter-ms: uniform "
                        "±jitter around it)")
    p.add_argument("--jitter-ms", type=nonneg_float, help="uniform jitter half-width (needs "
                                                          "--delay-ms)")
    p.add_argument("--loss", type=nonneg_float, metavar="P",
                   help="override both directions: Bernoulli loss probability in [0, 1]")
    p.add_argument("--order", choices=["fifo", "arrival"],
                   help="override both directions: FIFO or release in due order (reordering)")
    p.add_argument("--seed", type=int, help="impairment seed (default: the scenario's)")
    p.add_argument("--ground-truth", metavar="PATH",
                   help="write per-packet ground truth on exit (.npz, or .csv)")
    p.add_argument("--duration", type=run_seconds, metavar="S",
                   help="run this many seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--summary-json", metavar="PATH", help="also write the exit summary there")
    p.add_argument("--sched-fifo", action="store_true",
                   help="run the release thread under SCHED_FIFO (needs root or "
                        "CAP_SYS_NICE)")
    p.add_argument("--record", metavar="PATH.mcap",
                   help="record every packet's ground truth and the telemetry to an MCAP file")
    p.add_argument("--telemetry-hz", type=telemetry_hz, default=20.0, metavar="HZ",
                   help="telemetry (ground-truth delays) on teleop/<session>/proxy/telemetry "
                        "(default: 20; 0: off)")
    p.add_argument("--key-file", metavar="FILE",
                   help="the sites' pre-shared key: drop packets without a valid HMAC tag here "
                        "already (counted as rejected, bad_tag); valid ones are forwarded "
                        "untouched")
    return p


def direction_specs(args: argparse.Namespace) -> tuple[dict[str, DirectionSpec], int, str]:
    from netem.delay import delay_model_from_spec
    from netem.loss import loss_model_from_spec
    from teleopnet.scenario import load_scenario

    sc = load_scenario(args.scenario)
    specs = {"local_to_remote": sc.local_to_remote, "remote_to_local": sc.remote_to_local}
    changes: dict[str, Any] = {}
    if args.jitter_ms is not None and args.delay_ms is None:
        raise ConfigError("--jitter-ms needs --delay-ms (the mean delay)")
    if args.delay_ms is not None:
        d = args.delay_ms / 1e3
        spec = ({"model": "uniform", "delay_s": d, "jitter_s": args.jitter_ms / 1e3}
                if args.jitter_ms else {"model": "constant", "delay_s": d})
        changes["delay"] = delay_model_from_spec(spec, "--delay-ms/--jitter-ms")
    if args.loss is not None:
        if not 0.0 <= args.loss <= 1.0:
            raise ConfigError(f"--loss {args.loss!r}: must be a probability in [0, 1]")
        changes["loss"] = loss_model_from_spec({"model": "bernoulli", "p": args.loss}, "--loss")
    if args.order is not None:
        changes["order"] = args.order
    if changes:
        specs = {k: dataclasses.replace(v, **changes) for k, v in specs.items()}
    seed = sc.seed if args.seed is None else args.seed
    if seed < 0:
        raise ConfigError(f"--seed {seed}: must be >= 0")
    return specs, seed, sc.name

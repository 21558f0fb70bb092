"""``teleop view`` (also ``teleop-view``): the operator station in the browser.

- ``teleop view --session S [--connect E ...]``: live, on a running session (:mod:`.live`);
- ``teleop view RUN/*.mcap``: replay of recorded files (:mod:`.replay`).

It serves the page on ``--host`` (default 127.0.0.1) and ``--port``: without ``--port`` on 8080,
or the next free port when 8080 is taken; ``--port 0``: any free port; a ``--port`` in use is a
one-line error. Once the page is ready it prints its URL once (the ``READY view ...`` line) and
runs until Ctrl-C (or ``--duration``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from teleopnet.argtypes import OneLineParser, positive_float, tcp_port
from teleopnet.errors import TeleopError

__all__ = ["add_parser", "cmd_view", "main"]


def _fill_parser(p: argparse.ArgumentParser) -> None:
    from teleopnet.process import add_zenoh_arguments

    p.add_argument("recordings", nargs="*", metavar="RUN.mcap",
                   help="replay these recordings (one run's --record files) instead of "
                        "joining a live session")
    add_zenoh_arguments(p)
    p.add_argument("--host", default="127.0.0.1",
                   help="address the page is served on (default: 127.0.0.1; 0.0.0.0: every "
                        "interface)")
    p.add_argument("--port", type=tcp_port, default=None,
                   help="port of the page; in use: an error (default: 8080, or the next free "
                        "one when 8080 is taken; 0: any free port)")
    p.add_argument("--scenario", help="the sites' scenario: arms and environment drawn "
                                      "(live default: operate; replay: the recorded one)")
    p.add_argument("--arm", help="draw this arm for both sides (planar2, sample6, a .urdf)")
    p.add_argument("--layout", choices=("side", "ghost"), default="side",
                   help="side: the remote beside the local (default); ghost: the remote "
                        "translucent over the local")
    p.add_argument("--key-file", metavar="FILE",
                   help="the session's pre-shared key: sign set-points, verify the feedback")
    p.add_argument("--setpoint-hz", type=positive_float, default=50.0, metavar="HZ",
                   help="set-point rate while the hand is on the arm (30..100, default 50)")
    p.add_argument("--hz", type=positive_float, default=50.0,
                   help="scene update rate (default 50, at least 30)")
    p.add_argument("--watch-only", action="store_true",
                   help="no handle or sliders: never publish set-points")
    p.add_argument("--lost-after", type=positive_float, default=1.5, metavar="S",
                   help="a site silent this long is shown as peer lost (default 1.5)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="replay speed (×)")
    p.add_argument("--paused", action="store_true", help="replay: start paused")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="exit after S seconds (default: until Ctrl-C)")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "view", help="the operator station in the browser: live 3-D view, drag to operate, "
                     "plots; or replay recordings",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    _fill_parser(p)
    p.set_defaults(func=cmd_view)
    return p


def cmd_view(args: argparse.Namespace) -> int:
    if args.recordings:
        from teleopnet.station.replay import run_replay

        return run_replay(args)
    from teleopnet.station.live import run_live

    if args.scenario is None:
        args.scenario = "operate"
    return run_live(args)


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="teleop-view", description="The operator station in the browser "
                                                      "(teleop view).")
    _fill_parser(p)
    args = p.parse_args(argv)
    try:
        return cmd_view(args)
    except TeleopError as e:
        print(f"teleop-view: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

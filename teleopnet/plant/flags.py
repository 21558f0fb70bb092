"""The plant flags of ``teleop-local``/``teleop-remote`` (light: no model is imported)."""

from __future__ import annotations

import argparse

from teleopnet.argtypes import nonneg_float, positive_float

__all__ = ["PLANTS", "VIA_PROXY", "add_plant_arguments", "add_plant_process_arguments",
           "link_keys"]

PLANTS = ("internal", "external")
#: the key suffix of the site's end of a plant link that runs through teleop-netem
#: (``--plant-via-proxy``; the proxy's ``--plant SIDE`` forwards it to and from the plant's keys)
VIA_PROXY = "netem"


def link_keys(session: str, side: str, via_proxy: bool = False) -> tuple[str, str]:
    """(the key the site publishes its commands on, the key it reads the states on): the
    plant's own keys, or with ``via_proxy`` their ``/netem`` twins, which teleop-netem's
    ``--plant SIDE`` bridges to them through its impairments."""
    from teleopnet import transport

    cmd = transport.plant_command_key(session, side)
    state = transport.plant_state_key(session, side)
    return (f"{cmd}/{VIA_PROXY}", f"{state}/{VIA_PROXY}") if via_proxy else (cmd, state)


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """--plant, --plant-mode, --plant-stiffness, --plant-damping, --plant-timeout-s,
    --plant-via-proxy, --plant-tdpa."""
    p.add_argument("--plant", choices=PLANTS, default="internal",
                   help="who runs the arm: internal (Pinocchio in this process, the default) "
                        "or external (a plant process on teleop/<session>/<side>/plant/...: "
                        "teleop-plant or a robot's driver; its states drive the ticks)")
    p.add_argument("--plant-mode", choices=("effort", "impedance"), default="effort",
                   help="external plant: send the torque (effort, default) or an impedance "
                        "around the tick's state with --plant-stiffness/--plant-damping")
    p.add_argument("--plant-stiffness", type=nonneg_float, default=0.0, metavar="K",
                   help="impedance stiffness on every joint, N·m/rad (default: 0)")
    p.add_argument("--plant-damping", type=nonneg_float, default=0.0, metavar="B",
                   help="impedance damping on every joint, N·m·s/rad (default: 0)")
    p.add_argument("--plant-timeout-s", type=positive_float, metavar="S",
                   help="external plant: safe hold after S seconds without a valid state "
                        "(default: the site's watchdog timeout)")
    p.add_argument("--plant-via-proxy", action="store_true",
                   help="external plant: reach it through teleop-netem --plant SIDE (commands "
                        "on .../plant/command/netem, states from .../plant/state/netem)")
    p.add_argument("--plant-tdpa", action="store_true",
                   help="effort mode: run the TDPA passivity observer and controller on the "
                        "site-plant port (the damping that keeps the delayed link passive; "
                        "its energy and dissipation are in the telemetry's plant object); "
                        "passive, but the arms drift: for a robot use --plant-mode impedance "
                        "(docs/plant.md)")


def add_plant_process_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of a process that *is* a plant (``teleop-plant``, ``teleop-ros2 plant``):
    --gravity-compensated, --hold-timeout-s, --hold-damping, --key-file."""
    p.add_argument("--gravity-compensated", action="store_true",
                   help="the plant adds g(q) itself (a Franka does, MuJoCo alone does not): "
                        "the site leaves g out of its commands")
    p.add_argument("--hold-timeout-s", type=positive_float, default=0.05, metavar="S",
                   help="hold (damp to rest) when no command arrived for S seconds "
                        "(default: 0.05)")
    p.add_argument("--hold-damping", type=nonneg_float, default=2.0, metavar="B",
                   help="damping of the hold, N·m·s/rad (default: 2)")
    p.add_argument("--key-file", metavar="FILE",
                   help="pre-shared key: sign the states, refuse unsigned or forged commands "
                        "(the sites' file)")

"""The plant flags of ``teleop-local``/``teleop-remote`` (light: no model is imported)."""

from __future__ import annotations

import argparse

from teleopnet.argtypes import nonneg_float, positive_float

__all__ = ["PLANTS", "add_plant_arguments"]

PLANTS = ("internal", "external")


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """--plant, --plant-mode, --plant-stiffness, --plant-damping, --plant-timeout-s."""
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

"""Command-line value types and the one-line-error parser shared by every teleopnet command.

Each ``type=`` function turns a flag's text into a checked value or raises
``argparse.ArgumentTypeError`` with a message naming what is wrong; :class:`OneLineParser`
prints that as one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import math
from typing import NoReturn

__all__ = ["OneLineParser", "finite_float", "int_at_least", "nonneg_float", "nonneg_int",
           "positive_float"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return v


def positive_float(text: str) -> float:
    v = finite_float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def nonneg_float(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def int_at_least(lowest: int, text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < lowest:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= {lowest}")
    return v


def nonneg_int(text: str) -> int:
    return int_at_least(0, text)

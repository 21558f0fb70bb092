"""Command-line value types and the one-line-error parser shared by every teleopnet command.

Each ``type=`` function turns a flag's text into a checked value or raises
``argparse.ArgumentTypeError`` with a message naming what is wrong; :class:`OneLineParser`
prints that as one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import NoReturn

__all__ = [
    "MAX_RUN_S",
    "MAX_SIM_S",
    "MAX_TELEMETRY_HZ",
    "RATE_HZ_RANGE",
    "OneLineParser",
    "check_output_dir",
    "finite_float",
    "int_at_least",
    "jobs",
    "make_output_dir",
    "max_jobs",
    "nonneg_float",
    "nonneg_int",
    "positive_float",
    "rate_hz",
    "run_seconds",
    "sim_seconds",
    "telemetry_hz",
    "wait_seconds",
]

#: The bounds every command applies to the same kind of value (one message form for all):
#: simulated seconds (``teleop sim``/``table1``/``bench sim``, a scenario's ``duration_s``):
#: the run's trace is kept in memory
MAX_SIM_S = 3600.0
#: wall-clock seconds of a real-time run (``teleop demo``, the sites, the proxy, the dashboard,
#: ``bench rt``); without ``--duration`` they run until Ctrl-C
MAX_RUN_S = 86400.0
#: telemetry rate: at most one message per control tick at the default 1 kHz
MAX_TELEMETRY_HZ = 1000.0
#: the control rate (as a scenario's ``rate_hz``)
RATE_HZ_RANGE = (10.0, 20000.0)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2:
    ``<prog>: error: <message> (see <prog> --help)`` (no usage block). Its subparsers
    (``add_subparsers``) are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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


def tcp_port(text: str) -> int:
    """A TCP port to serve on: 0..65535 (0: any free one)."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (0..65535; 0: any free)")
    return v


def _in_range(text: str, lo: float, hi: float, *, lo_open: bool, unit: str) -> float:
    v = finite_float(text)
    if not ((lo < v) if lo_open else (lo <= v)) or v > hi:
        br = "(" if lo_open else "["
        raise argparse.ArgumentTypeError(f"{text!r} must be in {br}{lo:g}, {hi:g}]{unit}")
    return v


def sim_seconds(text: str) -> float:
    """Simulated seconds: (0, :data:`MAX_SIM_S`]."""
    return _in_range(text, 0.0, MAX_SIM_S, lo_open=True, unit=" simulated seconds")


def run_seconds(text: str) -> float:
    """Wall-clock seconds of a real-time run: (0, :data:`MAX_RUN_S`] (a day)."""
    return _in_range(text, 0.0, MAX_RUN_S, lo_open=True,
                     unit=" seconds (a day at most; without --duration it runs until Ctrl-C)")


def soak_minutes(text: str) -> float:
    """Minutes of ``teleop bench soak``: (0, :data:`MAX_RUN_S` / 60]."""
    return _in_range(text, 0.0, MAX_RUN_S / 60, lo_open=True, unit=" minutes")


def wait_seconds(text: str) -> float:
    """A wait: [0, :data:`MAX_RUN_S`]."""
    return _in_range(text, 0.0, MAX_RUN_S, lo_open=False, unit=" seconds")


def telemetry_hz(text: str) -> float:
    """A telemetry rate: [0, :data:`MAX_TELEMETRY_HZ`] (0: off)."""
    return _in_range(text, 0.0, MAX_TELEMETRY_HZ, lo_open=False, unit=" Hz (0: off)")


def rate_hz(text: str) -> float:
    """A control rate in :data:`RATE_HZ_RANGE`."""
    return _in_range(text, *RATE_HZ_RANGE, lo_open=False, unit=" Hz")


def max_jobs() -> int:
    """Worker processes worth starting: the CPUs (at least 2)."""
    return max(2, os.cpu_count() or 1)


def jobs(text: str) -> int:
    """A number of worker processes: [1, :func:`max_jobs`]."""
    v = int_at_least(1, text)
    if v > max_jobs():
        raise argparse.ArgumentTypeError(f"{text!r} must be in [1, {max_jobs()}] (this machine's "
                                         "CPUs: more workers only compete for them)")
    return v


def check_output_dir(path: str, flag: str) -> Path:
    """``path`` is a directory, or one that can be made (its nearest existing ancestor is a
    writable directory); else a one-line :class:`~teleopnet.errors.ConfigError`. Creates
    nothing."""
    from teleopnet.errors import ConfigError

    p = Path(path)
    fix = "give a directory that exists or can be created"
    if p.exists():
        if not p.is_dir():
            raise ConfigError(f"{flag} {path!r}: is a file, not a directory; {fix}")
        if not os.access(p, os.W_OK | os.X_OK):
            raise ConfigError(f"{flag} {path!r}: the directory is not writable; {fix}")
        return p
    anc = p.absolute().parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(f"{flag} {path!r}: cannot create it under {str(anc)!r}, which is a "
                          f"file; {fix}")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path!r}: cannot create it: {str(anc)!r} is not writable; "
                          f"{fix}")
    return p


def make_output_dir(path: str, flag: str) -> Path:
    """:func:`check_output_dir`, then create it (with its parents); one-line errors."""
    from teleopnet.errors import ConfigError

    p = check_output_dir(path, flag)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{flag} {path!r}: cannot create the directory "
                          f"({e.strerror or e}); give a writable directory") from None
    return p

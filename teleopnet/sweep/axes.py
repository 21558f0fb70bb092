"""Sweep axes and designs: ``--grid`` specs parsed, grids crossed, random designs drawn.

An axis is written ``NAME=START:STOP:N`` (N values, linear), ``NAME=START:STOP:N:log``
(geometric, START > 0) or ``NAME=a,b,c`` (listed values: numbers or words such as ``hold``).
With ``--samples N --seed S`` the numeric axes are ranges instead (``NAME=START:STOP`` or
``NAME=START:STOP:log``; a count is ignored): each of the N samples draws every numeric axis
uniformly (log-uniformly) from its range with one PCG64 generator seeded by S, and listed axes
stay crossed (every sample runs at every combination of the listed values, so two controllers
are compared at the same points). What a NAME means is :mod:`teleopnet.sweep.apply`'s business.

Point order is the grid's lexicographic order, the first axis slowest; a random design's points
come sample by sample. Same specs (and seed) → same points, in the same order.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError

__all__ = ["Axis", "Point", "grid_points", "parse_axis", "random_points"]

#: a point: axis name → value (float for numeric axes, str for listed words)
Point = dict[str, Any]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: most values one axis may have (a typo like 1e6 would otherwise plan a million runs)
MAX_VALUES = 10_000


@dataclass(frozen=True)
class Axis:
    """One axis: its ``values`` (a grid's points, or listed values), and for a numeric range
    its bounds and spacing (random designs draw from ``[low, high]``)."""

    name: str
    values: tuple[Any, ...]
    low: float | None = None
    high: float | None = None
    log: bool = False
    #: written as START:STOP[:N] (a range) rather than listed values
    is_range: bool = False

    @property
    def numeric(self) -> bool:
        return all(isinstance(v, float) for v in self.values) if self.values else self.is_range

    def spec(self) -> str:
        """The axis as it would be written on the command line (the manifest records it)."""
        if self.is_range:
            n = f":{len(self.values)}" if self.values else ""
            return f"{self.name}={self.low!r}:{self.high!r}{n}{':log' if self.log else ''}"
        return f"{self.name}=" + ",".join(v if isinstance(v, str) else repr(v)
                                          for v in self.values)


def parse_axis(text: str, *, random: bool = False) -> Axis:
    """``NAME=START:STOP:N[:log]`` or ``NAME=a,b,c`` → :class:`Axis`; one-line ConfigError."""
    hint = "write NAME=START:STOP:N, NAME=START:STOP:N:log or NAME=a,b,c"
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not _NAME.fullmatch(name) or not rest.strip():
        raise ConfigError(f"--grid {text!r}: {hint}")
    rest = rest.strip()
    if ":" in rest:
        return _parse_range(name, rest, text, random)
    values = tuple(_value(v.strip(), text) for v in rest.split(","))
    if any(v == "" for v in values):
        raise ConfigError(f"--grid {text!r}: an empty value in the list; {hint}")
    if len(set(values)) != len(values):
        raise ConfigError(f"--grid {text!r}: a value is listed twice")
    return Axis(name, values)


def _parse_range(name: str, rest: str, text: str, random: bool) -> Axis:
    parts = rest.split(":")
    log = parts[-1].strip().lower() == "log"
    if log:
        parts = parts[:-1]
    if len(parts) not in (2, 3):
        raise ConfigError(f"--grid {text!r}: a range is START:STOP:N[:log]")
    start, stop = (_number(p, text) for p in parts[:2])
    if len(parts) == 2 and not random:
        raise ConfigError(f"--grid {text!r}: give the number of values, {name}=START:STOP:N "
                          "(or draw a random design with --samples N)")
    n = _count(parts[2], text) if len(parts) == 3 else 0
    if log and not (start > 0 and stop > 0):
        raise ConfigError(f"--grid {text!r}: a log axis needs START > 0 and STOP > 0")
    if random:
        if stop <= start:
            raise ConfigError(f"--grid {text!r}: a sampled range needs START < STOP")
        return Axis(name, (), min(start, stop), max(start, stop), log, is_range=True)
    grid = np.geomspace(start, stop, n) if log else np.linspace(start, stop, n)
    values = tuple(float(f"{v:.12g}") for v in grid)  # 1.6, not 1.5999999999999999
    if len(set(values)) != len(values):
        raise ConfigError(f"--grid {text!r}: START = STOP gives the same value {n} times; "
                          "use N = 1 or a wider range")
    return Axis(name, values, min(start, stop), max(start, stop), log, is_range=True)


def _number(s: str, text: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise ConfigError(f"--grid {text!r}: {s.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"--grid {text!r}: {s.strip()!r} must be finite")
    return v


def _count(s: str, text: str) -> int:
    try:
        n = int(s)
    except ValueError:
        raise ConfigError(f"--grid {text!r}: N = {s.strip()!r} must be an integer "
                          "(the number of values)") from None
    if not 1 <= n <= MAX_VALUES:
        raise ConfigError(f"--grid {text!r}: N = {n} must be in [1, {MAX_VALUES}]")
    return n


def _value(s: str, text: str) -> Any:
    """A listed value: a finite number becomes a float, anything else stays a word."""
    try:
        v = float(s)
    except ValueError:
        return s
    if not math.isfinite(v):
        raise ConfigError(f"--grid {text!r}: {s!r} must be finite")
    return v


def grid_points(axes: list[Axis]) -> list[Point]:
    """Every combination of the axes' values, the first axis slowest."""
    _check_unique(axes)
    names = [a.name for a in axes]
    return [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(a.values for a in axes))]


def random_points(axes: list[Axis], samples: int, seed: int) -> list[Point]:
    """``samples`` random draws of the range axes, each crossed with the listed axes."""
    _check_unique(axes)
    rng = np.random.Generator(np.random.PCG64(seed))
    ranges = [a for a in axes if a.is_range]
    listed = [a for a in axes if not a.is_range]
    if not ranges:
        raise ConfigError("--samples needs at least one range axis (--grid NAME=START:STOP)")
    draws: list[dict[str, float]] = []
    for _ in range(samples):
        d: dict[str, float] = {}
        for a in ranges:
            assert a.low is not None and a.high is not None
            u = float(rng.random())
            d[a.name] = (math.exp(math.log(a.low) + u * (math.log(a.high) - math.log(a.low)))
                         if a.log else a.low + u * (a.high - a.low))
        draws.append(d)
    out: list[Point] = []
    for d in draws:
        for combo in itertools.product(*(a.values for a in listed)):
            p = dict(d)
            p.update(zip((a.name for a in listed), combo, strict=True))
            out.append({a.name: p[a.name] for a in axes})  # the axes' order in every point
    return out


def _check_unique(axes: list[Axis]) -> None:
    seen: set[str] = set()
    for a in axes:
        if a.name in seen:
            raise ConfigError(f"axis {a.name!r} is given twice; give each axis once")
        seen.add(a.name)

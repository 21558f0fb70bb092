"""A sweep's plan: the base scenario, the axes, the points with their keys and seeds, and the
manifest that identifies the sweep in its ``--out`` directory.

A point's *key* is its canonical JSON (sorted names, floats as ``repr``): the journal records it
with the row, and a rerun into the same directory skips the points whose key is there. A point's
channel *seed* is derived from the point: the first 63 bits of SHA-256 of ``"<base seed>:<key>"``
(base seed: ``--seed``, else the scenario's), unless the point has a ``seed`` axis. Same
arguments → same points, keys and seeds → the same table.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Any

from teleopnet.errors import ConfigError, TeleopError
from teleopnet.laws import get_law
from teleopnet.scenario import Scenario, load_scenario
from teleopnet.sweep.apply import apply_point, check_axes
from teleopnet.sweep.axes import Axis, Point, grid_points, parse_axis, random_points

__all__ = ["MANIFEST_VERSION", "Plan", "PointJob", "build_plan", "point_key", "point_seed"]

#: 2: outcomes from the envelope's fitted growth rate (a sweep of version 1 is another sweep)
MANIFEST_VERSION = 2


@dataclass(frozen=True)
class PointJob:
    """One run to do: the point's index in the plan, its key, values and channel seed."""

    index: int
    key: str
    point: Point
    seed: int


@dataclass(frozen=True)
class Plan:
    scenario: Scenario
    axes: list[Axis]
    jobs: list[PointJob]
    manifest: dict[str, Any]

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]


def point_key(point: Point) -> str:
    return json.dumps(point, sort_keys=True, separators=(",", ":"))


def point_seed(base: int, key: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{base}:{key}".encode()).digest()[:8], "big") >> 1


def build_plan(scenario: str, controllers: list[str] | None, grids: list[str],
               samples: int | None = None, seed: int | None = None,
               duration_s: float | None = None, arm: str | None = None) -> Plan:
    """Parse and check everything a sweep needs before it starts; one-line ConfigError."""
    if not grids:
        raise ConfigError("give at least one axis: --grid NAME=START:STOP:N (see --list-axes)")
    sc = load_scenario(scenario)
    if arm:
        sc = sc.with_overrides(arm_local=arm, arm_remote=arm)
    sc = sc.with_overrides(duration_s=duration_s)
    names = controllers or [sc.controller]
    for n in names:
        get_law(n)
    axes = [parse_axis(g, random=samples is not None) for g in grids]
    if any(a.name == "controller" for a in axes):
        if controllers:
            raise ConfigError("give the controllers either with --controller or with a "
                              "controller axis, not both")
        names = [str(v) for v in next(a for a in axes if a.name == "controller").values]
    elif len(names) > 1:
        axes.insert(0, Axis("controller", tuple(names)))
    else:
        sc = replace(sc, controller=names[0])
    check_axes(axes, names)
    points = (random_points(axes, samples, seed if seed is not None else sc.seed)
              if samples is not None else grid_points(axes))
    base = seed if seed is not None else sc.seed
    jobs = []
    for i, p in enumerate(points):
        key = point_key(p)
        s = int(p["seed"]) if "seed" in p else point_seed(base, key)
        jobs.append(PointJob(i, key, p, s))
    _check_some_point_runs(sc, jobs)
    manifest = {
        "version": MANIFEST_VERSION,
        "scenario": scenario,
        "scenario_name": sc.name,
        # the base scenario itself: a rerun after editing the TOML is another sweep
        "scenario_digest": hashlib.sha256(repr(sc).encode()).hexdigest()[:16],
        "controllers": names,
        "axes": [a.spec() for a in axes],
        "samples": samples,
        "seed": base,
        "duration_s": sc.duration_s,
        "arm": arm,
        "points": len(jobs),
    }
    return Plan(sc, axes, jobs, manifest)


def _check_some_point_runs(sc: Scenario, jobs: list[PointJob]) -> None:
    """Points whose values are out of range get their error in their row; if *every* point is
    out of range the axes are wrong: say so now."""
    first: str | None = None
    for j in jobs:
        try:
            apply_point(sc, j.point)
            return
        except TeleopError as e:
            first = first or f"point {j.index} ({j.key}): {e}"
    if first is not None:
        raise ConfigError(f"no point of the sweep can run; the first: {first}")

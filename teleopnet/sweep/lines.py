"""The lines a map draws over its outcomes: the gain conditions' boundaries, exact, and the 1-DOF
difference mode's stability boundary.

Condition lines. A law's conditions are closed-form in its gains and delay bounds
(``Law.conditions(gains, DelayBounds)``), so a map does not interpolate its sampled margins:
on a :data:`GRID` × :data:`GRID` raster over the panel each point (the panel's fixed values and
that x, y) is applied to the sweep's base scenario exactly as a run applies it
(:func:`apply.apply_point`, :func:`lockstep.delay_bounds`) and the combined margin of each basis
(:func:`runner.combined_margin`: printed, proof-supported) is computed; every sign change along
a row or a column is refined (regula falsi, Illinois variant: the margins are smooth) to 1e-10
of the axis span. The line's vertices are where the law's own formula changes verdict
(``B = K·T̄/√2`` and ``B = K·T̄`` for P+d with K_l = K_r, T̄ = T + 1 ms), whatever the sweep's
grid, joined by straight segments (scanning rows too finds the steep parts, and a jump such as
the hold bound's at loss rate 0); it is drawn for two numeric axes only (with a third the
boundary depends on the values not drawn).

Difference-mode line (P+d and PD+d, axes B and a constant delay, K_l = K_r):
``B*(T̄)`` of :func:`difference_mode.critical_damping` at the largest B* over the
eigen-inertias of the arm's ``M(q₀)`` (q₀ the scenario's initial position; the heaviest mode
binds for P+d). The arm's M varies along a run; the line is the 1-DOF model's, not a bound.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.scenario import Scenario
from teleopnet.sweep.axes import Axis, Point

__all__ = ["DmLine", "condition_lines", "difference_mode_line", "eigen_inertias"]

#: the raster of margins whose rows and columns are scanned for sign changes
GRID = 32
#: refinement steps at most; each crossing stops at 1e-10 of the axis span
REFINE = 30
#: axes that no law's conditions depend on (conditions take gains and delay bounds only; the
#: bounds, :func:`lockstep.delay_bounds`, the channel's delay and loss models only)
_NO_CONDITION = ("arm", "seed", "human_stiffness", "human_damping", "wave_loss", "tdpa")
BASES = ("printed", "supported")
#: the laws whose difference mode :mod:`teleopnet.sweep.difference_mode` derives (K_d: PD+d)
DM_LAWS = {"p+d": False, "pd+d": True}


def _space(lo: float, hi: float, n: int, log: bool) -> np.ndarray:
    return np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)


def _margins(sc: Scenario, point: Point) -> tuple[float | None, float | None]:
    from teleopnet.errors import TeleopError
    from teleopnet.laws import get_law
    from teleopnet.laws.base import supported
    from teleopnet.lockstep import delay_bounds, make_gains
    from teleopnet.sweep.apply import apply_point
    from teleopnet.sweep.runner import combined_margin

    try:
        psc, name = apply_point(sc, point)
        law = get_law(name)
        conds = law.conditions(make_gains(law, psc), delay_bounds(psc))
    except (TeleopError, ValueError, ArithmeticError):
        return None, None
    printed = [c for c in conds if c.basis != "proof"]
    return combined_margin(printed), combined_margin(supported(conds))


Lines = dict[str, list[tuple[np.ndarray, np.ndarray]]]


def condition_lines(sc: Scenario, fixed: Point, xa: Axis, ya: Axis,
                    xlim: tuple[float, float], ylim: tuple[float, float],
                    cache: dict[Any, Lines] | None = None) -> Lines:
    """basis → polylines ``(x, y)`` (NaN breaks a line) where its margin changes sign, over
    the panel's ``xlim`` × ``ylim``, the panel's other axes at ``fixed`` (see module). Panels
    that differ only in axes no condition depends on (the arm) share one entry of ``cache``."""
    keep = {k: v for k, v in fixed.items() if k not in _NO_CONDITION}
    key = (tuple(sorted(keep.items())), xa.name, xa.log, ya.name, ya.log, xlim, ylim)
    if cache is not None and key in cache:
        return cache[key]
    out = _lines(sc, keep, (xa.name, xa.log, xlim, _inside(xa, xlim)),
                 (ya.name, ya.log, ylim, _inside(ya, ylim)))
    if cache is not None:
        cache[key] = out
    return out


def _inside(a: Axis, lim: tuple[float, float]) -> tuple[float, ...]:
    """The axis' sampled values within the panel (the raster includes them: the verdict at a
    sample's own coordinate is exact, and a jump there is found)."""
    return tuple(float(v) for v in a.values if lim[0] <= float(v) <= lim[1])


_Ax = tuple[str, bool, tuple[float, float], tuple[float, ...]]


def _raster(lim: tuple[float, float], log: bool, samples: tuple[float, ...]) -> np.ndarray:
    return np.unique(np.concatenate([_space(*lim, GRID, log), np.asarray(samples, float)]))


def _lines(sc: Scenario, base: Point, x_ax: _Ax, y_ax: _Ax) -> Lines:
    (xn, xlog, xlim, xsamp), (yn, ylog, ylim, ysamp) = x_ax, y_ax
    xs, ys = _raster(xlim, xlog, xsamp), _raster(ylim, ylog, ysamp)
    raster = [[_margins(sc, {**base, xn: float(x), yn: float(y)}) for x in xs] for y in ys]
    out: Lines = {}
    for k, basis in enumerate(BASES):
        m = [[c[k] for c in row] for row in raster]  # m[j][i]: at (xs[i], ys[j])
        cols = [[(float(x), v) for v in _crossings(sc, {**base, xn: float(x)}, k, yn, ys,
                                                  [row[i] for row in m], ylog)]
                for i, x in enumerate(xs)]
        rows = [[(v, float(y)) for v in _crossings(sc, {**base, yn: float(y)}, k, xn, xs, m[j],
                                                  xlog)]
                for j, y in enumerate(ys)]
        out[basis] = _polylines(cols, rows, xs, xlog, ylog)
    return out


def _crossings(sc: Scenario, at: Point, k: int, name: str, vs: np.ndarray,
               ms: list[float | None], log: bool) -> list[float]:
    """The values of axis ``name`` (the point ``at`` otherwise) where margin ``k`` changes sign
    between neighbouring samples ``vs`` (margins ``ms``), each refined (see :func:`_refine`)."""
    out = []
    for j, (a, b) in enumerate(itertools.pairwise(ms)):
        if a is None or b is None or (a > 0) == (b > 0):
            continue
        out.append(_refine(sc, at, k, name, (float(vs[j]), a), (float(vs[j + 1]), b), log))
    return out


def _polylines(cols: list[list[tuple[float, float]]], rows: list[list[tuple[float, float]]],
               xs: np.ndarray, xlog: bool, ylog: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """One line through the crossings of both scans when the boundary is monotone (at most one
    crossing per column and per row: ordered along x, then along y in the curve's direction);
    else the columns' crossings, one branch per crossing index (NaN where a column has none)."""
    pts = [p for c in cols for p in c] + [p for r in rows for p in r]
    if not pts:
        return []
    if all(len(c) <= 1 for c in cols) and all(len(r) <= 1 for r in rows):
        x, y = (np.array(v) for v in zip(*pts, strict=True))
        tx, ty = (np.log(x) if xlog else x), (np.log(y) if ylog else y)
        rising = len(pts) < 2 or float(np.cov(tx, ty)[0, 1]) >= 0
        order = np.lexsort((ty if rising else -ty, tx))
        return [(x[order], y[order])]
    n = max(len(c) for c in cols)
    return [(xs.copy(), np.array([c[i][1] if len(c) > i else math.nan for c in cols]))
            for i in range(n)]


def _refine(sc: Scenario, at: Point, k: int, name: str, a: tuple[float, float],
            b: tuple[float, float], log: bool) -> float:
    """Where margin ``k`` is 0 with axis ``name`` between ``a`` and ``b`` ((value, margin) of
    opposite signs), the rest at ``at``: regula falsi with the Illinois halving (in log on a
    log axis)."""
    f = math.log if log else float
    (va, ma), (vb, mb) = (f(a[0]), a[1]), (f(b[0]), b[1])
    tol = 1e-10 * abs(vb - va) * GRID
    side = 0
    v = 0.5 * (va + vb)
    for _ in range(REFINE):
        v = (va * mb - vb * ma) / (mb - ma) if mb != ma else 0.5 * (va + vb)
        m = _margins(sc, {**at, name: math.exp(v) if log else v})[k]
        if m is None or abs(m) < 1e-13:
            break
        if (m > 0) == (ma > 0):
            va, ma = v, m
            if side == -1:
                mb *= 0.5
            side = -1
        else:
            vb, mb = v, m
            if side == 1:
                ma *= 0.5
            side = 1
        if abs(vb - va) < tol:
            break
    return math.exp(v) if log else v


@functools.lru_cache(maxsize=16)
def eigen_inertias(arm: str, q0: tuple[float, ...] | None) -> tuple[float, ...]:
    """The eigenvalues (kg·m²) of ``M(q₀)`` of the arm ``arm`` (q₀ fitted to its joints)."""
    from teleopnet.arm import Arm
    from teleopnet.scenario import fit_dof

    a = Arm.load(arm)
    q = np.array(fit_dof(q0, a.nq) if q0 is not None else np.zeros(a.nq), dtype=float)
    return tuple(float(v) for v in np.linalg.eigvalsh(a.mass_matrix(q)))


@dataclass(frozen=True)
class DmLine:
    """B*(T) of the 1-DOF difference mode over a panel's delays, for the arm's mode ``m``."""

    T: np.ndarray  #: the delay axis' values (s)
    B: np.ndarray  #: B* at T̄ = T + one period (N·m·s/rad); ≤ 0: stable at every B ≥ 0
    m: float  #: the eigen-inertia that binds (kg·m²)
    K: float
    K_d: float


def difference_mode_line(sc: Scenario, controller: str, fixed: Point, xa: Axis, ya: Axis,
                         tlim: tuple[float, float]) -> DmLine | None:
    """The difference mode's boundary for a panel, or None where the model does not apply
    (another law, other axes, K_l ≠ K_r, a delay that is not an axis; see module)."""
    from teleopnet.errors import TeleopError
    from teleopnet.laws import get_law
    from teleopnet.lockstep import make_gains
    from teleopnet.sweep.apply import apply_point

    if controller not in DM_LAWS or {xa.name, ya.name} != {"B", "delay_s"}:
        return None
    try:  # the gains a run at this panel has (its other axes applied)
        psc, name = apply_point(sc, {**fixed, "controller": controller, "B": 1.0,
                                     "delay_s": 0.1})
        g = make_gains(get_law(name), psc)
    except TeleopError:
        return None
    if not math.isclose(g.K_l, g.K_r):
        return None
    K, K_d = float(g.K_l), float(g.K_d) if DM_LAWS[controller] else 0.0
    arm = str(fixed.get("arm", sc.arm_local))
    try:
        ms = eigen_inertias(arm, sc.q_local)
    except Exception:
        return None
    T = _space(*tlim, 64, ya.log if ya.name == "delay_s" else xa.log)
    B, m = _dm_boundary(ms, K, K_d, tuple(T + sc.dt_s))
    return DmLine(T, B, m, K, K_d)


@functools.lru_cache(maxsize=64)
def _dm_boundary(ms: tuple[float, ...], K: float, K_d: float, Tbar: tuple[float, ...]
                 ) -> tuple[np.ndarray, float]:
    """B*(T̄) of the binding mode (the largest B* somewhere) and that mode's inertia."""
    from teleopnet.sweep.difference_mode import critical_damping

    per_m = [np.array([critical_damping(m, K, t, K_d) for t in Tbar]) for m in ms]
    worst = max(range(len(ms)), key=lambda i: float(np.max(per_m[i])))
    return per_m[worst], ms[worst]

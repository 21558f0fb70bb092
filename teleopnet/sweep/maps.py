"""The maps (one PNG per pair of numeric axes) and the findings against the conditions.

A map has one panel per combination of the listed axes (controller, wave_loss ...). On a grid
each cell is coloured by its outcome (:mod:`teleopnet.sweep.outcome`); with more than two
numeric axes a cell shows the worst outcome over the axes not drawn. Both condition boundaries
are drawn as the 0-contour of their margin over the grid (:func:`runner.combined_margin`):
the printed condition (basis printed or both) solid black, the proof-supported one (proof or
both) dashed blue; one line "printed = supported" where they coincide. A random design is drawn
as points, the boundaries as contours of the scattered margins.

Findings, per panel (in the legend and in ``summary.json``):

- *conservatism*: the fraction of the panel's points that are stable (not diverged) but outside
  the condition: how much of the stable region the sufficient condition gives away;
- *violation*: a point inside a condition (all its conditions of that basis hold) that diverged.
  The conditions are sufficient for stability, so that would contradict the proposition (or the
  implementation): the panel's title turns red and says so, and the points get a red ✕.

``--map-metric NAME`` adds a map of a metric (e.g. ``channel_energy_min``, ``rms_position_error``)
per pair: the worst value over the axes not drawn (the minimum for ``*_min`` metrics, else the
maximum), diverged and failed points masked grey.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.sweep.axes import Axis
from teleopnet.sweep.outcome import OUTCOMES

__all__ = ["COLORS", "draw_maps", "summarize"]

COLORS = {"converged": "#2e9e44", "decaying": "#9ccc3c", "marginal": "#f2c12e",
          "active channel": "#9b59b6", "diverged": "#d62728", "error": "#9e9e9e"}
BASES: tuple[tuple[str, str, Any], ...] = (("printed", "black", "-"),
                                           ("supported", "#1f5fbf", "--"))


def _facets(rows: list[dict[str, Any]], listed: list[Axis]) -> list[tuple[str, list[dict[str,
                                                                                       Any]]]]:
    out = []
    for combo in itertools.product(*(a.values for a in listed)):
        sel = [r for r in rows if all(r.get(a.name) == v for a, v in zip(listed, combo,
                                                                          strict=True))]
        label = ", ".join(f"{a.name}={v}" if a.name != "controller" else str(v)
                          for a, v in zip(listed, combo, strict=True))
        if not label:
            names = sorted({str(r.get("controller")) for r in sel})
            label = ", ".join(names) if names else "all points"
        out.append((label, sel))
    return out


def summarize(rows: list[dict[str, Any]], axes: list[Axis]) -> dict[str, Any]:
    """Per panel: outcome counts, conservatism of each condition, violations (see module)."""
    listed = [a for a in axes if not a.numeric]
    panels: dict[str, Any] = {}
    for label, sel in _facets(rows, listed):
        ok = [r for r in sel if r.get("outcome") != "error"]
        counts = {o: sum(r.get("outcome") == o for r in sel) for o in OUTCOMES}
        p: dict[str, Any] = {"points": len(sel), "outcomes": {k: v for k, v in counts.items()
                                                                if v},
                             # runs shorter than the outcome's length rule (outcome.MIN_PERIODS)
                             "short_runs": sum(bool(r.get("growth.short")) for r in ok)}
        for basis, _, _ in BASES:
            with_cond = [r for r in ok if r.get(f"{basis}.holds") is not None]
            if not with_cond:
                p[basis] = None
                continue
            inside = [r for r in with_cond if r[f"{basis}.holds"]]
            stable_out = [r for r in with_cond if r.get("stable") and not r[f"{basis}.holds"]]
            stable = [r for r in with_cond if r.get("stable")]
            p[basis] = {
                "text": with_cond[0].get(f"{basis}.text"),
                "inside": len(inside),
                "stable_outside_fraction": len(stable_out) / len(with_cond),
                "stable_outside_of_stable": (len(stable_out) / len(stable)) if stable else None,
                "violations": [r["key"] for r in inside if r.get("outcome") == "diverged"],
                "inside_not_converged": sum(r.get("outcome") != "converged" for r in inside),
            }
        panels[label] = p
    return {"panels": panels,
            "violations": sum(len(p[b]["violations"]) for p in panels.values()
                              for b, _, _ in BASES if p.get(b))}


def _edges(values: Sequence[float], log: bool) -> np.ndarray:
    v = np.log(np.asarray(values)) if log else np.asarray(values, dtype=float)
    if len(v) == 1:
        mid = np.array([v[0] - 0.5, v[0] + 0.5]) if not log else np.array([v[0] - 0.1,
                                                                            v[0] + 0.1])
    else:
        inner = (v[1:] + v[:-1]) / 2
        mid = np.concatenate([[v[0] - (inner[0] - v[0])], inner, [v[-1] + (v[-1] - inner[-1])]])
    return np.exp(mid) if log else mid


def _worse(metric: str) -> Any:
    return min if metric.endswith("_min") else max


def _reduce(sel: list[dict[str, Any]], xa: Axis, ya: Axis, field: str,
            how: Any) -> np.ndarray:
    """A (len(y), len(x)) array of ``how`` over the rows at each (x, y); NaN where none."""
    xs, ys = list(xa.values), list(ya.values)
    cells: dict[tuple[int, int], list[float]] = {}
    for r in sel:
        v = r.get(field)
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            continue
        try:
            i, j = ys.index(r[ya.name]), xs.index(r[xa.name])
        except (KeyError, ValueError):
            continue
        cells.setdefault((i, j), []).append(float(v))
    z = np.full((len(ys), len(xs)), np.nan)
    for (i, j), vs in cells.items():
        z[i, j] = how(vs)
    return z


def _outcome_codes(sel: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{**r, "_code": OUTCOMES.index(r.get("outcome", "error"))} for r in sel]


def draw_maps(rows: list[dict[str, Any]], axes: list[Axis], out: Path,
              metrics: Sequence[str] = (), title: str = "",
              summary: dict[str, Any] | None = None) -> list[Path]:
    """The PNGs of the sweep (``map-X-Y.png``, ``map-X-Y-METRIC.png``) into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    numeric = [a for a in axes if a.numeric and (a.is_range or len(a.values) > 1)]
    listed = [a for a in axes if not a.numeric]
    if len(numeric) < 2:
        return []
    summary = summary or summarize(rows, axes)
    paths = []
    for xa, ya in itertools.combinations(numeric, 2):
        for metric in (None, *metrics):
            name = f"map-{xa.name}-{ya.name}" + (f"-{metric}" if metric else "") + ".png"
            _draw_pair(rows, xa, ya, listed, out / name, metric, title, summary)
            paths.append(out / name)
    return paths


def _draw_pair(rows: list[dict[str, Any]], xa: Axis, ya: Axis, listed: list[Axis], path: Path,
               metric: str | None, title: str, summary: dict[str, Any]) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap, TwoSlopeNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    facets = _facets(rows, listed)
    n = len(facets)
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    fig, axs = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 4.4 * nrows + 0.9),
                            squeeze=False, constrained_layout=True)
    grid = not xa.is_range or bool(xa.values)
    grid = grid and (not ya.is_range or bool(ya.values))
    if metric:
        vals = [float(r[metric]) for r in rows if isinstance(r.get(metric), (int, float))
                and r.get("outcome") != "diverged" and math.isfinite(float(r[metric]))]
        lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
        if lo < 0 <= hi:  # red: below zero (for the channel energy: energy created)
            norm: Any = TwoSlopeNorm(0.0, lo, max(hi, -lo * 1e-3))
            cmap: Any = plt.get_cmap("RdBu")
        else:
            norm, cmap = plt.Normalize(lo, hi if hi > lo else lo + 1e-12), plt.get_cmap("viridis")
    else:
        cmap = ListedColormap([COLORS[o] for o in OUTCOMES])
        norm = BoundaryNorm(np.arange(len(OUTCOMES) + 1) - 0.5, len(OUTCOMES))
    mappable = None
    for k, (label, sel) in enumerate(facets):
        ax = axs[k // ncols][k % ncols]
        p = summary["panels"].get(label, {})
        if grid:
            X, Y = _edges(xa.values, xa.log), _edges(ya.values, ya.log)
            if metric:
                ok = [r for r in sel if r.get("outcome") not in ("diverged", "error")]
                z = _reduce(ok, xa, ya, metric, _worse(metric))
                bad = _reduce(_outcome_codes(sel), xa, ya, "_code", max)
                ax.pcolormesh(X, Y, np.where(np.isnan(z) & ~np.isnan(bad), 1.0, np.nan),
                              cmap=ListedColormap(["#bdbdbd"]), vmin=0, vmax=2)
                mappable = ax.pcolormesh(X, Y, np.ma.masked_invalid(z), cmap=cmap, norm=norm)
            else:
                z = _reduce(_outcome_codes(sel), xa, ya, "_code", max)
                ax.pcolormesh(X, Y, np.ma.masked_invalid(z), cmap=cmap, norm=norm)
            _boundaries_grid(ax, sel, xa, ya)
        else:
            xs = [float(r[xa.name]) for r in sel]
            ys = [float(r[ya.name]) for r in sel]
            if metric:
                c = [float(r[metric]) if isinstance(r.get(metric), (int, float))
                     and r.get("outcome") != "diverged" else np.nan for r in sel]
                mappable = ax.scatter(xs, ys, c=c, cmap=cmap, norm=norm, s=18,
                                      plotnonfinite=True)
            else:
                ax.scatter(xs, ys, c=[COLORS[r.get("outcome", "error")] for r in sel], s=18)
            _boundaries_scatter(ax, sel, xa, ya)
        _violations(ax, sel, xa, ya, p)
        if xa.log:
            ax.set_xscale("log")
        if ya.log:
            ax.set_yscale("log")
        ax.set_xlabel(xa.name)
        ax.set_ylabel(ya.name)
        _panel_title(ax, label, p)
        _panel_text(ax, p)
    for k in range(n, nrows * ncols):
        axs[k // ncols][k % ncols].set_visible(False)
    handles: list[Any] = []
    if metric:
        if mappable is not None:
            fig.colorbar(mappable, ax=axs, shrink=0.8, label=metric)
        handles.append(Patch(color="#bdbdbd", label="diverged / error"))
    else:
        present = {r.get("outcome") for r in rows}
        handles += [Patch(color=COLORS[o], label=o) for o in OUTCOMES if o in present]
    same = _same_boundaries(rows)
    for basis, color, style in BASES:
        if any(r.get(f"{basis}.margin") is not None for r in rows):
            lab = ("condition: printed = supported" if same else f"{basis} condition")
            handles.append(Line2D([], [], color=color, linestyle=style, label=lab))
            if same:
                break
    if summary.get("violations"):
        handles.append(Line2D([], [], color="red", marker="x", linestyle="",
                              label="INSIDE A CONDITION, DIVERGED"))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=8, frameon=False)
    what = metric or "outcome"
    fig.suptitle(f"{title + ': ' if title else ''}{what} over {xa.name} × {ya.name}",
                 fontsize=10)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _same_boundaries(rows: list[dict[str, Any]]) -> bool:
    return all(r.get("printed.margin") == r.get("supported.margin") for r in rows)


def _boundaries_grid(ax: Any, sel: list[dict[str, Any]], xa: Axis, ya: Axis) -> None:
    same = _same_boundaries(sel)
    for basis, color, style in BASES:
        z = _reduce(sel, xa, ya, f"{basis}.margin", min)
        if np.all(np.isnan(z)) or not (np.nanmin(z) < 0 < np.nanmax(z)):
            continue
        if min(z.shape) < 2:
            continue
        ax.contour(np.asarray(xa.values), np.asarray(ya.values), np.ma.masked_invalid(z),
                   levels=[0.0], colors=color, linestyles=style, linewidths=1.8)
        if same:
            return


def _boundaries_scatter(ax: Any, sel: list[dict[str, Any]], xa: Axis, ya: Axis) -> None:
    same = _same_boundaries(sel)
    for basis, color, style in BASES:
        pts = [(float(r[xa.name]), float(r[ya.name]), float(r[f"{basis}.margin"]))
               for r in sel if r.get(f"{basis}.margin") is not None]
        if len(pts) < 3:
            continue
        x, y, m = (np.array(c) for c in zip(*pts, strict=True))
        if not (m.min() < 0 < m.max()):
            continue
        tx = np.log(x) if xa.log else x
        ty = np.log(y) if ya.log else y
        try:
            import matplotlib.tri as mtri

            tri = mtri.Triangulation(tx, ty)
            cs = ax.tricontour(tri, m, levels=[0.0], colors=color, linestyles=style,
                               linewidths=1.8)
            if xa.log or ya.log:  # contour drawn in log coordinates: move its paths back
                for path in cs.get_paths():
                    v = path.vertices
                    if xa.log:
                        v[:, 0] = np.exp(v[:, 0])
                    if ya.log:
                        v[:, 1] = np.exp(v[:, 1])
        except (ValueError, RuntimeError):
            continue  # collinear points: no triangulation, no boundary drawn
        if same:
            return


def _violations(ax: Any, sel: list[dict[str, Any]], xa: Axis, ya: Axis, p: dict[str, Any]
                ) -> None:
    keys = {k for b, _, _ in BASES if p.get(b) for k in p[b]["violations"]}
    pts = [(float(r[xa.name]), float(r[ya.name])) for r in sel if r["key"] in keys]
    if pts:
        ax.scatter(*zip(*pts, strict=True), marker="x", color="red", s=60, linewidths=2,
                   zorder=5)


def _panel_title(ax: Any, label: str, p: dict[str, Any]) -> None:
    bad = {b: len(p[b]["violations"]) for b, _, _ in BASES if p.get(b) and p[b]["violations"]}
    if bad:
        what = " and ".join(f"{n} inside the {b}" for b, n in bad.items())
        ax.set_title(f"{label}\nFINDING: {what} condition DIVERGED", color="red",
                     fontweight="bold", fontsize=9)
    else:
        ax.set_title(label, fontsize=10)


def _panel_text(ax: Any, p: dict[str, Any]) -> None:
    lines = []
    same = bool(p.get("printed")) and p.get("printed") == p.get("supported")
    for b, _, _ in BASES:
        if p.get(b):
            name = "the condition (printed = supported)" if same else f"the {b} condition"
            lines.append(f"stable outside {name}: {100 * p[b]['stable_outside_fraction']:.0f} "
                         f"% of points; inside & diverged: {len(p[b]['violations'])}")
            if same:
                break
    if not lines and p:
        lines.append("no gain condition (any positive gains)")
    if lines:
        ax.text(0.01, 0.01, "\n".join(lines), transform=ax.transAxes, fontsize=7,
                va="bottom", ha="left", bbox={"facecolor": "white", "alpha": 0.8,
                                              "edgecolor": "none", "pad": 2})

"""The maps: one PNG per pair of numeric axes (and per ``--map-metric``), one panel per
combination of the listed axes (controller, arm, wave_loss ...).

What a panel shows, so that a reader needs nothing else:

- **each sample point as a marker** coloured by its outcome (:mod:`teleopnet.sweep.outcome`;
  with more than two numeric axes, the worst over the axes not drawn), over faint cells of the
  same colours; a point's side of a line is where its marker lies, never a cell's colour;
- **the conditions' boundaries as exact lines** (:mod:`teleopnet.sweep.lines`: where the law's
  own closed-form condition changes verdict), the printed one solid black, the proof-supported
  one dashed blue, one line where they coincide; and for P+d / PD+d over B × T the 1-DOF
  difference mode's boundary B*(T̄) (dotted purple) for the panel's arm;
- **units** on every axis and colour bar (:mod:`teleopnet.sweep.labels`), the fixed parameters
  (the law's gains not swept, the arm, the delay, the run length) in the titles;
- the findings (:mod:`teleopnet.sweep.findings`: conservatism, points inside a condition that
  diverged, marked ✕ and turning the panel's title red) as a note under the panel, the legend
  below all panels, neither over the data (:mod:`teleopnet.sweep.layout` checks it).

A metric map colours cells by the worst value over the axes not drawn (the minimum of a ``*_min``
metric, else the maximum; diverged and failed points grey): a diverging colour map centred at 0
only when the values have both signs, a sequential one otherwise, and a note instead of a
colour scale when the values are all equal (a flat map is not data). A random design is drawn
as markers only.
"""

from __future__ import annotations

import itertools
import math
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.scenario import Scenario
from teleopnet.sweep.axes import Axis
from teleopnet.sweep.findings import BASES, facets, summarize
from teleopnet.sweep.outcome import OUTCOMES

__all__ = ["COLORS", "draw_maps", "figures", "summarize"]

COLORS = {"converged": "#2e9e44", "decaying": "#9ccc3c", "marginal": "#f2c12e",
          "active channel": "#9b59b6", "diverged": "#d62728", "error": "#9e9e9e"}
STYLE: dict[str, tuple[str, Any]] = {"printed": ("black", "-"), "supported": ("#1f5fbf", "--")}
DM_STYLE: tuple[str, Any] = ("#8e44ad", ":")
GREY = "#bdbdbd"
PANEL_W, PANEL_H = 4.6, 4.3  # inches per panel; + room for the titles and the legend
DPI = 72


def draw_maps(rows: list[dict[str, Any]], axes: list[Axis], out: Path,
              metrics: Sequence[str] = (), title: str = "",
              summary: dict[str, Any] | None = None, base: Scenario | None = None
              ) -> list[Path]:
    """The PNGs of the sweep (``map-X-Y.png``, ``map-X-Y-METRIC.png``) into ``out``.
    ``base``: the sweep's scenario (the exact condition lines and the fixed parameters need
    it; without it the maps have neither)."""
    import matplotlib.pyplot as plt

    paths = []
    for name, fig in figures(rows, axes, metrics, title, summary, base):
        fig.savefig(out / name, dpi=DPI)
        plt.close(fig)
        paths.append(out / name)
    return paths


def figures(rows: list[dict[str, Any]], axes: list[Axis], metrics: Sequence[str] = (),
            title: str = "", summary: dict[str, Any] | None = None,
            base: Scenario | None = None) -> Iterator[tuple[str, Any]]:
    """(file name, matplotlib Figure) of each map, drawn at its default size."""
    import matplotlib

    matplotlib.use("Agg")
    numeric = [a for a in axes if a.numeric and (a.is_range or len(a.values) > 1)]
    if len(numeric) < 2:
        return
    summary = summary or summarize(rows, axes)
    cache: dict[Any, Any] = {}
    for xa, ya in itertools.combinations(numeric, 2):
        for metric in (None, *metrics):
            m = _Map(rows, axes, xa, ya, metric, title, summary, base, cache)
            yield (f"map-{xa.name}-{ya.name}" + (f"-{metric}" if metric else "") + ".png",
                   m.draw())


class _Map:
    """One figure: its panels, lines, notes, legend and titles (see module)."""

    def __init__(self, rows: list[dict[str, Any]], axes: list[Axis], xa: Axis, ya: Axis,
                 metric: str | None, title: str, summary: dict[str, Any],
                 base: Scenario | None, cache: dict[Any, Any]) -> None:
        self.rows, self.xa, self.ya, self.metric = rows, xa, ya, metric
        self.title, self.summary, self.base, self.cache = title, summary, base, cache
        self.listed = [a for a in axes if not a.numeric]
        numeric = [a for a in axes if a.numeric and (a.is_range or len(a.values) > 1)]
        self.undrawn = [a.name for a in numeric if a.name not in (xa.name, ya.name)]
        self.grid = all(bool(a.values) for a in (xa, ya))
        self.controllers = sorted({str(r.get("controller")) for r in rows
                                   if r.get("controller") is not None}
                                  or ({base.controller} if base else set()))
        self.handles: dict[str, Any] = {}
        self.scale = _metric_scale(rows, metric) if metric else None
        self._dm_note: str | None = None

    def draw(self) -> Any:
        import matplotlib.pyplot as plt

        from teleopnet.sweep.layout import fit_legend

        panels = facets(self.rows, self.listed)
        ncols = min(len(panels), 4)
        nrows = math.ceil(len(panels) / ncols)
        fig, axs = plt.subplots(nrows, ncols, squeeze=False, constrained_layout=True,
                                figsize=(PANEL_W * ncols + (1.2 if self.metric else 0),
                                         PANEL_H * nrows + 1.6))
        for k, (label, fixed, sel) in enumerate(panels):
            self._panel(axs[k // ncols][k % ncols], label, fixed, sel)
        for k in range(len(panels), nrows * ncols):
            axs[k // ncols][k % ncols].set_visible(False)
        if (self.scale is not None and self.scale.mappable is not None
                and self.scale.constant is None):
            cb = fig.colorbar(self.scale.mappable, ax=axs, shrink=0.8, label=self.scale.label)
            cb.ax.set_gid("colorbar")
        order = [f"o:{o}" for o in OUTCOMES]
        keys = sorted(self.handles, key=lambda k: (order.index(k) if k in order
                                                   else len(order), k.startswith("v")))
        fit_legend(fig, [self.handles[k] for k in keys])
        fig.suptitle(self._suptitle(fig), fontsize=10)
        return fig

    def _suptitle(self, fig: Any) -> str:
        from teleopnet.sweep.labels import metric_label, run_text

        what = metric_label(self.metric) if self.metric else "outcome"
        head = f"{self.title + ': ' if self.title else ''}{what} over {self.xa.name} × " \
               f"{self.ya.name}"
        swept = [a.name for a in self.listed] + [self.xa.name, self.ya.name, *self.undrawn]
        tail = run_text(self.base, swept) if self.base else ""
        if self.undrawn:
            tail += f"; worst over {', '.join(self.undrawn)}"
        width = max(40, int(fig.get_figwidth() * 72 / 5.6))  # ≈ characters at 10 pt
        return textwrap.fill(f"{head} — {tail}" if tail else head, width,
                             break_on_hyphens=False)

    def _panel(self, ax: Any, label: str, fixed: dict[str, Any],
               sel: list[dict[str, Any]]) -> None:
        xlim, ylim = _limits(self.xa, sel), _limits(self.ya, sel)
        if not sel or xlim is None or ylim is None:
            _empty(ax, f"{label}\nno point of this panel ran")
            return
        if self.metric:
            self._metric_panel(ax, sel)
        else:
            self._outcome_panel(ax, sel)
        self._lines(ax, fixed, sel, xlim, ylim)
        if _violations(ax, sel, self.xa, self.ya, self.summary["panels"].get(label, {})):
            self.handles.setdefault("v", _cross_handle())
        _axes_style(ax, self.xa, self.ya, xlim, ylim, self.controllers)
        self._titles(ax, label, fixed, sel)

    def _outcome_panel(self, ax: Any, sel: list[dict[str, Any]]) -> None:
        codes = [{**r, "_code": OUTCOMES.index(r.get("outcome", "error"))} for r in sel]
        if self.grid:
            from matplotlib.colors import BoundaryNorm, ListedColormap

            z = _reduce(codes, self.xa, self.ya, "_code", max)
            ax.pcolormesh(_edges(self.xa), _edges(self.ya), np.ma.masked_invalid(z),
                          cmap=ListedColormap([COLORS[o] for o in OUTCOMES]), alpha=0.35,
                          norm=BoundaryNorm(np.arange(len(OUTCOMES) + 1) - 0.5, len(OUTCOMES)))
        pts = _points(codes, self.xa, self.ya, "_code", max)
        for code in sorted({int(c) for _, _, c in pts}):
            o = OUTCOMES[code]
            xs = [x for x, _, c in pts if c == code]
            ys = [y for _, y, c in pts if c == code]
            ax.scatter(xs, ys, s=_marker_size(self.xa, self.ya), c=COLORS[o],
                       edgecolors="black", linewidths=0.5, zorder=4, gid="outcomes")
            self.handles.setdefault(
                f"o:{o}", _marker_handle(COLORS[o], f"{o} (a run)"))

    def _metric_panel(self, ax: Any, sel: list[dict[str, Any]]) -> None:
        assert self.scale is not None and self.metric is not None
        sc, metric = self.scale, self.metric
        ok = [r for r in sel if r.get("outcome") not in ("diverged", "error")]
        worse = min if metric.endswith("_min") else max
        bad = [r for r in sel if r.get("outcome") in ("diverged", "error")]
        if self.grid:
            z = _reduce(ok, self.xa, self.ya, metric, worse)
            if bad:
                zb = _reduce([{**r, "_bad": 1.0} for r in bad], self.xa, self.ya, "_bad", max)
                ax.pcolormesh(_edges(self.xa), _edges(self.ya),
                              np.ma.masked_invalid(np.where(np.isnan(z), zb, np.nan)),
                              cmap=_single(GREY), vmin=0, vmax=2)
            m = ax.pcolormesh(_edges(self.xa), _edges(self.ya), np.ma.masked_invalid(z),
                              cmap=sc.cmap, norm=sc.norm, gid="metric")
        else:
            pts = _points(ok, self.xa, self.ya, metric, worse)
            m = ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=30, zorder=4,
                           c=[p[2] for p in pts], cmap=sc.cmap, norm=sc.norm, gid="metric")
        sc.mappable = sc.mappable or m
        pts = _points(sel, self.xa, self.ya, "point", max)
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=6, c="black", zorder=4)
        self.handles.setdefault("m:dot", _marker_handle("black", "sample point", 4))
        if bad:
            self.handles.setdefault("m:bad", _patch(GREY, "diverged / could not run"))
        if sc.constant is not None and math.isfinite(sc.constant):
            self.handles.setdefault("m:const", _patch(sc.constant_color, sc.constant_text))

    def _lines(self, ax: Any, fixed: dict[str, Any], sel: list[dict[str, Any]],
               xlim: tuple[float, float], ylim: tuple[float, float]) -> None:
        if self.base is None or self.undrawn:
            return
        from teleopnet.sweep.lines import condition_lines, difference_mode_line

        controller = str(fixed.get("controller", self.controllers[0]))
        lines = condition_lines(self.base, {**fixed, "controller": controller}, self.xa,
                                self.ya, xlim, ylim, self.cache)
        same = _same(lines.get("printed", []), lines.get("supported", []))
        for basis in BASES:
            color, style = STYLE[basis]
            for x, y in lines.get(basis, []):
                ax.plot(x, y, color=color, linestyle=style, linewidth=1.8, zorder=3)
            if lines.get(basis):
                lab = "condition: printed = proof-supported" if same else (
                    "printed condition" if basis == "printed" else "proof-supported condition")
                self.handles.setdefault(f"l:{lab}", _line_handle(color, style, lab))
            if same:
                break
        t_axis = self.ya if self.ya.name == "delay_s" else self.xa
        dm = difference_mode_line(self.base, controller, fixed, self.xa, self.ya,
                                  ylim if t_axis is self.ya else xlim)
        if dm is not None:
            b = np.where(dm.B > 0, dm.B, np.nan)
            xy = (b, dm.T) if t_axis is self.ya else (dm.T, b)
            ax.plot(*xy, color=DM_STYLE[0], linestyle=DM_STYLE[1], linewidth=2.2,
                    zorder=3.5)  # over the dashed line it nearly follows on heavy arms
            self.handles.setdefault("l:dm", _line_handle(
                *DM_STYLE, "1-DOF difference mode: stable for B > B*(T̄)"))
            self._dm_note = (f"B* for m = {dm.m:.3g} kg·m²"
                             + (" (≤ 0 at every T: stable for all B)"
                                if not np.any(dm.B > 0) else ""))

    def _titles(self, ax: Any, label: str, fixed: dict[str, Any],
                sel: list[dict[str, Any]]) -> None:
        from teleopnet.sweep.labels import fixed_gains

        p = self.summary["panels"].get(label, {})
        bad = {b: len(p[b]["violations"]) for b in BASES if p.get(b) and p[b]["violations"]}
        head = label.replace("arm=", "arm ").replace(", ", " · ")
        controller = str(fixed.get("controller", self.controllers[0]))
        gains = (fixed_gains(self.base, controller,
                             [*fixed, self.xa.name, self.ya.name, *self.undrawn])
                 if self.base else "")
        lines = [head] + ([gains] if gains else [])
        if bad:
            what = " and ".join(f"{n} inside the {b}" for b, n in bad.items())
            lines.append(f"FINDING: {what} condition diverged")
        ax.set_title(_wrap("\n".join(lines), 50), fontsize=9, color="red" if bad else "black",
                     fontweight="bold" if bad else "normal")
        note = _findings(p, sel, self.scale, self.metric)
        dm = getattr(self, "_dm_note", None)
        self._dm_note = None
        if dm:
            note.append(dm)
        if note:
            ax.annotate(_wrap("\n".join(note), 66), xy=(0.0, 0.0),  # under the x label
                        xycoords=("axes fraction", ax.xaxis.label),
                        xytext=(0, -3), textcoords="offset points", ha="left", va="top",
                        fontsize=7, gid="note", annotation_clip=False)


class _Scale:
    """A metric map's colour scale (see module)."""

    def __init__(self, cmap: Any, norm: Any, label: str, constant: float | None = None,
                 constant_text: str = "") -> None:
        self.cmap, self.norm, self.label = cmap, norm, label
        self.constant, self.constant_text = constant, constant_text
        self.constant_color = "#cfd8dc"
        self.mappable: Any = None


def _metric_scale(rows: list[dict[str, Any]], metric: str) -> _Scale:
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    from teleopnet.sweep.labels import metric_label

    label = metric_label(metric)
    vals = [float(r[metric]) for r in rows if isinstance(r.get(metric), (int, float))
            and r.get("outcome") not in ("diverged", "error") and math.isfinite(float(r[metric]))]
    if not vals:
        return _Scale(_single("#cfd8dc"), Normalize(0, 1), label, math.nan,
                      f"{label}: no value (every run diverged or failed)")
    lo, hi = min(vals), max(vals)
    if hi - lo <= 1e-12 * max(1.0, abs(lo), abs(hi)):  # flat: a note, not a colour scale
        s = _Scale(_single("#cfd8dc"), Normalize(lo - 1, hi + 1), label, lo,
                   f"{label} = {lo:.3g} at every point")
        return s
    if lo < 0 < hi:  # signed: diverging, centred at 0, symmetric
        a = max(-lo, hi)
        return _Scale(plt.get_cmap("RdBu"), Normalize(-a, a), label)
    if hi <= 0:  # all ≤ 0 (e.g. min E(t)): 0 pale yellow (not white: no value), darkest red
        return _Scale(plt.get_cmap("YlOrRd_r"), Normalize(lo, 0.0), label)
    return _Scale(plt.get_cmap("viridis"), Normalize(lo, hi), label)


def _findings(p: dict[str, Any], sel: list[dict[str, Any]], scale: _Scale | None,
              metric: str | None) -> list[str]:
    out = []
    same = bool(p.get("printed")) and p.get("printed") == p.get("supported")
    for b in BASES:
        if p.get(b):
            name = "the condition (printed = supported)" if same else (
                "the printed condition" if b == "printed" else "the proof's condition")
            out.append(f"stable outside {name}: {100 * p[b]['stable_outside_fraction']:.0f} % "
                       f"of points; inside it and diverged: {len(p[b]['violations'])} of "
                       f"{p[b]['inside']}")
            if same:
                break
    if not out and p:
        out.append("no gain condition (any positive gains)")
    if p.get("short_runs"):
        out.append(f"{p['short_runs']} run(s) not diverged but shorter than 8 periods of "
                   "their slowest oscillation (growth.short)")
    if scale is not None and scale.constant is not None:
        out.append(scale.constant_text)
    elif metric:
        vals = {float(r[metric]) for r in sel if isinstance(r.get(metric), (int, float))
                and r.get("outcome") not in ("diverged", "error")}
        if len(vals) == 1:
            out.append(f"{metric} = {vals.pop():.3g} at every point of this panel")
    return out


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.fill(line, width, break_on_hyphens=False)
                     for line in text.split("\n"))


def _empty(ax: Any, text: str) -> None:
    ax.set_axis_off()
    ax.set_gid("empty")
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9)


def _same(a: list[Any], b: list[Any]) -> bool:
    if len(a) != len(b):
        return False
    return all(ya.shape == yb.shape and np.allclose(xa, xb, equal_nan=True)
               and np.allclose(ya, yb, equal_nan=True)
               for (xa, ya), (xb, yb) in zip(a, b, strict=True))


def _limits(a: Axis, sel: list[dict[str, Any]]) -> tuple[float, float] | None:
    if a.values:
        e = _edges(a)
        return float(e[0]), float(e[-1])
    vs = [float(r[a.name]) for r in sel if isinstance(r.get(a.name), (int, float))]
    if not vs:
        return None
    lo, hi = (a.low or min(vs)), (a.high or max(vs))
    return (lo, hi) if hi > lo else None


def _edges(a: Axis) -> np.ndarray:
    v = np.log(np.asarray(a.values, dtype=float)) if a.log else np.asarray(a.values, dtype=float)
    if len(v) == 1:
        half = 0.1 if a.log else 0.5 * max(abs(v[0]), 1.0)
        mid = np.array([v[0] - half, v[0] + half])
    else:
        inner = (v[1:] + v[:-1]) / 2
        mid = np.concatenate([[v[0] - (inner[0] - v[0])], inner, [v[-1] + (v[-1] - inner[-1])]])
    return np.exp(mid) if a.log else mid


def _reduce(sel: list[dict[str, Any]], xa: Axis, ya: Axis, field: str, how: Any) -> np.ndarray:
    """A (len(y), len(x)) array of ``how`` over the rows at each (x, y); NaN where none."""
    xs, ys = list(xa.values), list(ya.values)
    z = np.full((len(ys), len(xs)), np.nan)
    for x, y, v in _points(sel, xa, ya, field, how):
        z[ys.index(y), xs.index(x)] = v
    return z


def _points(sel: list[dict[str, Any]], xa: Axis, ya: Axis, field: str, how: Any
            ) -> list[tuple[float, float, float]]:
    """(x, y, ``how`` of the field over the rows there): one per distinct sample point."""
    cells: dict[tuple[float, float], list[float]] = {}
    for r in sel:
        v = r.get(field)
        if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            continue
        if not isinstance(r.get(xa.name), (int, float)) or not isinstance(r.get(ya.name),
                                                                          (int, float)):
            continue
        cells.setdefault((float(r[xa.name]), float(r[ya.name])), []).append(float(v))
    return [(x, y, how(vs)) for (x, y), vs in cells.items()]


def _marker_size(xa: Axis, ya: Axis) -> float:
    n = max(len(xa.values), len(ya.values), 8)
    return float(min(40.0, max(10.0, 2600.0 / n**2)))


def _violations(ax: Any, sel: list[dict[str, Any]], xa: Axis, ya: Axis, p: dict[str, Any]
                ) -> bool:
    """Mark the points inside a condition that diverged (✕); whether there were any."""
    keys = {k for b in BASES if p.get(b) for k in p[b]["violations"]}
    pts = [(float(r[xa.name]), float(r[ya.name])) for r in sel if r["key"] in keys]
    if pts:
        ax.scatter(*zip(*pts, strict=True), marker="x", color="black", s=70, linewidths=1.6,
                   zorder=5)
    return bool(pts)


def _axes_style(ax: Any, xa: Axis, ya: Axis, xlim: tuple[float, float],
                ylim: tuple[float, float], controllers: list[str]) -> None:
    from teleopnet.sweep.labels import axis_label

    for a, lim, axis, set_scale, set_lim in ((xa, xlim, ax.xaxis, ax.set_xscale, ax.set_xlim),
                                             (ya, ylim, ax.yaxis, ax.set_yscale, ax.set_ylim)):
        if a.log:
            set_scale("log")
            _log_ticks(axis, a, lim)
        set_lim(*lim)
    ax.set_xlabel(axis_label(xa.name, controllers), fontsize=9)
    ax.set_ylabel(axis_label(ya.name, controllers), fontsize=9)


def _log_ticks(axis: Any, a: Axis, lim: tuple[float, float]) -> None:
    """Plain-number ticks on a log axis: the sampled values when few, else 1-2-5 per decade
    (a log axis of 1…16 would otherwise show 10⁰ and 10¹ only)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullLocator

    if a.values and len(a.values) <= 7:
        axis.set_major_locator(FixedLocator([float(v) for v in a.values]))
    else:
        decades = math.log10(lim[1] / lim[0])
        subs = (1.0, 2.0, 3.0, 5.0) if decades <= 2 else (1.0, 2.0, 5.0) if decades <= 3 else (
            1.0,)
        axis.set_major_locator(LogLocator(base=10, subs=subs))
    axis.set_minor_locator(NullLocator())
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))


def _single(color: str) -> Any:
    from matplotlib.colors import ListedColormap

    return ListedColormap([color])


def _patch(color: str, label: str) -> Any:
    from matplotlib.patches import Patch

    return Patch(color=color, label=label)


def _marker_handle(color: str, label: str, size: float = 7) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], marker="o", linestyle="", markerfacecolor=color,
                  markeredgecolor="black", markeredgewidth=0.5, markersize=size, label=label)


def _cross_handle() -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], marker="x", color="black", linestyle="", markersize=8,
                  markeredgewidth=1.6, label="inside a condition, diverged (a FINDING)")


def _line_handle(color: str, style: Any, label: str) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], color=color, linestyle=style, linewidth=1.8, label=label)

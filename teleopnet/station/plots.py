"""The station's live plots (viser's uPlot) and its status panel.

Plots, one point per sample of :meth:`Plots.append` over a sliding window (live) or the whole run
(replay): the tracking error ``|q_l − q_r|``; the delay each way, each receiving site's estimate
beside the proxy's ground truth; the Ṫ estimates (Remark 4) of both sites; the channel energy
``E(t)`` (25) and the sum ``V₁+V₂+E−κ`` (A1's κ and V₃'s coupling terms left out: not the
paper's V ≥ 0, see ``teleopnet.energy``); the felt and contact force magnitudes. Missing values
(a site not heard yet, no proxy) are drawn flat at the last known value (uPlot's autoscale does
not take NaN).
"""

from __future__ import annotations

import html
import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from teleopnet.energy import SHOWN_KEYS, SHOWN_NOTE, SHOWN_SUM, SHOWN_SUM_KEY, SHOWN_V2

__all__ = ["PLOTS", "WAITING_NOTE", "Plots", "status_html"]

#: shown in the Status and Plots panels until the first value arrives
WAITING_NOTE = "waiting for data"

#: plot title → series (name, colour, key of the sample dict)
PLOTS: dict[str, list[tuple[str, str, str]]] = {
    "tracking error |q_l − q_r| (rad)": [("|e|", "#1f77b4", "error")],
    "delay (ms): site estimate vs proxy": [
        ("r→l site", "#d62728", "delay_rl"), ("r→l proxy", "#ff9896", "delay_rl_proxy"),
        ("l→r site", "#2ca02c", "delay_lr"), ("l→r proxy", "#98df8a", "delay_lr_proxy")],
    "Ṫ estimates": [("local", "#1f77b4", "tdot_l"), ("remote", "#ff7f0e", "tdot_r")],
    f"energy (J): E(t) (25) and {SHOWN_SUM} (κ, V₃ left out)": [
        ("E(t)", "#9467bd", "E"), (SHOWN_SUM, "#8c564b", SHOWN_SUM_KEY),
        ("plant port", "#17becf", "E_plant_port")],
    "force (N): felt and contact": [("felt", "#c71585", "felt"),
                                    ("contact", "#d62728", "contact")],
}


def _ffill(vals: Sequence[float | None]) -> np.ndarray:
    out = np.empty(len(vals), dtype=np.float64)
    last = 0.0
    for i, v in enumerate(vals):
        if v is not None and math.isfinite(v):
            last = float(v)
        out[i] = last
    return out


class Plots:
    """uPlot charts in a GUI folder; ``window`` samples kept (None: all)."""

    def __init__(self, server: Any, window: int | None = 600, *, order: float = 3,
                 waiting: str | None = None) -> None:
        from viser import uplot

        self.server = server
        self.t: deque[float] = deque(maxlen=window)
        self.series: dict[str, deque[float | None]] = {
            key: deque(maxlen=window) for s in PLOTS.values() for _, _, key in s}
        self.handles: list[tuple[Any, list[str]]] = []
        self.has_data = False  # a value (not None) was appended
        self.note: Any = None
        with server.gui.add_folder("Plots", order=order):
            if waiting is not None:  # until the first value: the charts are empty
                self.note = server.gui.add_markdown(f"*{waiting}*")
            for title, ss in PLOTS.items():
                data = (np.zeros(2), *[np.zeros(2) for _ in ss])
                h = server.gui.add_uplot(
                    data=data,
                    series=(uplot.Series(label="t (s)"),
                            *[uplot.Series(label=name, stroke=col, width=1.5)
                              for name, col, _ in ss]),
                    title=title, aspect=2.2,
                    scales={"x": uplot.Scale(time=False, auto=True),
                            "y": uplot.Scale(auto=True)},
                    legend=uplot.Legend(show=True))
                self.handles.append((h, [key for _, _, key in ss]))

    def append(self, t: float, values: dict[str, float | None]) -> None:
        self.t.append(t)
        for key, d in self.series.items():
            v = values.get(key)
            d.append(v)
            if v is not None:
                self.has_data = True

    def clear(self) -> None:
        self.t.clear()
        for d in self.series.values():
            d.clear()

    def flush(self) -> None:
        """Send the windows to the page."""
        if len(self.t) < 2:
            return
        if self.note is not None and self.has_data:
            self.note.visible = False
            self.note = None
        t = np.asarray(self.t, dtype=np.float64)
        for h, keys in self.handles:
            h.data = (t, *[_ffill(self.series[k]) for k in keys])


_STATE_COLOUR = {"running": "#1a7f37", "waiting": "#9a6700", "safe-hold": "#cf222e",
                 "PEER LOST": "#cf222e", "gone": "#cf222e"}


def _span(text: str, colour: str, bold: bool = True) -> str:
    w = "font-weight:600;" if bold else ""
    return f'<span style="color:{colour};{w}">{html.escape(text)}</span>'


def _ms(v: Any) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "—"
    return f"{x * 1e3:.1f} ms" if math.isfinite(x) else "—"


def status_html(d: Any, now: float, extra: Sequence[str] = ()) -> str:
    """The status panel from a :class:`teleopnet.dash.Dashboard`: each site's state (running /
    safe hold / waiting / PEER LOST), loop figures, delays; PASSIVE / NOT PASSIVE; alerts."""
    rows = []
    for side in ("local", "remote"):
        st = d.status(side, now)
        m = d.views[side].msg or {}
        if st == "live":
            state = str(m.get("state", "—"))
            label = {"safe-hold": "SAFE HOLD"}.get(state, state)
        else:
            state = label = {"silent": "PEER LOST", "gone": "PEER LOST",
                             "waiting": "waiting"}[st]
        lp, ch = m.get("loop") or {}, m.get("channel") or {}
        cpu = lp.get("cpu_percent")
        rows.append(
            f"<b>{side}</b> {_span(label, _STATE_COLOUR.get(state, '#57606a'))} · "
            f"late {lp.get('late_ticks', '—')} · CPU "
            f"{'—' if cpu is None else f'{float(cpu):.0f}%'} · delay in {_ms(ch.get('delay_s'))}")
    e = d.energy(now)
    if e is None:
        rows.append(_span("energy: waiting for both sites", "#57606a", bold=False))
    else:
        mark = _span("PASSIVE", "#1a7f37") if e["passive"] else _span("NOT PASSIVE", "#cf222e")
        v1, v2, ee, tot = ("—" if e[k] is None else f"{e[k]:.3g} J" for k in SHOWN_KEYS)
        rows.append(f"{mark} <small>{html.escape(e['why'])}</small><br>"
                    f"<small>V₁ {v1} · {SHOWN_V2} {v2} · E(t) {ee} · {SHOWN_SUM} {tot}"
                    f"<br>({html.escape(SHOWN_NOTE)})</small>")
    prox = d.status("proxy", now)
    rows.append(f"<small>proxy: {html.escape(prox)}</small>")
    alerts = []
    for side in ("local", "remote", "proxy"):
        if d.status(side, now) == "live":
            alerts += [f"{side}: {a}" for a in (d.views[side].msg or {}).get("alerts") or []]
    for a in alerts[:4]:
        rows.append(_span(a, "#cf222e", bold=False))
    rows += [html.escape(x) for x in extra]
    return '<div style="font-size:0.85em;line-height:1.5">' + "<br>".join(rows) + "</div>"

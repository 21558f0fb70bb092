"""``teleop-dash`` (``teleop dash``): the live terminal dashboard of a teleoperation session.

It joins the Zenoh network like any peer (``--session``, ``--connect``, ``--listen``,
``--zenoh-config``, as the sites), so it runs on any host that reaches one of them, and only
*subscribes*: the sites' and the proxy's decimated telemetry (``teleop/<session>/*/telemetry``,
:mod:`teleopnet.telemetry`) and their liveliness tokens (``teleop/<session>/*/alive/**``). It never
publishes to the control keys and cannot slow a control loop (telemetry is published with
congestion DROP at low priority).

Screen (fits 80×24): both sites side by side (state, loop rate, jitter, late ticks, CPU,
tracking error, the incoming channel: the site's delay estimate beside the proxy's ground truth,
Ṫ̂, γ, loss, rejected), an energy panel (V₁, V₂ − κ, E(t) and their sum ``V₁+V₂+E−κ``: A1's
κ and V₃'s coupling terms left out, so not the paper's V ≥ 0, see ``teleopnet.energy``; with a
PASSIVE / NOT PASSIVE mark: E(t) ≥ 0 for the wave laws, and every gain condition the proofs
support holding for the measured delay bound, the sites' ``gain_conditions``, see ``telemetry``),
sparklines of tracking error, delay and energy over the last ~15 s, with an external plant
(``--plant external``) the site–plant port's energy per site (:func:`plant_port_text`), and
the alerts. A site whose
telemetry stops for ``--lost-after`` seconds is marked *silent*, one whose liveliness token
disappears *gone*; a restarted site (new pid) starts fresh trend lines. ``q`` or Ctrl-C exits.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from teleopnet.energy import SHOWN_KEYS, SHOWN_SUM, SHOWN_SUM_KEY, SHOWN_V2, shown_terms
from teleopnet.errors import TeleopError

__all__ = ["Dashboard", "add_parser", "cmd_dash", "main", "render", "sparkline"]

SIDES = ("local", "remote")
HISTORY = 60  # samples per sparkline (4 Hz → 15 s)
BARS = "▁▂▃▄▅▆▇█"


def sparkline(values: Sequence[float | None], width: int) -> str:
    """``values`` (newest last; None is a gap) as ``width`` block characters, scaled to their
    own min..max."""
    vals = list(values)[-width:]
    fin = [v for v in vals if v is not None and math.isfinite(v)]
    if not fin:
        return " " * width
    lo, hi = min(fin), max(fin)
    span = hi - lo
    out = []
    for v in vals:
        if v is None or not math.isfinite(v):
            out.append(" ")
        elif span <= 0:
            out.append(BARS[0])
        else:
            out.append(BARS[min(len(BARS) - 1, int((v - lo) / span * len(BARS)))])
    return "".join(out).rjust(width)


#: a site–plant port energy below −this (J) is shown as created energy (rounding stays far
#: under it)
PORT_ROUNDING_J = 1e-6


@dataclass
class SiteView:
    """What the dashboard knows of one side (local, remote or proxy)."""

    msg: dict[str, Any] | None = None
    last_rx: float = -math.inf  # monotonic time of the newest telemetry
    pid: Any = None
    alive: bool | None = None  # liveliness token: True present, False gone, None unknown
    restarts: int = 0
    hist_err: deque[float | None] = field(default_factory=lambda: deque(maxlen=HISTORY))
    hist_delay: deque[float | None] = field(default_factory=lambda: deque(maxlen=HISTORY))


class Dashboard:
    """The dashboard's state: fed by the Zenoh callbacks, read by :func:`render`."""

    def __init__(self, session: str, lost_after_s: float = 1.5) -> None:
        self.session = session
        self.lost_after_s = lost_after_s
        self.views = {s: SiteView() for s in (*SIDES, "proxy")}
        self.hist_energy: deque[float | None] = deque(maxlen=HISTORY)
        self.lock = threading.Lock()
        self.received = 0

    def on_telemetry(self, side: str, msg: dict[str, Any], now: float) -> None:
        if side not in self.views:
            return
        with self.lock:
            v = self.views[side]
            pid = msg.get("pid")
            if v.pid is not None and pid != v.pid:  # the process restarted
                v.restarts += 1
                v.hist_err.clear()
                v.hist_delay.clear()
            v.pid, v.msg, v.last_rx = pid, msg, now
            v.alive = True if v.alive is None else v.alive
            self.received += 1

    def on_alive(self, side: str, present: bool) -> None:
        if side in self.views:
            with self.lock:
                self.views[side].alive = present

    def status(self, side: str, now: float) -> str:
        """``live``, ``silent`` (telemetry stopped), ``gone`` (token gone) or ``waiting``."""
        v = self.views[side]
        if v.alive is False:
            return "gone"
        if v.msg is None:
            return "waiting"
        if now - v.last_rx > self.lost_after_s:
            return "silent"
        return "live"

    def sample(self, now: float) -> None:
        """Append one point to the trend lines (called at the render rate)."""
        with self.lock:
            for s in SIDES:
                v = self.views[s]
                live = v.msg is not None and self.status(s, now) == "live"
                m = v.msg or {}
                v.hist_err.append(m.get("error_norm") if live else None)
                v.hist_delay.append((m.get("channel") or {}).get("delay_s") if live else None)
            e = self.energy(now)
            self.hist_energy.append(e[SHOWN_SUM_KEY] if e else None)

    def energy(self, now: float) -> dict[str, Any] | None:
        """:func:`teleopnet.energy.shown_terms` (V₁, V₂ − κ, E(t), their sum) from both sites'
        shares, and the passivity verdict (E(t) and the gain conditions, not the sum)."""
        ml, mr = self.views["local"].msg, self.views["remote"].msg
        if ml is None or mr is None:
            return None
        el, er = ml.get("energy") or {}, mr.get("energy") or {}
        try:
            beta = float(el.get("beta_r", 1.0))
            V1 = float(el["kinetic_J"]) + beta * float(er["kinetic_J"])
            V2 = float(el["E_ext_J"]) + beta * float(er["E_ext_J"])
            has_E = bool(el.get("has_channel_energy"))
            E = float(el["E_port_J"]) - float(er["E_port_J"]) if has_E else None
        except (KeyError, TypeError, ValueError):
            return None
        violated = sorted({k for m in (ml, mr) for k, ok in (m.get("gain_conditions") or {}
                                                              ).items() if not ok})
        if has_E and E is not None and E < -1e-6:
            passive, why = False, f"E(t) = {E:.3g} J < 0: the channel generates energy"
        elif violated:
            passive, why = False, f"gain condition {', '.join(violated)} violated"
        elif has_E:
            passive, why = True, "E(t) ≥ 0 (25)"
        else:
            passive, why = True, "gain conditions hold for the measured delays"
        return {**shown_terms(V1, V2, E), "passive": passive, "why": why}


# -- rendering ------------------------------------------------------------------------------

def _f(v: Any, fmt: str = ".3g", unit: str = "") -> str:
    if v is None:
        return "—"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(x):
        return "—"
    return f"{x:{fmt}}{unit}"


def _ms(v: Any) -> str:
    return "—" if v is None else f"{float(v) * 1e3:.1f} ms"


STATE_STYLE = {"running": "bold green", "waiting": "yellow", "safe-hold": "bold red"}
STATUS_STYLE = {"live": "green", "silent": "bold red", "gone": "bold red", "waiting": "yellow"}


def _site_panel(d: Dashboard, side: str, now: float, width: int) -> Any:
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    v = d.views[side]
    st = d.status(side, now)
    peer = "remote" if side == "local" else "local"
    m = v.msg or {}
    t = Table.grid(padding=(0, 1))
    t.add_column(style="dim", no_wrap=True)
    t.add_column(no_wrap=True, overflow="ellipsis")
    state = m.get("state", "—")
    if st == "live":
        head = Text(state, style=STATE_STYLE.get(state, ""))
    else:
        head = Text({"silent": "PEER LOST (telemetry stopped)", "gone": "GONE (peer lost)",
                     "waiting": "waiting for telemetry"}[st], style=STATUS_STYLE[st])
    if v.restarts:
        head.append(f"  restarted ×{v.restarts}", style="yellow")
    t.add_row("state", head)
    lp, ch = m.get("loop") or {}, m.get("channel") or {}
    q = m.get("q") or []
    t.add_row("t, q", f"{_f(m.get('t_s'), '.1f', ' s')}  "
                      + " ".join(_f(x, '+.2f') for x in q[:3]) + (" …" if len(q) > 3 else ""))
    t.add_row("loop", f"{_f(lp.get('rate_hz'), '.0f', ' Hz')} "
                      f"jit {_f(lp.get('jitter_max_us'), '.0f', ' µs')} "
                      f"CPU {_f(lp.get('cpu_percent'), '.0f', '%')}")
    t.add_row("late", f"{lp.get('late_ticks', '—')} (1 s: {lp.get('late_ticks_1s', '—')}) "
                      f"skip {lp.get('skipped_ticks', '—')}")
    t.add_row("|e|", _f(m.get("error_norm"), ".2e", " rad"))
    truth = None
    pm = d.views["proxy"].msg
    if pm is not None and d.status("proxy", now) == "live":
        truth = ((pm.get("directions") or {}).get(f"{peer}_to_{side}") or {}).get("delay_s")
    t.add_row(f"{peer[0]}→{side[0]}", f"delay {_ms(ch.get('delay_s'))} · proxy "
                                      f"{'—' if truth is None else f'{truth * 1e3:.1f}'}")
    t.add_row("Ṫ est", f"{_f(ch.get('tdot'), '+.3f')}  γ {_f(ch.get('gamma'), '.3f')}")
    t.add_row("rx", f"{ch.get('received', '—')} loss {_f(ch.get('loss'), '.1%')} "
                    f"rej {ch.get('rejected', '—')}")
    title = f"[b]{side}[/b] {m.get('controller', '')}"
    return Panel(t, title=title, width=width, border_style=STATUS_STYLE.get(st, ""),
                 padding=(0, 1))


def plant_port_text(msg: dict[str, Any] | None) -> str | None:
    """One line of a site's site–plant port (its telemetry's ``plant``), None without an
    external plant: the mode, the port's energy, the plant-measured energy, the TDPA's
    dissipation; "ENERGY CREATED" when the port's energy is below zero (the plant starts at
    rest: a passive link and plant never take it there beyond rounding)."""
    pl = (msg or {}).get("plant")
    if not isinstance(pl, dict):
        return None
    mode = f"{pl.get('mode', '?')}{' + TDPA' if pl.get('tdpa') else ''}"
    e_port = pl.get("E_port_J")
    created = isinstance(e_port, (int, float)) and e_port < -PORT_ROUNDING_J
    text = (f"{mode} · port {_f(e_port, '.3g', ' J')} · "
            f"plant {_f(pl.get('E_plant_J'), '.3g', ' J')} · "
            f"TDPA {_f(pl.get('tdpa_dissipated_J'), '.3g', ' J')} · {pl.get('status') or '—'}")
    return text + (" · ENERGY CREATED" if created else "")


def render(d: Dashboard, now: float, width: int = 80, height: int = 24) -> Any:
    """The whole screen for a ``width``×``height`` terminal."""
    from rich.console import Group
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    width = max(40, width)
    half = width // 2
    top = Table.grid(padding=0, collapse_padding=True)
    top.add_column()
    top.add_column()
    top.add_row(_site_panel(d, "local", now, half), _site_panel(d, "remote", now, width - half))
    e = d.energy(now)
    en = Table.grid(padding=(0, 1))
    en.add_column(style="dim", no_wrap=True)
    en.add_column(no_wrap=True, overflow="ellipsis")
    if e is None:
        en.add_row("energy", "— (needs both sites' telemetry)")
    else:
        mark = Text("PASSIVE" if e["passive"] else "NOT PASSIVE",
                    style="bold green" if e["passive"] else "bold white on red")
        mark.append(f"  {e['why']}", style="")
        en.add_row("mark", mark)
        v1, v2, ee, tot = (_f(e[k], '.3g', ' J') for k in SHOWN_KEYS)
        en.add_row("terms", f"V₁ {v1}  {SHOWN_V2} {v2}  E(t) {ee}  {SHOWN_SUM} {tot}")
    spark_w = max(10, width - 18)
    vl, vr = d.views["local"], d.views["remote"]
    en.add_row("|e| local", sparkline(list(vl.hist_err), spark_w))
    en.add_row("delay r→l", sparkline(list(vl.hist_delay), spark_w))
    en.add_row("delay l→r", sparkline(list(vr.hist_delay), spark_w))
    en.add_row(SHOWN_SUM, sparkline(list(d.hist_energy), spark_w))
    plant_rows = 0
    for s in SIDES:  # the site–plant ports (--plant external)
        line = plant_port_text(d.views[s].msg) if d.status(s, now) == "live" else None
        if line is not None:
            en.add_row(f"plant {s}", Text(line, style="bold white on red"
                                          if line.endswith("ENERGY CREATED") else ""))
            plant_rows += 1
    energy = Panel(en, title="energy (3), (5) without κ, (25); no V₃ · trends (15 s)",
                   width=width, padding=(0, 1))
    alerts: list[Text] = []
    for s in (*SIDES, "proxy"):
        st = d.status(s, now)
        if s != "proxy" and st in ("silent", "gone"):
            alerts.append(Text(f"{s}: peer lost ({st})", style="bold red"))
        for a in ((d.views[s].msg or {}).get("alerts") or []) if st == "live" else []:
            alerts.append(Text(f"{s}: {a}", style="red", overflow="ellipsis", no_wrap=True))
    room = max(1, height - 21 - plant_rows)
    if not alerts:
        alerts = [Text("no alerts", style="dim")]
    lines = alerts[:room] + ([Text(f"… {len(alerts) - room} more", style="dim")]
                             if len(alerts) > room else [])
    prox = d.status("proxy", now)
    head = Text(f"teleop dash · session {d.session} · proxy {prox} · "
                f"{time.strftime('%H:%M:%S')} · q quits", style="bold", overflow="ellipsis",
                no_wrap=True)
    return Group(head, top, energy, *lines)


# -- Zenoh and the terminal -----------------------------------------------------------------

def _side_of(key: str) -> str:
    parts = str(key).split("/")
    return parts[2] if len(parts) >= 4 else ""


def run_dash(args: argparse.Namespace) -> int:
    import zenoh
    from rich.console import Console
    from rich.live import Live

    from teleopnet import transport

    name = transport.check_session_name(args.session)
    cfg = transport.zenoh_config(args.listen, args.connect, args.zenoh_config)
    d = Dashboard(name, lost_after_s=args.lost_after)

    def on_tel(sample: Any) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(msg, dict):
            d.on_telemetry(_side_of(str(sample.key_expr)), msg, time.monotonic())

    def on_alive(sample: Any) -> None:
        d.on_alive(_side_of(str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT)

    zs = transport.open_session(cfg)
    ents: list[Any] = []
    console = Console()
    fd = sys.stdin.fileno() if sys.stdin is not None and sys.stdin.isatty() else None
    old_tty: Any = None
    try:
        ents.append(zs.declare_subscriber(f"teleop/{name}/*/telemetry", on_tel))
        with contextlib.suppress(zenoh.ZError):
            ents.append(zs.liveliness().declare_subscriber(
                transport.alive_key(name, "*"), on_alive, history=True))
        if fd is not None:
            import termios
            import tty

            old_tty = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        period = 1.0 / args.refresh_hz
        with Live(console=console, screen=not args.no_screen, auto_refresh=False,
                  transient=False) as live:
            while t_end is None or time.monotonic() < t_end:
                now = time.monotonic()
                d.sample(now)
                w, h = console.size
                with d.lock:
                    live.update(render(d, now, w, h), refresh=True)
                if fd is not None:
                    r, _, _ = select.select([fd], [], [], period)
                    if r and "q" in os.read(fd, 32).decode("utf-8", "replace").lower():
                        break
                else:
                    time.sleep(period)
    except KeyboardInterrupt:
        pass
    finally:
        if old_tty is not None and fd is not None:
            import termios

            termios.tcsetattr(fd, termios.TCSADRAIN, old_tty)
        transport.close_quietly(*ents, zs)
    return 0


def _positive(text: str) -> float:
    from teleopnet.argtypes import positive_float

    return positive_float(text)


def _run_seconds(text: str) -> float:
    from teleopnet.argtypes import run_seconds

    return run_seconds(text)


def _fill_parser(p: argparse.ArgumentParser) -> None:
    from teleopnet.process import add_zenoh_arguments

    add_zenoh_arguments(p)
    p.add_argument("--duration", type=_run_seconds, metavar="S", help="exit after S seconds")
    p.add_argument("--refresh-hz", type=_positive, default=4.0, help="screen refresh rate")
    p.add_argument("--lost-after", type=_positive, default=1.5, metavar="S",
                   help="mark a site silent after S seconds without telemetry (default: 1.5)")
    p.add_argument("--no-screen", action="store_true",
                   help="draw in the normal screen instead of the alternate one")
    p.set_defaults(func=cmd_dash)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop dash``."""
    p = subparsers.add_parser(
        "dash", help="live terminal dashboard of a session (joins the Zenoh network)",
        description="Watch a teleoperation session live: both sites, the channel in each "
                    "direction, energy and alerts. q or Ctrl-C exits.")
    _fill_parser(p)
    return p


def cmd_dash(args: argparse.Namespace) -> int:
    return run_dash(args)


def main(argv: Sequence[str] | None = None) -> int:
    """``teleop-dash``."""
    from teleopnet.argtypes import OneLineParser

    p = OneLineParser(prog="teleop-dash", description=(__doc__ or "").split("\n")[0])
    _fill_parser(p)
    args = p.parse_args(argv)
    try:
        return cmd_dash(args)
    except TeleopError as e:
        print(f"teleop-dash: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

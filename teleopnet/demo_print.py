"""The ``teleop demo`` summary as tables on the terminal (without ``--json``).

The tables fit 80 columns (a piped or default terminal): units in the headings, no vertical
rules, the title and the closing figures on their own lines, and three legend lines saying what
the figures a first reader asks about count. ``rich`` is imported when a summary is printed.
"""

from __future__ import annotations

from typing import Any

__all__ = ["print_summary"]


def print_summary(console: Any, s: dict[str, Any]) -> None:
    """The summary tables; they fit 80 columns (a piped or default terminal): units in the
    headings, no vertical rules, the title and the closing figures on their own lines."""
    from rich import box
    from rich.table import Table

    def f(v: Any, nd: int = 4) -> str:
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.{nd}g}"
        return f"{v}"

    def us(v: Any) -> str:
        return "—" if v is None else f"{v:.0f}"

    console.print(f"teleop demo: {s['controller']} on {s['scenario']} (session {s['session']})",
                  overflow="fold")
    t = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0))
    t.add_column("\nsite", no_wrap=True)
    for col in ("\nticks", "late\n> 1 ms", "\nskipped", "jitter\np50 µs", "\np99 µs", "\nmax µs",
                "\nCPU %"):
        t.add_column(col, justify="right", no_wrap=True)
    for side, v in s["sites"].items():
        t.add_row(side, f(v["ticks"]), f(v["late_ticks"]), f(v["skipped_ticks"]),
                  us(v["period_jitter_p50_us"]), us(v["period_jitter_p99_us"]),
                  us(v["period_jitter_max_us"]), f(v["cpu_percent"], 3))
    console.print(t)
    c = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0))
    c.add_column("\nchannel", no_wrap=True)
    for col in ("\nsent", "\ndelivered", "\ndropped", "\nrejected", "delay\np50 ms", "\np99 ms",
                "Ṫ RMS\nerror"):
        c.add_column(col, justify="right", no_wrap=True)
    for name, v in s["channel"].items():
        c.add_row(name.replace("_to_", "→"), f(v["sent"]), f(v["delivered"]), f(v["dropped"]),
                  f(v["rejected"]), f(v.get("one_way_delay_p50_ms")),
                  f(v.get("one_way_delay_p99_ms")), f(v.get("tdot_rms_error"), 3))
    console.print(c)
    e_min = s.get("channel_energy_min")
    energy = ("n/a (no wave channel)" if s.get("has_channel_energy") is False
              else "—" if e_min is None else f"{f(e_min)} J")
    console.print(f"final position error {f(s['final_position_error'])} rad, RMS "
                  f"{f(s['rms_position_error'])} rad", overflow="fold")
    console.print(f"min channel energy {energy}", overflow="fold")
    sides = s["sites"]
    modes = {v.get("wave_loss") for v in sides.values()}
    if s.get("has_channel_energy") and len(modes) == 1 and None not in modes:
        # a wave law: what the sites did with lost waves (site.py), as both ran it
        src = {v.get("wave_loss_source") for v in sides.values()}
        lost = " / ".join(f(v.get("waves_lost_ticks")) for v in sides.values())
        scaled = " / ".join(f(v.get("waves_scaled_ticks")) for v in sides.values())
        console.print(f"lost waves: {modes.pop()} ({', '.join(sorted(map(str, src)))})",
                      overflow="fold")
        console.print(f"  {' / '.join(sides)}: {lost} ticks past the wave hold, {scaled} "
                      "scaled down", overflow="fold")
    console.print(f"proxy CPU {f((s.get('proxy') or {}).get('cpu_percent'), 3)} %")
    if s.get("plants"):
        console.print(_plants_table(s["plants"], f, Table, box))
    for line in _legend(s):
        console.print(line, overflow="fold", style="dim")


def _plants_table(plants: dict[str, Any], f: Any, table: Any, box: Any) -> Any:
    """The plants (``--plant mujoco``): states sent and accepted by the site, commands
    accepted and refused by the plant, their age at the plant (plant ticks), holds, CPU."""
    t = table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0))
    t.add_column("\nplant", no_wrap=True)
    for col in ("states\nsent", "site\nrefused", "cmds\naccepted", "\nrefused",
                "age p50\nticks", "\np99", "\nholds", "\nCPU %"):
        t.add_column(col, justify="right", no_wrap=True)
    for side, v in plants.items():
        site = v.get("site") or {}
        t.add_row(side, f(v.get("states_sent")), f(site.get("states_rejected")),
                  f(v.get("commands_accepted")), f(v.get("commands_rejected")),
                  f(v.get("age_p50_ticks")), f(v.get("age_p99_ticks")), f(v.get("holds")),
                  f(v.get("cpu_percent"), 3))
    return t


def _late_share(v: dict[str, Any]) -> str:
    """The share of a site's ticks that woke > 1 ms late, in %."""
    ticks, late = v.get("ticks"), v.get("late_ticks")
    if not ticks or late is None:
        return "—"
    pct = 100.0 * late / ticks
    return f"{pct:.1f} %" if pct >= 1 else f"{pct:.2f} %"


def _legend(s: dict[str, Any]) -> list[str]:
    """The three lines under the summary: what the figures a first reader asks about count
    (each fits 80 columns)."""
    late = ", ".join(f"{side} {_late_share(v)}" for side, v in s["sites"].items())
    return ["delivered < sent, 0 dropped: in flight at stop, or sent before the peer was up",
            "Ṫ RMS error: the receiver's Ṫ estimate vs the imposed delay's Ṫ, after 1 s",
            f"late: ticks that woke > 1 ms after their deadline: {late}"]

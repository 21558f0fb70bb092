"""Benchmarks that print figures (not timed tests): ``teleop bench sim``, ``teleop bench rt``."""

from __future__ import annotations

import json
import math
import os
import platform
import struct
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table


def bench_sim(duration_s: float = 5.0) -> list[dict[str, object]]:
    """Lockstep real-time factor for planar2 and sample6 pairs with pd+d and
    scattering-tracking-vtd on push-release-vtd (median of 3 runs each)."""
    from teleopnet import lockstep
    from teleopnet.scenario import load_scenario

    rows: list[dict[str, object]] = []
    for arm in ("planar2", "sample6"):
        for ctrl in ("pd+d", "scattering-tracking-vtd"):
            sc = load_scenario("push-release-vtd").with_overrides(
                arm_local=arm, arm_remote=arm, duration_s=duration_s)
            rfs = []
            for _ in range(3):
                rfs.append(lockstep.run(sc, ctrl).metrics["realtime_factor"])
            rfs.sort()
            rows.append({"arm": arm, "controller": ctrl, "realtime_factor_median": rfs[1],
                         "realtime_factor_min": rfs[0], "us_per_tick": 1e6 / (1000 * rfs[1])})
    t = Table(title=f"lockstep real-time factor ({duration_s:g} s simulated, median of 3; "
                    f"{platform.processor() or platform.machine()}, {time.strftime('%Y-%m-%d')})")
    for col in ("arm", "controller", "× real time (median)", "min", "µs per tick (both sites)"):
        t.add_column(col)
    for r in rows:
        t.add_row(str(r["arm"]), str(r["controller"]), f"{r['realtime_factor_median']:.1f}",
                  f"{r['realtime_factor_min']:.1f}", f"{r['us_per_tick']:.1f}")
    Console().print(t)
    return rows


# -- teleop bench rt ---------------------------------------------------------------------------

RT_SCENARIO = "push-release"


@dataclass
class _Probe:
    """Arrival times (monotonic ns) of the packets a callback subscriber sees, by key."""

    rows: dict[str, list[tuple[int, float, int]]] = field(default_factory=dict)

    def callback(self, key: str) -> Callable[[Any], None]:
        from teleopnet.wire import peek_header

        rows = self.rows.setdefault(key, [])
        append = rows.append
        now = time.monotonic_ns

        def cb(sample: Any) -> None:
            t = now()
            _, _, seq, t_send = peek_header(sample.payload.to_bytes())
            append((seq, t_send, t))

        return cb


def _pcts(x: np.ndarray, scale: float = 1.0) -> dict[str, float | None]:
    if x.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(x, 50) * scale), "p99": float(np.percentile(x, 99) * scale),
            "max": float(x.max() * scale)}


def bare_zenoh_latency(duration_s: float = 5.0, rate_hz: float = 1000.0) -> dict[str, Any]:
    """One-way latency of bare zenoh-python between two processes on this host: a publisher
    process (``python -m teleopnet.bench zenoh-pub``, the control QoS, absolute 1 kHz
    schedule) puts its ``time.monotonic_ns()`` as payload; a callback subscriber here
    (``indirect=False``: in Zenoh's receive thread) takes ``monotonic_ns()`` on arrival."""
    import zenoh

    from teleopnet import transport
    from teleopnet.demo import Proc, free_tcp_port, stop_all

    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    key = f"teleop/bench-{os.getpid()}/bare"
    lat: list[int] = []
    now = time.monotonic_ns

    def cb(sample: Any) -> None:
        t = now()
        lat.append(t - struct.unpack("<q", sample.payload.to_bytes()[:8])[0])

    zs = transport.open_session(transport.zenoh_config([ep], []))
    sub = zs.declare_subscriber(key, zenoh.handlers.Callback(cb, indirect=False))
    with tempfile.TemporaryDirectory(prefix="teleop-bench-") as tmp:
        pub = Proc("zenoh-pub", [sys.executable, "-m", "teleopnet.bench", "zenoh-pub", ep, key,
                                 repr(duration_s), repr(rate_hz)], Path(tmp) / "pub.stderr")
        try:
            pub.wait_ready()
            pub.popen.wait(duration_s + 30)
        finally:
            codes = stop_all([pub])
    transport.close_quietly(sub, zs)
    x = np.array(lat[100:], dtype=np.float64)  # skip the first 0.1 s (connection warm-up)
    return {"samples": int(x.size), "exit": codes["zenoh-pub"],
            **{f"one_way_{k}_us": v for k, v in _pcts(x, 1e-3).items()}}


def _matching(pub: Any) -> bool:
    ms = pub.matching_status
    return bool(getattr(ms, "matching", ms))


def _zenoh_pub_main(argv: Sequence[str]) -> int:
    """``python -m teleopnet.bench zenoh-pub ENDPOINT KEY DURATION_S RATE_HZ``."""
    from teleopnet import transport
    from teleopnet.rt_clock import RtClock, set_timer_slack

    ep, key, duration_s, rate_hz = argv[0], argv[1], float(argv[2]), float(argv[3])
    set_timer_slack(1)
    zs = transport.open_session(transport.zenoh_config([], [ep]))
    pub = zs.declare_publisher(key, **transport.CONTROL_QOS)
    try:
        t_end = time.monotonic() + 15.0
        while not _matching(pub) and time.monotonic() < t_end:
            time.sleep(0.01)
        print("READY zenoh-pub", flush=True)
        clock = RtClock(rate_hz)
        pad = bytes(56)  # ~ the size of a teleop packet
        for _ in range(round(duration_s * rate_hz)):
            clock.wait()
            pub.put(struct.pack("<q", time.monotonic_ns()) + pad)
    finally:
        transport.close_quietly(pub, zs)
    return 0


def _rt_case(duration_s: float, sched_fifo: bool, delay_ms: float = 0.0, direct: bool = False
             ) -> dict[str, Any]:
    """One run of remote + proxy + local (``teleop demo``'s processes) with a constant delay
    ``delay_ms`` (0: zero impairment), and a probe subscriber here on the keys the sites
    receive (their ``in`` keys; ``direct``: the sites talk without the proxy, so the peer's
    ``out`` keys)."""
    import zenoh

    from teleopnet import transport
    from teleopnet.demo import DemoOptions, _connectable, run_demo

    session = f"bench-{os.getpid()}-{int(sched_fifo)}-{round(delay_ms)}-{int(direct)}"
    probe = _Probe()
    ents: list[Any] = []
    zs_box: list[Any] = []

    def on_endpoint(ep: str) -> None:
        zs = transport.open_session(transport.zenoh_config([], [_connectable(ep)]))
        zs_box.append(zs)
        for side in ("local", "remote"):
            key = (transport.out_key(session, transport.peer_of(side)) if direct
                   else transport.in_key(session, side))
            ents.append(zs.declare_subscriber(
                key, zenoh.handlers.Callback(probe.callback(side), indirect=False)))

    load0 = os.getloadavg()
    row: dict[str, Any] = {"sched_fifo": sched_fifo, "duration_s": duration_s,
                           "delay_ms": delay_ms, "direct": direct, "sites": {}, "latency": {}}
    with tempfile.TemporaryDirectory(prefix="teleop-bench-rt-") as tmp:
        o = DemoOptions(scenario=RT_SCENARIO, duration_s=duration_s, session=session,
                        delay_ms=delay_ms, sched_fifo=sched_fifo, log_dir=tmp,
                        site_args=["--direct"] if direct else [])
        try:
            res = run_demo(o, on_endpoint=on_endpoint)
        finally:
            transport.close_quietly(*ents, *zs_box)
        t0 = {}
        for side in ("local", "remote"):
            with np.load(Path(tmp) / f"{side}.npz") as f:
                t0[side] = json.loads(str(f["meta"]))["t0_mono_ns"]
    load1 = os.getloadavg()
    s = res.summary
    row.update(loadavg_1min_before=load0[0], loadavg_1min_after=load1[0],
               exit_codes=res.exit_codes, proxy=s.get("proxy"))
    for side in ("local", "remote"):
        v = s["sites"][side]
        ticks = v["ticks"] or 0
        row["sites"][side] = {
            k: v.get(k) for k in ("ticks", "late_ticks", "skipped_ticks", "stalls",
                                  "period_jitter_p50_us", "period_jitter_p99_us",
                                  "period_jitter_p999_us", "period_jitter_max_us",
                                  "lateness_p50_us", "lateness_p99_us", "tick_busy_p50_us",
                                  "tick_busy_p99_us", "cpu_percent",
                                  "sched_fifo")}
        row["sites"][side]["late_percent"] = 100.0 * (v["late_ticks"] or 0) / max(ticks, 1)
    # added one-way latency: sender's tick (its deadline: the packet's t on the sender's
    # clock) + the imposed delay → the packet available at a subscriber of the receiver's key
    for src, dst in (("local", "remote"), ("remote", "local")):
        rows = probe.rows.get(dst, [])
        if not rows:
            continue
        a = np.array([(ts, tr) for _, ts, tr in rows], dtype=np.float64)
        lat = a[:, 1] - (t0[src] + a[:, 0] * 1e9) - delay_ms * 1e6
        lat = lat[a[:, 0] > 0.5]  # the first 0.5 s of the sender: connection warm-up
        ch = s["channel"][f"{src}_to_{dst}"]
        row["latency"][f"{src}_to_{dst}"] = {
            "samples": int(lat.size), **{f"{k}_us": v for k, v in _pcts(lat, 1e-3).items()},
            "sender_to_proxy_p50_us": None if direct else (
                (ch.get("sender_to_proxy_p50_ms") or math.nan) * 1e3)}
    return row


def bench_rt(duration_s: float = 30.0, modes: Sequence[bool] = (False, True),
             bare_s: float = 5.0, release_delay_ms: float = 20.0, json_out: bool = False,
             short_s: float | None = None) -> dict[str, Any]:
    """``teleop bench rt``: bare zenoh-python latency, then remote + proxy + local for
    ``duration_s`` with zero impairment under each scheduler of ``modes`` (False: normal,
    True: SCHED_FIFO), then a third as long with a constant ``release_delay_ms`` (the proxy's
    timed release path: its release error) under each, and once ``--direct`` (no proxy: one
    Zenoh hop) under the last (those two: ``short_s``, default a third, ≥ 5 s); prints tables
    (or one JSON object)."""
    out: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M"), "machine": _machine(),
        "scenario": RT_SCENARIO, "bare_zenoh": bare_zenoh_latency(bare_s), "cases": []}
    short = short_s if short_s is not None else max(duration_s / 3, 5.0)
    for fifo in modes:
        out["cases"].append(_rt_case(duration_s, fifo))
    for fifo in modes:  # the proxy's timed release path (at zero delay it publishes at once)
        if release_delay_ms > 0:
            out["cases"].append(_rt_case(short, fifo, release_delay_ms))
    out["cases"].append(_rt_case(short, modes[-1], direct=True))  # one hop: no proxy
    bare = out["bare_zenoh"]["one_way_p50_us"]
    for c in out["cases"]:
        for v in c["latency"].values():
            v["ratio_to_bare_p50"] = (v["p50_us"] / bare) if bare and v["p50_us"] else None
    if json_out:
        print(json.dumps(out))
    else:
        _print_rt(out)
    return out


def _machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} CPUs, Linux {platform.release()}, "
            f"Python {platform.python_version()}")


def _sched(c: dict[str, Any]) -> str:
    if not c["sched_fifo"]:
        return "normal"
    ok = all(v.get("sched_fifo") for v in c["sites"].values())
    return "FIFO" if ok else "FIFO refused (not root?)"


def _print_rt(out: dict[str, Any]) -> None:
    def f(v: Any, nd: int = 0) -> str:
        return "—" if v is None else f"{v:.{nd}f}"

    con = Console()
    if not con.is_terminal:
        con = Console(width=150)
    b = out["bare_zenoh"]
    con.print(f"teleop bench rt — {out['date']}, {out['machine']}; zero impairment, "
              f"{out['scenario']}")
    con.print(f"bare zenoh-python one-way latency (process → process, callback): p50 "
              f"{f(b['one_way_p50_us'])} µs, p99 {f(b['one_way_p99_us'])} µs, max "
              f"{f(b['one_way_max_us'])} µs ({b['samples']} samples)")
    t = Table(title="sites: period jitter |wake_k − wake_{k−1} − P| (µs), late = wake > 1 ms "
                    "after its deadline, stalls = ≥ 3 periods late (skipped); wake = "
                    "lateness, wake→put = the tick's work until its packet is published")
    for col in ("sched", "site", "ticks", "jitter p50", "p99", "p99.9", "max", "late > 1 ms",
                "stalls (skipped)", "wake p50", "wake→put p50", "CPU %"):
        t.add_column(col, justify="right")
    for c in out["cases"]:
        if c["delay_ms"] or c["direct"]:
            continue
        for side, v in c["sites"].items():
            t.add_row(_sched(c), side, str(v["ticks"]),
                      f(v["period_jitter_p50_us"]), f(v["period_jitter_p99_us"]),
                      f(v["period_jitter_p999_us"]), f(v["period_jitter_max_us"]),
                      f"{v['late_ticks']} ({v['late_percent']:.2f} %)",
                      f"{v['stalls']} ({v['skipped_ticks']})", f(v["lateness_p50_us"]),
                      f(v["tick_busy_p50_us"]), f(v["cpu_percent"], 1))
    con.print(t)
    t2 = Table(title="added one-way latency: sender's tick deadline (+ the imposed delay) → "
                     "packet at a subscriber of the receiver's key, through the proxy, µs")
    for col in ("sched", "delay", "direction", "p50", "p99", "max", "× bare p50", "→ proxy p50",
                "proxy release err p50", "p99", "proxy CPU %", "load 1 min"):
        t2.add_column(col, justify="right")
    for c in out["cases"]:
        px = {} if c["direct"] else (c.get("proxy") or {})
        for name, v in c["latency"].items():
            t2.add_row(_sched(c),
                       "direct" if c["direct"] else f"{c['delay_ms']:g} ms",
                       name.replace("_", " "),
                       f(v["p50_us"]), f(v["p99_us"]), f(v["max_us"]),
                       f(v.get("ratio_to_bare_p50"), 2), f(v["sender_to_proxy_p50_us"]),
                       f(px.get(f"{name}_release_error_p50_us")),
                       f(px.get(f"{name}_release_error_p99_us")), f(px.get("cpu_percent"), 1),
                       f"{c['loadavg_1min_before']:.2f}→{c['loadavg_1min_after']:.2f}")
    con.print(t2)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "zenoh-pub":
        raise SystemExit(_zenoh_pub_main(sys.argv[2:]))
    raise SystemExit("usage: python -m teleopnet.bench zenoh-pub ENDPOINT KEY DURATION_S RATE_HZ")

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

from teleopnet import native
from teleopnet.process import Proc, connectable, free_tcp_port, stop_all

#: `teleop bench sim` targets (× real time): the floor and the aim of issue 10
SIM_TARGETS = {"planar2": (30.0, 50.0), "sample6": (15.0, 25.0)}


#: the forward-dynamics calls one lockstep tick must make: two arms × RK4's four stages
ABA_PER_TICK = 8
#: ``pin.aba`` calls per timed batch of the baseline (~20 ms on planar2)
ABA_CALLS = 10_000


def aba_cpu_us(arm: Any, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
               calls: int = ABA_CALLS) -> float:
    """This process's CPU µs per ``pin.aba`` call from Python on ``arm`` at ``(q, v, τ)``: the
    floor a lockstep tick is compared against (absolute figures move 2× between machines; the
    ratio to this baseline, timed in the same run, does not)."""
    import pinocchio as pin

    model, data, aba = arm.model, arm.data, pin.aba
    c0 = time.process_time()
    for _ in range(calls):
        aba(model, data, q, v, tau)
    return 1e6 * (time.process_time() - c0) / calls


def _sim_row(arm: str, ctrl: str, duration_s: float) -> dict[str, object]:
    """One (arm, controller) row: 3 lockstep runs, each followed by a batch of ``pin.aba`` on
    the same arm at the run's last state (so both see the same load); medians."""
    from teleopnet import lockstep
    from teleopnet.arm import Arm
    from teleopnet.scenario import load_scenario

    sc = load_scenario("push-release-vtd").with_overrides(
        arm_local=arm, arm_remote=arm, duration_s=duration_s)
    baseline_arm = Arm.load(arm)
    rfs, cpus, ticks_us, abas_us = [], [], [], []
    for _ in range(3):
        c0 = time.process_time()
        res = lockstep.run(sc, ctrl)
        cpu = max(time.process_time() - c0, 1e-9)
        m, tr = res.metrics, res.trace
        cpus.append(m["sim_s"] / cpu)
        rfs.append(m["realtime_factor"])
        ticks_us.append(1e6 * cpu / max(len(tr.t), 1))
        q, v, tau = (np.ascontiguousarray(x[-1]) for x in (tr.q_l, tr.dq_l, tr.tau_l))
        abas_us.append(aba_cpu_us(baseline_arm, q, v, tau))
    for xs in (rfs, cpus, ticks_us, abas_us):
        xs.sort()
    floor, aim = SIM_TARGETS[arm]
    ratio = ticks_us[1] / (ABA_PER_TICK * abas_us[1]) if abas_us[1] > 0 else None
    return {"arm": arm, "controller": ctrl, "realtime_factor_median": rfs[1],
            "realtime_factor_min": rfs[0], "us_per_tick": 1e6 / (1000 * rfs[1]),
            "cpu_realtime_factor_median": cpus[1], "cpu_us_per_tick": ticks_us[1],
            "aba_cpu_us": abas_us[1],
            "tick_over_8_aba": ratio if ratio is not None and math.isfinite(ratio) else None,
            "target": floor, "aim": aim, "met": rfs[1] >= floor}


def bench_sim(duration_s: float = 5.0, json_out: bool = False) -> list[dict[str, object]]:
    """Lockstep real-time factor for planar2 and sample6 pairs with pd+d and
    scattering-tracking-vtd on push-release-vtd (median of 3 runs each), by wall time (the
    ``realtime_factor`` metric) and by this process's CPU time (steadier on a shared machine:
    other processes' load does not count), and the CPU cost of one tick against the
    :data:`ABA_PER_TICK` ``pin.aba`` calls it must make, timed in the same run on the same arm
    and state (``tick_over_8_aba``: what the tick costs beyond Pinocchio's forward dynamics);
    printed as a table, or one JSON object."""
    load0 = os.getloadavg()[0]
    rows = [_sim_row(arm, ctrl, duration_s) for arm in ("planar2", "sample6")
            for ctrl in ("pd+d", "scattering-tracking-vtd")]
    load1 = os.getloadavg()[0]
    if json_out:
        print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M"), "machine": _machine(),
                          "duration_s": duration_s, "scenario": "push-release-vtd",
                          "aba_per_tick": ABA_PER_TICK,
                          "loadavg_1min_before": load0, "loadavg_1min_after": load1,
                          "compiled": native.describe(), "rows": rows}))
        return rows
    title = (f"lockstep real-time factor ({duration_s:g} s simulated, median of 3; "
             f"{_machine()}, {time.strftime('%Y-%m-%d %H:%M')}, load {load0:.2f}→{load1:.2f})\n"
             f"what ran: {native.describe()}")
    print_sim_table(Console(), title, rows)
    return rows


def _ratio_text(r: dict[str, Any]) -> str:
    x = r.get("tick_over_8_aba")
    return "—" if x is None else f"{x:.1f}"


def print_sim_table(console: Any, title: str, rows: list[dict[str, Any]]) -> None:
    """``teleop bench sim``'s table; it fits 80 columns (a pipe, a default terminal): the
    title on its own lines, units in the headings, no vertical rules."""
    from rich import box

    console.print(title, overflow="fold")
    t = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=0, pad_edge=False)
    t.add_column("\narm", no_wrap=True)
    t.add_column("\ncontroller", no_wrap=True)
    for col in ("× real\ntime", "\nmin", "µs per\ntick", "× by\nCPU", "÷ 8\naba",
                "target\n(aim)", "\n"):
        t.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        t.add_row(str(r["arm"]), str(r["controller"]), f"{r['realtime_factor_median']:.1f}",
                  f"{r['realtime_factor_min']:.1f}", f"{r['us_per_tick']:.1f}",
                  f"{r['cpu_realtime_factor_median']:.1f}", _ratio_text(r),
                  f"≥ {r['target']:g} ({r['aim']:g})", "met" if r["met"] else "missed")
    console.print(t)
    for r in rows:
        if (r["arm"], r["controller"]) == ("planar2", "pd+d") and "aba_cpu_us" in r:
            console.print(f"planar2 pd+d: tick = {_ratio_text(r)} × {ABA_PER_TICK} aba "
                          f"({r['cpu_us_per_tick']:.1f} µs of CPU per tick; pin.aba "
                          f"{r['aba_cpu_us']:.2f} µs)", overflow="fold")
    console.print("× real time: the median of 3 runs by wall time, min: the slowest; µs per "
                  "tick: the whole lockstep tick (both sites, both directions); × by CPU: "
                  "simulated time over this process's CPU time; ÷ 8 aba: one tick's CPU "
                  f"over {ABA_PER_TICK} pin.aba calls (two arms × RK4's 4 stages) timed in the "
                  "same run on the same arm and state", overflow="fold")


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


#: what ``teleop bench rt`` keeps of a site's exit summary (then its ``late_percent``)
_SITE_FIELDS = ("ticks", "late_ticks", "skipped_ticks", "stalls", "period_jitter_p50_us",
                "period_jitter_p99_us", "period_jitter_p999_us", "period_jitter_max_us",
                "lateness_p50_us", "lateness_p99_us", "tick_busy_p50_us", "tick_busy_p99_us",
                "cpu_percent", "sched_fifo")


def _site_fields(v: dict[str, Any]) -> dict[str, Any]:
    """A site's clock, tick and CPU figures from its exit summary ``v``, and the share of its
    ticks that woke > 1 ms late."""
    out = {k: v.get(k) for k in _SITE_FIELDS}
    out["late_percent"] = 100.0 * (v["late_ticks"] or 0) / max(v["ticks"] or 0, 1)
    return out


def _rt_case(duration_s: float, sched_fifo: bool, delay_ms: float = 0.0, direct: bool = False
             ) -> dict[str, Any]:
    """One run of remote + proxy + local (``teleop demo``'s processes) with a constant delay
    ``delay_ms`` (0: zero impairment), and a probe subscriber here on the keys the sites
    receive (their ``in`` keys; ``direct``: the sites talk without the proxy, so the peer's
    ``out`` keys)."""
    import zenoh

    from teleopnet import transport
    from teleopnet.demo import run_demo
    from teleopnet.demo_supervise import DemoOptions

    session = f"bench-{os.getpid()}-{int(sched_fifo)}-{round(delay_ms)}-{int(direct)}"
    probe = _Probe()
    ents: list[Any] = []
    zs_box: list[Any] = []

    def on_endpoint(ep: str) -> None:
        zs = transport.open_session(transport.zenoh_config([], [connectable(ep)]))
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
        beside = _SleepBeside(Path(tmp))

        def on_tick(el: float, procs: Any) -> bool:
            beside.start()  # once every process is ready: the steady state only
            return True

        try:
            res = run_demo(o, on_tick=on_tick, on_endpoint=on_endpoint)
        finally:
            transport.close_quietly(*ents, *zs_box)
            row["sleep_loop"] = beside.stop()
        t0 = {}
        for side in ("local", "remote"):
            with np.load(Path(tmp) / f"{side}.npz") as f:
                t0[side] = json.loads(str(f["meta"]))["t0_mono_ns"]
    load1 = os.getloadavg()
    s = res.summary
    row.update(loadavg_1min_before=load0[0], loadavg_1min_after=load1[0],
               exit_codes=res.exit_codes, proxy=s.get("proxy"))
    for side in ("local", "remote"):
        row["sites"][side] = _site_fields(s["sites"][side])
    # added one-way latency: sender's tick (its deadline: the packet's t on the sender's
    # clock) + the imposed delay → the packet available at a subscriber of the receiver's key
    for src, dst in (("local", "remote"), ("remote", "local")):
        rows = probe.rows.get(dst, [])
        if not rows:
            continue
        ch = s["channel"][f"{src}_to_{dst}"]
        row["latency"][f"{src}_to_{dst}"] = {
            **_added_latency(rows, t0[src], delay_ms),
            "sender_to_proxy_p50_us": None if direct else (
                (ch.get("sender_to_proxy_p50_ms") or math.nan) * 1e3)}
    return row


# -- the bare baselines (teleopnet.bench_baselines), in the same run ---------------------------

def _baseline_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "teleopnet.bench_baselines", *args]


class _SleepBeside:
    """A bare 1 kHz sleep loop (normal scheduler) run beside a case from when it is ready until
    it stops: the machine's period-jitter floor at that moment."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.proc: Any = None

    def start(self) -> None:
        if self.proc is None:
            self.proc = Proc("sleep", _baseline_cmd("sleep", "1e6", "1000", "0.00025", "0"),
                             self.tmp / "sleep.stderr")
            self.proc.wait_ready()  # its SIGINT handler is in place: the summary is printed

    def stop(self) -> dict[str, Any] | None:
        if self.proc is None:
            return None
        stop_all([self.proc])
        return _clock_fields(self.proc.summary)


def _clock_fields(v: dict[str, Any] | None) -> dict[str, Any] | None:
    if v is None:
        return None
    ticks = v.get("ticks") or 0
    out = {k: v.get(k) for k in ("ticks", "late_ticks", "skipped_ticks", "stalls",
                                 "period_jitter_p50_us", "period_jitter_p99_us",
                                 "period_jitter_p999_us", "period_jitter_max_us",
                                 "lateness_p50_us", "lateness_p99_us", "cpu_percent",
                                 "sched_fifo")}
    out["late_percent"] = 100.0 * (v.get("late_ticks") or 0) / max(ticks, 1)
    return out


def _wire_fields() -> dict[str, tuple[tuple[str, ...], tuple[str, ...], int]]:
    """What each site of :data:`RT_SCENARIO` sends and receives, and its DOF: the packets of
    the wire exchange (``bench_baselines``)."""
    from teleopnet.rt_site import build_site

    _, _, site = build_site("local", RT_SCENARIO, None, None, None)
    return {"local": (site.sends, site.receives, site.n),
            "remote": (site.receives, site.sends, site.n)}


class BarePair:
    """The processes of one bare or wire exchange (``teleop demo``'s topology: "remote"
    listens, the ``forwarder`` connects to it and listens, "local" connects to both;
    ``direct``: no forwarder) and the probe subscribers here on the keys the ends receive, which
    note each packet's (seq, sender time, arrival ns) in :attr:`rows`, as :class:`_Probe` does
    for the sites. ``wire``: the ends speak teleopnet's wire format (the wire exchange)."""

    def __init__(self, sched_fifo: bool, delay_ms: float, direct: bool, wire: bool) -> None:
        from teleopnet.bench_baselines import wire_arg

        self.session = (f"{'wire' if wire else 'bare'}-{os.getpid()}-{int(sched_fifo)}-"
                        f"{round(delay_ms)}-{int(direct)}")
        self.fifo = "1" if sched_fifo else "0"
        self.delay_ms, self.direct, self.wire = delay_ms, direct, wire
        self.rows: dict[str, list[tuple[int, float, int]]] = {"local": [], "remote": []}
        fields = _wire_fields() if wire else {}
        self.wire_args = {side: [wire_arg(self.session, *fields[side])] if wire else []
                          for side in ("local", "remote")}
        self.procs: list[Any] = []
        self.ents: list[Any] = []
        self.zs: Any = None

    def probe(self, side: str) -> Callable[[Any], None]:
        """The probe callback of ``side``'s input key (in Zenoh's receive thread)."""
        from teleopnet.bench_baselines import unpack_probe
        from teleopnet.wire import peek_header

        append, now, wire = self.rows[side].append, time.monotonic_ns, self.wire

        def cb(sample: Any) -> None:
            t = now()
            data = sample.payload.to_bytes()
            if wire:
                _, _, seq, t_send = peek_header(data)
            else:
                seq, t_send = unpack_probe(data)
            append((seq, t_send, t))

        return cb

    def sub_key(self, side: str) -> str:
        """The key ``side`` receives on: the proxy's output, or ``direct`` the peer's."""
        from teleopnet import transport

        return (transport.out_key(self.session, transport.peer_of(side)) if self.direct
                else transport.in_key(self.session, side))

    def start(self, tmp: Path, duration_s: float) -> None:
        """Remote, the probes, the forwarder (unless direct), local; each waited ready. The
        ends run far longer than ``duration_s``: :meth:`stop` ends them (SIGINT, as
        ``run_demo``)."""
        import zenoh

        from teleopnet import transport

        session, fifo = self.session, self.fifo
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        long = repr(duration_s + 600.0)
        remote = Proc("remote", _baseline_cmd(
            "exchange", "remote", ep, "-", transport.out_key(session, "remote"),
            self.sub_key("remote"), long, "1000", "0.0005", fifo, "0", *self.wire_args["remote"]),
            tmp / "r.stderr")
        self.procs.append(remote)
        remote.wait_ready()
        self.zs = transport.open_session(transport.zenoh_config([], [ep]))
        for side in ("local", "remote"):
            self.ents.append(self.zs.declare_subscriber(
                self.sub_key(side), zenoh.handlers.Callback(self.probe(side), indirect=False)))
        connect = ep
        if not self.direct:
            fep = f"tcp/127.0.0.1:{free_tcp_port()}"
            fwd = Proc("forwarder", _baseline_cmd(
                "forwarder", fep, ep, session, repr(self.delay_ms / 1e3), long, fifo),
                tmp / "f.stderr")
            self.procs.append(fwd)
            fwd.wait_ready()
            connect = f"{ep},{fep}"
        local = Proc("local", _baseline_cmd(
            "exchange", "local", "-", connect, transport.out_key(session, "local"),
            self.sub_key("local"), long, "1000", "0", fifo, "15", *self.wire_args["local"]),
            tmp / "l.stderr")
        self.procs.append(local)
        local.wait_ready()

    def stop(self) -> dict[str, int]:
        """Stop every process started (the last first) and close the probes; their exit
        codes."""
        from teleopnet import transport

        codes = stop_all(list(reversed(self.procs)))
        transport.close_quietly(*self.ents, self.zs)
        return codes


def _added_latency(rows: list[tuple[int, float, int]], t0_ns: float, delay_ms: float
                   ) -> dict[str, Any]:
    """The added one-way latency of the probed packets ``rows`` (seq, sender time s, arrival
    ns): from the sender's tick deadline (its ``t0_ns`` + the packet's time) plus the imposed
    ``delay_ms`` to the packet at the probe, without the sender's first 0.5 s (connection
    warm-up)."""
    a = np.array([(ts, tr) for _, ts, tr in rows], dtype=np.float64)
    lat = a[:, 1] - (t0_ns + a[:, 0] * 1e9) - delay_ms * 1e6
    lat = lat[a[:, 0] > 0.5]
    return {"samples": int(lat.size), **{f"{k}_us": v for k, v in _pcts(lat, 1e-3).items()}}


def _bare_case(duration_s: float, sched_fifo: bool, delay_ms: float = 0.0,
               direct: bool = False, wire: bool = False) -> dict[str, Any]:
    """Two bare ``exchange`` processes (:class:`BarePair`), a sleep loop beside them, and the
    probe subscribers on the keys the ends receive, for ``duration_s`` once all are ready: CPU,
    jitter and one-way latency measured as :func:`_rt_case` measures the sites'. ``wire``: the
    ends speak teleopnet's wire format (the wire exchange)."""
    pair = BarePair(sched_fifo, delay_ms, direct, wire)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="teleop-bench-bare-") as tmp:
        beside = _SleepBeside(Path(tmp))
        try:
            pair.start(Path(tmp), duration_s)
            beside.start()
            time.sleep(duration_s)
        finally:
            codes = pair.stop()
            sleep_loop = beside.stop()
    load1 = os.getloadavg()
    sums = {p.name: p.summary or {} for p in pair.procs}
    row: dict[str, Any] = {
        "sched_fifo": sched_fifo, "duration_s": duration_s, "delay_ms": delay_ms,
        "direct": direct, "wire": wire, "exit_codes": codes, "loadavg_1min_before": load0[0],
        "loadavg_1min_after": load1[0], "sleep_loop": sleep_loop,
        "ends": {side: _clock_fields(sums.get(side)) for side in ("local", "remote")},
        "forwarder": None if direct else sums.get("forwarder"), "latency": {}}
    for side in ("local", "remote"):  # what the end received (with ``wire``: decoded, refused)
        if row["ends"][side] is not None:
            row["ends"][side].update(received=sums[side].get("received"),
                                     rejected=sums[side].get("rejected"))
    for src, dst in (("local", "remote"), ("remote", "local")):
        r = pair.rows[dst]
        t0 = sums.get(src, {}).get("t0_mono_ns")
        if not r or t0 is None:
            continue
        row["latency"][f"{src}_to_{dst}"] = _added_latency(r, t0, delay_ms)
    return row


#: issue 10's targets for `teleop bench rt`
RT_TARGETS = {"site_cpu_ratio": 1.5, "proxy_cpu_ratio": 1.5, "jitter_p99_over_sleep_us": 100.0,
              "fifo_jitter_p99_us": 150.0, "fifo_late_percent": 0.1, "latency_ratio": 2.0}


def _ratio(a: Any, b: Any) -> float | None:
    return a / b if a is not None and b else None


def rt_verdicts(out: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of issue 10 against its same-run baseline: one row per (case, what)."""
    T = RT_TARGETS
    rows: list[dict[str, Any]] = []

    def add(case: dict[str, Any], what: str, value: float | None, baseline: float | None,
            target: str, ok: bool | None) -> None:
        rows.append({"sched": _sched(case), "path": _path(case), "what": what,
                     "value": value, "baseline": baseline, "target": target, "met": ok})

    for c in out["cases"]:
        b = c.get("baseline") or {}
        ends, sl = b.get("ends") or {}, c.get("sleep_loop") or {}
        for side, v in c["sites"].items():
            be = ends.get(side) or {}
            r = _ratio(v.get("cpu_percent"), be.get("cpu_percent"))
            add(c, f"{side} CPU / bare exchange CPU", r, be.get("cpu_percent"),
                f"≤ {T['site_cpu_ratio']:g}×", None if r is None else r <= T["site_cpu_ratio"])
            if c["delay_ms"] or c["direct"]:
                continue
            p99 = v.get("period_jitter_p99_us")
            if not c["sched_fifo"]:
                s99 = sl.get("period_jitter_p99_us")
                d = None if p99 is None or s99 is None else p99 - s99
                add(c, f"{side} jitter p99 − sleep loop p99 (µs)", d, s99,
                    f"≤ +{T['jitter_p99_over_sleep_us']:g} µs",
                    None if d is None else d <= T["jitter_p99_over_sleep_us"])
            elif all(x.get("sched_fifo") for x in c["sites"].values()):
                add(c, f"{side} jitter p99 (µs), FIFO", p99, sl.get("period_jitter_p99_us"),
                    f"≤ {T['fifo_jitter_p99_us']:g} µs",
                    None if p99 is None else p99 <= T["fifo_jitter_p99_us"])
                lp = v.get("late_percent")
                add(c, f"{side} late > 1 ms (%), FIFO", lp, sl.get("late_percent"),
                    f"≤ {T['fifo_late_percent']:g} %", lp <= T["fifo_late_percent"])
        px, fw = c.get("proxy") or {}, b.get("forwarder") or {}
        if not c["direct"]:
            r = _ratio(px.get("cpu_percent"), fw.get("cpu_percent"))
            add(c, "proxy CPU / bare forwarder CPU", r, fw.get("cpu_percent"),
                f"≤ {T['proxy_cpu_ratio']:g}×", None if r is None else r <= T["proxy_cpu_ratio"])
        for name, v in c["latency"].items():
            bl = (b.get("latency") or {}).get(name) or {}
            r = _ratio(v.get("p50_us"), bl.get("p50_us"))
            add(c, f"{name.replace('_', ' ')} latency p50 / bare p50", r, bl.get("p50_us"),
                f"≤ {T['latency_ratio']:g}×", None if r is None else r <= T["latency_ratio"])
    return rows


def _path(c: dict[str, Any]) -> str:
    return "direct" if c["direct"] else f"proxy, {c['delay_ms']:g} ms"


def _pairs_row(i: int, res: Any) -> dict[str, Any]:
    s = res.summary
    row: dict[str, Any] = {"pair": i, "exit_codes": res.exit_codes,
                           "proxy_cpu_percent": (s.get("proxy") or {}).get("cpu_percent")}
    for side in ("local", "remote"):
        v = s["sites"][side]
        ticks = v.get("ticks") or 0
        row[side] = {"ticks": ticks, "late_ticks": v.get("late_ticks"),
                     "late_percent": 100.0 * (v.get("late_ticks") or 0) / max(ticks, 1),
                     "period_jitter_p99_us": v.get("period_jitter_p99_us"),
                     "cpu_percent": v.get("cpu_percent")}
    return row


def bench_pairs(n: int, duration_s: float = 20.0, sched_fifo: bool = False,
                json_out: bool = False) -> dict[str, Any]:
    """``teleop bench rt --pairs N``: N teleoperator pairs at once (``teleop demo``'s processes:
    N sessions, each with its own remote, proxy and local; the pairs' remotes join the first
    pair's, so all are one Zenoh network), with a bare sleep loop beside them; per pair the
    late ticks and CPU of each process. The pairs start one after another; each runs
    ``duration_s`` once its processes are ready."""
    import threading

    from teleopnet.demo import run_demo
    from teleopnet.demo_supervise import DemoOptions

    load0 = os.getloadavg()
    results: dict[int, Any] = {}
    errors: dict[int, str] = {}
    first_ep: list[str] = []
    ready0 = threading.Event()
    tmp = tempfile.TemporaryDirectory(prefix="teleop-bench-pairs-")
    beside = _SleepBeside(Path(tmp.name))

    def one(i: int) -> None:
        o = DemoOptions(scenario=RT_SCENARIO, duration_s=duration_s,
                        session=f"pairs-{os.getpid()}-{i}", sched_fifo=sched_fifo,
                        log_dir=str(Path(tmp.name) / f"pair{i}"),
                        connect=[] if i == 0 else list(first_ep))

        def on_endpoint(ep: str) -> None:
            if i == 0:
                first_ep.append(connectable(ep))
                ready0.set()

        def on_tick(el: float, procs: Any) -> bool:
            if i == n - 1:
                beside.start()
            return True

        try:
            results[i] = run_demo(o, on_tick=on_tick, on_endpoint=on_endpoint)
        except Exception as e:  # reported per pair; the other pairs go on
            errors[i] = f"{type(e).__name__}: {e}"
        finally:
            ready0.set()

    threads = [threading.Thread(target=one, args=(i,), name=f"pair-{i}") for i in range(n)]
    try:
        threads[0].start()
        ready0.wait(60.0)
        for th in threads[1:]:
            th.start()
        for th in threads:
            th.join()
    finally:
        sleep_loop = beside.stop()
        tmp.cleanup()
    load1 = os.getloadavg()
    pairs: list[dict[str, Any]] = [
        _pairs_row(i, results[i]) if i in results else {"pair": i, "error": errors.get(i)}
        for i in range(n)]
    worst: float | None = max((float(max(p[s]["late_percent"] for s in ("local", "remote")))
                               for p in pairs if "error" not in p), default=None)
    out: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M"), "machine": _machine(), "pairs": n,
        "duration_s": duration_s, "sched_fifo": sched_fifo, "proxies": "one per pair",
        "loadavg_1min_before": load0[0], "loadavg_1min_after": load1[0],
        "sleep_loop": sleep_loop, "per_pair": pairs, "worst_late_percent": worst,
        "all_below_1_percent_late": worst is not None and worst < 1.0 and not errors}
    if json_out:
        print(json.dumps(out))
    else:
        _print_pairs(out)
    return out


def _print_pairs(out: dict[str, Any]) -> None:
    f = _fmt
    con = _wide_console()
    sl = out["sleep_loop"] or {}
    con.print(f"teleop bench rt --pairs {out['pairs']} — {out['date']}, {out['machine']}; "
              f"{out['duration_s']:g} s, {'SCHED_FIFO' if out['sched_fifo'] else 'normal'} "
              f"scheduler, a proxy per pair; load {out['loadavg_1min_before']:.2f}→"
              f"{out['loadavg_1min_after']:.2f}; bare sleep loop beside: jitter p99 "
              f"{f(sl.get('period_jitter_p99_us'))} µs, late {f(sl.get('late_percent'), 2)} %")
    t = Table(title="per pair: ticks > 1 ms late and CPU % of one core")
    for col in ("pair", "local late", "remote late", "local jitter p99", "remote jitter p99",
                "local CPU", "remote CPU", "proxy CPU"):
        t.add_column(col, justify="right")
    for p in out["per_pair"]:
        if "error" in p:
            t.add_row(str(p["pair"]), p["error"] or "failed", "", "", "", "", "", "")
            continue
        lo, re_ = p["local"], p["remote"]
        t.add_row(str(p["pair"]), f"{lo['late_ticks']} ({lo['late_percent']:.2f} %)",
                  f"{re_['late_ticks']} ({re_['late_percent']:.2f} %)",
                  f(lo["period_jitter_p99_us"]), f(re_["period_jitter_p99_us"]),
                  f(lo["cpu_percent"], 1), f(re_["cpu_percent"], 1),
                  f(p["proxy_cpu_percent"], 1))
    con.print(t)
    con.print(f"every pair < 1 % late ticks: {'yes' if out['all_below_1_percent_late'] else 'no'}"
              f" (worst {f(out['worst_late_percent'], 2)} %)")


#: the cases of ``teleop bench rt`` (``--cases``): the sites' real-time runs, the external
#: plant (issue 23), the ROS 2 bridge (issue 24)
CASES = ("rt", "plant", "ros2")
#: what each optional case needs: (modules, the extra that installs them)
_CASE_NEEDS: dict[str, tuple[tuple[str, ...], str]] = {
    "plant": (("mujoco",), "plant"), "ros2": (("rosbags", "xxhash"), "ros2")}


def parse_cases(text: str) -> tuple[str, ...]:
    """``--cases rt,plant,ros2``: the cases named, in :data:`CASES`' order; a one-line
    :class:`~teleopnet.errors.ConfigError` naming a bad one and the choices."""
    from teleopnet.errors import ConfigError

    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in CASES]
    if bad or not names:
        what = f"unknown case {bad[0]!r}" if bad else "no case named"
        raise ConfigError(f"--cases {text!r}: {what}; choose from {', '.join(CASES)} "
                          "(comma-separated, e.g. --cases rt,ros2)")
    return tuple(c for c in CASES if c in names)


def case_seconds(duration_s: float) -> float:
    """The seconds of each run of the plant and ROS 2 cases for ``--duration`` ``duration_s``:
    a third, within 2–10 s (the plant case makes three runs, the ROS 2 case two)."""
    return min(max(duration_s / 3.0, 2.0), 10.0)


def _missing_extra(case: str) -> str | None:
    """What to install for ``case`` when a module it needs is missing, else None."""
    import importlib.util

    mods, extra = _CASE_NEEDS.get(case, ((), ""))
    gone = [m for m in mods if importlib.util.find_spec(m) is None]
    if not gone:
        return None
    return f"{', '.join(gone)} not installed: pip install 'teleopnet[{extra}]'"


def _case_module(case: str) -> Any:
    import importlib

    return importlib.import_module(f"teleopnet.{case}.bench_case")


def extra_case(case: str, seconds: float,
               run: Callable[[float], list[tuple[str, float, float]]] | None = None
               ) -> dict[str, Any]:
    """One optional case (``plant``, ``ros2``): its ``run_case(seconds)`` rows, each with its
    same-run baseline, the ratio and the issue's target (the module's ``TARGETS``: figure →
    (most ratio, as the issue says it)); ``missing``: the extra to install instead, ``error``:
    why it did not run (one line)."""
    out: dict[str, Any] = {"case": case, "seconds": seconds, "rows": [], "missing": None,
                           "error": None}
    out["missing"] = None if run is not None else _missing_extra(case)
    if out["missing"] is not None:
        return out
    mod = _case_module(case)
    targets: dict[str, tuple[float, str]] = getattr(mod, "TARGETS", {})
    load0 = os.getloadavg()[0]
    try:
        rows = (run or mod.run_case)(seconds)
    except Exception as e:  # the section says why; the other cases and sections stand
        out["error"] = " ".join(f"{type(e).__name__}: {e}".split())[:200]
        return out
    for name, value, baseline in rows:
        ratio = _finite(_ratio(_finite(value), _finite(baseline)))
        most, text = targets.get(name, (None, None))
        out["rows"].append({"figure": name, "value": _finite(value),
                            "baseline": _finite(baseline), "ratio": ratio, "target": text,
                            "met": None if most is None or ratio is None else ratio <= most})
    out.update(loadavg_1min_before=load0, loadavg_1min_after=os.getloadavg()[0])
    return out


def _finite(x: Any) -> float | None:
    """``x`` as a float, None when it is not a finite number (JSON has no NaN)."""
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else None


def _rt_runs(out: dict[str, Any], duration_s: float, modes: Sequence[bool], bare_s: float,
             release_delay_ms: float, short_s: float | None) -> None:
    """The ``rt`` case: bare zenoh, then the sites' runs with their baselines (into ``out``)."""
    out["bare_zenoh"] = bare_zenoh_latency(bare_s)
    short = short_s if short_s is not None else max(duration_s / 3, 5.0)

    def case(d: float, fifo: bool, delay_ms: float = 0.0, direct: bool = False) -> None:
        base = _bare_case(d, fifo, delay_ms, direct)  # the same shape, just before
        # direct: the bare pair speaking the wire format too (what of a site's CPU the wire
        # format alone costs: wire_floor)
        wire = _bare_case(d, fifo, delay_ms, direct, wire=True) if direct else None
        c = _rt_case(d, fifo, delay_ms, direct)
        c["baseline"] = base
        if wire is not None:
            c["wire_baseline"] = wire
        out["cases"].append(c)

    for fifo in modes:
        case(duration_s, fifo)
    for fifo in modes:  # the proxy's timed release path (at zero delay it publishes at once)
        if release_delay_ms > 0:
            case(short, fifo, release_delay_ms)
    case(short, modes[-1], direct=True)  # one hop: no proxy
    bare = out["bare_zenoh"]["one_way_p50_us"]
    for c in out["cases"]:
        for v in c["latency"].values():
            v["ratio_to_bare_p50"] = (v["p50_us"] / bare) if bare and v["p50_us"] else None
    out["verdicts"] = rt_verdicts(out)
    out["wire_floor"] = wire_floor(out)


def bench_rt(duration_s: float = 30.0, modes: Sequence[bool] = (False, True),
             bare_s: float = 5.0, release_delay_ms: float = 20.0, json_out: bool = False,
             short_s: float | None = None, cases: Sequence[str] = CASES,
             case_s: float | None = None) -> dict[str, Any]:
    """``teleop bench rt``: the ``cases`` chosen (:data:`CASES`), in that order. ``rt``: bare
    zenoh-python latency, then remote + proxy + local for ``duration_s`` with zero impairment
    under each scheduler of ``modes`` (False: normal, True: SCHED_FIFO), then a third as long
    with a constant ``release_delay_ms`` (the proxy's timed release path: its release error)
    under each, and once ``--direct`` (no proxy: one Zenoh hop) under the last (those two:
    ``short_s``, default a third, ≥ 5 s). ``plant``, ``ros2``: :func:`extra_case` with
    ``case_s`` seconds per run (default :func:`case_seconds`). Prints tables (or one JSON
    object: the rt runs under ``cases``, the others under their names)."""
    out: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M"), "machine": _machine(),
        "scenario": RT_SCENARIO, "selected_cases": list(cases), "cases": []}
    if "rt" in cases:
        _rt_runs(out, duration_s, modes, bare_s, release_delay_ms, short_s)
    for name in cases:
        if name != "rt":
            out[name] = extra_case(name, case_s if case_s is not None
                                   else case_seconds(duration_s))
    if json_out:
        print(json.dumps(out))
    else:
        _print_rt(out)
    return out


def wire_floor(out: dict[str, Any]) -> list[dict[str, Any]]:
    """Where a site's CPU and latency go, per end of each case with a wire exchange: the bare
    exchange's, the wire exchange's (the bare loop + teleopnet's wire format: its decode, its
    checks and its encode, no law), the site's; ``wire_over_bare`` is the floor under the site
    CPU ratio that no change to the law, the arm or the telemetry can go below."""
    rows: list[dict[str, Any]] = []
    for c in out["cases"]:
        w = c.get("wire_baseline")
        if w is None:
            continue
        b = c.get("baseline") or {}
        for side, v in c["sites"].items():
            peer = "remote" if side == "local" else "local"
            cpu = [v.get("cpu_percent"), ((w.get("ends") or {}).get(side) or {}).get(
                "cpu_percent"), ((b.get("ends") or {}).get(side) or {}).get("cpu_percent")]
            lat = [(x.get("latency") or {}).get(f"{side}_to_{peer}", {}).get("p50_us")
                   for x in (c, w, b)]
            rows.append({"sched": _sched(c), "path": _path(c), "end": side,
                         "site_cpu_percent": cpu[0], "wire_cpu_percent": cpu[1],
                         "bare_cpu_percent": cpu[2],
                         "wire_over_bare": _ratio(cpu[1], cpu[2]),
                         "site_over_wire": _ratio(cpu[0], cpu[1]),
                         "site_over_bare": _ratio(cpu[0], cpu[2]),
                         "site_latency_p50_us": lat[0], "wire_latency_p50_us": lat[1],
                         "bare_latency_p50_us": lat[2],
                         "wire_latency_over_bare": _ratio(lat[1], lat[2])})
    return rows


def _machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} CPUs, Linux {platform.release()}, "
            f"Python {platform.python_version()}")


def _sched(c: dict[str, Any]) -> str:
    if not c["sched_fifo"]:
        return "normal"
    ok = all(v.get("sched_fifo") for v in c["sites"].values())
    return "FIFO" if ok else "FIFO refused (not root?)"


def _fmt(v: Any, nd: int = 0) -> str:
    """A figure of a table: ``nd`` decimals, or "—" when it was not measured."""
    return "—" if v is None else f"{v:.{nd}f}"


def _wide_console() -> Console:
    """The terminal, or (a pipe, a file) 150 columns: the rt tables are wide."""
    con = Console()
    return con if con.is_terminal else Console(width=150)


def _rt_sites_table(out: dict[str, Any]) -> Table:
    """The sites' clock figures of the zero-impairment cases through the proxy."""
    f = _fmt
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
    return t


def _rt_latency_table(out: dict[str, Any]) -> Table:
    """Every case's added one-way latency, with the proxy's release error and CPU."""
    f = _fmt
    t = Table(title="added one-way latency: sender's tick deadline (+ the imposed delay) → "
                    "packet at a subscriber of the receiver's key, through the proxy, µs")
    for col in ("sched", "delay", "direction", "p50", "p99", "max", "× bare p50", "→ proxy p50",
                "proxy release err p50", "p99", "proxy CPU %", "load 1 min"):
        t.add_column(col, justify="right")
    for c in out["cases"]:
        px = {} if c["direct"] else (c.get("proxy") or {})
        for name, v in c["latency"].items():
            t.add_row(_sched(c),
                      "direct" if c["direct"] else f"{c['delay_ms']:g} ms",
                      name.replace("_", " "),
                      f(v["p50_us"]), f(v["p99_us"]), f(v["max_us"]),
                      f(v.get("ratio_to_bare_p50"), 2), f(v["sender_to_proxy_p50_us"]),
                      f(px.get(f"{name}_release_error_p50_us")),
                      f(px.get(f"{name}_release_error_p99_us")), f(px.get("cpu_percent"), 1),
                      f"{c['loadavg_1min_before']:.2f}→{c['loadavg_1min_after']:.2f}")
    return t


def _rt_baselines_table(out: dict[str, Any]) -> Table:
    """Each case's bare baseline (its ends, the forwarder, the sleep loops beside)."""
    f = _fmt
    t = Table(title="the bare baselines of each case, same run (bench_baselines: two bare "
                    "exchange processes, through a bare forwarder unless direct; a sleep loop "
                    "beside every case)")
    for col in ("sched", "path", "end", "jitter p99", "late > 1 ms", "CPU %", "forwarder CPU %",
                "latency p50", "sleep loop jitter p99", "sleep late", "load 1 min"):
        t.add_column(col, justify="right")
    for c in out["cases"]:
        b = c.get("baseline") or {}
        sl, fw = b.get("sleep_loop") or {}, b.get("forwarder") or {}
        for side, v in (b.get("ends") or {}).items():
            v = v or {}
            peer = "remote" if side == "local" else "local"
            lat = (b.get("latency") or {}).get(f"{peer}_to_{side}") or {}
            t.add_row(_sched(c), _path(c), side, f(v.get("period_jitter_p99_us")),
                      f"{v.get('late_ticks')} ({f(v.get('late_percent'), 2)} %)",
                      f(v.get("cpu_percent"), 1), f(fw.get("cpu_percent"), 1),
                      f(lat.get("p50_us")), f(sl.get("period_jitter_p99_us")),
                      f"{f(sl.get('late_percent'), 2)} %",
                      f"{b.get('loadavg_1min_before', 0):.2f}→"
                      f"{b.get('loadavg_1min_after', 0):.2f}")
        sl = c.get("sleep_loop") or {}
        t.add_row(_sched(c), _path(c), "(teleop case) sleep loop", "", "", "", "", "",
                  f(sl.get("period_jitter_p99_us")), f"{f(sl.get('late_percent'), 2)} %", "")
    return t


def _rt_floor_table(out: dict[str, Any]) -> Table:
    """:func:`wire_floor`'s rows: bare exchange, wire exchange and site, side by side."""
    f = _fmt
    t = Table(title="where a site's CPU goes, same run: the bare exchange, the wire exchange "
                    "(the bare loop + teleopnet's wire format: decode with its checks, encode; "
                    "no law, no arm), the site; CPU % of one core, latency p50 µs (sender → "
                    "the peer's key)")
    for col in ("sched", "path", "end", "bare CPU", "wire CPU", "site CPU", "wire / bare",
                "site / wire", "site / bare", "bare lat", "wire lat", "site lat"):
        t.add_column(col, justify="right")
    for r in out.get("wire_floor", []):
        t.add_row(r["sched"], r["path"], r["end"], f(r["bare_cpu_percent"], 1),
                  f(r["wire_cpu_percent"], 1), f(r["site_cpu_percent"], 1),
                  f(r["wire_over_bare"], 2), f(r["site_over_wire"], 2),
                  f(r["site_over_bare"], 2), f(r["bare_latency_p50_us"]),
                  f(r["wire_latency_p50_us"]), f(r["site_latency_p50_us"]))
    return t


def _rt_verdicts_table(out: dict[str, Any]) -> Table:
    """:func:`rt_verdicts`' rows: each target against its same-run baseline."""
    t = Table(title="issue 10's targets, each against its baseline in the same run")
    for col in ("sched", "path", "what", "value", "baseline", "target", "met"):
        t.add_column(col, justify="right")
    for v in out.get("verdicts", []):
        t.add_row(v["sched"], v["path"], v["what"], _fmt(v["value"], 2), _fmt(v["baseline"], 1),
                  v["target"], "—" if v["met"] is None else ("yes" if v["met"] else "no"))
    return t


#: the sections of the optional cases: title, the baseline's meaning
_CASE_TITLES = {
    "plant": ("plant case (issue 23): teleop-plant (MuJoCo) as the remote's arm, same run",
              "baseline: the age target (the in-process arm's command has age 0), the "
              "in-process remote's jitter and CPU, a bare MuJoCo 1 kHz loop's CPU"),
    "ros2": ("ROS 2 case (issue 24): teleop-ros2's path against a bare zenoh exchange of the "
             "same CDR bytes, same run",
             "baseline: the bare exchange (latency, CPU per message), one end of a bare 1 kHz "
             "exchange pair run beside the bridge (the bridge's CPU)")}


def _print_case(con: Any, sec: dict[str, Any]) -> None:
    """One optional case's section: its rows with baseline, ratio, target; or why it did not
    run."""
    from rich.markup import escape

    f = _fmt
    title, note = _CASE_TITLES.get(sec["case"], (f"{sec['case']} case", ""))
    if sec.get("missing") or sec.get("error"):
        why = sec.get("missing") or sec.get("error")
        con.print(f"{title}: not run — {why}", overflow="fold", markup=False)  # [plant]
        return
    t = Table(title=f"{title} ({sec['seconds']:g} s per run; load "
                    f"{sec.get('loadavg_1min_before', 0):.2f}→"
                    f"{sec.get('loadavg_1min_after', 0):.2f})")
    for col in ("figure", "value", "baseline", "ratio", "target", "met"):
        t.add_column(col, justify="left" if col == "figure" else "right")
    for r in sec["rows"]:
        ratio = r["ratio"]  # 3 decimals below 1: a 10 % target's 0.104 is not "0.10"
        t.add_row(escape(r["figure"]), f(r["value"], 2), f(r["baseline"], 2),
                  f(ratio, 3 if ratio is not None and abs(ratio) < 1 else 2),
                  r["target"] or "", "" if r["met"] is None else ("yes" if r["met"] else "no"))
    con.print(t)
    con.print(note, overflow="fold", markup=False)


def _print_rt(out: dict[str, Any]) -> None:
    """``teleop bench rt``'s report: the bare zenoh latency, then one table per view of the
    rt cases (sites, latency, baselines, where a site's CPU goes, the targets), then a section
    per optional case (plant, ROS 2)."""
    f = _fmt
    con = _wide_console()
    con.print(f"teleop bench rt — {out['date']}, {out['machine']}; zero impairment, "
              f"{out['scenario']}")
    b = out.get("bare_zenoh")
    if b is not None:
        con.print(f"bare zenoh-python one-way latency (process → process, callback): p50 "
                  f"{f(b['one_way_p50_us'])} µs, p99 {f(b['one_way_p99_us'])} µs, max "
                  f"{f(b['one_way_max_us'])} µs ({b['samples']} samples)")
        for table in (_rt_sites_table(out), _rt_latency_table(out), _rt_baselines_table(out),
                      _rt_floor_table(out), _rt_verdicts_table(out)):
            con.print(table)
    for name in CASES:
        if name != "rt" and name in out:
            _print_case(con, out[name])


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "zenoh-pub":
        raise SystemExit(_zenoh_pub_main(sys.argv[2:]))
    raise SystemExit("usage: python -m teleopnet.bench zenoh-pub ENDPOINT KEY DURATION_S RATE_HZ")

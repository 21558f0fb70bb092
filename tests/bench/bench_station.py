"""Benchmark of the operator station (``teleop view``): what it costs the sites, and how fast a
set-point reaches the local arm.

Run: ``python tests/bench/bench_station.py [--phase-s 15] [--trials 40]`` (not collected by
pytest; needs Debian's chromium at /usr/bin/chromium for the browser phase). One run, one
session (teleop-remote, teleop-netem, teleop-local on ``operate``, loopback), three phases of
``--phase-s`` seconds each, in this order:

1. **baseline**: the three processes only;
2. **view**: ``teleop view`` joined to the session, no page open (it polls and plots nothing);
3. **view + browser**: a headless Chromium (SwiftShader WebGL) showing the live page.

Per phase and site: late ticks (> 1 ms, from the site's own telemetry counters) per minute, and
CPU (%) of each process from /proc (utime + stime over the phase's wall time); the view's and
the browser's CPU too. Then the **set-point → τ_h delay**: ``--trials`` steps of the joint target
(±0.2 rad on q1) published by the station's own :class:`SetpointPublisher` (the code path a page
drives after the websocket), timed from the ``put`` to the first operator feedback whose τ_h
differs from the one before the step by > 0.05 N·m (same host, one monotonic clock; the feedback
is published at 125 Hz, so the figure includes up to 8 ms of feedback period; p50 / p99).
Figures print beside the baseline of the same run (ratios), never as pass/fail.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet import transport
from teleopnet.process import Proc, free_tcp_port, stop_all

CHROMIUM = "/usr/bin/chromium"
TICK_HZ = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` and its live descendants (s)."""
    total = 0.0
    stack = [pid]
    seen: set[int] = set()
    while stack:
        p = stack.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / TICK_HZ
            for t in Path(f"/proc/{p}/task").iterdir():
                kids = (t / "children").read_text().split()
                stack.extend(int(k) for k in kids)
        except (OSError, ValueError, IndexError):
            continue
    return total


def driver_pid() -> int:
    """The Playwright driver (node) among this process's children (chromium runs under it)."""
    me = os.getpid()
    for t in Path(f"/proc/{me}/task").iterdir():
        for k in (t / "children").read_text().split():
            if "node" in Path(f"/proc/{k}/comm").read_text():
                return int(k)
    raise RuntimeError("no Playwright driver process found")


class Latest:
    """The newest telemetry per side and every feedback (receive time, τ_h)."""

    def __init__(self, zs: Any, session: str) -> None:
        from teleopnet.operator.messages import decode_feedback

        self.tel: dict[str, dict[str, Any]] = {}
        self.fb: list[tuple[float, np.ndarray]] = []
        self.lock = threading.Lock()
        self._dec = decode_feedback
        self.session = session
        self.subs = [zs.declare_subscriber(f"teleop/{session}/*/telemetry", self._on_tel),
                     zs.declare_subscriber(transport.feedback_key(session), self._on_fb)]

    def _on_tel(self, s: Any) -> None:
        with self.lock:
            self.tel[str(s.key_expr).split("/")[2]] = json.loads(s.payload.to_bytes())

    def _on_fb(self, s: Any) -> None:
        t = time.monotonic()
        fb = self._dec(s.payload.to_bytes(), self.session)
        with self.lock:
            self.fb.append((t, np.asarray(fb.tau_h)))


def phase(name: str, seconds: float, latest: Latest, pids: dict[str, int]) -> dict[str, Any]:
    def late() -> dict[str, int]:
        with latest.lock:
            return {s: int(latest.tel[s]["loop"]["late_ticks"]) for s in ("local", "remote")}

    c0 = {k: cpu_s(p) for k, p in pids.items()}
    l0, w0 = late(), time.monotonic()
    time.sleep(seconds)
    c1 = {k: cpu_s(p) for k, p in pids.items()}
    l1, w1 = late(), time.monotonic()
    wall = w1 - w0
    out = {"phase": name, "wall_s": wall,
           "late_per_min": {s: (l1[s] - l0[s]) * 60.0 / wall for s in l0},
           "cpu_percent": {k: (c1[k] - c0[k]) / wall * 100.0 for k in c0}}
    print(f"{name:>15}: late/min local {out['late_per_min']['local']:.0f} remote "
          f"{out['late_per_min']['remote']:.0f} · CPU "
          + " ".join(f"{k} {v:.0f}%" for k, v in out["cpu_percent"].items()), flush=True)
    return out


def setpoint_delay(zs: Any, session: str, latest: Latest, trials: int) -> dict[str, Any]:
    from teleopnet.operator.messages import encode_setpoint
    from teleopnet.station.operate import SetpointPublisher

    pub = zs.declare_publisher(transport.setpoint_key(session), **transport.OPERATOR_QOS)
    stamps: list[float] = []

    def put(data: bytes) -> None:
        stamps.append(time.monotonic())
        pub.put(data)

    sp = SetpointPublisher(put, lambda s: encode_setpoint(s, session), 2, 50.0)
    delays: list[float] = []
    with latest.lock:
        q = list(latest.tel["local"]["q"])
    for k in range(trials):
        target = [q[0] + (0.2 if k % 2 == 0 else -0.2), q[1]]
        with latest.lock:
            n0 = len(latest.fb)
            before = latest.fb[-1][1] if latest.fb else np.zeros(2)
        stamps.clear()
        sp.move("joint", target)
        sp.publish_once()  # the grab, timed from its put
        t_put = stamps[0]
        end = t_put + 2.0
        got = None
        while got is None and time.monotonic() < end:
            time.sleep(0.001)
            if time.monotonic() - t_put > 0.015:
                sp.publish_once()  # keep it fresh as the thread would (50 Hz)
            with latest.lock:
                for t, tau in latest.fb[n0:]:
                    if t >= t_put and float(np.abs(tau - before).max()) > 0.05:
                        got = t
                        break
        if got is not None:
            delays.append(got - t_put)
        sp.release()
        for _ in range(5):
            sp.publish_once()
        time.sleep(0.6)  # the hand lets go; the arm settles a little
    transport.close_quietly(pub)
    d = np.array(delays) * 1e3
    res = {"trials": trials, "measured": int(d.size),
           "p50_ms": float(np.percentile(d, 50)) if d.size else None,
           "p99_ms": float(np.percentile(d, 99)) if d.size else None,
           "max_ms": float(d.max()) if d.size else None}
    print(f"set-point → τ_h at the local: p50 {res['p50_ms']:.1f} ms, p99 {res['p99_ms']:.1f} "
          f"ms, max {res['max_ms']:.1f} ms over {res['measured']}/{trials} steps", flush=True)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--phase-s", type=float, default=15.0)
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--json", metavar="PATH", help="also write the figures there")
    a = ap.parse_args()
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench-station-{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    session = f"bench-view-{os.getpid()}"
    ep, px = f"tcp/127.0.0.1:{free_tcp_port()}", f"tcp/127.0.0.1:{free_tcp_port()}"
    py = [sys.executable, "-m"]
    common = ["--scenario", "operate", "--session", session]
    procs: list[Proc] = []
    out: dict[str, Any] = {"load_avg_start": os.getloadavg()}
    zs: Any = None
    try:
        for name, mod, args in (
                ("remote", "sites.remote", ["--listen", ep]),
                ("proxy", "netem.proxy", ["--connect", ep, "--listen", px]),
                ("local", "sites.local", ["--connect", ep, "--connect", px, "--wait-peer", "15"])):
            p = Proc(name, [*py, mod, *common, *args], tmp / f"{name}.stderr")
            procs.append(p)
            p.wait_ready(120.0)
        zs = transport.open_session(transport.zenoh_config(connect=[ep]))
        latest = Latest(zs, session)
        end = time.monotonic() + 20
        while not {"local", "remote"} <= latest.tel.keys() and time.monotonic() < end:
            time.sleep(0.1)
        time.sleep(2.0)  # past the start
        pids = {p.name: p.popen.pid for p in procs}
        out["phases"] = [phase("baseline", a.phase_s, latest, pids)]
        view = Proc("view", [*py, "teleopnet.station.cli", "--session", session, "--connect", ep,
                             "--port", "0"], tmp / "view.stderr")
        procs.append(view)
        view.wait_ready(180.0)
        pids["view"] = view.popen.pid
        out["phases"].append(phase("view", a.phase_s, latest, pids))
        url = next(x for x in view.lines if x.startswith("READY view")).split()[-1]
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=[
                "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                "--disable-background-networking"])
            page = b.new_page(viewport={"width": 1280, "height": 800})
            page.set_default_timeout(180_000)
            page.goto(url)
            page.get_by_text("Connected", exact=True).wait_for()
            pids["browser"] = driver_pid()  # Playwright's driver and its chromium
            out["phases"].append(phase("view + browser", a.phase_s, latest, pids))
            out["setpoint_to_tau_h"] = setpoint_delay(zs, session, latest, a.trials)
            b.close()
        out["load_avg_end"] = os.getloadavg()
        base = out["phases"][0]
        for ph in out["phases"][1:]:
            ratio = {s: (ph["cpu_percent"][s] / base["cpu_percent"][s]
                         if base["cpu_percent"][s] else None) for s in ("local", "remote")}
            print(f"{ph['phase']:>15}: site CPU ÷ baseline: local {ratio['local']:.2f} "
                  f"remote {ratio['remote']:.2f}")
        print(f"load average: start {out['load_avg_start']}, end {out['load_avg_end']}")
    finally:
        transport.close_quietly(zs)
        stop_all(list(reversed(procs)))
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Where the telemetry thread's wakes land: in the loop's idle gap, or on a plain timer.

Run: ``python tests/bench/bench_loop_gap.py [--rounds R] [--seconds S] [ARM] [CONTROLLER]``
(not collected by pytest; default 4 rounds of 4 s each schedule, planar2 pd+d). A 1 kHz
``RtClock`` loop does what ``sites/runner.py``'s loop does each tick (decode the peer's packet,
``Site.tick``, encode; no Zenoh peer) with the site's real telemetry thread beside it
(``SiteTelemetry`` on a Zenoh session of its own, 40 Hz). Rounds alternate between two
schedules of that thread:

- ``timer``: a plain 40 Hz timer (``LoopGap`` without a clock: the schedule before
  ``teleopnet/loop_gap.py``), started at a random phase of the loop's period, as a site's thread
  starts at whatever instant the process reaches it;
- ``gap``: ``LoopGap`` on the loop's clock (what the sites run).

For each round: the telemetry's lock holds (from building a snapshot's message to the end of its
put; median), the ticks that came due during a hold (the loop had to wait for the lock: per
second) with their median lateness beside the other ticks', and the lateness p99 of all ticks.
A timer's phase is fixed for the whole run (both clocks are ``CLOCK_MONOTONIC``): depending on
where it started, it collides with the loop on every wake or on none.
"""

from __future__ import annotations

import argparse
import gc
import random
import sys
import time
from typing import Any

import numpy as np

from teleopnet import lockstep, transport
from teleopnet.loop_gap import LoopGap
from teleopnet.rt_clock import RtClock, set_timer_slack
from teleopnet.rt_site import build_site
from teleopnet.telemetry import LoopTap, SiteTelemetry
from teleopnet.wire import Decoder, encode


class _TimedPut:
    """The telemetry's publisher, noting when each put returned."""

    def __init__(self, pub: Any, holds: list[list[int]]) -> None:
        self.pub, self.holds = pub, holds

    def put(self, data: bytes) -> None:
        self.pub.put(data)
        self.holds[-1][1] = time.monotonic_ns()

    def undeclare(self) -> None:
        self.pub.undeclare()


class _Telemetry(SiteTelemetry):
    """SiteTelemetry noting each lock hold, on the round's schedule."""

    plain_timer = False
    holds: list[list[int]]

    def build(self, snap: tuple[Any, ...]) -> Any:
        self.holds.append([time.monotonic_ns(), 0])
        return super().build(snap)

    def _schedule(self, tap: LoopTap) -> LoopGap:
        return LoopGap(None if self.plain_timer else tap.clock, self.period_s)


def one_round(zs: Any, arm: str, controller: str, seconds: float, plain_timer: bool
              ) -> dict[str, float]:
    sc, law, site = build_site("local", "push-release", controller, arm, None)
    _, _, peer = build_site("remote", "push-release", controller, arm, None)
    n = round(seconds * 1000)
    packets = [encode(peer.tick(k * 1e-3, []), "s", "remote") for k in range(n)]
    dec = Decoder(session="s", expect_side="remote", fields=site.receives, n=site.n)
    clock = RtClock(sc.rate_hz)
    tel = _Telemetry(zs, "s", "local", law, site.gains, lockstep.delay_bounds(sc))
    tel.plain_timer, tel.holds = plain_timer, []
    tel.pub = _TimedPut(tel.pub, tel.holds)
    tap = LoopTap(site, clock, dec, telemetry=tel)
    deadline, wake = np.zeros(n, np.int64), np.zeros(n, np.int64)

    def send(p: Any) -> None:
        encode(p, "s", "local")

    gc.collect()
    clock.start()
    if plain_timer:  # the thread starts at a random instant of the loop's period
        time.sleep(random.random() * clock.period_s)
    tap.start({"side": "local", "session": "s", "scenario": sc.name})
    for k in range(n):
        t = clock.wait()
        deadline[k], wake[k] = clock.deadline_ns, clock.wake_ns
        site.tick(t, [dec.decode(packets[k], t)], send)
        tap.after_tick(t)
    tap.stop()
    holds = np.array([h for h in tel.holds if h[1]], np.int64).reshape(-1, 2)
    due = np.zeros(n, bool)
    for a, b in holds:
        due[np.searchsorted(deadline, a):np.searchsorted(deadline, b)] = True
    late_us = (wake - deadline) / 1e3
    return {"holds": len(holds),
            "hold_us": float(np.median(holds[:, 1] - holds[:, 0]) / 1e3) if len(holds) else 0.0,
            "due_per_s": float(due.sum()) / seconds,
            "due_late_us": float(np.median(late_us[due])) if due.any() else float("nan"),
            "other_late_us": float(np.median(late_us[~due])),
            "p99_us": float(np.percentile(late_us, 99))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("arm", nargs="?", default="planar2")
    p.add_argument("controller", nargs="?", default="pd+d")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--seconds", type=float, default=4.0)
    a = p.parse_args(argv)
    set_timer_slack(1)
    sys.setswitchinterval(1e-4)  # as sites/runner.py
    zs = transport.open_session(transport.zenoh_config([], []))
    try:
        print(f"{a.arm} {a.controller}: a 1 kHz loop with the site's 40 Hz telemetry thread, "
              f"{a.rounds} rounds of {a.seconds:g} s each schedule")
        print(f"{'schedule':9s}{'holds':>6s}{'hold µs':>9s}{'due/s':>8s}{'due late µs':>13s}"
              f"{'others µs':>11s}{'p99 µs':>8s}")
        for _ in range(a.rounds):
            for plain in (True, False):
                r = one_round(zs, a.arm, a.controller, a.seconds, plain)
                print(f"{'timer' if plain else 'gap':9s}{r['holds']:6.0f}{r['hold_us']:9.0f}"
                      f"{r['due_per_s']:8.1f}{r['due_late_us']:13.0f}{r['other_late_us']:11.0f}"
                      f"{r['p99_us']:8.0f}")
    finally:
        transport.close_quietly(zs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What one real-time tick costs, part by part (in-process, µs per call, the minimum over rounds
of this thread's CPU time, so that other processes' load on a shared machine counts as little as
possible).

Run: ``python tests/bench/bench_tick_breakdown.py [ARM] [CONTROLLER]`` (not collected by
pytest; default planar2 pd+d). The site is built as ``teleop-local`` builds it (safety layer
on); the parts are what ``sites/runner.py``'s loop calls each tick besides sleeping.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from teleopnet.auth import Authenticator
from teleopnet.packet import Packet
from teleopnet.rt_clock import Histogram
from teleopnet.rt_site import build_site
from teleopnet.wire import PROCESS_EPOCH, Decoder, encode

ROUNDS = 15
N = 400


def best_us(fn: Callable[[int], Any], n: int = N) -> float:
    best = float("inf")
    for r in range(ROUNDS):
        base = r * n
        t0 = time.thread_time()
        for k in range(base, base + n):
            fn(k)
        best = min(best, (time.thread_time() - t0) / n * 1e6)
    return best


def main(arm: str = "planar2", controller: str = "pd+d") -> None:
    _, _, site = build_site("local", "push-release", controller, arm, None)
    _, _, peer = build_site("remote", "push-release", controller, arm, None)
    total = ROUNDS * N + 10
    pkts = [peer.tick(k * 1e-3, []) for k in range(total)]
    wire = [encode(p, "s", "remote") for p in pkts]
    dec = Decoder(session="s", expect_side="remote", fields=site.receives, n=site.n)
    auth = Authenticator(b"k" * 32)
    rows: list[tuple[str, float]] = []

    rows.append(("decode + validate + stream checks", best_us(
        lambda k: dec.decode(wire[k], k * 1e-3))))
    # a fresh site for the tick parts (same construction)
    _, _, site = build_site("local", "push-release", controller, arm, None)
    dq, q = site.dq.copy(), site.q.copy()
    rows.append(("Site.tick (whole: receive → law → safety → actuate)", best_us(
        lambda k: site.tick(k * 1e-3, [pkts[k]]))))
    _, _, s2 = build_site("local", "push-release", controller, arm, None)
    rows.append(("  receive (seq window, Ṫ estimator update)", best_us(
        lambda k: s2.receive(k * 1e-3, pkts[k]))))
    sm = s2.safety
    assert sm is not None
    rows.append(("  safety watchdog + velocity limits", best_us(
        lambda k: sm.update(k * 1e-3, k * 1e-3, q, dq))))
    rows.append(("  peer view (+ Ṫ̂, γ)", best_us(lambda k: s2._peer_view(k * 1e-3))))
    meas, view = s2._meas, s2.view
    rows.append(("  law half step", best_us(lambda k: s2.half.step(meas, view))))
    tau, payload = s2.half.step(meas, view)
    rows.append(("  safety supervise (finite checks, ramp)", best_us(
        lambda k: s2._supervise(sm, 10.0, tau, payload))))
    rows.append(("  Packet()", best_us(lambda k: Packet(k, k * 1e-3, payload))))
    tau0 = np.zeros(site.n)
    rows.append(("  actuate (A2 gravity, clip, human, RK4)", best_us(
        lambda k: s2.actuate(k * 1e-3, tau0))))
    u = np.zeros(site.n)
    arm_ = s2.arm
    grav = ((lambda k: arm_.add_gravity(u, q)) if hasattr(arm_, "add_gravity")
            else (lambda k: u + arm_.gravity(q)))  # (before the in-place form)
    rows.append(("    gravity g(q)", best_us(grav)))
    rows.append(("    RK4 (4 ABA)", best_us(lambda k: s2.arm.step(q, dq, tau0, 1e-3))))
    rows.append(("encode", best_us(lambda k: encode(pkts[k], "s", "local"))))
    data = wire[0]
    rows.append(("sign (HMAC-SHA256, --key-file)", best_us(
        lambda k: auth.sign(data, PROCESS_EPOCH, k))))
    h = Histogram()
    rows.append(("Histogram.add (×3 per tick)", best_us(lambda k: h.add(k * 37))))
    rows.append(("divergence check np.dot(dq, dq)", best_us(lambda k: float(np.dot(dq, dq)))))
    print(f"{arm} {controller}: µs per call (min over {ROUNDS} rounds of {N})")
    for name, us in rows:
        print(f"  {name:55s} {us:7.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:3])

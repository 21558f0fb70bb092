"""What a tick's parts cost in a real 1 kHz loop, beside what they cost warm.

Run: ``python tests/bench/bench_wake_cost.py [--ticks N] [--rounds R] [ARM] [CONTROLLER]`` (not
collected by pytest; default planar2 pd+d, 3000 ticks, 2 rounds). A bare ``RtClock`` loop at
1 kHz, without Zenoh, does each tick exactly one of: nothing (the baseline: the sleep and the
wake), one decode of the peer's packet, one ``Site.tick``, one encode, or all three as
``sites/runner.py`` does; modes alternate within each round. For each it prints the process's CPU
per tick (``time.process_time``), the extra over the baseline of the same round, the part's warm
cost (the minimum over rounds of back-to-back calls' thread time, as
``bench_tick_breakdown.py``) and the ratio of the two, plus page faults and context switches per
tick (``getrusage``). On this project's VM a part costs several times its warm cost in the loop
(docs/performance.md, "Why a tick costs more in the loop than warm"): the work of a tick that
wakes from sleep runs on cold caches.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from collections.abc import Callable
from typing import Any

from teleopnet.rt_clock import RtClock
from teleopnet.rt_site import build_site
from teleopnet.wire import Decoder, encode

MODES = ("sleep only", "decode", "Site.tick", "encode", "all three")


def _parts(arm: str, controller: str, n_calls: int) -> dict[str, Callable[..., Any]]:
    """Each part with its own site, decoder and stream of the peer's packets (a new one each
    call: the replay window and the site's receive path see what they see in a session)."""
    _, _, peer = build_site("remote", "push-release", controller, arm, None)
    packets = [encode(peer.tick(k * 1e-3, []), "s", "remote") for k in range(n_calls)]

    def fresh() -> tuple[Any, Decoder]:
        _, _, site = build_site("local", "push-release", controller, arm, None)
        return site, Decoder(session="s", expect_side="remote", fields=site.receives, n=site.n)

    site_t, dec_t = fresh()
    decoded = [dec_t.decode(b, 0.0) for b in packets]
    site_a, dec_a = fresh()
    _, dec_d = fresh()
    mine = site_t.tick(0.0, [])
    k = {"decode": 0, "Site.tick": 0, "all three": 0}

    def send(p: Any) -> None:
        encode(p, "s", "local")

    def decode(t: float) -> Any:
        k["decode"] += 1
        return dec_d.decode(packets[k["decode"]], t)

    def tick(t: float) -> Any:
        k["Site.tick"] += 1
        return site_t.tick(t, [decoded[k["Site.tick"]]])

    def enc(t: float) -> Any:
        return encode(mine, "s", "local")

    def all_three(t: float) -> Any:
        k["all three"] += 1
        return site_a.tick(t, [dec_a.decode(packets[k["all three"]], t)], send)

    def unused() -> list[str]:
        """What a part's site or decoder did not use of what it was given (should be nothing)."""
        bad = [f"{name}: {site.ignored_old} packets ignored" for name, site in
               (("Site.tick", site_t), ("all three", site_a)) if site.ignored_old]
        bad += [f"{name}: {d.stats.rejected} packets rejected" for name, d in
                (("decode", dec_d), ("all three", dec_a)) if d.stats.rejected]
        return bad

    return {"decode": decode, "Site.tick": tick, "encode": enc, "all three": all_three,
            "unused": unused}


def _loop(clock: RtClock, fn: Callable[[float], Any] | None, n: int) -> dict[str, float]:
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    c0, w0 = time.process_time(), time.monotonic()
    for _ in range(n):
        t = clock.wait()
        if fn is not None:
            fn(t)
    c1, w1 = time.process_time(), time.monotonic()
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return {"us": (c1 - c0) / n * 1e6, "cpu_pct": (c1 - c0) / (w1 - w0) * 100.0,
            "minflt": (r1.ru_minflt - r0.ru_minflt) / n,
            "nvcsw": (r1.ru_nvcsw - r0.ru_nvcsw) / n, "nivcsw": (r1.ru_nivcsw - r0.ru_nivcsw) / n}


def _warm_us(fn: Callable[[float], Any], n: int, t0_s: float, rounds: int = 5) -> float:
    """Back-to-back calls: the minimum over ``rounds`` of the thread time per call."""
    best = float("inf")
    per = max(1, n // rounds)
    t = t0_s
    for _ in range(rounds):
        c0 = time.thread_time()
        for _ in range(per):
            t += 1e-3
            fn(t)
        best = min(best, (time.thread_time() - c0) / per * 1e6)
    return best


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("arm", nargs="?", default="planar2")
    ap.add_argument("controller", nargs="?", default="pd+d")
    ap.add_argument("--ticks", type=int, default=3000, help="loop ticks per mode and round")
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    n, rounds = a.ticks, a.rounds
    parts = _parts(a.arm, a.controller, n * (rounds + 1) + 2)  # the loops, then the warm calls
    per_mode: dict[str, list[dict[str, float]]] = {m: [] for m in MODES}
    clock = RtClock(1000.0)  # one clock: the sites' time only moves forward
    for _ in range(rounds):
        for mode in MODES:
            per_mode[mode].append(_loop(clock, None if mode == "sleep only" else parts[mode], n))
    t_end = clock.wait()  # the warm calls continue the sites' time from here
    warm = {m: _warm_us(parts[m], n, t_end) for m in MODES[1:]}
    print(f"{a.arm} {a.controller}: a bare 1 kHz RtClock loop, {n} ticks a mode, {rounds} rounds "
          "(CPU per tick: median of the rounds)")
    print(f"{'mode':12s} {'CPU µs/tick':>11s} {'over sleep':>10s} {'warm µs':>8s} {'× warm':>7s}"
          f" {'faults/tick':>11s} {'csw/tick':>8s}")
    out: dict[str, dict[str, float]] = {}
    base = [r["us"] for r in per_mode["sleep only"]]
    for mode in MODES:
        rows = per_mode[mode]
        us = statistics.median(r["us"] for r in rows)
        extra = statistics.median(r["us"] - b for r, b in zip(rows, base, strict=True))
        w = warm.get(mode)
        ratio = extra / w if w else float("nan")
        flt = statistics.median(r["minflt"] for r in rows)
        csw = statistics.median(r["nvcsw"] + r["nivcsw"] for r in rows)
        out[mode] = {"us": us, "over_sleep_us": extra, "warm_us": w or 0.0, "ratio": ratio,
                     "minflt": flt, "csw": csw}
        print(f"{mode:12s} {us:11.1f} {extra if w else 0.0:10.1f} "
              f"{(f'{w:8.1f}' if w else '       —')} {(f'{ratio:7.1f}' if w else '      —')} "
              f"{flt:11.3f} {csw:8.2f}")
    bad = parts["unused"]()
    if bad:  # a part that skipped its work would look cheap
        raise SystemExit(f"bench_wake_cost: {'; '.join(bad)}")
    print("every packet was decoded and used")
    return out


if __name__ == "__main__":
    main()

"""Benchmarks that print figures (not timed tests): ``teleop bench sim``."""

from __future__ import annotations

import platform
import time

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

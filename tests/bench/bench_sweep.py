"""Benchmark of ``teleop sweep``'s executors: runs per second and scheduling overhead per task.

Run: ``python tests/bench/bench_sweep.py [--points N] [--duration S]`` (not collected by
pytest). Three executors on the same points: ``--jobs 1`` (in this process), ``--jobs 2``
(local worker processes) and a ``dask.distributed.LocalCluster`` of two worker processes
started here. Each is timed from the first submission to the last row (the pool or the cluster
already started: its start-up is printed apart). Two workloads:

- *runs*: p+d on push-release, ``--duration`` simulated seconds per point (default 2 s);
- *overhead*: the same points with 10-tick runs (0.01 s): per task, the executor's wall time
  minus the in-process cost of the same tiny run is the scheduling overhead.

Prints the machine (cores, load average before and after): the figures are ratios within one
run, the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

from teleopnet.sweep.executors import batches, run_dask, run_local
from teleopnet.sweep.plan import Plan, build_plan


def plan(points: int, duration: float) -> Plan:
    return build_plan("push-release", ["p+d"], [f"B=0.5:5:{points}", "delay_s=0.05"],
                      duration_s=duration)


def timed(fn: Any) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench(points: int, duration: float) -> dict[str, dict[str, float]]:
    from dask.distributed import LocalCluster

    out: dict[str, dict[str, float]] = {}
    for what, d in (("runs", duration), ("overhead", 0.01)):
        p = plan(points, d)
        work = batches(p.jobs, 1)
        sink: list[Any] = []
        res: dict[str, float] = {}
        run_local(p.scenario, work[:1], 1, sink.append)  # warm: imports, arm load
        sc, put = p.scenario, sink.append
        res["jobs1"] = timed(lambda: run_local(sc, work, 1, put))  # noqa: B023
        res["jobs2"] = timed(lambda: run_local(sc, work, 2, put))  # noqa: B023
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            res["cluster_start"] = time.perf_counter() - t0
            addr = cluster.scheduler_address
            run_dask(addr, sc, work[:2], put)  # warm the workers
            res["dask2"] = timed(lambda: run_dask(addr, sc, work, put))  # noqa: B023
        out[what] = res
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=24)
    ap.add_argument("--duration", type=float, default=2.0)
    a = ap.parse_args()
    load0 = os.getloadavg()
    r = bench(a.points, a.duration)
    load1 = os.getloadavg()
    n = a.points
    print(f"machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}; load average {load0[0]:.2f} before, "
          f"{load1[0]:.2f} after")
    print(f"runs: {n} points of p+d on push-release, {a.duration:g} s simulated each")
    base = n / r["runs"]["jobs1"]
    for k in ("jobs1", "jobs2", "dask2"):
        rate = n / r["runs"][k]
        print(f"  {k:<6} {rate:6.2f} runs/s  ({rate / base:.2f}× --jobs 1)")
    o = r["overhead"]
    inproc = o["jobs1"] / n
    print(f"overhead: {n} tasks of 10-tick runs; in-process {1e3 * inproc:.1f} ms per run")
    for k in ("jobs2", "dask2"):
        per = o[k] / n
        # two workers: each task occupies one for (overhead + run); wall ≈ n·(that)/2
        print(f"  {k:<6} {1e3 * per:6.1f} ms wall per task; scheduling overhead ≈ "
              f"{1e3 * (2 * per - inproc):.1f} ms per task per worker")
    print(f"LocalCluster start: {r['runs']['cluster_start']:.1f} s")


if __name__ == "__main__":
    main()

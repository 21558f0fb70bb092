"""``teleop sweep``: the command (argument parsing, the progress bar, the closing summary).

    teleop sweep --controller p+d --scenario push-release \\
        --grid B=0.1:4:40 --grid delay_s=0.01:0.5:25 --out DIR [--jobs N | --dask ADDRESS]
    teleop sweep --study pd-boundary --out DIR
    teleop sweep --controller p+d --list-axes

Exit status: 0 done; 1 some points could not be run (a worker died: rerun to do them);
2 bad arguments (one line); 130 interrupted (what finished is kept: rerun to resume).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from teleopnet.argtypes import int_at_least, nonneg_int, positive_float
from teleopnet.errors import ConfigError

__all__ = ["add_parser", "check_extras", "handler"]


def _jobs(text: str) -> int:
    return int_at_least(1, text)


def add_parser(sub: Any) -> None:
    from teleopnet.sweep.studies import STUDIES

    p = sub.add_parser(
        "sweep", help="stability and passivity maps over gains × delay × loss (lockstep runs)",
        description="Run one lockstep simulation per point of a grid or random design, "
                    "write a table (Parquet or CSV) and a map per pair of axes with the law's "
                    "printed and proof-supported conditions. Resumable: rerun into the same "
                    "--out to continue.")
    p.add_argument("--controller", help="control law(s), comma-separated (default: the "
                                        "scenario's); several become a controller axis")
    p.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or .toml path (default: push-release)")
    p.add_argument("--arm", help="arm for both sides: planar2, sample6 or a .urdf path "
                                 "(NAME*S: its masses and inertias × S)")
    p.add_argument("--duration", type=positive_float, help="simulated seconds per run")
    p.add_argument("--seed", type=nonneg_int,
                   help="base seed: of the random design and of the per-point channel seeds "
                        "(default: the scenario's)")
    p.add_argument("--grid", action="append", default=[], metavar="AXIS=SPEC",
                   help="an axis: NAME=START:STOP:N[:log] or NAME=a,b,c (repeat; see "
                        "--list-axes)")
    p.add_argument("--samples", type=_jobs, metavar="N",
                   help="a random design of N samples over the range axes (NAME=START:STOP)")
    p.add_argument("--jobs", type=_jobs, help="local worker processes (default: the core count)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on an existing Dask scheduler (tcp://HOST:8786) instead")
    p.add_argument("--batch", type=_jobs, default=1,
                   help="points per task (default 1)")
    p.add_argument("--out", help="directory for the table, the maps and the resume journal")
    p.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                   help="table format (default parquet)")
    p.add_argument("--map-metric", action="append", default=[], metavar="METRIC",
                   help="also map this metric per pair of axes (e.g. channel_energy_min)")
    p.add_argument("--no-maps", action="store_true", help="write the table only")
    p.add_argument("--study", choices=sorted(STUDIES),
                   help="a shipped study (fixes scenario, controllers, axes, duration): "
                        + "; ".join(f"{s.name}: {s.title}" for s in STUDIES.values()))
    p.add_argument("--list-axes", action="store_true",
                   help="print the axes the controller(s) accept and exit")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from teleopnet.sweep.plan import build_plan

    title = ""
    metrics = list(args.map_metric)
    if args.study:
        from teleopnet.sweep.studies import STUDIES

        st = STUDIES[args.study]
        given = [f for f, v in (("--controller", args.controller), ("--grid", args.grid),
                                ("--samples", args.samples), ("--duration", args.duration),
                                ("--seed", args.seed), ("--arm", args.arm)) if v]
        if given or args.scenario != "push-release":
            raise ConfigError(f"--study {st.name} fixes the sweep; drop "
                              f"{', '.join(given) or '--scenario'} (or run the sweep by hand)")
        args.scenario, args.controller = st.scenario, ",".join(st.controllers)
        args.grid, args.duration = list(st.grids), st.duration_s
        metrics = list(dict.fromkeys([*st.metrics, *metrics]))
        title = st.title
    controllers = ([c.strip() for c in args.controller.split(",") if c.strip()]
                   if args.controller else None)
    if args.list_axes:
        return _list_axes(controllers, args.scenario)
    if not args.out:
        raise ConfigError("give --out DIR (the table, the maps and the resume journal go there)")
    if args.dask and args.jobs:
        raise ConfigError("--jobs is for local workers; with --dask the cluster's workers run "
                          "the points")
    check_extras(dask=bool(args.dask))  # before the first point, not after the last
    plan = build_plan(args.scenario, controllers, args.grid, args.samples, args.seed,
                      args.duration, args.arm)
    return run_sweep(plan, Path(args.out), jobs=args.jobs or os.cpu_count() or 1,
                     dask=args.dask, batch=args.batch, fmt=args.format, metrics=metrics,
                     maps=not args.no_maps, title=title)


#: the ``sweep`` extra: pyarrow writes the table (Parquet and CSV alike); dask.distributed runs
#: ``--dask``. Not core dependencies: pyarrow alone installs ~176 MB (more than numpy, pin and
#: matplotlib together), dask + distributed ~23 MB, for one command.
EXTRAS = {"pyarrow": "to write the table", "dask.distributed": "to run --dask"}


def check_extras(dask: bool = False) -> None:
    """The modules of the ``sweep`` extra that this sweep needs are importable: else a one-line
    ConfigError naming them and the install command, before any point runs."""
    import importlib

    missing = []
    for mod, why in EXTRAS.items():
        if mod.startswith("dask") and not dask:
            continue
        try:
            importlib.import_module(mod)
        except ImportError:
            missing.append(f"{mod.split('.')[0]} ({why})")
    if missing:
        raise ConfigError(f"teleop sweep needs {' and '.join(missing)}, in the 'sweep' extra: "
                          "pip install -e '.[sweep]' in the checkout (or pip install "
                          "'teleopnet[sweep]')")


def _list_axes(controllers: list[str] | None, scenario: str) -> int:
    from teleopnet.laws import get_law
    from teleopnet.scenario import load_scenario
    from teleopnet.sweep.apply import OTHER_AXES, gains_help

    names = controllers or [load_scenario(scenario).controller]
    for n in names:
        print(f"gains of {n}: {gains_help(get_law(n))}")
    width = max(len(k) for k in OTHER_AXES)
    for k, v in OTHER_AXES.items():
        print(f"{k:<{width}}  {v}")
    return 0


def run_sweep(plan: Any, out: Path, *, jobs: int, dask: str | None, batch: int, fmt: str,
              metrics: list[str], maps: bool, title: str = "") -> int:
    from teleopnet.sweep.executors import batches, run_dask, run_local
    from teleopnet.sweep.table import Journal, check_manifest

    resumed = check_manifest(out, plan.manifest)
    journal = Journal(out)
    todo = [j for j in plan.jobs if j.key not in journal.keys]
    skipped = len(plan.jobs) - len(todo)
    if resumed:
        print(f"teleop sweep: resuming {out}: {skipped} of {len(plan.jobs)} points done",
              file=sys.stderr)
    bar, task = _progress(len(plan.jobs), skipped)
    t0 = time.perf_counter()
    n_run = 0

    def on_rows(rows: list[dict[str, Any]]) -> None:
        nonlocal n_run
        journal.append(rows)
        n_run += len(rows)
        if bar is not None:
            bar.update(task, advance=len(rows))

    interrupted = False
    failed = 0
    import signal

    def on_term(signum: int, frame: Any) -> None:  # a kill (TERM) stops like Ctrl-C: the
        raise KeyboardInterrupt  # workers are shut down and what finished is kept

    old_term = signal.signal(signal.SIGTERM, on_term)
    try:
        if bar is not None:
            bar.start()
        work = batches(todo, batch)
        if dask:
            failed = run_dask(dask, plan.scenario, work, on_rows)
        else:
            failed = run_local(plan.scenario, work, jobs, on_rows)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if bar is not None:
            bar.stop()
        journal.close()
    wall = time.perf_counter() - t0
    return _finish(plan, out, journal.rows, fmt, metrics, maps, title, wall, n_run, skipped,
                   failed, interrupted)


def _finish(plan: Any, out: Path, rows: list[dict[str, Any]], fmt: str, metrics: list[str],
            maps: bool, title: str, wall: float, n_run: int, skipped: int, failed: int,
            interrupted: bool) -> int:
    from teleopnet.sweep.maps import draw_maps, summarize
    from teleopnet.sweep.table import write_table

    table = out / f"table.{fmt}"
    n = write_table(rows, plan.axis_names, table)
    summary = summarize(rows, plan.axes)
    summary.update(points=len(plan.jobs), done=n, run_now=n_run, wall_s=round(wall, 3))
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    pngs = (draw_maps(rows, plan.axes, out, metrics, title, summary, base=plan.scenario)
            if maps and n else [])
    rate = f", {n_run / wall:.2f} runs/s" if n_run and wall > 0 else ""
    print(f"teleop sweep: {n} of {len(plan.jobs)} points ({n_run} run now in {wall:.1f} s"
          f"{rate}, {skipped} from before); table {table}", file=sys.stderr)
    for p in pngs:
        print(f"  map {p}", file=sys.stderr)
    for label, p in summary["panels"].items():
        outs = ", ".join(f"{k} {v}" for k, v in p["outcomes"].items())
        print(f"  {label}: {outs}", file=sys.stderr)
        for basis in ("printed", "supported"):
            b = p.get(basis)
            if not b:
                continue
            print(f"    {basis} condition {b['text']}: stable outside it "
                  f"{100 * b['stable_outside_fraction']:.0f} % of the points; inside it "
                  f"{b['inside']}, of which diverged {len(b['violations'])}", file=sys.stderr)
            if b["violations"]:
                print(f"    FINDING: {len(b['violations'])} point(s) inside the {basis} "
                      f"condition diverged, e.g. {b['violations'][0]}", file=sys.stderr)
    if interrupted:
        print(f"teleop sweep: interrupted; {n} of {len(plan.jobs)} points are kept in {out}: "
              "rerun the same command to resume", file=sys.stderr)
        return 130
    if failed:
        print(f"teleop sweep: {failed} point(s) not run (a worker died); rerun the same command"
              " to do them", file=sys.stderr)
        return 1
    return 0


class _Lines:
    """The progress without a terminal (a log, CI): a line at every tenth of the points."""

    def __init__(self, total: int, done: int) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.t0 = time.perf_counter()
        self.next = done + max(1, total // 10)

    def start(self) -> None:
        self.t0 = time.perf_counter()

    def stop(self) -> None:
        pass

    def update(self, task: Any, advance: int) -> None:
        self.done += advance
        if self.done < self.next and self.done < self.total:
            return
        self.next = self.done + max(1, self.total // 10)
        wall = time.perf_counter() - self.t0
        rate = (self.done - self.start_done) / wall if wall > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        print(f"sweep: {self.done}/{self.total} points, {rate:.2f} runs/s, ETA {eta:.0f} s",
              file=sys.stderr, flush=True)


def _progress(total: int, done: int) -> tuple[Any, Any]:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task: Any) -> Text:
            s = task.speed
            return Text(f"{s:.2f} runs/s" if s else "– runs/s")

    console = Console(stderr=True)
    if not console.is_terminal:
        return _Lines(total, done), "sweep"
    bar = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), Rate(),
                   TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                   console=console, transient=False)
    task = bar.add_task("sweep", total=total, completed=done)
    return bar, task

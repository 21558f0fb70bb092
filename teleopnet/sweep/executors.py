"""Where the points run: in this process, in local worker processes, or on a Dask cluster.

Every executor takes the batches (small lists of points) and hands each batch's rows to
``on_rows`` as soon as the batch finishes, in completion order (the journal appends them; the
table is sorted by point at the end, so the order does not change the table).

- ``--jobs 1``: in this process, one batch after another;
- ``--jobs N``: a :class:`concurrent.futures.ProcessPoolExecutor` of N workers (forkserver:
  no fork of a process that already runs threads; the workers ignore SIGINT so a Ctrl-C
  reaches only the driver, which then lets the running batches finish, keeps their rows and
  cancels the rest);
- ``--dask ADDRESS``: a :class:`dask.distributed.Client` to an existing scheduler; the base
  scenario is scattered to the workers once, each batch is one task, results come back with
  ``distributed.as_completed``. No cluster protocol of ours.

A batch that fails as a whole (a worker process died) is not recorded: its points stay
unfinished and a rerun does them; the count is returned.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from teleopnet.errors import ConfigError
from teleopnet.scenario import Scenario
from teleopnet.sweep.plan import PointJob

__all__ = ["OnRows", "batches", "run_dask", "run_local"]

OnRows = Callable[[list[dict[str, Any]]], None]
#: seconds to wait for a Dask scheduler before saying it cannot be reached
CONNECT_TIMEOUT_S = 10


def batches(jobs: list[PointJob], size: int) -> list[list[PointJob]]:
    return [jobs[i:i + size] for i in range(0, len(jobs), size)]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_local(sc: Scenario, work: list[list[PointJob]], jobs: int, on_rows: OnRows) -> int:
    """Run the batches here (``jobs == 1``) or on ``jobs`` worker processes. Returns the
    number of points whose batch failed as a whole."""
    from teleopnet.sweep.runner import run_batch

    if jobs <= 1:
        for b in work:
            on_rows(run_batch(sc, b))
        return 0
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["teleopnet.sweep.runner", "teleopnet.lockstep"])
    failed = 0
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                             initializer=_ignore_sigint) as pool:
        # keep at most 2 batches per worker in flight: a Ctrl-C then waits for little
        todo = list(reversed(work))
        running: dict[Future[list[dict[str, Any]]], list[PointJob]] = {}

        def fill() -> None:
            while todo and len(running) < 2 * jobs:
                b = todo.pop()
                running[pool.submit(run_batch, sc, b)] = b

        try:
            fill()
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in done:
                    b = running.pop(f)
                    try:
                        rows = f.result()
                    except Exception:  # BrokenProcessPool: a worker died with the batch
                        failed += len(b)
                        continue
                    on_rows(rows)
                fill()
        except KeyboardInterrupt:
            todo.clear()
            for f in list(running):
                if f.cancel():
                    running.pop(f)
            for f in wait(running).done:  # the running ones finish in about a run's time
                if f.exception() is None:
                    on_rows(f.result())
            raise
    return failed


def run_dask(address: str, sc: Scenario, work: list[list[PointJob]], on_rows: OnRows) -> int:
    """Submit the batches to the Dask scheduler at ``address``; see the module doc."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--dask needs dask.distributed: pip install 'teleopnet[sweep]'"
                          ) from None

    from teleopnet.sweep.runner import run_batch

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"cannot reach the Dask scheduler at {address!r} ({_one(e)}); start "
                          "one with `dask scheduler` and give its tcp://HOST:8786") from None
    failed = 0
    futures: list[Any] = []
    try:
        sc_f = client.scatter(sc, broadcast=True)
        futures = [client.submit(run_batch, sc_f, b, pure=False) for b in work]
        sizes = {f.key: len(b) for f, b in zip(futures, work, strict=True)}
        for f in as_completed(futures):
            try:
                rows = f.result()
            except Exception:  # the worker died (KilledWorker) or lost the task
                failed += sizes[f.key]
                continue
            on_rows(rows)
    except KeyboardInterrupt:
        client.cancel(futures)
        raise
    finally:
        client.close()
    return failed


def _one(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__

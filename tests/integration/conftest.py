"""Process fixtures of the integration tests: real processes over real Zenoh.

Every process is a :class:`teleopnet.process.Proc` (its own process group, ``PR_SET_PDEATHSIG`` so
it dies with pytest, stdout read for the ``READY`` line and the JSON summary). Ports come from
:func:`teleopnet.process.free_tcp_port`, readiness is the ``READY`` line (never a sleep), and the
finalisers stop every process (:func:`teleopnet.process.stop_all`: SIGINT, then SIGTERM, then
SIGKILL), reap it, and check that nothing of its process group is left running.
"""

from __future__ import annotations

import itertools
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from teleopnet.demo import DemoResult, run_demo
from teleopnet.demo_supervise import DemoOptions
from teleopnet.process import Proc, stop_all

from ._baseline import Baseline, SleepProbe

_counter = itertools.count()


def unique_session(tag: str) -> str:
    """A session name no other test (or engineer) on this host uses at the same time."""
    return f"it-{tag}-{os.getpid()}-{next(_counter)}"


def group_alive(pid: int) -> bool:
    """Whether any process of the process group ``pid`` (a Proc leads its own) still exists."""
    try:
        os.killpg(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def kill_leftovers(pids: Sequence[int]) -> list[int]:
    """SIGKILL the process groups that still exist; returns their ids."""
    left = [pid for pid in pids if group_alive(pid)]
    for pid in left:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


class Procs:
    """The processes one test started; :meth:`stop` stops them in reverse start order."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[Proc] = []
        self.codes: dict[str, int] | None = None

    def start(self, name: str, module: str, args: Sequence[str], *,
              prefix: Sequence[str] = (), wait: bool = True) -> Proc:
        """``[*prefix, python, -m, module, *args]``; waits for its READY line (``wait``)."""
        p = Proc(name, [*prefix, sys.executable, "-m", module, *args],
                 self.tmp / f"{name}.stderr")
        self.procs.append(p)
        if wait:
            p.wait_ready()
        return p

    def stop(self) -> dict[str, int]:
        if self.codes is None:
            self.codes = stop_all(list(reversed(self.procs)))
        return self.codes

    def leftovers(self) -> list[int]:
        return kill_leftovers([p.popen.pid for p in self.procs])


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Procs]:
    """Start processes with ``procs.start(...)``; all are stopped and reaped at the end."""
    g = Procs(tmp_path)
    try:
        yield g
    finally:
        g.stop()
        left = g.leftovers()
        assert not left, f"process groups left running after stop: {left}"


class DemoRun:
    """A finished ``teleop demo`` run (remote, proxy, local) and the pids it started."""

    def __init__(self, result: DemoResult, pids: list[int], duration_s: float,
                 machine: Baseline | None = None) -> None:
        self.result = result
        self.machine = machine  # what a bare 1 kHz loop got beside the run (_baseline.py)
        self.summary = result.summary
        self.pids = pids
        self.duration_s = duration_s
        self.log_dir = result.log_dir

    def load(self, name: str) -> dict[str, Any]:
        import json

        import numpy as np

        with np.load(self.log_dir / f"{name}.npz") as f:
            d = {k: f[k] for k in f.files}
        d["meta"] = json.loads(str(d["meta"]))
        return d


_DEMO_CACHE: dict[tuple[Any, ...], DemoRun] = {}


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``demo_run(scenario, duration_s, **options) -> DemoRun``: one real-time loopback run
    per distinct arguments per test session (test_loopback and test_sim_vs_rt share them)."""

    def run(scenario: str, duration_s: float, **kw: Any) -> DemoRun:
        key = (scenario, duration_s, tuple(sorted(kw.items())))
        if key not in _DEMO_CACHE:
            log_dir = tmp_path_factory.mktemp(f"demo-{scenario}")
            seen: list[int] = []

            def on_tick(el: float, ps: list[Proc]) -> bool:
                seen[:] = [p.popen.pid for p in ps]
                return True

            o = DemoOptions(scenario=scenario, duration_s=duration_s,
                            session=unique_session(scenario), log_dir=str(log_dir), **kw)
            with SleepProbe() as probe:
                res = run_demo(o, on_tick=on_tick)
            _DEMO_CACHE[key] = DemoRun(res, seen, duration_s, probe.baseline)
        return _DEMO_CACHE[key]

    return run

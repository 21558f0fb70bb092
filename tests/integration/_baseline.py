"""What this machine gives a real-time loop, measured beside a run: a bare 1 kHz sleep loop in
the test process (no Zenoh, no law, no arm) while the processes under test run.

Real-time *quality* figures (release errors, one-way delays, the Ṫ estimate against the proxy's
ground truth, real time against lockstep) can only be judged where the machine can keep a 1 kHz
schedule at all. On a host that wakes even this bare loop more than 1 ms late on more than
``LATE_SHARE_MAX`` of its ticks (an oversubscribed VM: seen here with 7–17 % beside nothing),
those checks are skipped, naming the baseline; what does not depend on timing (exit codes,
accounting, rejection counts, convergence) is still checked by the same tests.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

#: a quiet 2-core VM wakes the bare loop > 1 ms late on < 1 % of its ticks; two busy loops
#: beside it (load 2) bring that to a few %
LATE_SHARE_MAX = 0.05


@dataclass(frozen=True)
class Baseline:
    ticks: int
    late_share: float  # of the ticks, woken > 1 ms after their deadline
    p50_us: float
    p99_us: float

    def describe(self) -> str:
        return (f"a bare 1 kHz sleep loop beside the run woke > 1 ms late on "
                f"{100 * self.late_share:.1f} % of {self.ticks} ticks (p50 {self.p50_us:.0f} µs, "
                f"p99 {self.p99_us:.0f} µs; limit {100 * LATE_SHARE_MAX:g} %)")


class SleepProbe:
    """``with SleepProbe() as p: ...`` then ``p.baseline``."""

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._late: list[int] = []
        self._thread = threading.Thread(target=self._run, name="sleep-probe", daemon=True)
        self.baseline: Baseline | None = None

    def _run(self) -> None:
        P = 1_000_000
        t0 = time.monotonic_ns()
        k = 0
        while not self._stop.is_set():
            k += 1
            d = t0 + k * P
            now = time.monotonic_ns()
            if d > now:
                time.sleep((d - now) / 1e9)
            late = time.monotonic_ns() - d
            self._late.append(late)
            if late > 3 * P:  # as RtClock: a stall skips the missed grid points
                k += late // P

    def __enter__(self) -> SleepProbe:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        late = sorted(self._late)
        n = len(late)
        if n:
            self.baseline = Baseline(n, sum(x > 1_000_000 for x in late) / n,
                                     late[n // 2] / 1e3, late[min(n - 1, (99 * n) // 100)] / 1e3)


def require_real_time(b: Baseline | None) -> None:
    """Skip the calling test's timing checks where the machine could not keep 1 kHz."""
    if b is not None and b.late_share > LATE_SHARE_MAX:
        pytest.skip(f"this machine cannot keep a 1 kHz schedule now: {b.describe()}")

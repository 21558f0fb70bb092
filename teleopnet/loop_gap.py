"""When a site's background threads run: in the control loop's idle gap, right after a tick.

The 1 kHz loop thread and a site's background threads (the telemetry publisher, the MCAP
writer, the operator feedback) share one interpreter lock. A background thread that wakes on a
timer of its own has a phase against the loop's grid fixed by the instant it started (both run
on ``CLOCK_MONOTONIC``): for the whole run, either every wake of it holds the lock across a
tick's deadline, so that the loop waits for it until the switch interval (100 µs, set by
``sites/runner.py``) makes the thread hand it over and the tick runs late, or none does.
Measured on this project's 2-core VM (2026-12-17, ``tests/bench/bench_loop_gap.py``: a 1 kHz loop
doing a site's tick beside the site's 40 Hz telemetry thread): one telemetry wake held the lock
130–235 µs (median), though its work costs ~24 µs warm (code that runs right after a sleep runs
several times slower than warm on this VM: README, "The scattering ports in C"), and 0.2–37.8
ticks a second came due during one, by the phase the timer happened to start at; in the gap,
none.

:class:`LoopGap` places each wake of such a thread where it cannot collide: after the loop has
finished its tick (it is inside :meth:`RtClock.wait <teleopnet.rt_clock.RtClock.wait>`, the
lock released) and with at least ``need_s`` left before the loop's next deadline. It reads
three numbers the clock keeps anyway (``idle_ns``, ``wake_ns``, ``next_deadline_ns``) and adds
no work to the loop. Its schedule stays the thread's own (one wake per ``period_s``, never
drifting), moved to the first grid point of the loop at or after each nominal wake plus the
loop's recent tick length, so the first look usually finds the loop asleep. Where the gap
does not come (a loop that runs late for two periods), it runs anyway and counts it:
telemetry late is better than none, and the loop is never waited for. A give-up the machine
caused (this thread's sleeps overran by a whole period, or the loop stayed inside one tick for
longer than its room: CPU starvation, which the loop's late ticks also show) is counted apart as
``starved``, so that the share of wakes in the gap measures the schedule, not the machine's
load. A thread whose work may
outlast the gap (the MCAP writer) stops at ``until_ns`` (the loop's next deadline less a margin)
and asks for the next tick's gap with ``wait(stop, soon=True)``.

Before the loop's clock starts (a site waiting for its peer), or without a clock (a thread
built outside a site's loop, as in tests), the schedule is plain time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from teleopnet.errors import ConfigError

__all__ = ["LoopGap"]

#: how often to look again while the loop is inside a tick
POLL_NS = 50_000
#: added to the loop's measured tick length when aiming a wake just after a tick
MARGIN_NS = 50_000


class LoopClock(Protocol):
    """What :class:`LoopGap` reads of :class:`~teleopnet.rt_clock.RtClock`."""

    started: bool
    t0_ns: int
    period_ns: int
    wake_ns: int
    idle_ns: int

    @property
    def next_deadline_ns(self) -> int: ...


class LoopGap:
    """``wait(stop)`` sleeps to the thread's next wake, in the loop's idle gap (module doc).

    ``need_s``: the time the thread's work needs before the loop's next deadline (capped at
    half the loop's period). ``clock_ns`` is injectable for tests (it must be the loop clock's
    time base, ``CLOCK_MONOTONIC``).
    """

    def __init__(self, clock: LoopClock | None, period_s: float, *, need_s: float = 4e-4,
                 clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        if not (period_s > 0.0 and need_s >= 0.0):
            raise ConfigError(f"LoopGap: period_s = {period_s!r} must be > 0 and need_s = "
                              f"{need_s!r} >= 0")
        self.clock = clock
        self.period_ns = max(1, round(period_s * 1e9))
        self._need_ns = round(need_s * 1e9)
        self._now = clock_ns
        self._next_ns = 0
        self.settle_ns = 0  # the loop's recent tick length (wake → idle) plus a margin
        #: after a wake in the gap, when the thread should hand the lock back (the loop's next
        #: deadline less a margin); None after a plain-time wake or a give-up
        self.until_ns: int | None = None
        self.wakes = 0  # returned wakes (not counting a stop)
        self.in_gap = 0  # of them: with the loop asleep and need_s left before its deadline
        self.gave_up = 0  # of them: no such gap within two of the loop's periods
        #: of the give-ups: those the machine caused, not the schedule: this thread's sleeps
        #: overran by a period in all, or the loop was seen inside one tick for longer than
        #: its period less ``need_s`` (both CPU starvation; the loop's own late ticks count it)
        self.starved = 0

    def _aim(self, t_ns: int) -> int:
        """The first grid point of the loop at or after ``t_ns``, plus its recent tick length."""
        c = self.clock
        assert c is not None
        P = c.period_ns
        return c.t0_ns + -(-(t_ns - c.t0_ns) // P) * P + self.settle_ns

    def wait(self, stop: threading.Event, *, soon: bool = False) -> bool:
        """Sleep to the next wake; True if ``stop`` was set meanwhile (then stop the thread).

        ``soon``: the loop's next gap instead of the schedule's next wake (work left over from
        a gap that closed; the schedule itself is not moved)."""
        now = self._now()
        self.until_ns = None
        if soon:
            nxt = now
        else:
            nxt = (self._next_ns or now) + self.period_ns
            if nxt < now - self.period_ns:  # fell behind (a stall, a long put): restart
                nxt = now
            self._next_ns = nxt
        c = self.clock
        started = c is not None and c.started
        target = self._aim(nxt) if started else nxt
        first = max(0, target - now)
        if stop.wait(first / 1e9):
            return True
        if c is None or not started:
            self.wakes += 1
            return False
        P = c.period_ns
        need = min(self._need_ns, P // 2)
        slept_from = now
        now = self._now()
        overrun = max(0, now - slept_from - first)  # how much later than asked it got to run
        starved = False
        give_up = now + 2 * P
        while True:
            idle, wake, nd = c.idle_ns, c.wake_ns, c.next_deadline_ns
            if idle > wake:  # the loop is inside wait(): its tick is done
                busy = idle - wake
                self.settle_ns = min(max(busy + MARGIN_NS, self.settle_ns * 7 // 8), P - need)
                if nd - now >= need:
                    self.wakes += 1
                    self.in_gap += 1
                    self.until_ns = nd - MARGIN_NS
                    return False
                target = nd + self.settle_ns  # too close to its deadline: after the next tick
            else:
                starved = starved or now - wake > P - need  # a tick longer than its room
                target = now + POLL_NS
            if now >= give_up:
                self.wakes += 1
                self.gave_up += 1
                self.starved += starved or overrun >= P
                return False
            asked = max(0, min(target, give_up) - now)
            if stop.wait(asked / 1e9):
                return True
            t = self._now()
            overrun += max(0, t - now - asked)
            now = t

    def summary(self) -> dict[str, int]:
        return {"wakes": self.wakes, "in_gap": self.in_gap, "gave_up": self.gave_up,
                "starved": self.starved}

    @staticmethod
    def share_in_gap(summary: dict[str, int]) -> float:
        """Of the wakes that looked for the loop's gap and that the machine let run (the
        give-ups it starved left out), the share that found it; 0.0 when none looked."""
        looked = summary["in_gap"] + summary["gave_up"] - summary.get("starved", 0)
        return summary["in_gap"] / looked if looked > 0 else 0.0

"""teleopnet.loop_gap: a background thread's wakes land in the loop's idle gap, on a schedule
that does not drift, and never wait for a gap that does not come (a fake loop and fake time)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from teleopnet.errors import ConfigError
from teleopnet.loop_gap import LoopGap
from teleopnet.rt_clock import RtClock

P = 1_000_000  # the loop's period (ns)
T0 = 5 * 10**12


class FakeLoop:
    """A 1 kHz loop on fake time: tick k wakes ``late_ns`` after its deadline ``T0 + kP`` and
    works ``busy_ns``, then sleeps (as RtClock keeps ``wake_ns``/``idle_ns``)."""

    def __init__(self, busy_ns: int | Callable[[int], int], late_ns: int = 20_000) -> None:
        self.now = T0 - 25 * P  # the 25 ms schedules below aim at the ticks k = 0, 25, 50, ...
        self._busy, self.late_ns = busy_ns, late_ns
        self.started, self.t0_ns, self.period_ns = True, T0, P

    def __call__(self) -> int:
        return self.now

    def _k(self) -> int:
        return (self.now - T0 - self.late_ns) // P  # the tick that woke last

    def busy(self, k: int) -> int:
        return self._busy(k) if callable(self._busy) else self._busy

    @property
    def wake_ns(self) -> int:
        return T0 + self._k() * P + self.late_ns

    @property
    def idle_ns(self) -> int:  # entered wait() after the tick's work (or the previous tick's)
        k = self._k()
        if self.busy(k) >= P:  # catching up: wait() never sleeps, it returns at once
            return self.wake_ns
        end = self.wake_ns + self.busy(k)
        return end if self.now >= end else self.wake_ns - P + self.busy(k - 1)

    @property
    def next_deadline_ns(self) -> int:
        return T0 + (self._k() + 1) * P

    def asleep(self) -> bool:
        return self.idle_ns > self.wake_ns


class FakeStop:
    """``threading.Event.wait`` on fake time: advances the loop's clock; set after ``n`` waits."""

    def __init__(self, loop: FakeLoop, n: int = 10**9) -> None:
        self.loop, self.n, self.waits = loop, n, 0

    def wait(self, timeout: float) -> bool:
        assert timeout >= 0.0
        self.waits += 1
        self.loop.now += round(timeout * 1e9)
        return self.waits > self.n


def _wakes(loop: FakeLoop, gap: LoopGap, n: int, max_waits: int = 10**9) -> list[int]:
    stop = FakeStop(loop, max_waits)
    out = []
    for _ in range(n):
        assert not gap.wait(stop)  # type: ignore[arg-type]
        out.append(loop.now)
    return out


@pytest.mark.parametrize("busy_us", [150, 300, 450])
def test_every_wake_is_in_the_gap_after_a_tick(busy_us: int) -> None:
    loop = FakeLoop(busy_us * 1000)
    gap = LoopGap(loop, 0.025, need_s=4e-4, clock_ns=loop)
    start = loop.now
    wakes = []
    for _ in range(200):
        assert not gap.wait(FakeStop(loop))  # type: ignore[arg-type]
        assert loop.asleep(), "woke while the loop was inside a tick"
        assert loop.next_deadline_ns - loop.now >= 400_000, "too close to the loop's deadline"
        wakes.append(loop.now)
    assert gap.in_gap == gap.wakes == 200 and gap.gave_up == gap.starved == 0
    # the thread's own schedule: the k-th wake within one loop period (+ the tick) of k × 25 ms
    for k, w in enumerate(wakes, 1):
        assert 0 <= w - (start + k * 25 * P) <= P + busy_us * 1000 + 100_000, k
    # after the first wake it aims right past the tick: one look, no polling
    assert gap.settle_ns == pytest.approx(busy_us * 1000 + 50_000, abs=1)


def test_a_tick_longer_than_the_last_ones_is_waited_out() -> None:
    # ticks of 150 µs, but every 25th (the ones the thread's 25 ms schedule aims at) of 450 µs:
    # the aim, one recent tick length past the deadline, lands inside the long tick
    loop = FakeLoop(lambda k: 450_000 if k % 25 == 0 else 150_000)
    gap = LoopGap(loop, 0.025, need_s=3e-4, clock_ns=loop)
    for _ in range(100):
        assert not gap.wait(FakeStop(loop))  # type: ignore[arg-type]
        assert loop.asleep(), "woke while the loop was inside a tick"
        assert loop.next_deadline_ns - loop.now >= 300_000
    assert gap.in_gap == 100


def test_a_loop_that_never_idles_is_not_waited_for() -> None:
    loop = FakeLoop(busy_ns=P + 1)  # always inside a tick (catching up, say)
    gap = LoopGap(loop, 0.025, clock_ns=loop)
    before = loop.now
    _wakes(loop, gap, 10, max_waits=10_000)  # a gap waited for forever: "stopped", fails
    assert gap.gave_up == 10 and gap.in_gap == 0
    assert loop.now - before <= 10 * 25 * P + 3 * P  # ≤ 2 periods of looking, each time
    # the loop stayed inside ticks longer than their room: the machine's, not the schedule's
    assert gap.starved == 10 and LoopGap.share_in_gap(gap.summary()) == 0.0


class OverrunStop(FakeStop):
    """A thread the machine runs late: each of its sleeps ends ``extra_ns`` after it should."""

    extra_ns = 0

    def wait(self, timeout: float) -> bool:
        self.loop.now += self.extra_ns
        return super().wait(timeout)


def test_give_ups_are_counted_starved_only_when_the_machine_caused_them() -> None:
    # a loop that leaves 490 µs after 490 µs ticks, a thread that needs 500 µs: the gap is
    # always too short (the schedule's limit) and never starved by the machine...
    loop = FakeLoop(busy_ns=490_000)
    gap = LoopGap(loop, 0.025, need_s=5e-4, clock_ns=loop)
    _wakes(loop, gap, 10)
    assert gap.gave_up == 10 and gap.starved == 0 and gap.in_gap == 0
    # ...unless this thread's sleeps overran by a period in all
    loop2 = FakeLoop(busy_ns=490_000)
    gap2 = LoopGap(loop2, 0.025, need_s=5e-4, clock_ns=loop2)
    stop = OverrunStop(loop2)
    stop.extra_ns = 400_000
    for _ in range(10):
        assert not gap2.wait(stop)  # type: ignore[arg-type]
    assert gap2.gave_up == gap2.starved == 10


def test_the_share_in_gap_leaves_out_the_starved_wakes() -> None:
    assert LoopGap.share_in_gap({"wakes": 12, "in_gap": 6, "gave_up": 4, "starved": 2}) == 0.75
    assert LoopGap.share_in_gap({"wakes": 3, "in_gap": 0, "gave_up": 0, "starved": 0}) == 0.0


def test_a_gap_too_short_before_the_deadline_waits_for_the_next_tick() -> None:
    loop = FakeLoop(busy_ns=300_000)
    gap = LoopGap(loop, 0.025, need_s=6e-4, clock_ns=loop)  # capped at P/2 = 500 µs
    for _ in range(50):
        assert not gap.wait(FakeStop(loop))  # type: ignore[arg-type]
        assert loop.asleep() and loop.next_deadline_ns - loop.now >= 500_000


def test_without_a_running_loop_clock_the_schedule_is_plain_time() -> None:
    t = [10**9]
    gap = LoopGap(None, 0.01, clock_ns=lambda: t[0])

    class Stop:
        def wait(self, timeout: float) -> bool:
            t[0] += round(timeout * 1e9)
            return False

    for k in range(1, 6):
        assert not gap.wait(Stop())  # type: ignore[arg-type]
        assert t[0] == 10**9 + k * 10_000_000
    clock = RtClock(1000)  # built, not started: the same
    gap2 = LoopGap(clock, 0.01, clock_ns=lambda: t[0])
    t0 = t[0]
    assert not gap2.wait(Stop())  # type: ignore[arg-type]
    assert t[0] == t0 + 10_000_000 and gap2.in_gap == gap2.gave_up == 0 and gap2.wakes == 1


def test_stop_ends_the_wait() -> None:
    loop = FakeLoop(busy_ns=300_000)
    gap = LoopGap(loop, 0.025, clock_ns=loop)
    assert gap.wait(FakeStop(loop, n=0))  # type: ignore[arg-type]
    assert gap.wakes == 0


def test_rtclock_keeps_what_the_gap_reads() -> None:
    now = [10**12]

    def sleep(s: float) -> None:
        now[0] += round(s * 1e9)

    clock = RtClock(1000, clock_ns=lambda: now[0], sleep=sleep)
    clock.start()
    clock.wait()
    assert clock.next_deadline_ns == clock.deadline_ns + P
    now[0] += 200_000  # the tick's work
    idle_before = clock.idle_ns
    assert idle_before < clock.wake_ns  # inside the tick
    clock.wait()
    assert clock.idle_ns == clock.deadline_ns - P + 200_000  # entered wait() after the work
    assert clock.wake_ns == clock.deadline_ns  # (fake sleep: on time) and idle < wake again


@pytest.mark.parametrize("bad", [{"period_s": 0.0}, {"period_s": -1.0},
                                 {"period_s": 0.01, "need_s": -1e-3}])
def test_bad_parameters_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="LoopGap"):
        LoopGap(None, **bad)


def test_until_and_soon_for_work_left_over_from_a_gap() -> None:
    loop = FakeLoop(busy_ns=300_000)
    gap = LoopGap(loop, 0.02, need_s=2e-4, clock_ns=loop)
    stop = FakeStop(loop)
    assert not gap.wait(stop)  # type: ignore[arg-type]
    assert gap.until_ns == loop.next_deadline_ns - 50_000  # hand the lock back before it
    first = loop.now
    assert not gap.wait(stop, soon=True)  # type: ignore[arg-type]
    assert 0 < loop.now - first <= P + 400_000  # the next tick's gap, not 20 ms later
    assert loop.asleep() and gap.until_ns == loop.next_deadline_ns - 50_000
    assert not gap.wait(stop)  # type: ignore[arg-type]
    assert loop.now - first <= 20 * P + P + 400_000  # the schedule did not move
    clockless = LoopGap(None, 0.02, clock_ns=loop)
    assert not clockless.wait(stop) and clockless.until_ns is None  # type: ignore[arg-type]

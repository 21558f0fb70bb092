"""The absolute schedule: deadlines on a grid, no drift, the stall rule (fake clock), and a
short real-clock run."""

from __future__ import annotations

import time

import pytest

from teleopnet.errors import ConfigError
from teleopnet.rt_clock import Histogram, RtClock, set_timer_slack

P = 1_000_000  # 1 kHz in ns


class FakeClock:
    """A monotonic clock in ns; ``sleep`` advances it by the request plus ``overshoot_ns``;
    ``work(ns)`` advances it as a tick's computation would; ``stall_at`` injects stalls."""

    def __init__(self, start_ns: int = 10 * P + 123_456, overshoot_ns: int = 0) -> None:
        self.now = start_ns
        self.overshoot_ns = overshoot_ns
        self.sleeps: list[float] = []

    def clock_ns(self) -> int:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += round(s * 1e9) + self.overshoot_ns

    def work(self, ns: int) -> None:
        self.now += ns


def make(fc: FakeClock, **kw: object) -> RtClock:
    return RtClock(1000.0, clock_ns=fc.clock_ns, sleep=fc.sleep, **kw)  # type: ignore[arg-type]


def test_deadlines_on_absolute_grid_aligned_to_period() -> None:
    fc = FakeClock()
    clk = make(fc)
    t0 = clk.start()
    assert t0 % P == 0
    assert P <= t0 - fc.now <= 3 * P
    for k in range(50):
        t = clk.wait()
        assert clk.deadline_ns == t0 + k * P
        assert t == pytest.approx(k * 1e-3, abs=1e-12)
        fc.work(200_000)


def test_phase_offset_shifts_the_grid() -> None:
    fc = FakeClock()
    clk = make(fc, phase_offset_s=0.0005)
    t0 = clk.start()
    assert t0 % P == 500_000
    # an offset of more than a period is taken modulo the period
    clk2 = make(FakeClock(), phase_offset_s=0.0025)
    assert clk2.start() % P == 500_000


def test_no_drift_with_sleep_overshoot_and_work() -> None:
    # every sleep oversleeps by 80 µs and every tick computes for 300 µs: a "now + period"
    # schedule would drift by 380 µs per tick; the absolute grid does not drift at all
    fc = FakeClock(overshoot_ns=80_000)
    clk = make(fc)
    t0 = clk.start()
    N = 10_000
    for _ in range(N):
        clk.wait()
        fc.work(300_000)
    assert clk.deadline_ns == t0 + (N - 1) * P
    assert fc.now - t0 == (N - 1) * P + 80_000 + 300_000
    assert clk.late_ticks == 0 and clk.skipped_ticks == 0
    s = clk.summary()
    assert s["lateness_p50_us"] == 80.0 and s["lateness_max_us"] == 80.0
    assert s["period_jitter_max_us"] == 0.0


def test_short_lateness_is_caught_up_without_skipping() -> None:
    fc = FakeClock()
    clk = make(fc, max_behind=3)
    clk.start()
    clk.wait()
    fc.work(2_500_000)  # 2.5 periods late: below the stall threshold
    ts = [clk.wait() for _ in range(4)]
    # ticks 1, 2, 3 ran back to back (no sleep), late; tick 4 is back on the grid
    assert ts == pytest.approx([0.001, 0.002, 0.003, 0.004])
    assert clk.skipped_ticks == 0 and clk.stalls == 0
    assert clk.late_ticks == 1  # only tick 1 was > 1 ms late (1.5 ms); tick 2 was 0.5 ms late


def test_stall_skips_missed_ticks_and_keeps_the_grid() -> None:
    fc = FakeClock()
    clk = make(fc, max_behind=3)
    t0 = clk.start()
    for _ in range(10):
        clk.wait()
    fc.work(7_300_000)  # a 7.3 ms stall after tick 9 (due at 9 ms): now = 16.3 ms
    t = clk.wait()
    # tick 10 was due at 10 ms; 6.3 ms late ≥ 3 periods → the 6 missed grid points are
    # skipped and this tick runs for the newest past grid point, 16 ms
    assert clk.skipped_ticks == 6
    assert clk.stalls == 1
    assert t == pytest.approx(0.016)
    assert clk.deadline_ns == t0 + 16 * P
    assert clk.longest_stall_ns == 6_300_000
    t_next = clk.wait()
    assert t_next == pytest.approx(0.017)  # back on the same grid, no re-anchoring on "now"
    assert clk.ticks == 12  # ticks run; the arm's simulated time is ticks × dt = 12 ms
    assert clk.ticks + clk.skipped_ticks == 18  # = grid points elapsed
    assert clk.late_ticks == 1  # the stalled tick (6.3 ms late); the next one is on time
    assert clk.lateness.max_ns == 6_300_000


def test_sent_time_never_ahead_of_clock_and_monotonic() -> None:
    fc = FakeClock(overshoot_ns=30_000)
    clk = make(fc)
    t0 = clk.start()
    last = -1.0
    for k in range(2000):
        t = clk.wait()
        assert t > last
        assert t0 + round(t * 1e9) <= fc.now  # f(t) is a reading the clock has passed
        last = t
        fc.work(5_000_000 if k % 500 == 499 else 100_000)


def test_validation() -> None:
    with pytest.raises(ConfigError, match="rate_hz"):
        RtClock(0.0)
    with pytest.raises(ConfigError, match="max_behind"):
        RtClock(1000.0, max_behind=0)
    with pytest.raises(ConfigError, match="phase_offset_s"):
        RtClock(1000.0, phase_offset_s=float("nan"))


def test_histogram_percentiles() -> None:
    h = Histogram(max_us=1000)
    for us in range(1, 101):
        h.add(us * 1000)
    assert h.percentile_us(50) == 50.0
    assert h.percentile_us(99) == 99.0
    assert h.percentile_us(100) == 100.0
    h.add(5_000_000)  # beyond the bins: overflow, still the exact max
    assert h.overflow == 1 and h.summary()["max_us"] == 5000.0
    assert h.percentile_us(100) == 5000.0
    assert Histogram().percentile_us(50) is None


def test_real_clock_does_not_drift() -> None:
    set_timer_slack(1)
    clk = RtClock(1000.0)
    t0 = clk.start()
    N = 300
    for _ in range(N):
        clk.wait()
    end = time.monotonic_ns()
    # every grid point was either run or counted as skipped, and nothing drifted
    assert clk.deadline_ns == t0 + (N - 1 + clk.skipped_ticks) * P
    assert clk.ticks == N
    # the last tick woke within a few ms of its grid point (a loaded CI host may stall)
    assert 0 <= end - clk.deadline_ns < 20 * P

"""The fixed absolute schedule of a site's control loop (1 kHz by default).

Schedule
--------
Deadlines lie on an absolute grid of the monotonic clock: ``d_k = d_0 + k·P`` (``P`` the
period, integer nanoseconds), and the loop computes ``next += P``, never ``now + P``, so it never
drifts: after any number of ticks the k-th tick is due at exactly ``d_0 + k·P``. ``d_0`` is the
first multiple of ``P`` of ``CLOCK_MONOTONIC`` after ``start()`` plus ``phase_offset_s``, so two
sites on one host with offsets 0 and ``P/2`` tick interleaved (CLOCK_MONOTONIC is system-wide).
The loop sleeps to each deadline (``time.sleep`` of the remainder, which CPython implements with
``clock_nanosleep``); :func:`set_timer_slack` sets the kernel timer slack to 1 ns
(``prctl(PR_SET_TIMERSLACK)``, measured here: ticks > 100 µs late fall from ~30 % to ~5 %) and
:func:`try_sched_fifo` opts into ``SCHED_FIFO`` where permitted. No busy-spinning.

Stall rule
----------
A tick that wakes late by less than ``max_behind`` periods runs for its own grid point and the
following ticks run back to back without sleeping until the loop is back on the grid (*catch-up*:
every grid point gets its tick, late). A tick that wakes ``max_behind`` periods late or more
(a *stall*; default 3, i.e. 3 ms at 1 kHz) *skips* the missed grid points: the ``k = ⌊late/P⌋``
grid points already past are counted in ``skipped_ticks`` and never run, and the tick runs for
the newest past grid point.

Time seen by the site
---------------------
``wait()`` returns ``t_s = d_k − d_0``: the monotonic-clock instant the tick was scheduled for,
in seconds since the first deadline. That is the site's clock ``f(t)``: it goes into the packets
it sends and into its own receive bookkeeping, and it is exact (no wake-up jitter in it) and at
unit rate with the real clock across stalls, so the peer's Ṫ estimate is unaffected by the
schedule. The arm integrates one period per tick *run* (``Arm.step(dt)``), so its simulated time
is ``ticks_run × P``: after a stall it lags ``t_s`` by ``skipped_ticks × P`` (the arm was frozen
during the stall, as a real arm whose controller stopped would not be — the skip count says how
much). Lateness (wake − deadline) counts as part of the one-way delay the peer sees.

Statistics
----------
Per tick: lateness ``wake − deadline`` (against the tick's own grid point, before a skip) and
period error ``|wake_k − wake_{k−1} − P|``, both kept
in bounded histograms of 1 µs bins up to 100 ms plus the exact maximum (no per-tick allocation),
for p50/p99/p99.9/max. ``late_ticks`` counts wakes more than ``late_threshold_s`` (1 ms) late
(a stall is one late tick plus its skipped ones).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import time
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError

__all__ = ["Histogram", "RtClock", "set_timer_slack", "try_sched_fifo"]

PR_SET_TIMERSLACK = 29


def set_timer_slack(ns: int = 1) -> bool:
    """Set this thread's kernel timer slack (threads created later inherit it). True if done."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def try_sched_fifo(priority: int = 50) -> str | None:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority``; None if done, else why not.

    Called from the loop thread after the Zenoh session is open, so only the loop runs FIFO
    (Zenoh's threads keep the normal policy). Linux's RT throttling (95 % by default) keeps a
    runaway loop from locking the machine.
    """
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    try:
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(max(priority, lo), hi)))
    except PermissionError:
        return ("SCHED_FIFO not permitted (needs root or CAP_SYS_NICE, or an rtprio limit in "
                "/etc/security/limits.conf); running with the normal scheduler")
    except OSError as e:
        return f"SCHED_FIFO failed ({e.strerror or e}); running with the normal scheduler"
    return None


class Histogram:
    """Counts of non-negative durations in bins of ``bin_us`` µs up to ``max_us``, an overflow
    bin and the exact maximum. ``add`` allocates nothing but the int it is given."""

    __slots__ = ("_bin_ns", "_bins", "_half_ns", "_nbins", "bin_us", "count", "max_ns", "max_us",
                 "overflow", "sum_ns")

    def __init__(self, max_us: int = 100_000, bin_us: int = 1) -> None:
        self.max_us = max_us
        self.bin_us = bin_us
        self._bin_ns = bin_us * 1000
        self._bins = array("q", bytes(8 * (max_us // bin_us + 1)))
        self._nbins = len(self._bins)
        self._half_ns = self._bin_ns // 2
        self.count = 0
        self.overflow = 0
        self.max_ns = 0
        self.sum_ns = 0

    def add(self, ns: int) -> None:
        if ns < 0:
            ns = 0
        self.count += 1
        self.sum_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns
        i = (ns + self._half_ns) // self._bin_ns
        if i < self._nbins:
            self._bins[i] += 1
        else:
            self.overflow += 1

    def percentile_us(self, p: float) -> float | None:
        """The ``p``-th percentile (0–100) in µs, to the bin (overflow: the maximum)."""
        if self.count == 0:
            return None
        rank = max(1, math.ceil(p / 100.0 * self.count))
        cum = np.cumsum(np.frombuffer(self._bins, dtype=np.int64))
        if cum[-1] < rank:
            return self.max_ns / 1000.0
        return float(np.searchsorted(cum, rank) * self.bin_us)

    def summary(self) -> dict[str, float | None]:
        mean = self.sum_ns / self.count / 1000.0 if self.count else None
        return {"p50_us": self.percentile_us(50), "p99_us": self.percentile_us(99),
                "p999_us": self.percentile_us(99.9),
                "max_us": self.max_ns / 1000.0 if self.count else None, "mean_us": mean}


class RtClock:
    """An absolute periodic schedule: ``start()`` once, then ``t_s = wait()`` before each tick.

    ``clock_ns`` and ``sleep`` are injectable (tests use a fake clock); ``sleep`` takes seconds.
    """

    def __init__(
        self,
        rate_hz: float,
        *,
        phase_offset_s: float = 0.0,
        max_behind: int = 3,
        late_threshold_s: float = 1e-3,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], Any] = time.sleep,
    ) -> None:
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 100_000.0):
            raise ConfigError(f"rate_hz = {rate_hz!r}: must be in [1, 100000]")
        self.period_ns = round(1e9 / rate_hz)
        if not math.isfinite(phase_offset_s):
            raise ConfigError(f"phase_offset_s = {phase_offset_s!r}: must be finite")
        # any offset is taken modulo the period
        self.phase_ns = round(phase_offset_s * 1e9) % self.period_ns
        if max_behind < 1:
            raise ConfigError(f"max_behind = {max_behind!r}: must be >= 1 period")
        self.max_behind = int(max_behind)
        self.late_threshold_ns = round(late_threshold_s * 1e9)
        self._clock = clock_ns
        self._sleep = sleep
        self.t0_ns = 0  # first deadline (absolute monotonic ns)
        self.deadline_ns = 0  # deadline of the tick being run
        self.wake_ns = 0  # when the tick being run woke up
        # when the loop last entered wait(): ``idle_ns > wake_ns`` while it sleeps to its next
        # deadline (its tick done, the interpreter lock released); ``teleopnet.loop_gap``
        # reads it from the site's background threads
        self.idle_ns = 0
        self._next_ns = 0
        self._prev_wake_ns = 0
        self.ticks = 0
        self.late_ticks = 0
        self.skipped_ticks = 0
        self.stalls = 0
        self.longest_stall_ns = 0
        self.lateness = Histogram()
        self.period_error = Histogram()
        self.started = False

    @property
    def period_s(self) -> float:
        return self.period_ns / 1e9

    @property
    def next_deadline_ns(self) -> int:
        """The deadline ``wait()`` sleeps to next (absolute monotonic ns; 0 before start)."""
        return self._next_ns

    def start(self) -> int:
        """Anchor the grid: the first deadline is a multiple of the period plus the phase, one
        to three periods from now. Returns it (absolute monotonic ns)."""
        now = self._clock()
        P = self.period_ns
        first = (now // P + 2) * P + self.phase_ns
        self.t0_ns = self._next_ns = first
        self.started = True
        return first

    def wait(self) -> float:
        """Sleep to the next deadline, apply the stall rule, and return the tick's ``t_s``."""
        if not self.started:
            self.start()
        d = self._next_ns
        P = self.period_ns
        now = self._clock()
        self.idle_ns = now
        rem = d - now
        if rem > 0:
            self._sleep(rem / 1e9)
            now = self._clock()
        late = now - d  # against the tick's own grid point, before any skip
        if late > self.late_threshold_ns:
            self.late_ticks += 1
        self.lateness.add(late)
        if late >= self.max_behind * P:
            k = late // P
            d += k * P
            self.skipped_ticks += k
            self.stalls += 1
            if late > self.longest_stall_ns:
                self.longest_stall_ns = late
        self.deadline_ns = d
        self.wake_ns = now
        self._next_ns = d + P
        if self.ticks:
            self.period_error.add(abs(now - self._prev_wake_ns - P))
        self._prev_wake_ns = now
        self.ticks += 1
        return (d - self.t0_ns) / 1e9

    def summary(self) -> dict[str, Any]:
        """Counters and jitter statistics (µs) as a JSON-ready dict."""
        pe, la = self.period_error.summary(), self.lateness.summary()
        return {
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "skipped_ticks": self.skipped_ticks,
            "stalls": self.stalls,
            "longest_stall_ms": self.longest_stall_ns / 1e6,
            "period_jitter_p50_us": pe["p50_us"],
            "period_jitter_p99_us": pe["p99_us"],
            "period_jitter_p999_us": pe["p999_us"],
            "period_jitter_max_us": pe["max_us"],
            "lateness_p50_us": la["p50_us"],
            "lateness_p99_us": la["p99_us"],
            "lateness_p999_us": la["p999_us"],
            "lateness_max_us": la["max_us"],
        }

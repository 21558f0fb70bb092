"""One-way delay models, drawn per packet by its SEND time.

A model gives a packet sent at ``t_s`` (sender clock, the run starts at 0) the one-way delay
``d = d(t_s) + jitter``. ``nominal(t_s)`` is the smooth part ``d(t_s)``; ``sample`` adds the
jitter and never returns less than 0 or more than ``upper_bound_s()`` (the T̄ of A3).

The tutorial's delay ``T(t)`` is a function of RECEIVER time: what arrives at ``t`` was sent at
``t - T(t)``. For the smooth part a packet sent at ``t_s`` arrives at ``t_r = t_s + d(t_s)``, so
``T(t_r) = t_r - t_s(t_r)`` and ``Ṫ = d'(t_s) / (1 + d'(t_s))``. ``send_time_for(t_r)`` inverts
``t_r = t_s + d(t_s)`` and ``tdot_true(t_r)`` returns that Ṫ (the ground truth a Ṫ estimator is
compared with). A4 (``|d'| < 1``) makes the inversion unique; the continuous models reject
specs that break it. Where the nominal delay jumps (``steps`` with ``ramp_s = 0``),
``send_time_for`` is the latest send time whose packet has arrived by ``t_r``: while the delay
jumps up nothing arrives, ``T`` grows at slope 1 and ``tdot_true`` is 1; a jump down makes ``T``
jump down (its derivative is an impulse, reported as 0 off the jump).

Spec keys (seconds throughout), picked by ``spec["model"]``:

============  ==================================================================================
constant      delay_s
uniform       delay_s, jitter_s: delay_s + U(-jitter_s, +jitter_s), clipped at 0
normal        mean_s, std_s: normal, truncated (resampled) to [0, mean_s + 4·std_s]
pareto        delay_s, shape, scale_s, cap_s: delay_s + scale_s·Lomax(shape), capped at cap_s
              (default delay_s + 20·scale_s); shape > 1
sinusoid      mean_s, amplitude_s, freq_hz, phase_rad = 0, jitter_s = 0:
              mean_s + amplitude_s·sin(2π·freq_hz·t_s + phase_rad) + U(-jitter_s, +jitter_s)
steps         steps = [[0, d0], [t1, d1], ...], jitter_s = 0, ramp_s = 0 (linear transitions)
trace         file (CSV ``t_s,delay_s``, linear interpolation, held beyond the ends), jitter_s = 0
============  ==================================================================================

Each model's table (its keys, units and bounds) is declared in :mod:`netem.spec`; a bad value
raises :class:`~teleopnet.errors.ConfigError` with one line naming the field, the value and the
whole allowed range, prefixed by the caller's ``where`` (for instance
``channel.local_to_remote.delay``). A model built in code is checked against the same table.
Trace files are read by :mod:`netem.delay_traces`.
"""


from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from netem.delay_traces import load_trace, resolve_trace_path
from netem.spec import (
    ConstantTable,
    DelayTable,
    NormalTable,
    ParetoTable,
    SinusoidTable,
    StepsTable,
    TraceSamples,
    TraceTable,
    UniformTable,
    check_fields,
)
from teleopnet.config import decode

__all__ = [
    "ConstantDelay",
    "DelayModel",
    "NormalDelay",
    "ParetoDelay",
    "SinusoidDelay",
    "StepsDelay",
    "TraceDelay",
    "UniformDelay",
    "delay_model_from_spec",
    "delay_model_from_table",
]

_MEAN_GRID = 4096  # midpoint-rule points for time averages of time-varying models


# --------------------------------------------------------------------------------------------
# Small math helpers
# --------------------------------------------------------------------------------------------


def _clipped_uniform_mean(d: float, j: float) -> float:
    """E[max(0, d + U(-j, j))] for d >= 0."""
    if j <= d:
        return d
    return (d + j) ** 2 / (4.0 * j)


def _clipped_uniform_sample(d: float, j: float, rng: np.random.Generator) -> float:
    if j <= 0.0:
        return d
    x = d + j * (2.0 * rng.random() - 1.0)
    return x if x > 0.0 else 0.0


def _phi(x: float) -> float:
    return math.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


def _Phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


# --------------------------------------------------------------------------------------------
# The interface
# --------------------------------------------------------------------------------------------


class DelayModel(ABC):
    """A one-way delay drawn per packet by send time. Stateless: one model may serve many runs."""

    #: the spec's ``model`` name
    name: str = ""

    @abstractmethod
    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        """The delay of a packet sent at ``t_send_s``: ``0 <= sample <= upper_bound_s()``."""

    @abstractmethod
    def nominal(self, t_send_s: float) -> float:
        """The smooth, jitter-free part ``d(t_s)``."""

    @abstractmethod
    def upper_bound_s(self) -> float:
        """T̄ of A3: a bound on every ``sample``."""

    @abstractmethod
    def mean_s(self) -> float:
        """The long-run mean of ``sample`` (the limit of its time average as t → ∞)."""

    def nominal_rate(self, t_send_s: float) -> float:
        """``d'(t_s)``, the derivative of ``nominal`` with respect to SEND time."""
        return 0.0

    def max_abs_rate(self) -> float:
        """``sup |d'|`` of the smooth part (A4 asks for < 1; ``inf`` where it jumps)."""
        return 0.0

    def send_time_for(self, t_recv_s: float) -> float:
        """The send time ``t_s`` with ``t_s + d(t_s) = t_recv_s`` (smooth part; the default is
        for a constant nominal, the time-varying models override it)."""
        return t_recv_s - self.nominal(t_recv_s)

    def tdot_true(self, t_recv_s: float) -> float:
        """Ground-truth Ṫ at RECEIVER time ``t_recv_s``: ``d'(t_s) / (1 + d'(t_s))`` at
        ``t_s = send_time_for(t_recv_s)``."""
        return 0.0

    def delay_at_receiver(self, t_recv_s: float) -> float:
        """``T(t_r) = t_r - send_time_for(t_r)``, the tutorial's delay (smooth part)."""
        return t_recv_s - self.send_time_for(t_recv_s)

    def expected_at(self, t_send_s: float) -> float:
        """E[sample] for a packet sent at ``t_send_s``."""
        return self.mean_s()

    def mean_over(self, t0_s: float, t1_s: float) -> float:
        """The time average of ``expected_at`` over send times ``[t0_s, t1_s]`` (midpoint rule
        on 4096 points for the time-varying models; exact for the stationary ones)."""
        if type(self).expected_at is DelayModel.expected_at:
            return self.mean_s()  # stationary
        if t1_s <= t0_s:
            return self.expected_at(t0_s)
        h = (t1_s - t0_s) / _MEAN_GRID
        return sum(self.expected_at(t0_s + (k + 0.5) * h) for k in range(_MEAN_GRID)) / _MEAN_GRID


# --------------------------------------------------------------------------------------------
# Stationary models
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConstantDelay(DelayModel):
    """Every packet is delayed by ``delay_s``."""

    delay_s: float
    where: InitVar[str] = ""
    name = "constant"

    def __post_init__(self, where: str) -> None:
        check_fields(ConstantTable, self, where or "ConstantDelay")

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        return self.delay_s

    def nominal(self, t_send_s: float) -> float:
        return self.delay_s

    def upper_bound_s(self) -> float:
        return self.delay_s

    def mean_s(self) -> float:
        return self.delay_s

    def send_time_for(self, t_recv_s: float) -> float:
        return t_recv_s - self.delay_s


@dataclass(frozen=True)
class UniformDelay(DelayModel):
    """``delay_s + U(-jitter_s, +jitter_s)``, clipped at 0 (the clip shifts the mean when
    ``jitter_s > delay_s``; ``mean_s`` accounts for it)."""

    delay_s: float
    jitter_s: float
    where: InitVar[str] = ""
    name = "uniform"

    def __post_init__(self, where: str) -> None:
        check_fields(UniformTable, self, where or "UniformDelay")

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        return _clipped_uniform_sample(self.delay_s, self.jitter_s, rng)

    def nominal(self, t_send_s: float) -> float:
        return self.delay_s

    def upper_bound_s(self) -> float:
        return self.delay_s + self.jitter_s

    def mean_s(self) -> float:
        return _clipped_uniform_mean(self.delay_s, self.jitter_s)

    def send_time_for(self, t_recv_s: float) -> float:
        return t_recv_s - self.delay_s


@dataclass(frozen=True)
class NormalDelay(DelayModel):
    """Normal(mean_s, std_s) truncated to ``[0, mean_s + 4·std_s]`` by resampling (a true
    truncated normal, no atoms). The bound T̄ = mean_s + 4·std_s is the 0.99997 quantile of the
    untruncated law. ``nominal`` is the parameter mean_s; ``mean_s()`` and ``std_s_true()`` are
    the moments of the truncated law. The field is called ``mean`` (``mean_s`` is the method)."""

    mean: float
    std_s: float
    where: InitVar[str] = ""
    name = "normal"
    _hi: float = field(init=False, repr=False, compare=False)

    def __post_init__(self, where: str) -> None:
        check_fields(NormalTable, self, where or "NormalDelay")
        object.__setattr__(self, "_hi", self.mean + 4.0 * self.std_s)

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        if self.std_s == 0.0:
            return self.mean
        hi = self._hi
        # P(accept) >= Φ(4) - 1/2 ≈ 0.49997 since mean >= 0, so this ends in < 2 tries on average.
        for _ in range(200):
            x = self.mean + self.std_s * rng.standard_normal()
            if 0.0 <= x <= hi:
                return x
        return min(max(x, 0.0), hi)

    def nominal(self, t_send_s: float) -> float:
        return self.mean

    def upper_bound_s(self) -> float:
        return self._hi

    def _trunc(self) -> tuple[float, float, float]:
        a = -self.mean / self.std_s
        b = 4.0
        z = _Phi(b) - _Phi(a)
        return a, b, z

    def mean_s(self) -> float:
        if self.std_s == 0.0:
            return self.mean
        a, b, z = self._trunc()
        return self.mean + self.std_s * (_phi(a) - _phi(b)) / z

    def std_s_true(self) -> float:
        """The standard deviation of the truncated law."""
        if self.std_s == 0.0:
            return 0.0
        a, b, z = self._trunc()
        m = (_phi(a) - _phi(b)) / z
        var = 1.0 + (a * _phi(a) - b * _phi(b)) / z - m * m
        return self.std_s * math.sqrt(max(var, 0.0))

    def send_time_for(self, t_recv_s: float) -> float:
        return t_recv_s - self.mean


@dataclass(frozen=True)
class ParetoDelay(DelayModel):
    """``delay_s + scale_s·Y`` with ``Y ~ Lomax(shape)`` (Pareto II: ``P(Y > y) = (1+y)^-shape``,
    so ``delay_s`` is the minimum and ``nominal``), clipped at ``cap_s`` = T̄ (default
    ``delay_s + 20·scale_s``, the ``1 - 21^-shape`` quantile: 99.95 % at shape 2.5).
    ``mean_s`` is the exact mean of the clipped law."""

    delay_s: float
    shape: float
    scale_s: float
    cap_s: float | None = None
    where: InitVar[str] = ""
    name = "pareto"
    _cap: float = field(init=False, repr=False, compare=False)

    def __post_init__(self, where: str) -> None:
        check_fields(ParetoTable, self, where or "ParetoDelay")
        cap = self.delay_s + 20.0 * self.scale_s if self.cap_s is None else self.cap_s
        object.__setattr__(self, "_cap", cap)

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        x = self.delay_s + self.scale_s * rng.pareto(self.shape)
        return x if x < self._cap else self._cap

    def nominal(self, t_send_s: float) -> float:
        return self.delay_s

    def upper_bound_s(self) -> float:
        return self._cap

    def mean_s(self) -> float:
        # E[min(Y, m)] = ∫_0^m (1 + y)^-a dy = (1 - (1 + m)^(1-a)) / (a - 1)
        a = self.shape
        m = (self._cap - self.delay_s) / self.scale_s
        return self.delay_s + self.scale_s * (1.0 - (1.0 + m) ** (1.0 - a)) / (a - 1.0)

    def tail_probability(self, x_s: float) -> float:
        """``P(sample > x_s)`` (0 at and above the cap)."""
        if x_s >= self._cap:
            return 0.0
        if x_s < self.delay_s:
            return 1.0
        return float((1.0 + (x_s - self.delay_s) / self.scale_s) ** (-self.shape))

    def send_time_for(self, t_recv_s: float) -> float:
        return t_recv_s - self.delay_s


# --------------------------------------------------------------------------------------------
# Time-varying models
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SinusoidDelay(DelayModel):
    """``d(t_s) = mean_s + amplitude_s·sin(2π·freq_hz·t_s + phase_rad)`` plus uniform jitter
    (clipped at 0). A4 needs ``2π·freq_hz·amplitude_s < 1``; ``amplitude_s <= mean_s`` keeps the
    smooth part non-negative."""

    mean: float
    amplitude_s: float
    freq_hz: float
    phase_rad: float = 0.0
    jitter_s: float = 0.0
    where: InitVar[str] = ""
    name = "sinusoid"
    _omega: float = field(init=False, repr=False, compare=False)

    def __post_init__(self, where: str) -> None:
        check_fields(SinusoidTable, self, where or "SinusoidDelay")  # A4 included
        object.__setattr__(self, "_omega", 2.0 * math.pi * self.freq_hz)

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        d = self.mean + self.amplitude_s * math.sin(self._omega * t_send_s + self.phase_rad)
        return _clipped_uniform_sample(d, self.jitter_s, rng)

    def nominal(self, t_send_s: float) -> float:
        return self.mean + self.amplitude_s * math.sin(self._omega * t_send_s + self.phase_rad)

    def nominal_rate(self, t_send_s: float) -> float:
        return self.amplitude_s * self._omega * math.cos(self._omega * t_send_s + self.phase_rad)

    def max_abs_rate(self) -> float:
        return self.amplitude_s * self._omega

    def upper_bound_s(self) -> float:
        return self.mean + self.amplitude_s + self.jitter_s

    def expected_at(self, t_send_s: float) -> float:
        return _clipped_uniform_mean(self.nominal(t_send_s), self.jitter_s)

    def mean_s(self) -> float:
        if self.freq_hz == 0.0:
            return self.expected_at(0.0)
        if self.mean - self.amplitude_s >= self.jitter_s:
            return self.mean  # the jitter never clips
        return self.mean_over(0.0, 1.0 / self.freq_hz)

    def send_time_for(self, t_recv_s: float) -> float:
        # Newton on g(t) = t + d(t) - t_r, g' = 1 + d' >= 1 - 2πfA > 0, safeguarded by the
        # bracket [t_r - mean - A, t_r - mean + A] that holds the root.
        lo = t_recv_s - self.mean - self.amplitude_s
        hi = t_recv_s - self.mean + self.amplitude_s
        t = t_recv_s - self.mean
        for _ in range(60):
            g = t + self.nominal(t) - t_recv_s
            if g > 0.0:
                hi = t
            else:
                lo = t
            step = g / (1.0 + self.nominal_rate(t))
            t_new = t - step
            if not lo <= t_new <= hi:
                t_new = 0.5 * (lo + hi)
            if abs(t_new - t) <= 1e-15 * max(1.0, abs(t)):
                return t_new
            t = t_new
        return t

    def tdot_true(self, t_recv_s: float) -> float:
        r = self.nominal_rate(self.send_time_for(t_recv_s))
        return r / (1.0 + r)


class _Knots:
    """A piecewise-linear nominal delay through knots ``(t_k, d_k)`` (times non-decreasing; two
    knots at one time are a jump), held constant before the first and after the last knot."""

    __slots__ = ("ds", "gs", "monotone", "n", "ts")

    def __init__(self, ts: Sequence[float], ds: Sequence[float]) -> None:
        self.ts = list(ts)
        self.ds = list(ds)
        self.n = len(self.ts)
        self.gs = [t + d for t, d in zip(self.ts, self.ds, strict=True)]
        self.monotone = all(self.gs[k] <= self.gs[k + 1] for k in range(self.n - 1))

    def value(self, t: float) -> float:
        k = bisect.bisect_right(self.ts, t)
        if k == 0:
            return self.ds[0]
        if k == self.n:
            return self.ds[-1]
        t0, t1 = self.ts[k - 1], self.ts[k]
        d0, d1 = self.ds[k - 1], self.ds[k]
        return d0 + (d1 - d0) * (t - t0) / (t1 - t0)

    def slope(self, t: float) -> float:
        k = bisect.bisect_right(self.ts, t)
        if k == 0 or k == self.n:
            return 0.0
        return (self.ds[k] - self.ds[k - 1]) / (self.ts[k] - self.ts[k - 1])

    def max_abs_slope(self) -> float:
        worst = 0.0
        for k in range(1, self.n):
            dt = self.ts[k] - self.ts[k - 1]
            dd = abs(self.ds[k] - self.ds[k - 1])
            if dd == 0.0:
                continue
            if dt == 0.0:
                return math.inf
            worst = max(worst, dd / dt)
        return worst

    def send_time(self, t_r: float) -> tuple[float, float]:
        """``(t_s, Ṫ)``: the latest send time whose packet has arrived by ``t_r`` (the root of
        ``t_s + d(t_s) = t_r`` where it is unique) and ``dT/dt_r`` there."""
        ts, ds, gs = self.ts, self.ds, self.gs
        if t_r >= gs[-1]:
            return t_r - ds[-1], 0.0
        if self.monotone:
            k = bisect.bisect_right(gs, t_r)
            if k == 0:
                return t_r - ds[0], 0.0
            return self._on_segment(k, t_r)
        # Non-monotone (a jump down): scan back from the last segment for the latest time whose
        # arrival is <= t_r. Only ``steps`` can get here, and step lists are short.
        for k in range(self.n - 1, 0, -1):
            if ts[k] == ts[k - 1]:
                continue  # the jump itself holds no send time; the next segment starts there
            if gs[k] <= t_r:
                return ts[k], 1.0  # the next piece arrives later than t_r: a gap
            if gs[k - 1] <= t_r:
                return self._on_segment(k, t_r)
        return t_r - ds[0], 0.0

    def _on_segment(self, k: int, t_r: float) -> tuple[float, float]:
        t0, t1 = self.ts[k - 1], self.ts[k]
        if t1 == t0:
            return t1, 1.0  # a jump up: nothing arrives, T grows at slope 1
        g0, g1 = self.gs[k - 1], self.gs[k]
        t_s = t0 + (t_r - g0) * (t1 - t0) / (g1 - g0)
        s = (self.ds[k] - self.ds[k - 1]) / (t1 - t0)
        return t_s, s / (1.0 + s)


class _PiecewiseDelay(DelayModel):
    """Shared by ``steps`` and ``trace``: knots plus uniform jitter."""

    jitter_s: float
    _knots: _Knots

    def sample(self, t_send_s: float, rng: np.random.Generator) -> float:
        return _clipped_uniform_sample(self._knots.value(t_send_s), self.jitter_s, rng)

    def nominal(self, t_send_s: float) -> float:
        return self._knots.value(t_send_s)

    def nominal_rate(self, t_send_s: float) -> float:
        return self._knots.slope(t_send_s)

    def max_abs_rate(self) -> float:
        return self._knots.max_abs_slope()

    def upper_bound_s(self) -> float:
        return max(self._knots.ds) + self.jitter_s

    def expected_at(self, t_send_s: float) -> float:
        return _clipped_uniform_mean(self._knots.value(t_send_s), self.jitter_s)

    def mean_s(self) -> float:
        """The long-run mean: the delay is held at its last value, so the limit is that value
        (with jitter). For a finite run use ``mean_over(0, duration)``."""
        return _clipped_uniform_mean(self._knots.ds[-1], self.jitter_s)

    def send_time_for(self, t_recv_s: float) -> float:
        return self._knots.send_time(t_recv_s)[0]

    def tdot_true(self, t_recv_s: float) -> float:
        return self._knots.send_time(t_recv_s)[1]


@dataclass(frozen=True)
class StepsDelay(_PiecewiseDelay):
    """Piecewise-constant delay ``d_i`` from ``t_i`` on (``steps = ((0, d0), (t1, d1), ...)``).
    With ``ramp_s > 0`` each change is a linear ramp from ``t_i`` to ``t_i + ramp_s``; A4 then
    needs ``ramp_s > |d_i - d_{i-1}|`` and ramps must end before the next step starts."""

    steps: tuple[tuple[float, float], ...]
    jitter_s: float = 0.0
    ramp_s: float = 0.0
    where: InitVar[str] = ""
    name = "steps"
    _knots: _Knots = field(init=False, repr=False, compare=False)

    def __post_init__(self, where: str) -> None:
        check_fields(StepsTable, self, where or "StepsDelay")  # order and A4 included
        ts: list[float] = [0.0]
        ds: list[float] = [self.steps[0][1]]
        r = self.ramp_s
        for i in range(1, len(self.steps)):
            t, d = self.steps[i]
            d_prev = self.steps[i - 1][1]
            if d == d_prev:
                continue
            ts += [t, t + r]
            ds += [d_prev, d]
        object.__setattr__(self, "_knots", _Knots(ts, ds))


@dataclass(frozen=True)
class TraceDelay(_PiecewiseDelay):
    """A measured delay ``delay_s(t_s)``: linear interpolation between the samples, held
    constant before the first and after the last. The samples must respect A4
    (``|Δdelay_s / Δt_s| < 1`` between consecutive rows); use ``jitter_s`` for fast noise."""

    times_s: tuple[float, ...]
    delays_s: tuple[float, ...]
    jitter_s: float = 0.0
    source: str = ""
    where: InitVar[str] = ""
    name = "trace"
    _knots: _Knots = field(init=False, repr=False, compare=False)

    def __post_init__(self, where: str) -> None:
        check_fields(TraceSamples, self, where or "TraceDelay")  # A4 between rows included
        object.__setattr__(self, "_knots", _Knots(self.times_s, self.delays_s))


# --------------------------------------------------------------------------------------------
# The factory
# --------------------------------------------------------------------------------------------


def delay_model_from_table(t: DelayTable, where: str, base_dir: Path | None = None
                           ) -> DelayModel:
    """The model a decoded table describes (``where`` names the table in errors; ``base_dir``
    is the directory relative trace paths are taken from)."""
    if isinstance(t, ConstantTable):
        return ConstantDelay(t.delay_s, where=where)
    if isinstance(t, UniformTable):
        return UniformDelay(t.delay_s, t.jitter_s, where=where)
    if isinstance(t, NormalTable):
        return NormalDelay(t.mean, t.std_s, where=where)
    if isinstance(t, ParetoTable):
        return ParetoDelay(t.delay_s, t.shape, t.scale_s, t.cap_s, where=where)
    if isinstance(t, SinusoidTable):
        return SinusoidDelay(t.mean, t.amplitude_s, t.freq_hz, t.phase_rad, t.jitter_s,
                             where=where)
    if isinstance(t, StepsTable):
        return StepsDelay(t.steps, t.jitter_s, t.ramp_s, where=where)
    assert isinstance(t, TraceTable)  # the union's last member (mypy checks the cases above)
    path = resolve_trace_path(t.file, base_dir, where)
    times, delays = load_trace(path, where, shown_as=t.file)
    return TraceDelay(times, delays, t.jitter_s, source=t.file, where=where)


def delay_model_from_spec(
    spec: Mapping[str, Any], where: str, base_dir: Path | None = None
) -> DelayModel:
    """Build a delay model from a spec table (``spec["model"]`` picks it, see the module doc).

    ``where`` prefixes every error (``channel.local_to_remote.delay``); ``base_dir`` is the
    directory relative trace paths are taken from (the scenario file's). Unknown keys, missing
    keys, wrong types and out-of-range values raise :class:`ConfigError`.
    """
    return delay_model_from_table(decode(DelayTable, spec, where), where, base_dir)  # type: ignore[arg-type]

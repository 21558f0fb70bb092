"""netem's spec tables, each declared once as a typed schema (units, bounds), decoded by msgspec.

A channel direction (``[channel.local_to_remote]`` of a scenario, the proxy's flags) is a
:class:`DirectionTable`; its ``delay`` is one of the delay tables (:data:`DelayTable`, picked by
``model``), its ``loss`` one of the loss tables (:data:`LossTable`). Every field carries its unit
(in its name and its ``description``) and its bounds (``Meta``); what spans fields (a sinusoid's
A4 bound, a step list's order) is a ``__post_init__`` check raising
:func:`~teleopnet.config.invalid`. :func:`teleopnet.config.decode` turns a refusal into the
project's one-line :class:`~teleopnet.errors.ConfigError`, ``<where>.<key> = <value>: <what is
allowed> (<unit>)``, where ``where`` is the caller's path to the table (for instance
``channel.local_to_remote.delay``).

The models (``netem.delay``, ``netem.loss``, ``netem.channel``) are built from these tables; a
model constructed directly in code is checked against its table too (:func:`check_fields`).
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Any, Literal, TypeVar, Union, get_args

import msgspec
from msgspec import Meta, Struct, field

from teleopnet.config import decode, invalid

__all__ = [
    "DELAY_TABLES",
    "LOSS_TABLES",
    "MAX_DELAY_S",
    "BernoulliTable",
    "ConstantTable",
    "DelayTable",
    "DirectionTable",
    "GilbertElliottTable",
    "LossTable",
    "NoLossTable",
    "NormalTable",
    "ParetoTable",
    "SinusoidTable",
    "StepsTable",
    "TraceSamples",
    "TraceTable",
    "UniformTable",
    "check_fields",
]

T = TypeVar("T")

#: largest delay, jitter, spread or ramp a model accepts (an hour: anything longer is a typo, and
#: the models' statistics stay in floating-point range)
MAX_DELAY_S = 3600.0
_BIG = sys.float_info.max  # "finite" as a bound: no NaN, no ±Inf

#: a duration of a delay model, in seconds
Seconds = Annotated[float, Meta(ge=0, le=MAX_DELAY_S, description="s")]
#: a send time, in seconds (any finite time from 0 on)
Time = Annotated[float, Meta(ge=0, le=_BIG, description="s")]
#: a probability
Probability = Annotated[float, Meta(ge=0, le=1, description="probability")]


class _Table(Struct, frozen=True, forbid_unknown_fields=True):
    """A spec table: immutable, and a key it does not declare is an error (a typo must not pass
    silently)."""


class _DelayTable(_Table, frozen=True, tag_field="model"):
    """A delay model's table; ``model`` names it."""


class ConstantTable(_DelayTable, frozen=True, tag="constant"):
    """Every packet is delayed by ``delay_s``."""

    delay_s: Seconds


class UniformTable(_DelayTable, frozen=True, tag="uniform"):
    """``delay_s + U(-jitter_s, +jitter_s)``, clipped at 0."""

    delay_s: Seconds
    jitter_s: Seconds


class NormalTable(_DelayTable, frozen=True, tag="normal"):
    """Normal(mean_s, std_s) truncated to ``[0, mean_s + 4·std_s]``."""

    mean: Seconds = field(name="mean_s")
    std_s: Seconds


class ParetoTable(_DelayTable, frozen=True, tag="pareto"):
    """``delay_s + scale_s·Lomax(shape)``, capped at ``cap_s`` (default
    ``delay_s + 20·scale_s``)."""

    delay_s: Seconds
    shape: Annotated[float, Meta(gt=1, le=_BIG,
                                 description="the Lomax α; > 1 keeps the mean finite")]
    scale_s: Annotated[float, Meta(gt=0, le=MAX_DELAY_S, description="s")]
    cap_s: Annotated[float, Meta(ge=0, le=_BIG, description="s")] | None = None

    def __post_init__(self) -> None:
        if self.cap_s is not None and not self.cap_s > self.delay_s:
            raise invalid("cap_s", f"must be > {self.delay_s:g} (s; the cap must exceed the "
                          "minimum delay_s)")


class SinusoidTable(_DelayTable, frozen=True, tag="sinusoid"):
    """``mean_s + amplitude_s·sin(2π·freq_hz·t_s + phase_rad) + U(-jitter_s, +jitter_s)``.

    A4 (``|d'| < 1``) needs ``2π·freq_hz·amplitude_s < 1``; ``amplitude_s <= mean_s`` keeps the
    smooth part non-negative."""

    mean: Seconds = field(name="mean_s")
    amplitude_s: Seconds
    freq_hz: Annotated[float, Meta(ge=0, le=1e6, description="Hz")]
    phase_rad: Annotated[float, Meta(ge=-1e6, le=1e6, description="rad")] = 0.0
    jitter_s: Seconds = 0.0

    def __post_init__(self) -> None:
        if self.amplitude_s > self.mean:
            raise invalid("amplitude_s", f"must be in [0, {self.mean:g}] (s; the delay "
                          "mean_s ± amplitude_s must stay >= 0)")
        omega = 2.0 * math.pi * self.freq_hz
        rate = omega * self.amplitude_s
        if not rate < 1.0:
            raise invalid("amplitude_s", f"2π·freq_hz·amplitude_s = {rate:.4g} violates A4 "
                          f"(|d'| < 1); need amplitude_s < {1.0 / omega:.4g} at freq_hz = "
                          f"{self.freq_hz:g}")


#: one step, ``[t_s, delay_s]``
StepPair = Annotated[tuple[Time, Seconds], Meta(description="[t_s, delay_s] in s")]


class StepsTable(_DelayTable, frozen=True, tag="steps"):
    """Piecewise-constant delay ``d_i`` from ``t_i`` on, ``steps = [[0, d0], [t1, d1], ...]``;
    with ``ramp_s > 0`` each change is a linear ramp over ``ramp_s`` (A4: ``ramp_s > |Δd|``,
    and a ramp ends before the next step)."""

    steps: Annotated[tuple[StepPair, ...], Meta(
        min_length=1, description="[t_s, delay_s] pairs in s, the first at t_s = 0")]
    jitter_s: Seconds = 0.0
    ramp_s: Seconds = 0.0

    def __post_init__(self) -> None:
        steps, r = self.steps, self.ramp_s
        prev_t = -math.inf
        for i, (t, _) in enumerate(steps):
            if i == 0 and t != 0.0:
                raise invalid("steps[0]", "the first step must start at t_s = 0")
            if not t > prev_t:
                raise invalid(f"steps[{i}]", f"step times must increase (previous t_s = "
                              f"{prev_t:g})")
            prev_t = t
        if r == 0.0:
            return
        for i in range(1, len(steps)):
            (t, d), d_prev = steps[i], steps[i - 1][1]
            if d == d_prev:
                continue
            if not r > abs(d - d_prev):
                raise invalid("ramp_s", f"steps[{i}] changes the delay by {d - d_prev:+g} s, so "
                              f"|d'| = {abs(d - d_prev) / r:.3g} violates A4 (|d'| < 1); need "
                              f"ramp_s > {abs(d - d_prev):g}")
            if i + 1 < len(steps) and t + r > steps[i + 1][0]:
                raise invalid("ramp_s", f"the ramp of steps[{i}] (t_s = {t:g}) overlaps "
                              f"steps[{i + 1}] (t_s = {steps[i + 1][0]:g}); need ramp_s <= "
                              f"{steps[i + 1][0] - t:g}")


class TraceTable(_DelayTable, frozen=True, tag="trace"):
    """A measured delay replayed from a ``t_s,delay_s`` CSV (``netem.delay_traces``): a path
    (relative to the scenario file) or ``builtin:<name>.csv``."""

    file: Annotated[str, Meta(description="path of a t_s,delay_s CSV, or builtin:<name>.csv")]
    jitter_s: Seconds = 0.0


#: a delay model's table, picked by its ``model``
DelayTable = Union[  # noqa: UP007  (a tagged union msgspec reads; ``|`` of classes is the same)
    ConstantTable, UniformTable, NormalTable, ParetoTable, SinusoidTable, StepsTable, TraceTable
]


class TraceSamples(_Table, frozen=True):
    """The samples a ``trace`` model replays (read from its file; checked again when a
    :class:`~netem.delay.TraceDelay` is built in code): increasing times, A4 between rows."""

    times_s: Annotated[tuple[Time, ...], Meta(min_length=1, description="s")]
    delays_s: Annotated[tuple[Seconds, ...], Meta(min_length=1, description="s")]
    jitter_s: Seconds = 0.0

    def __post_init__(self) -> None:
        ts, ds = self.times_s, self.delays_s
        if len(ts) != len(ds):
            raise invalid("delays_s", f"must have as many entries as times_s ({len(ts)})")
        for k in range(1, len(ts)):
            if not ts[k] > ts[k - 1]:
                raise invalid(f"times_s[{k}]", f"must be > the previous t_s = {ts[k - 1]:g}")
            rate = (ds[k] - ds[k - 1]) / (ts[k] - ts[k - 1])
            if not abs(rate) < 1.0:
                raise invalid(f"delays_s[{k}]", f"|d'| = {abs(rate):.3g} since the previous "
                              "sample violates A4 (|d'| < 1)")


class _LossTable(_Table, frozen=True, tag_field="model"):
    """A loss model's table; ``model`` names it."""


class NoLossTable(_LossTable, frozen=True, tag="none"):
    """Nothing is lost."""


class BernoulliTable(_LossTable, frozen=True, tag="bernoulli"):
    """Each packet is lost independently with probability ``p``."""

    p: Probability


_GE_FULL = ("p_gb", "p_bg", "loss_good", "loss_bad")
_GE_RATE = ("rate", "mean_burst")


class GilbertElliottTable(_LossTable, frozen=True, tag="gilbert-elliott"):
    """The Gilbert–Elliott chain: ``p_gb``, ``p_bg``, ``loss_good`` (default 0), ``loss_bad``
    (default 1); or the rate form ``rate``, ``mean_burst`` (``p_bg = 1/mean_burst``,
    ``p_gb = rate·p_bg/(1 - rate)``). Absent keys are None here; the model fills the defaults."""

    p_gb: Probability | None = None
    p_bg: Annotated[float, Meta(gt=0, le=1, description="probability; 0 would make the bad "
                                "state absorbing")] | None = None
    loss_good: Probability | None = None
    loss_bad: Probability | None = None
    rate: Annotated[float, Meta(ge=0, lt=1, description="probability")] | None = None
    mean_burst: Annotated[float, Meta(ge=1, le=_BIG, description="packets; a burst is at "
                                      "least 1 packet")] | None = None

    def __post_init__(self) -> None:
        if self.rate is None and self.mean_burst is None:
            for key in ("p_gb", "p_bg"):
                if getattr(self, key) is None:
                    raise invalid(key, "missing; give p_gb and p_bg (or the convenience form "
                                  "rate, mean_burst)")
            return
        for key in _GE_FULL:
            if getattr(self, key) is not None:
                raise invalid(key, "not a key of the rate/mean_burst form; give either rate, "
                              "mean_burst or p_gb, p_bg, loss_good, loss_bad")
        for key in _GE_RATE:
            if getattr(self, key) is None:
                raise invalid(key, "missing; the rate form needs both rate and mean_burst")
        rate, burst = float(self.rate or 0.0), float(self.mean_burst or 1.0)
        p_gb = rate * (1.0 / burst) / (1.0 - rate)  # as the model computes it
        if p_gb > 1.0:
            raise invalid("rate", f"with mean_burst = {burst:g} it needs p_gb = {p_gb:.3g} > 1; "
                          f"need rate <= {burst / (1.0 + burst):.4g} or a longer mean_burst")


#: a loss model's table, picked by its ``model``
LossTable = Union[NoLossTable, BernoulliTable, GilbertElliottTable]  # noqa: UP007


class DirectionTable(_Table, frozen=True):
    """One direction of a channel: ``delay`` (default constant 0), ``loss`` (default none),
    ``duplicate_p``, ``order``."""

    delay: DelayTable = ConstantTable(0.0)
    loss: LossTable = NoLossTable()
    duplicate_p: Probability = 0.0
    order: Annotated[Literal["fifo", "arrival"], Meta(
        description="fifo never reorders; arrival releases each packet at its own due time"
    )] = "fifo"


#: model name → its table (the tag ``model`` names)
DELAY_TABLES: dict[str, type[Struct]] = {
    str(t.__struct_config__.tag): t for t in get_args(DelayTable)
}
LOSS_TABLES: dict[str, type[Struct]] = {
    str(t.__struct_config__.tag): t for t in get_args(LossTable)
}


def check_fields(cls: type[T], model: Any, where: str) -> T:
    """A model built in code (not from a table) checked against its table ``cls``: the table
    made of the model's attributes of the same names, decoded (one-line error on ``where``)."""
    table: dict[str, Any] = {}
    for f in msgspec.structs.fields(cls):  # type: ignore[arg-type]
        if hasattr(model, f.name):
            v = getattr(model, f.name)
            table[f.encode_name] = _as_list(v)
    return decode(cls, table, where)


def _as_list(v: Any) -> Any:
    """Tuples as lists, so that an error shows ``[0.5, 0.05]`` as a table would."""
    return [_as_list(x) for x in v] if isinstance(v, tuple) else v

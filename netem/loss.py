"""Packet loss models, asked once per packet in send order.

Spec keys, picked by ``spec["model"]``:

================  ==========================================================================
none              (no other key)
bernoulli         p: each packet is lost independently with probability p
gilbert-elliott   p_gb, p_bg, loss_good = 0, loss_bad = 1: a two-state Markov chain per
                  packet (good → bad with p_gb, bad → good with p_bg; the packet is then lost
                  with loss_good or loss_bad in its state). Or the convenience form
                  rate, mean_burst (loss_good = 0, loss_bad = 1, p_bg = 1/mean_burst,
                  p_gb = rate·p_bg/(1 - rate)).
================  ==========================================================================

Gilbert–Elliott keeps a state, so a model is one packet stream's: ``clone()`` gives a fresh copy
in its initial (good) state; :class:`~netem.channel.Direction` clones the spec's model.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from typing import Any

import numpy as np

from netem.spec import as_table, check_keys, check_range, fail, model_name, number

__all__ = [
    "LOSS_MODELS",
    "BernoulliLoss",
    "GilbertElliottLoss",
    "LossModel",
    "NoLoss",
    "loss_model_from_spec",
]


class LossModel(ABC):
    """Decides, packet by packet in send order, whether a packet is lost."""

    #: the spec's ``model`` name
    name: str = ""

    @abstractmethod
    def lost(self, rng: np.random.Generator) -> bool:
        """Whether the next packet is lost; called once per packet, in send order."""

    @abstractmethod
    def mean_loss_rate(self) -> float:
        """The stationary probability that a packet is lost."""

    def mean_burst_length(self) -> float:
        """The long-run mean length of a run of consecutive losses (0 if nothing is lost)."""
        p = self.mean_loss_rate()
        return 0.0 if p == 0.0 else 1.0 / (1.0 - p) if p < 1.0 else float("inf")

    def reset(self) -> None:
        """Return to the initial state (stateless models: nothing to do)."""
        return None

    def clone(self) -> LossModel:
        """A copy in the initial state, for a new packet stream."""
        twin = copy.copy(self)
        twin.reset()
        return twin


@dataclass(frozen=True)
class NoLoss(LossModel):
    """Nothing is lost (and no random number is drawn)."""

    name = "none"

    def lost(self, rng: np.random.Generator) -> bool:
        return False

    def mean_loss_rate(self) -> float:
        return 0.0


@dataclass(frozen=True)
class BernoulliLoss(LossModel):
    """Each packet is lost independently with probability ``p`` (one uniform draw a packet)."""

    p: float
    where: InitVar[str] = ""
    name = "bernoulli"

    def __post_init__(self, where: str) -> None:
        check_range(self.p, where or "BernoulliLoss", "p", ge=0.0, le=1.0)

    def lost(self, rng: np.random.Generator) -> bool:
        return bool(rng.random() < self.p)

    def mean_loss_rate(self) -> float:
        return self.p


@dataclass
class GilbertElliottLoss(LossModel):
    """The Gilbert–Elliott channel. Per packet: one uniform draw moves the chain (good → bad
    with ``p_gb``, bad → good with ``p_bg``), then the packet is lost with the new state's
    probability (a second draw only when that probability is strictly between 0 and 1).
    Starts in the good state."""

    p_gb: float
    p_bg: float
    loss_good: float = 0.0
    loss_bad: float = 1.0
    where: InitVar[str] = ""
    name = "gilbert-elliott"
    bad: bool = field(default=False, init=False, compare=False)

    def __post_init__(self, where: str) -> None:
        w = where or "GilbertElliottLoss"
        check_range(self.p_gb, w, "p_gb", ge=0.0, le=1.0)
        check_range(self.p_bg, w, "p_bg", gt=0.0, le=1.0,
                    hint="p_bg = 0 would make the bad state absorbing")
        check_range(self.loss_good, w, "loss_good", ge=0.0, le=1.0)
        check_range(self.loss_bad, w, "loss_bad", ge=0.0, le=1.0)

    @classmethod
    def from_rate(cls, rate: float, mean_burst: float, where: str = "") -> GilbertElliottLoss:
        """The chain with loss_good = 0, loss_bad = 1, stationary loss ``rate`` and mean burst
        length ``mean_burst`` packets: ``p_bg = 1/mean_burst``, ``p_gb = rate·p_bg/(1-rate)``."""
        w = where or "GilbertElliottLoss"
        check_range(rate, w, "rate", ge=0.0, lt=1.0)
        check_range(mean_burst, w, "mean_burst", ge=1.0, hint="a burst is at least 1 packet")
        p_bg = 1.0 / mean_burst
        p_gb = rate * p_bg / (1.0 - rate)
        if p_gb > 1.0:
            fail(w, "rate", rate,
                 f"with mean_burst = {mean_burst:g} it needs p_gb = {p_gb:.3g} > 1; "
                 f"need rate <= {mean_burst / (1.0 + mean_burst):.4g} or a longer mean_burst")
        return cls(p_gb, p_bg, 0.0, 1.0, where=where)

    def reset(self) -> None:
        self.bad = False

    def stationary_bad(self) -> float:
        """π_b = p_gb / (p_gb + p_bg)."""
        return self.p_gb / (self.p_gb + self.p_bg)

    def lost(self, rng: np.random.Generator) -> bool:
        u = rng.random()
        if self.bad:
            if u < self.p_bg:
                self.bad = False
        elif u < self.p_gb:
            self.bad = True
        q = self.loss_bad if self.bad else self.loss_good
        if q >= 1.0:
            return True
        if q <= 0.0:
            return False
        return bool(rng.random() < q)

    def mean_loss_rate(self) -> float:
        pb = self.stationary_bad()
        return pb * self.loss_bad + (1.0 - pb) * self.loss_good

    def mean_burst_length(self) -> float:
        """E[burst] = P(lost) / P(not lost, then lost) in the stationary chain; this is
        ``1/p_bg`` when loss_good = 0 and loss_bad = 1."""
        pb = self.stationary_bad()
        pi = (1.0 - pb, pb)
        trans = ((1.0 - self.p_gb, self.p_gb), (self.p_bg, 1.0 - self.p_bg))
        loss = (self.loss_good, self.loss_bad)
        starts = sum(
            pi[s] * (1.0 - loss[s]) * trans[s][s2] * loss[s2] for s in (0, 1) for s2 in (0, 1)
        )
        rate = self.mean_loss_rate()
        if rate == 0.0:
            return 0.0
        return float("inf") if starts == 0.0 else rate / starts


def _build_none(s: Mapping[str, Any], w: str) -> LossModel:
    return NoLoss()


def _build_bernoulli(s: Mapping[str, Any], w: str) -> LossModel:
    return BernoulliLoss(number(s, w, "p"), where=w)


_GE_FULL = ("p_gb", "p_bg", "loss_good", "loss_bad")
_GE_RATE = ("rate", "mean_burst")


def _build_ge(s: Mapping[str, Any], w: str) -> LossModel:
    if any(k in s for k in _GE_RATE):
        check_keys(s, w, ("model", *_GE_RATE),
                   'loss model "gilbert-elliott" in its rate/mean_burst form (or give p_gb, '
                   "p_bg, loss_good, loss_bad instead)")
        needs = "the rate form needs both rate and mean_burst"
        return GilbertElliottLoss.from_rate(
            number(s, w, "rate", needs=needs), number(s, w, "mean_burst", needs=needs), where=w
        )
    needs = "give p_gb and p_bg (or the convenience form rate, mean_burst)"
    return GilbertElliottLoss(
        number(s, w, "p_gb", needs=needs), number(s, w, "p_bg", needs=needs),
        number(s, w, "loss_good", 0.0), number(s, w, "loss_bad", 1.0), where=w,
    )


#: model name → (allowed keys besides ``model``, builder)
LOSS_MODELS = {
    "none": ((), _build_none),
    "bernoulli": (("p",), _build_bernoulli),
    "gilbert-elliott": ((*_GE_FULL, *_GE_RATE), _build_ge),
}


def loss_model_from_spec(spec: Mapping[str, Any], where: str) -> LossModel:
    """Build a loss model from a spec table (``spec["model"]`` picks it, see the module doc).
    Unknown keys, missing keys, wrong types and out-of-range values raise ``ConfigError``."""
    s = as_table(spec, where)
    name = model_name(s, where, LOSS_MODELS)
    keys, build = LOSS_MODELS[name]
    check_keys(s, where, ("model", *keys), f'loss model "{name}"')
    return build(s, where)

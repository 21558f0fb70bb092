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

Each model's table (keys, bounds) is declared in :mod:`netem.spec`; a model built in code is
checked against the same table.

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

from netem.spec import (
    BernoulliTable,
    GilbertElliottTable,
    LossTable,
    NoLossTable,
    check_fields,
)
from teleopnet.config import decode

__all__ = [
    "BernoulliLoss",
    "GilbertElliottLoss",
    "LossModel",
    "NoLoss",
    "loss_model_from_spec",
    "loss_model_from_table",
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
        check_fields(BernoulliTable, self, where or "BernoulliLoss")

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
        check_fields(GilbertElliottTable, self, where or "GilbertElliottLoss")

    @classmethod
    def from_rate(cls, rate: float, mean_burst: float, where: str = "") -> GilbertElliottLoss:
        """The chain with loss_good = 0, loss_bad = 1, stationary loss ``rate`` and mean burst
        length ``mean_burst`` packets: ``p_bg = 1/mean_burst``, ``p_gb = rate·p_bg/(1-rate)``."""
        t = decode(GilbertElliottTable, {"rate": rate, "mean_burst": mean_burst},
                   where or "GilbertElliottLoss")
        return cls._of_rate(float(t.rate or 0.0), float(t.mean_burst or 1.0), where)

    @classmethod
    def _of_rate(cls, rate: float, mean_burst: float, where: str) -> GilbertElliottLoss:
        p_bg = 1.0 / mean_burst
        return cls(rate * p_bg / (1.0 - rate), p_bg, 0.0, 1.0, where=where)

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


def loss_model_from_table(t: LossTable, where: str) -> LossModel:
    """The model a decoded table describes (``where`` names the table in errors)."""
    if isinstance(t, NoLossTable):
        return NoLoss()
    if isinstance(t, BernoulliTable):
        return BernoulliLoss(t.p, where=where)
    if t.rate is not None and t.mean_burst is not None:  # the rate form (checked by the table)
        return GilbertElliottLoss._of_rate(t.rate, t.mean_burst, where)
    assert t.p_gb is not None and t.p_bg is not None  # the full form (checked by the table)
    return GilbertElliottLoss(
        t.p_gb, t.p_bg,
        0.0 if t.loss_good is None else t.loss_good,
        1.0 if t.loss_bad is None else t.loss_bad, where=where,
    )


def loss_model_from_spec(spec: Mapping[str, Any], where: str) -> LossModel:
    """Build a loss model from a spec table (``spec["model"]`` picks it, see the module doc).
    Unknown keys, missing keys, wrong types and out-of-range values raise ``ConfigError``."""
    return loss_model_from_table(decode(LossTable, spec, where), where)  # type: ignore[arg-type]

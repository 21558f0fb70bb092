"""Symmetric P plus damping injection: Prop. 12 / Cor. 13 of the tutorial with equal gains.

``τ_l = K (q_l − q_r(t − T_r)) + B q̇_l``,  ``τ_r = −K (q_r − q_l(t − T_l)) − B q̇_r``  (eq. 30 with
``K_l = K_r = K``, ``B_l = B_r = B``): a spring across the delay and a damper on each arm, no
delay compensation (the received position is used as it is, however old).

Condition (the proof of Prop. 12, ``4 B_l B_r > (T̄_l + T̄_r)² K_l K_r``) becomes
``B > K (T̄_l + T̄_r) / 2``: the damping must outgrow the spring's round-trip lag. With the
defaults (K = 10, B = 2) it holds for round trips up to 0.4 s. Storage: the arms' kinetic
energy plus ``V₃ = K/2 |q_l − q_r|²`` (28); equal gains make the weight β_r = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws.base import (
    Condition,
    CouplingState,
    DelayBounds,
    Dissipation,
    Gains,
    Half,
    Law,
    LawInfo,
    Measurement,
    PeerView,
    delay_dissipation,
    proof_condition,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class SymmetricPdGains(Gains):
    """Every float must be finite and > 0 (checked by ``Gains``)."""

    K: float = 10.0  #: stiffness across the delay, N·m/rad
    B: float = 2.0  #: damping injection on each arm, N·m·s/rad


class SymmetricPdLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        # peer.values["q"]: the newest remote position received (the delayed q_r)
        g = self.gains
        return g.K * (meas.q - peer.values["q"]) + g.B * meas.dq, {"q": meas.q}


class SymmetricPdRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        return -g.K * (meas.q - peer.values["q"]) - g.B * meas.dq, {"q": meas.q}


class SymmetricPd(Law):
    name = "symmetric-p-d"
    proposition = "Prop. 12 (K_l = K_r)"
    summary = "example outside teleopnet: P+d with one stiffness K and one damping B"
    GainsT = SymmetricPdGains
    Local = SymmetricPdLocal
    Remote = SymmetricPdRemote
    LOCAL_SENDS = ("q",)  # what each half puts in its payload, by name
    REMOTE_SENDS = ("q",)
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        g = gains
        return [proof_condition("Prop.12", "B > K·(T̄_l + T̄_r)/2 (4B² > (T̄_l + T̄_r)²K²)",
                                g.B, g.B, g.K, g.K, delays.T_l, delays.T_r)]

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        return delay_dissipation(gains.B, gains.B, gains.K, delays.T_l, delays.T_r)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        d = s.q_l - s.q_r
        return 0.5 * gains.K * float(np.dot(d, d))

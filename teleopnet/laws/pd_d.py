"""PD plus damping injection, Prop. 10 (variable delays) / Cor. 11 (constant delays), eq. (29).

``τ_l = K_d[q̇_l − γ_r q̇_r(t − T_r(t))] + K_l ε_l + B_l q̇_l``
``τ_r = −K_d[q̇_r − γ_l q̇_l(t − T_l(t))] − K_r ε_r − B_r q̇_r``
with ε from (27) (the newest received position) and γ_i = √(1 − Ṫ_i) from the site's own Ṫ
estimate (Remark 4); ``use_gamma = false`` gives Cor. 11's constant-delay form (γ = 1).
Conditions: ``B_r ≥ B_l``, ``K_r ≥ K_l``, ``4 B_l B_r > (T̄_l² + T̄_r²) K_l K_r``, any K_d > 0.
Claims: velocities and position error bounded; in free motion ``q̇_i → 0``, ``e_i → 0``.
V₃ is (28); V₁ and V₂ weigh the remote side by ``β_r = K_l/K_r`` (proof of Prop. 10).

Sampling: the delayed position and velocity are those of the newest received packet (held).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws.base import (
    Condition,
    CouplingState,
    DelayBounds,
    Gains,
    Half,
    Law,
    LawInfo,
    Measurement,
    PeerView,
    damping_condition,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class PDdGains(Gains):
    K_l: float = 10.0  #: local position-error stiffness, N·m/rad
    K_r: float = 10.0  #: remote position-error stiffness, N·m/rad
    K_d: float = 1.0  #: velocity-error gain, N·m·s/rad
    B_l: float = 2.0  #: local damping injection, N·m·s/rad
    B_r: float = 2.0  #: remote damping injection, N·m·s/rad
    use_gamma: bool = True  #: scale the received velocity by γ (29); false: Cor. 11


class PDdLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        v = peer.values
        tau = g.K_d * (meas.dq - gamma * v["dq"]) + g.K_l * (meas.q - v["q"]) + g.B_l * meas.dq
        return tau, {"q": meas.q, "dq": meas.dq}  # (29)


class PDdRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        v = peer.values
        tau = -g.K_d * (meas.dq - gamma * v["dq"]) - g.K_r * (meas.q - v["q"]) - g.B_r * meas.dq
        return tau, {"q": meas.q, "dq": meas.dq}  # (29)


class PDd(Law):
    name = "pd+d"
    proposition = "Prop. 10 / Cor. 11"
    summary = "PD plus damping injection: springs and dampers across the delay, γ on velocities"
    GainsT = PDdGains
    Local = PDdLocal
    Remote = PDdRemote
    LOCAL_SENDS = ("q", "dq")
    REMOTE_SENDS = ("q", "dq")
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        g = gains
        return [
            Condition("B_r>=B_l", "B_r ≥ B_l", g.B_r >= g.B_l, g.B_r, g.B_l),
            Condition("K_r>=K_l", "K_r ≥ K_l", g.K_r >= g.K_l, g.K_r, g.K_l),
            damping_condition("Prop.10", "4·B_l·B_r > (T̄_l² + T̄_r²)·K_l·K_r", g.B_l, g.B_r, 4.0,
                              delays.T_l, delays.T_r, g.K_l * g.K_r),
        ]

    @classmethod
    def beta_r(cls, gains: Any) -> float:
        return float(gains.K_l / gains.K_r)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        d = s.q_l - s.q_r
        b_r = cls.beta_r(gains)
        return (0.5 * gains.K_l * float(np.dot(d, d))
                + 0.5 * gains.K_d * (b_r * s.window_l + s.window_r))  # (28)

"""P plus damping injection, Prop. 12 / Cor. 13, eq. (30).

``τ_l = K_l ε_l + B_l q̇_l``, ``τ_r = −K_r ε_r − B_r q̇_r`` with ε of (27): the newest received
position. No γ (Remark 7: insensitive to abrupt delay changes). Claims as Prop. 6: bounded, and
in free motion ``q̇_i → 0``, ``e_i → 0``. V₃ is (28) with K_d = 0 and β_r = K_l/K_r.

Condition. The text prints ``4 B_l B_r > (T̄_l² + T̄_r²) K_l K_r``; its proof ends with
``λ_l = B_l − (K_l/2)(α_l + T̄_l²/α_r)``, ``λ_r = B_r − (K_r/2)(α_r + T̄_r²/α_l)`` and positive
α's with λ_l, λ_r > 0 exist exactly when ``4 B_l B_r > (T̄_l + T̄_r)² K_l K_r`` (``proof_condition``
in ``base``; up to 2× stronger than the printed one). **Choice made here:** both are reported
(basis "printed" / "proof"); every verdict (``teleop check``'s exit status, the simulator's
warnings, the dashboard's PASSIVE) rests on the proof's. Cor. 13 (constant delay) is the same
condition with T̄ = T.

Dissipation (``dissipation``): on V's scale (the remote's terms weighed by β_r = K_l/K_r) the
proof gives ``V(t) − V(t₀) ≤ −λ_l‖q̇_l‖² − β_rλ_r‖q̇_r‖²`` plus Lemma 2's reach back one delay.

Sampling: the delayed position is the newest received one, held between packets, so T̄ is the
age that sample reaches (``lockstep.delay_bounds``: including the hold through a loss burst).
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
    damping_condition,
    delay_dissipation,
    proof_condition,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class PdGains(Gains):
    K_l: float = 10.0  #: local stiffness, N·m/rad
    K_r: float = 10.0  #: remote stiffness, N·m/rad
    B_l: float = 2.0  #: local damping injection, N·m·s/rad
    B_r: float = 2.0  #: remote damping injection, N·m·s/rad


class PdLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        return g.K_l * (meas.q - peer.values["q"]) + g.B_l * meas.dq, {"q": meas.q}  # (30)


class PdRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        return -g.K_r * (meas.q - peer.values["q"]) - g.B_r * meas.dq, {"q": meas.q}  # (30)


class Pd(Law):
    name = "p+d"
    proposition = "Prop. 12 / Cor. 13"
    summary = "P plus damping injection: a spring across the delay and local dampers, no γ"
    GainsT = PdGains
    Local = PdLocal
    Remote = PdRemote
    LOCAL_SENDS = ("q",)
    REMOTE_SENDS = ("q",)
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        g = gains
        T_l, T_r = delays.T_l, delays.T_r
        return [
            proof_condition("Prop.12", "4·B_l·B_r > (T̄_l + T̄_r)²·K_l·K_r (proof)", g.B_l, g.B_r,
                            g.K_l, g.K_r, T_l, T_r),
            damping_condition("Prop.12-printed", "4·B_l·B_r > (T̄_l² + T̄_r²)·K_l·K_r (printed)",
                              g.B_l, g.B_r, 4.0, T_l, T_r, g.K_l * g.K_r, basis="printed"),
        ]

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        g = gains
        return delay_dissipation(g.B_l, cls.beta_r(g) * g.B_r, g.K_l, delays.T_l, delays.T_r)

    @classmethod
    def beta_r(cls, gains: Any) -> float:
        return float(gains.K_l / gains.K_r)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        d = s.q_l - s.q_r
        return 0.5 * gains.K_l * float(np.dot(d, d))  # (28), K_d = 0

"""Position tracking with scattering for variable delays, Prop. 9, eqs. (26)–(27).

``τ_l = τ_ls + K ε_l + B_l q̇_l``, ``τ_r = τ_rs − K ε_r − B_r q̇_r`` with the symmetric D couplings
(23), the received waves scaled by ``γ_i = √(1 − Ṫ_i)`` (24) from each side's own Ṫ estimate,
and ``ε_l = q_l − q_r(t − T_r(t))``, ``ε_r = q_r − q_l(t − T_l(t))`` (27), the newest received
positions.

Condition. The text prints ``4 B_l B_r > (T̄_l² + T̄_r²) K²``; the proof ends with the λ's of
Prop. 6 with T̄ (Lemma 2), so it supports ``4 B_l B_r > (T̄_l + T̄_r)² K²`` (up to 2× stronger).
**Choice made here:** both reported, verdicts on the proof's (see ``p_d``). T̄ is the age the
newest received position reaches, including the hold through a loss burst (the waves are zeroed
on loss; the position is held).
"""

from __future__ import annotations

from typing import Any

from teleopnet.laws.base import (
    Condition,
    DelayBounds,
    LawInfo,
    damping_condition,
    proof_condition,
)
from teleopnet.laws.scattering_tracking import ScatteringTracking, TrackingLocal, TrackingRemote


class TrackingVtdLocal(TrackingLocal):
    symmetric = True
    use_gamma = True


class TrackingVtdRemote(TrackingRemote):
    use_gamma = True


class ScatteringTrackingVtd(ScatteringTracking):
    name = "scattering-tracking-vtd"
    proposition = "Prop. 9"
    summary = "position tracking with γ-scaled waves and ε errors for variable delays"
    Local = TrackingVtdLocal
    Remote = TrackingVtdRemote
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True,
                   scattering=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        g = gains
        return [
            proof_condition("Prop.9", "4·B_l·B_r > (T̄_l + T̄_r)²·K² (proof)", g.B_l, g.B_r, g.K,
                            g.K, delays.T_l, delays.T_r),
            damping_condition("Prop.9-printed", "4·B_l·B_r > (T̄_l² + T̄_r²)·K² (printed)", g.B_l,
                              g.B_r, 4.0, delays.T_l, delays.T_r, g.K**2, basis="printed"),
        ]

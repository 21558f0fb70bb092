"""Position tracking with the scattering transformation (Chopra et al.), Prop. 6, eq. (18).

``τ_l = τ_ls + K e_l + B_l q̇_l``, ``τ_r = τ_rs − K e_r − B_r q̇_r`` with ``τ_rs = −K_dr q̃̇_r``
(the dot lost in the OCR, see READING-NOTES), ``τ_ls = √(2b) s_l⁻ + b q̇_l`` and
``q̇_rs = (√(2b) s_r⁺ − τ_rs)/b``; ``e_l = q_l − q_r(t − T_r)``, ``e_r = q_r − q_l(t − T_l)`` (17):
the positions travel beside the waves. Condition (19): ``2 B_l B_r > (T_l² + T_r²) K²``.
Claim: velocities and position error bounded; in free motion ``|q̇_i| → 0`` and ``|e_i| → 0``.
``V₃ = E + ½K|q_l − q_r|²`` (20).

The proof ends with ``λ_l = B_l − (K/2)(α_l + T_l²/α_r)``, ``λ_r = B_r − (K/2)(α_r + T_r²/α_l)``,
for which positive α's exist exactly when ``4 B_l B_r > (T_l + T_r)² K²``; (19) implies it
(``4B_lB_r > 2(T_l² + T_r²)K² ≥ (T_l + T_r)²K²``), so (19) is printed and supported (basis
"both"), only stronger than needed. ``dissipation``: those λ's; the wave part of V̇ (E(t) is the
integral of the port powers) adds ``−K_dr|q̃̇_r|²`` (and ``−K_dl|q̃̇_l|²``), dropped.

Sampling: the delayed position is the one in the newest received packet (held between packets).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws._ports import LocalPort, RemotePort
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
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class TrackingGains(Gains):
    b: float = 1.0  #: wave impedance, N·m·s/rad
    K: float = 10.0  #: position-error stiffness, N·m/rad
    B_l: float = 2.0  #: N·m·s/rad
    B_r: float = 2.0  #: N·m·s/rad
    K_dl: float = 1.0  #: local D coupling (Prop. 7, 9 only), N·m·s/rad
    K_dr: float = 1.0  #: remote D coupling, N·m·s/rad


class TrackingLocal(Half):
    side = "local"
    use_gamma = False
    symmetric = False  # Prop. 7 / 9: D coupling (23) on the local side too

    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        K_d = gains.K_dl if self.symmetric else None
        self.port = LocalPort(self.n, gains.b, 0.0, K_d, dt_s)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        s_in = peer.values["s_minus"]
        if self.use_gamma:
            s_in = peer.gamma * s_in  # (24)
        tau_s, s_plus, self.port_power = self.port.step(meas.dq, s_in)
        e = meas.q - peer.values["q"]  # (17) / (27)
        g = self.gains
        return tau_s + g.K * e + g.B_l * meas.dq, {"s_plus": s_plus, "q": meas.q}  # (18) / (26)

    def state(self) -> dict[str, Any]:
        return {"tau_s": self.port.tau_s, "dq_s": self.port.dq_s}


class TrackingRemote(Half):
    side = "remote"
    use_gamma = False

    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.port = RemotePort(self.n, gains.b, 0.0, gains.K_dr, dt_s)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        s_in = peer.values["s_plus"]
        if self.use_gamma:
            s_in = peer.gamma * s_in  # (24)
        tau_s, s_minus, self.port_power = self.port.step(meas.dq, s_in)
        e = meas.q - peer.values["q"]  # (17) / (27)
        g = self.gains
        return tau_s - g.K * e - g.B_r * meas.dq, {"s_minus": s_minus, "q": meas.q}  # (18) / (26)

    def state(self) -> dict[str, Any]:
        return {"tau_s": self.port.tau_s, "dq_s": self.port.dq_s}


class ScatteringTracking(Law):
    name = "scattering-tracking"
    proposition = "Prop. 6"
    summary = "scattering plus explicit position-error terms K·e_i: position tracking"
    GainsT = TrackingGains
    Local = TrackingLocal
    Remote = TrackingRemote
    LOCAL_SENDS = ("s_plus", "q")
    REMOTE_SENDS = ("s_minus", "q")
    WAVE_FIELDS = frozenset({"s_plus", "s_minus"})
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=True,
                   scattering=True)
    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        return [damping_condition("(19)", "(19) 2·B_l·B_r > (T_l² + T_r²)·K² (printed; implies "
                                  "the proof's 4·B_l·B_r > (T_l + T_r)²·K²)", gains.B_l,
                                  gains.B_r, 2.0, delays.T_l, delays.T_r, gains.K**2)]

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        return delay_dissipation(gains.B_l, gains.B_r, gains.K, delays.T_l, delays.T_r)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        d = s.q_l - s.q_r
        return s.E + 0.5 * gains.K * float(np.dot(d, d))  # (14) with Ψ of (20)

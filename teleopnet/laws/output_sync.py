"""Passive output synchronisation (Chopra & Spong), Prop. 14 / Cor. 15, eq. (31); Remark 8.

``τ_l = K_d[q̇_l − γ_r q̇_r(t − T_r(t))] + B_l q̇_l``,
``τ_r = −K_d[q̇_r − γ_l q̇_l(t − T_l(t))] − B_r q̇_r``.
With ``B_l = B_r = 0`` this is (31) exactly: velocities synchronise
(``|q̇_l − γ_r q̇_r(t − T_r)| → 0``) but need not vanish, and positions drift. Remark 8's damping
(the default, ``B_i = 0.5``) makes it a D+d controller and ``q̇_i → 0``. Any K_d > 0.
V₃ is (28) with K_l = 0: ``½K_d(∫_{t−T_l}^t|q̇_l|² + ∫_{t−T_r}^t|q̇_r|²)``, ``V̇ ≤ 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from teleopnet.laws.base import (
    CouplingState,
    DelayBounds,
    Dissipation,
    Gains,
    Half,
    Law,
    LawInfo,
    Measurement,
    PeerView,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class OutputSyncGains(Gains):
    NONNEGATIVE: ClassVar[frozenset[str]] = frozenset({"B_l", "B_r"})
    K_d: float = 2.0  #: velocity-coupling gain, N·m·s/rad
    B_l: float = 0.5  #: Remark 8 damping, local (0: pure (31)), N·m·s/rad
    B_r: float = 0.5  #: Remark 8 damping, remote (0: pure (31)), N·m·s/rad
    use_gamma: bool = True  #: scale the received velocity by γ (31)


class OutputSyncLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        return g.K_d * (meas.dq - gamma * peer.values["dq"]) + g.B_l * meas.dq, {"dq": meas.dq}


class OutputSyncRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        return -g.K_d * (meas.dq - gamma * peer.values["dq"]) - g.B_r * meas.dq, {"dq": meas.dq}


class OutputSync(Law):
    name = "output-sync"
    proposition = "Prop. 14 / Remark 8"
    summary = "passive output synchronisation: delayed velocity coupling, optional damping"
    GainsT = OutputSyncGains
    Local = OutputSyncLocal
    Remote = OutputSyncRemote
    LOCAL_SENDS = ("dq",)
    REMOTE_SENDS = ("dq",)
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=False)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        return 0.5 * gains.K_d * (s.window_l + s.window_r)  # (28), K_l = 0

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        # V̇ = −K_d|q̇_l − γ_r q̇_r(t − T_r)|² − K_d|q̇_r − γ_l q̇_l(t − T_l)|² − B_l|q̇_l|² − B_r|q̇_r|²
        # with Remark 8's damping (the K_d terms dropped; with B = 0 the rates are 0)
        return Dissipation(gains.B_l, gains.B_r)

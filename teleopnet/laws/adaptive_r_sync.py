"""Adaptive synchronisation of ``r_i = q̇_i + λ q_i`` (Chopra, Spong & Lozano), Remark 12.

The adaptive version of (32) with ``v_i = r_i`` in the update law (33):
``τ_l = Y_l θ̂_l + K[r_l − r_r(t − T_r)]``, ``τ_r = −Y_r θ̂_r + K[r_l(t − T_l) − r_r]``,
``Y_i θ = M_i λ q̇_i + C_i(q_i, q̇_i) λ q_i`` and ``θ̂̇_i = Γ Y_iᵀ r_i``; closed loops
``M ṙ + C r = Y θ̃ ∓ K[...]``.

Gravity: Remark 12 says "using assumption A2", and this law follows it — the site
pre-compensates gravity and only M and C are estimated. (Estimating g here as well would not
work: at rest ``r_i = λ q_i ≠ 0``, so (33) would keep integrating ``Γ G(q)ᵀ λ q`` and the arms
could only settle where that vanishes. Prop. 16 avoids this because its ``v_i`` vanishes at
rest.) Claim (Remark 12): ``|q̇_i| → 0`` and ``|e_i| → 0`` under constant delay with a wrong
initial model (``theta0_scale``).

Sampling: as ``r-sync``; θ̂ by forward Euler at the tick (``_adaptive``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws._adaptive import AdaptiveLaw, EstimatingHalf
from teleopnet.laws.adaptive import constant_delay_condition
from teleopnet.laws.base import (
    Condition,
    DelayBounds,
    Gains,
    LawInfo,
    Measurement,
    PeerView,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class AdaptiveRSyncGains(Gains):
    K: float = 5.0  #: coupling gain on r, N·m·s/rad
    lam: float = 2.0  #: λ of r = q̇ + λq, 1/s
    Gamma: float = 0.5  #: adaptation gain Γ = Gamma·I of (33)
    theta0_scale: float = 1.0  #: θ̂(0) = theta0_scale·θ (1.3: masses and inertias 30 % high)


class AdaptiveRSyncHalf(EstimatingHalf):
    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.r = np.zeros(self.n)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        q, dq = meas.q, meas.dq
        r = dq + g.lam * q  # Remark 9
        r_peer = peer.values["dq"] + g.lam * peer.values["q"]
        Y = self.est.regressor(q, dq, q, dq)  # Y θ = M λq̇ + C λq
        # local: Y θ̂ + K(r_l − r_r(t−T)); remote: −Y θ̂ + K(r_l(t−T) − r_r) — both sign·(...)
        tau = self.sign * (Y @ self.est.theta + g.K * (r - r_peer))
        self.est.update(Y, r)  # (33) with v_i = r_i
        self.r = r
        return tau, {"q": q, "dq": dq}

    def state(self) -> dict[str, Any]:
        return {"theta_hat": self.est.theta, "r": self.r}


class AdaptiveRSyncLocal(AdaptiveRSyncHalf):
    side = "local"


class AdaptiveRSyncRemote(AdaptiveRSyncHalf):
    side = "remote"
    sign = -1.0


class AdaptiveRSync(AdaptiveLaw):
    name = "adaptive-r-sync"
    proposition = "Remark 12"
    summary = "adaptive version of (32): r = q̇ + λq synchronised, M and C estimated (A2 kept)"
    GainsT = AdaptiveRSyncGains
    Local = AdaptiveRSyncLocal
    Remote = AdaptiveRSyncRemote
    LOCAL_SENDS = ("q", "dq")
    REMOTE_SENDS = ("q", "dq")
    GRAVITY_COMPENSATED = True  # Remark 12: "using assumption A2" (see the module docstring)
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=True,
                   extra={"in_table1": False})

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        return [constant_delay_condition(delays, "Remark 12")]

"""Adaptive asymptotic regulation (Nuño, Ortega & Basañez), Prop. 16, eqs. (33)–(36).

No A2: the law's torque is the whole ``τ_i*`` and gravity is estimated. With ``e_i`` of (17)
(the newest received peer position) and ``ė_l = q̇_l − q̇_r(t − T)``:

- (34) ``v_i = q̇_i + λ e_i``;
- (35) ``τ_l* = Y_l θ̂_l + τ̄_l``, ``τ_r* = −Y_r θ̂_r − τ̄_r``, ``τ̄_i = K_i v_i + B ė_i``, with the
  Slotine–Li regressor ``Y_i θ = M_i λ ė_i + C_i(q_i, q̇_i) λ e_i − g_i`` (``_adaptive``);
- (33) ``θ̂̇_i = Γ Y_iᵀ v_i``, ``Γ = Gamma·I``.

Closed loop (36): ``M v̇ + C v = Y θ̃ − τ̄ + τ_h`` (local; ``− τ_e`` remote). Claim (free motion,
any constant delay, any positive gains): all signals bounded, ``e_i → 0`` and ``q̇_i → 0``
with a wrong initial model (``theta0_scale``). The proof's
``V = Σ_i [½v_iᵀM_i v_i + ½θ̃_iᵀΓ⁻¹θ̃_i + ½λB|e_i|² + ½B∫_{t−T}^t |q̇_i|²]`` has
``V̇ = −Σ_i [v_iᵀK_i v_i + ½B|ė_i|²] ≤ 0`` (:meth:`Adaptive.lyapunov`). Under a variable delay
the proposition says nothing (its gain check flags it).

Sampling: as every law (``base``); ``θ̂`` is integrated by forward Euler at the tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws._adaptive import AdaptiveLaw, EstimatingHalf
from teleopnet.laws.base import (
    Condition,
    CouplingState,
    DelayBounds,
    Gains,
    LawInfo,
    Measurement,
    PeerView,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class AdaptiveGains(Gains):
    K_l: float = 2.0  #: local gain on v_l (35), N·m·s/rad
    K_r: float = 2.0  #: remote gain on v_r (35), N·m·s/rad
    B: float = 2.0  #: gain on the velocity errors ė_i (35), N·m·s/rad
    lam: float = 2.0  #: λ of (34), 1/s
    Gamma: float = 0.5  #: adaptation gain Γ = Gamma·I of (33)
    theta0_scale: float = 1.0  #: θ̂(0) = theta0_scale·θ (1.3: masses and inertias 30 % high)


class AdaptiveHalf(EstimatingHalf):
    """Both halves: the remote flips the sign of the torque (35)."""

    WITH_GRAVITY = True  # §6: no A2, g is estimated

    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.q = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.e = np.zeros(self.n)
        self.de = np.zeros(self.n)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        q, dq = meas.q, meas.dq
        e = q - peer.values["q"]  # (17)
        de = dq - peer.values["dq"]
        v = dq + g.lam * e  # (34)
        Y = self.est.regressor(q, dq, e, de)  # Y θ = M λė + C λe − g
        K = g.K_l if self.side == "local" else g.K_r
        tau = self.sign * (Y @ self.est.theta + K * v + g.B * de)  # (35)
        self.est.update(Y, v)  # (33)
        self.q, self.v, self.e, self.de = q, v, e, de
        return tau, {"q": q, "dq": dq}

    def state(self) -> dict[str, Any]:
        return {"theta_hat": self.est.theta, "v": self.v, "e": self.e}


class AdaptiveLocal(AdaptiveHalf):
    side = "local"


class AdaptiveRemote(AdaptiveHalf):
    side = "remote"
    sign = -1.0


def constant_delay_condition(delays: DelayBounds, prop: str) -> Condition:
    """§6's adaptive results hold for constant delays only: the check flags a variable one."""
    const = not delays.variable
    return Condition("constant-delay", f"{prop}: constant delay (Ṫ = 0)", const,
                     1.0 if const else 0.0, 0.0, gain=False)


class Adaptive(AdaptiveLaw):
    name = "adaptive"
    proposition = "Prop. 16"
    summary = "adaptive regulation: Slotine–Li regressor, gravity estimated, constant delay"
    GainsT = AdaptiveGains
    Local = AdaptiveLocal
    Remote = AdaptiveRemote
    LOCAL_SENDS = ("q", "dq")
    REMOTE_SENDS = ("q", "dq")
    GRAVITY_COMPENSATED = False  # §6: no A2, gravity is in the regressor
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        return [constant_delay_condition(delays, "Prop. 16")]

    @classmethod
    def lyapunov(cls, gains: Any, s: CouplingState) -> float | None:
        V = 0.5 * gains.B * (s.window_l + s.window_r)
        for h in (s.local, s.remote):
            assert isinstance(h, AdaptiveHalf)
            M = h.arm.mass_matrix(h.q)
            V += 0.5 * float(h.v @ M @ h.v) + h.est.storage()
            V += 0.5 * gains.lam * gains.B * float(h.e @ h.e)
        return V

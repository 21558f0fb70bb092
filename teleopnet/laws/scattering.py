"""Classical scattering (Anderson & Spong), Prop. 4, eqs. (10)–(12).

Local: ``τ_l = τ_ls + B_l q̇_l`` with ``q̇_ls = q̇_l`` and ``τ_ls`` from (11).
Remote: ``τ_r = τ_rs − B_r q̇_r``, ``τ_rs = −K_r q̃_r − K_dr (q̇_r − q̇_rs)``, ``q̇_rs`` from (10).
Claim (constant delay, any positive gains): ``|q̇_i| → 0``; no position tracking (the drift of
Remark 1 remains). ``V = V₁ + V₂ + E(t) + ½K_r|q̃_r|²``, ``V̇ = −B_l|q̇_l|² − B_r|q̇_r|² − K_dr|q̃̇_r|²``.

What the Lyapunov figures can show here: E(t) is the integral of the same port powers that
enter V̇₁, so ``V(t) ≤ V(0)`` and the dissipation ``V(t) − V(t₀) ≤ −B_l‖q̇_l‖² − B_r‖q̇_r‖²``
(``dissipation``) hold by construction whatever the channel does; they check the damping and
the bookkeeping, and can fail only through them. The channel's passivity is E(t) ≥ 0, which is
(25): E(t) equals the wave energy in flight (tested against it on real runs).

Sampling: see ``_ports``; the received wave is the newest one, held between packets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from teleopnet.laws._ports import LocalPort, RemotePort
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
class ScatteringGains(Gains):
    b: float = 1.0  #: wave impedance, N·m·s/rad
    B_l: float = 0.5  #: local damping injection, N·m·s/rad
    B_r: float = 0.5  #: remote damping injection, N·m·s/rad
    K_r: float = 10.0  #: remote PI stiffness, N·m/rad
    K_dr: float = 1.0  #: remote PI damping, N·m·s/rad (= b: matched)


class ScatteringLocal(Half):
    side = "local"
    use_gamma = False

    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.port = LocalPort(self.n, gains.b, 0.0, None, dt_s)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        s_in = peer.values["s_minus"]
        if self.use_gamma:
            s_in = peer.gamma * s_in  # (24)
        tau_s, s_plus, self.port_power = self.port.step(meas.dq, s_in)
        return tau_s + self.gains.B_l * meas.dq, {"s_plus": s_plus}  # (12)

    def state(self) -> dict[str, Any]:
        return {"tau_s": self.port.tau_s, "dq_s": self.port.dq_s}


class ScatteringRemote(Half):
    side = "remote"
    use_gamma = False

    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.port = RemotePort(self.n, gains.b, gains.K_r, gains.K_dr, dt_s)

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        s_in = peer.values["s_plus"]
        if self.use_gamma:
            s_in = peer.gamma * s_in  # (24)
        tau_s, s_minus, self.port_power = self.port.step(meas.dq, s_in)
        return tau_s - self.gains.B_r * meas.dq, {"s_minus": s_minus}  # (12)

    def state(self) -> dict[str, Any]:
        return {"tau_s": self.port.tau_s, "dq_s": self.port.dq_s, "q_tilde": self.port.q_tilde}


class Scattering(Law):
    name = "scattering"
    proposition = "Prop. 4"
    summary = "classical scattering: wave channel, PI on the remote, damping both sides"
    GainsT: ClassVar[type[Gains]] = ScatteringGains
    Local = ScatteringLocal
    Remote = ScatteringRemote
    LOCAL_SENDS = ("s_plus",)
    REMOTE_SENDS = ("s_minus",)
    WAVE_FIELDS = frozenset({"s_plus", "s_minus"})
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=False,
                   scattering=True)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        q_t = s.remote.state()["q_tilde"]
        return s.E + 0.5 * gains.K_r * float(np.dot(q_t, q_t))  # Prop. 4's V₃

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        return Dissipation(gains.B_l, gains.B_r)  # the K_d|q̃̇|² terms dropped

"""Symmetric impedance matching (Niemeyer & Slotine), Prop. 5, eqs. (15)–(16).

``τ_l = τ_ls + B_l q̇_l``, ``τ_ls = K_l q̃_l + K_dl q̃̇_l``; ``τ_r = τ_rs − B_r q̇_r``,
``τ_rs = −K_r q̃_r − K_dr q̃̇_r``; scattered velocities from (15). Matched when ``K_di = b``
(the defaults). Claim (constant delay, any positive gains): ``|q̇_i| → 0``; no position tracking.
``V₃ = E + ½K_l|q̃_l|² + ½K_r|q̃_r|²``; ``V̇ = −B_l|q̇_l|² − B_r|q̇_r|² − K_dl|q̃̇_l|² − K_dr|q̃̇_r|²``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from teleopnet.laws._ports import LocalPort
from teleopnet.laws.base import CouplingState, Gains, LawInfo
from teleopnet.laws.scattering import Scattering, ScatteringLocal, ScatteringRemote


@dataclass(frozen=True, slots=True)
class MatchedGains(Gains):
    b: float = 1.0  #: wave impedance, N·m·s/rad
    B_l: float = 0.5  #: N·m·s/rad
    B_r: float = 0.5  #: N·m·s/rad
    K_l: float = 10.0  #: local PI stiffness, N·m/rad
    K_dl: float = 1.0  #: local PI damping (= b: matched), N·m·s/rad
    K_r: float = 10.0  #: remote PI stiffness, N·m/rad
    K_dr: float = 1.0  #: remote PI damping (= b: matched), N·m·s/rad


class MatchedLocal(ScatteringLocal):
    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.port = LocalPort(self.n, gains.b, gains.K_l, gains.K_dl, dt_s)

    def state(self) -> dict[str, Any]:
        return {"tau_s": self.port.tau_s, "dq_s": self.port.dq_s, "q_tilde": self.port.q_tilde}


class ScatteringMatched(Scattering):
    name = "scattering-matched"
    proposition = "Prop. 5"
    summary = "symmetric impedance matching: PI couplings on both sides, K_di = b"
    GainsT: ClassVar[type[Gains]] = MatchedGains
    Local = MatchedLocal
    Remote = ScatteringRemote
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=False,
                   scattering=True)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        ql, qr = s.local.state()["q_tilde"], s.remote.state()["q_tilde"]
        return s.E + 0.5 * (gains.K_l * float(np.dot(ql, ql)) + gains.K_r * float(np.dot(qr, qr)))

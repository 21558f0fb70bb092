"""Adaptive control with the scattering transformation — scattering state synchronisation
(Chopra, Spong, Ortega & Barabanov), Remarks 13–14, eq. (38).

Remark 13 leaves open which reference variable ``v_i`` is scattered. **Choice made here:**
``v_i = r_i = q̇_i + λ q_i`` (Chopra, Spong & Lozano's adaptive coordination, as in Remarks 9 and
12). It needs no delayed position (everything crosses the channel as waves, so the channel stays
passive), and ``r`` vanishes only at ``q = 0`` so A2 is kept and M, C are estimated (the reason
is in ``adaptive_r_sync``). The alternative, Prop. 16's ``v_i = q̇_i + λ e_i``, needs the peer's
delayed position outside the waves, which is not a scattering scheme.

Per side the ``r``-dynamics are those of ``adaptive-r-sync``: ``τ_l = Y_l θ̂_l + τ̄_l``,
``τ_r = −Y_r θ̂_r + τ_rs`` with ``Y_i θ = M_i λ q̇_i + C_i λ q_i`` and (33) ``θ̂̇_i = Γ Y_iᵀ r_i``.
The coupling is (38): waves ``s⁺ = (τ̄ + b r_s)/√(2b)``, ``s⁻ = (τ̄ − b r_s)/√(2b)`` of the
scattered ``r_is`` with the D coupling ``τ̄_l = τ_ls = K (r_l − r_ls)``,
``τ_rs = −K (r_r − r_rs)`` (the ``_ports`` terminations with ``r`` in place of q̇), joined by (9)
for constant delays and by (24), γ-scaled, for variable ones (Remark 14; ``use_gamma``).
``V = Σ_i [½r_iᵀM_i r_i + ½θ̃_iᵀΓ⁻¹θ̃_i] + E(t)``, ``E = ∫(r_lsᵀτ_ls − r_rsᵀτ_rs) ≥ 0``, and
``V̇ = −K|r_l − r_ls|² − K|r_r − r_rs|² ≤ 0`` in free motion. Claim: position errors (17) → 0,
constant or variable delay; the channel energy stays ≥ 0.

Sign of (38). The text prints ``τ̄_i = K(v_is − v_i)``; the terminations here use
``τ̄_l = K(r_l − r_ls)`` (and ``τ_rs = −K(r_r − r_rs)``), the local sign opposite to the printed
one. **Choice made here:** the code's sign, because it is the one for which the storage above has
``V̇ = −K|r_l − r_ls|² − K|r_r − r_rs|² ≤ 0`` (with the printed sign the local term is
``+K|r_l − r_ls|²``); it is also the sign of (16)/(23) for q̇, which (38) transcribes for v.

Limit under variable delay (measured, not claimed away): Remark 14 says (38) with (24) yields
"the same conclusions"; on ``push-release-wrong-model-vtd`` the channel stays passive
(E ≥ 0.0014 J) but the arms keep moving: 0.052 rad/s and 0.0127 rad apart in the last second
of 8 s, still 0.037 rad/s at 16 s, and V rises by 5.4e-6 J. Why: at rest ``r_i = λq_i ≠ 0``,
so a steady wave carries ``λq``; the receiver decodes ``γ·λq`` with ``γ = √(1 − Ṫ)``, so the rest
point of the coupling moves with γ(t), and the sinusoidal delay's Ṫ never settles. Not
adaptation (Γ → 0: the same, 0.064 rad/s), smaller with a smaller λ (λ = 0.5: 0.036 rad/s), gone
with γ = 1 (2e-6 rad/s, but that channel is not passive under a varying delay). The remark's
conclusion thus needs r = 0 at the rest point (the origin) or a delay rate that vanishes; with
``r = q̇ + λq`` it holds for constant delays only. V's rise: V̇ ≤ 0 needs γ² = 1 − Ṫ exactly, the
estimate lags the sinusoid. ``teleop controllers``, the README and ``teleop table1`` (var. TD
cell ≠, with these figures) say so.

Sampling: the ports are solved at the tick with the newest received wave (``_ports``, zero wave
on loss by the site's policy); θ̂ by forward Euler at the tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws._adaptive import AdaptiveLaw, EstimatingHalf
from teleopnet.laws._ports import LocalPort, RemotePort
from teleopnet.laws.base import (
    CouplingState,
    Gains,
    LawInfo,
    Measurement,
    PeerView,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class AdaptiveScatteringGains(Gains):
    b: float = 1.0  #: wave impedance, N·m·s/rad
    K: float = 5.0  #: D coupling of r to the scattered r_s (38), N·m·s/rad
    lam: float = 2.0  #: λ of r = q̇ + λq, 1/s
    Gamma: float = 0.1  #: adaptation gain Γ = Gamma·I of (33)
    theta0_scale: float = 1.0  #: θ̂(0) = theta0_scale·θ (1.3: masses and inertias 30 % high)
    use_gamma: bool = True  #: scale the received waves by γ = √(1 − Ṫ) (24), Remark 14


class AdaptiveScatteringHalf(EstimatingHalf):
    def __init__(self, gains: Any, arm: Any, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.q = np.zeros(self.n)
        self.r = np.zeros(self.n)
        self.port: LocalPort | RemotePort = (
            LocalPort(self.n, gains.b, 0.0, gains.K, dt_s) if self.side == "local"
            else RemotePort(self.n, gains.b, 0.0, gains.K, dt_s))

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        q, dq = meas.q, meas.dq
        r = dq + g.lam * q
        key_in, key_out = ("s_minus", "s_plus") if self.side == "local" else ("s_plus", "s_minus")
        s_in = peer.values[key_in]
        if g.use_gamma:
            s_in = peer.gamma * s_in  # (24), Remark 14
        tau_s, s_out, self.port_power = self.port.step(r, s_in)  # (38) with (9) / (24)
        Y = self.est.regressor(q, dq, q, dq)  # Y θ = M λq̇ + C λq
        tau = self.sign * (Y @ self.est.theta) + tau_s
        self.est.update(Y, r)  # (33) with v_i = r_i
        self.q, self.r = q, r
        return tau, {key_out: s_out}

    def state(self) -> dict[str, Any]:
        return {"theta_hat": self.est.theta, "r": self.r, "r_s": self.port.dq_s,
                "tau_s": self.port.tau_s}


class AdaptiveScatteringLocal(AdaptiveScatteringHalf):
    side = "local"


class AdaptiveScatteringRemote(AdaptiveScatteringHalf):
    side = "remote"
    sign = -1.0


class AdaptiveScattering(AdaptiveLaw):
    name = "adaptive-scattering"
    proposition = "Remarks 13–14"
    summary = ("adaptive control with scattered r = q̇ + λq (38); under variable delay the "
               "channel stays passive but the arms do not settle (γ scales the steady wave λq)")
    GainsT = AdaptiveScatteringGains
    Local = AdaptiveScatteringLocal
    Remote = AdaptiveScatteringRemote
    LOCAL_SENDS = ("s_plus",)
    REMOTE_SENDS = ("s_minus",)
    WAVE_FIELDS = frozenset({"s_plus", "s_minus"})
    GRAVITY_COMPENSATED = True  # r is scattered: A2 kept, see the module docstring
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True,
                   scattering=True)

    @classmethod
    def lyapunov(cls, gains: Any, s: CouplingState) -> float | None:
        # every term at the last tick: E before that tick's port powers were integrated
        dt = s.local.dt_s
        V = s.E - dt * (s.local.port_power - s.remote.port_power)
        for h in (s.local, s.remote):
            assert isinstance(h, AdaptiveScatteringHalf)
            V += 0.5 * float(h.r @ h.arm.mass_matrix(h.q) @ h.r) + h.est.storage()
        return V

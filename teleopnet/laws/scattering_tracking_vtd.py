"""Position tracking with scattering for variable delays, Prop. 9, eqs. (26)–(27).

``τ_l = τ_ls + K ε_l + B_l q̇_l``, ``τ_r = τ_rs − K ε_r − B_r q̇_r`` with the symmetric D couplings
(23), the received waves scaled by ``γ_i = √(1 − Ṫ_i)`` (24) from each side's own Ṫ estimate,
and ``ε_l = q_l − q_r(t − T_r(t))``, ``ε_r = q_r − q_l(t − T_l(t))`` (27), the newest received
positions. Condition: ``4 B_l B_r > (T̄_l² + T̄_r²) K²`` with the delay bounds T̄ (A3).
"""

from __future__ import annotations

from teleopnet.laws.base import LawInfo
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
    COEFF = 4.0
    COND = "Prop.9 4·B_l·B_r > (T̄_l² + T̄_r²)·K²"

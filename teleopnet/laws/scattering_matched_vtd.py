"""Symmetric impedance matching for variable delays: Prop. 5 with the γ of (24), which Prop. 8
extends to variable delays ("Propositions 4 and 5 hold for variable time-delays, if the
scattering transformation is transmitted using (24) with γ_i² = 1 − Ṫ_i(t)").

Prop. 5's PI couplings on both sides (``scattering_matched``: ``τ_ls = K_l q̃_l + K_dl q̃̇_l``,
``τ_rs = −K_r q̃_r − K_dr q̃̇_r``, matched when ``K_di = b``), with the received waves scaled as in
``scattering_vtd``: ``s_r⁺ = γ_l s_l⁺(t − T_l(t))``, ``s_l⁻ = γ_r s_r⁻(t − T_r(t))``, each side's γ
from its own Ṫ estimate (Remark 4). Claim (any positive gains): ``|q̇_i| → 0`` and E(t) ≥ 0 (25);
no position tracking. ``V₃ = E + ½K_l|q̃_l|² + ½K_r|q̃_r|²`` as Prop. 5.

**Reading:** Prop. 8 states no new law; the two changes it names (γ-scaled reception, the rest of
Prop. 5 unchanged) are all this module adds: the terminations are ``_ports``' (through
``scattering_matched``'s halves), the γ switch is ``scattering``'s ``use_gamma``.
"""

from __future__ import annotations

from teleopnet.laws.base import LawInfo
from teleopnet.laws.scattering_matched import MatchedLocal, ScatteringMatched
from teleopnet.laws.scattering_vtd import ScatteringVtdRemote


class MatchedVtdLocal(MatchedLocal):
    use_gamma = True  # (24)


class ScatteringMatchedVtd(ScatteringMatched):
    name = "scattering-matched-vtd"
    proposition = "Prop. 8 (with Prop. 5)"
    summary = "symmetric impedance matching with the γ = √(1−Ṫ) wave gains of (24)"
    Local = MatchedVtdLocal
    Remote = ScatteringVtdRemote  # Prop. 4's and Prop. 5's remote terminations are the same
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=False,
                   scattering=True)

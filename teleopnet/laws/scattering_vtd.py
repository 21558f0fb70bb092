"""Classical scattering for variable delays, Prop. 8, eq. (24).

Prop. 4's controllers with the received waves scaled by ``γ_i = √(1 − Ṫ_i)``:
``s_r⁺ = γ_l s_l⁺(t − T_l(t))``, ``s_l⁻ = γ_r s_r⁻(t − T_r(t))``. Each receiving side uses γ from
its own estimate of Ṫ (Remark 4, ``teleopnet.delay_rate``), never the simulator's truth. With
``γ² ≤ 1 − Ṫ`` the channel energy (25) stays ≥ 0.
"""

from __future__ import annotations

from teleopnet.laws.base import LawInfo
from teleopnet.laws.scattering import Scattering, ScatteringLocal, ScatteringRemote


class ScatteringVtdLocal(ScatteringLocal):
    use_gamma = True


class ScatteringVtdRemote(ScatteringRemote):
    use_gamma = True


class ScatteringVtd(Scattering):
    name = "scattering-vtd"
    proposition = "Prop. 8"
    summary = "classical scattering with the γ = √(1−Ṫ) wave gains of (24) for variable delays"
    Local = ScatteringVtdLocal
    Remote = ScatteringVtdRemote
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=False,
                   scattering=True)

"""Symmetric position tracking (Namerikawa & Kawada), Prop. 7, eq. (23) with (18).

As Prop. 6 but both scattering terminations are D couplings: ``τ_ls = K_dl q̃̇_l``,
``τ_rs = −K_dr q̃̇_r`` (23), scattered velocities from (15). Matching ``K_dl = K_dr = b`` removes
the twice-delayed terms (Remark 3) and gives the PD+d controller of Cor. 11 with ``K_d = b/2``.
Condition (19). Claims as Prop. 6.
"""

from __future__ import annotations

from teleopnet.laws.base import LawInfo
from teleopnet.laws.scattering_tracking import ScatteringTracking, TrackingLocal


class SymmetricTrackingLocal(TrackingLocal):
    symmetric = True


class ScatteringSymmetricTracking(ScatteringTracking):
    name = "scattering-symmetric-tracking"
    proposition = "Prop. 7"
    summary = "symmetric position tracking: D couplings (23) on both wave terminations"
    Local = SymmetricTrackingLocal
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=True,
                   scattering=True)

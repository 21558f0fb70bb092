"""Model-based synchronisation of ``r_i = q̇_i + λ q_i`` (Chopra & Spong), Remark 9, eq. (32).

``τ_l = K[r_l − r_r(t − T_r)] + M_l(q_l) λ q̇_l + C_l(q_l, q̇_l) λ q_l + B_l q̇_l``,
``τ_r = K[r_l(t − T_l) − r_r] − M_r(q_r) λ q̇_r − C_r(q_r, q̇_r) λ q_r − B_r q̇_r``,
under A2 with the arm's own (exact) M and C. The model terms turn each closed loop into
``M ṙ + C r = ∓K[...] (+ τ_h / − τ_e)``: the delayed velocity coupling of output
synchronisation (31), but on ``r``. Claim (Remark 9): position tracking independent of the
constant delay for any ``K > 0``. In free motion the ``r_i`` synchronise to a common constant
``r*`` and both arms come to rest at ``q_l = q_r = r*/λ``.

``B_l``, ``B_r`` are damping on q̇ in the spirit of Remark 8 (default 0.5; 0 gives (32) exactly,
whose velocities decay much more slowly: 2e-3 rad/s after 6 s of free motion on push-release);
they keep the proof (add ``½λB_i|q_i|²`` to the storage).

Sampling: ``r`` of the peer is built from the newest received ``(q, q̇)`` (held between packets;
before the first packet it is the receiver's own initial position at rest, so the coupling starts
at rest); M and C are evaluated at the tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from teleopnet.laws.base import Gains, Half, Law, LawInfo, Measurement, PeerView
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class RSyncGains(Gains):
    NONNEGATIVE: ClassVar[frozenset[str]] = frozenset({"B_l", "B_r"})
    K: float = 2.0  #: coupling gain on r (32), N·m·s/rad
    lam: float = 2.0  #: λ of r = q̇ + λq, 1/s
    B_l: float = 0.5  #: local damping on q̇ (0: (32) exactly), N·m·s/rad
    B_r: float = 0.5  #: remote damping on q̇ (0: (32) exactly), N·m·s/rad


class RSyncLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g, arm = self.gains, self.arm
        q, dq = meas.q, meas.dq
        lam = g.lam
        r_peer = peer.values["dq"] + lam * peer.values["q"]
        model = arm.mass_matrix(q) @ (lam * dq) + arm.coriolis_matrix(q, dq) @ (lam * q)
        tau = g.K * (dq + lam * q - r_peer) + model + g.B_l * dq  # (32)
        return tau, {"q": q, "dq": dq}


class RSyncRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g, arm = self.gains, self.arm
        q, dq = meas.q, meas.dq
        lam = g.lam
        r_peer = peer.values["dq"] + lam * peer.values["q"]
        model = arm.mass_matrix(q) @ (lam * dq) + arm.coriolis_matrix(q, dq) @ (lam * q)
        tau = g.K * (r_peer - dq - lam * q) - model - g.B_r * dq  # (32)
        return tau, {"q": q, "dq": dq}


class RSync(Law):
    name = "r-sync"
    proposition = "Remark 9"
    summary = "model-based synchronisation of r = q̇ + λq (32): position tracking, uses M and C"
    GainsT = RSyncGains
    Local = RSyncLocal
    Remote = RSyncRemote
    LOCAL_SENDS = ("q", "dq")
    REMOTE_SENDS = ("q", "dq")
    INFO = LawInfo(constant_delay=True, variable_delay=False, position_tracking=True,
                   extra={"in_table1": False})

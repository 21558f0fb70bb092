"""PD plus damping injection, Prop. 10 (variable delays) / Cor. 11 (constant delays), eq. (29).

``τ_l = K_d[q̇_l − γ_r q̇_r(t − T_r(t))] + K_l ε_l + B_l q̇_l``
``τ_r = −K_d[q̇_r − γ_l q̇_l(t − T_l(t))] − K_r ε_r − B_r q̇_r``
with ε from (27) (the newest received position) and γ_i = √(1 − Ṫ_i) from the site's own Ṫ
estimate (Remark 4); ``use_gamma = false`` gives Cor. 11's constant-delay form (γ = 1).
Claims: velocities and position error bounded; in free motion ``q̇_i → 0``, ``e_i → 0``.
V₃ is (28); V₁ and V₂ weigh the remote side by ``β_r = K_l/K_r`` (proof of Prop. 10).

Conditions — what the text prints, what its proof supports, and which apply when:

- Prop. 10 prints ``B_r ≥ B_l``, ``K_r ≥ K_l``, ``4 B_l B_r > (T̄_l² + T̄_r²) K_l K_r``, any K_d.
  Cor. 11 (constant delay) prints only the last, without the orderings.
- Re-derived (V of the proof, β_r = K_l/K_r, Young with weight 1 on the K_d cross terms as the
  proof does): the K_d terms leave ``(K_d/2)(β_r − 1)|q̇_l|² + (K_d/2)(1 − β_r)|q̇_r|²`` in V̇ (they
  cancel only when K_l = K_r), so on V's scale
  ``λ_l = B_l + (K_d/2)(1 − β_r) − (K_l/2)(α_l + T̄_l²/α_r)`` and
  ``λ_r = β_r B_r − (K_d/2)(1 − β_r) − (K_l/2)(α_r + T̄_r²/α_l)``. The OCR's λ_r has the K_d term
  with the other sign (both λ's would then gain from K_d, which is where "any K_d" and the
  orderings come from); the derivation gives a gain on one side and an equal loss on the other
  (their sum is zero for any Young weights only at β_r = 1, and ≥ 0 otherwise). Positive α's exist
  exactly when ``(2B_l + K_dδ)(2B_r − K_dδK_r/K_l) > (T̄_l + T̄_r)² K_l K_r``, δ = 1 − K_l/K_r, both
  factors > 0 (``base.proof_condition``). With K_l = K_r (the defaults) this is
  ``4 B_l B_r > (T̄_l + T̄_r)² K_l K_r`` for any K_d; with K_l ≠ K_r a large K_d breaks it.
  The orderings B_r ≥ B_l, K_r ≥ K_l play no part in it.
- **Choice made here:** under a variable delay bound, Prop. 10's printed conditions (orderings
  included, basis "printed") beside the derived one (basis "proof"); under a constant delay,
  Cor. 11's printed condition (no orderings) beside the same derived one (γ = 1: the same
  proof). A variable delay with ``use_gamma = false`` is neither: it gets a failing channel
  assumption (no gain can fix it). Verdicts rest on the "proof" conditions only.

Sampling: the delayed position and velocity are those of the newest received packet (held), so
T̄ is the age that sample reaches (including the hold through a loss burst).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teleopnet.laws.base import (
    Condition,
    CouplingState,
    DelayBounds,
    Dissipation,
    Gains,
    Half,
    Law,
    LawInfo,
    Measurement,
    PeerView,
    damping_condition,
    delay_dissipation,
    proof_condition,
)
from teleopnet.packet import Vec


@dataclass(frozen=True, slots=True)
class PDdGains(Gains):
    K_l: float = 10.0  #: local position-error stiffness, N·m/rad
    K_r: float = 10.0  #: remote position-error stiffness, N·m/rad
    K_d: float = 1.0  #: velocity-error gain, N·m·s/rad
    B_l: float = 2.0  #: local damping injection, N·m·s/rad
    B_r: float = 2.0  #: remote damping injection, N·m·s/rad
    use_gamma: bool = True  #: scale the received velocity by γ (29); false: Cor. 11


class PDdLocal(Half):
    side = "local"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        v = peer.values
        tau = g.K_d * (meas.dq - gamma * v["dq"]) + g.K_l * (meas.q - v["q"]) + g.B_l * meas.dq
        return tau, {"q": meas.q, "dq": meas.dq}  # (29)


class PDdRemote(Half):
    side = "remote"

    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        g = self.gains
        gamma = peer.gamma if g.use_gamma else 1.0
        v = peer.values
        tau = -g.K_d * (meas.dq - gamma * v["dq"]) - g.K_r * (meas.q - v["q"]) - g.B_r * meas.dq
        return tau, {"q": meas.q, "dq": meas.dq}  # (29)


class PDd(Law):
    name = "pd+d"
    proposition = "Prop. 10 / Cor. 11"
    summary = "PD plus damping injection: springs and dampers across the delay, γ on velocities"
    GainsT = PDdGains
    Local = PDdLocal
    Remote = PDdRemote
    LOCAL_SENDS = ("q", "dq")
    REMOTE_SENDS = ("q", "dq")
    USES_GAMMA = True
    INFO = LawInfo(constant_delay=True, variable_delay=True, position_tracking=True)

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        g = gains
        T_l, T_r = delays.T_l, delays.T_r
        KK = g.K_l * g.K_r
        if delays.variable:
            conds = [
                proof_condition("Prop.10", "(2B_l + K_dδ)(2B_r − K_dδ·K_r/K_l) > "
                                "(T̄_l + T̄_r)²·K_l·K_r, δ = 1 − K_l/K_r (proof)", g.B_l, g.B_r,
                                g.K_l, g.K_r, T_l, T_r, g.K_d),
                damping_condition("Prop.10-printed", "4·B_l·B_r > (T̄_l² + T̄_r²)·K_l·K_r (printed)",
                                  g.B_l, g.B_r, 4.0, T_l, T_r, KK, basis="printed"),
                Condition("B_r>=B_l-printed", "B_r ≥ B_l (printed; not used by the proof)",
                          g.B_r >= g.B_l, g.B_r, g.B_l, basis="printed"),
                Condition("K_r>=K_l-printed", "K_r ≥ K_l (printed; not used by the proof)",
                          g.K_r >= g.K_l, g.K_r, g.K_l, basis="printed"),
            ]
            if not g.use_gamma:
                conds.append(Condition("gamma", "a variable delay needs the γ of (29) "
                                       "(use_gamma = true)", False, 0.0, 1.0, gain=False))
            return conds
        return [
            proof_condition("Cor.11", "(2B_l + K_dδ)(2B_r − K_dδ·K_r/K_l) > (T_l + T_r)²·K_l·K_r, "
                            "δ = 1 − K_l/K_r (proof)", g.B_l, g.B_r, g.K_l, g.K_r, T_l, T_r, g.K_d),
            damping_condition("Cor.11-printed", "4·B_l·B_r > (T_l² + T_r²)·K_l·K_r (printed)",
                              g.B_l, g.B_r, 4.0, T_l, T_r, KK, basis="printed"),
        ]

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        g = gains
        b = cls.beta_r(g)
        share = 0.5 * g.K_d * (1.0 - b)  # the K_d cross terms, Young with weight 1
        return delay_dissipation(g.B_l + share, b * g.B_r - share, g.K_l, delays.T_l, delays.T_r)

    @classmethod
    def beta_r(cls, gains: Any) -> float:
        return float(gains.K_l / gains.K_r)

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        d = s.q_l - s.q_r
        b_r = cls.beta_r(gains)
        return (0.5 * gains.K_l * float(np.dot(d, d))
                + 0.5 * gains.K_d * (b_r * s.window_l + s.window_r))  # (28)

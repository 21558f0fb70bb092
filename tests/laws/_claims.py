"""What each law's proposition claims in free motion after ``push-release`` (8 s run, the hand
lets go at 2 s, constant delay 0.1 s each way), and the tolerances the tests hold it to.

Velocities → 0: ``final_velocity_norm`` (max over the last second of max(|q̇_l|, |q̇_r|)) below
``VEL_TOL``. Position tracking: ``final_position_error`` (max over the last second of
|q_l − q_r|) below ``POS_TOL``. Lyapunov: ``V(t) − V(0) ≤ LYAP_TOL`` everywhere; where the proof
gives V̇ ≤ 0, V is also non-increasing (``lyapunov_rise_max ≤ LYAP_TOL``).

The four laws of §6 / Remark 9 run on ``push-release-wrong-model`` (the same run, with the
adaptive estimates starting from a model whose masses and inertias are all 30 % too large). Their
V is the proposition's own (``Law.lyapunov``: ``½vᵀMv + ½θ̃ᵀΓ⁻¹θ̃ + V₃``), stated for free motion,
so it is scored from the release on.
"""

from __future__ import annotations

VEL_TOL = 1e-3  # rad/s, after 6 s of free motion
POS_TOL = 1e-3  # rad
LYAP_TOL = 1e-6  # J (sampled-data bookkeeping, exact up to the RK4 error)

#: law -> (tracks position, V̇ ≤ 0 in the proof)
CLAIMS: dict[str, tuple[bool, bool]] = {
    "scattering": (False, True),  # Prop. 4
    "scattering-matched": (False, True),  # Prop. 5
    "scattering-tracking": (True, False),  # Prop. 6 (V(t) − V(0) ≤ −λ‖q̇‖², not V̇ ≤ 0)
    "scattering-symmetric-tracking": (True, False),  # Prop. 7
    "scattering-vtd": (False, True),  # Prop. 8
    "scattering-matched-vtd": (False, True),  # Prop. 8 with Prop. 5
    "scattering-tracking-vtd": (True, False),  # Prop. 9
    "pd+d": (True, False),  # Prop. 10
    "p+d": (True, False),  # Prop. 12
    "output-sync": (False, True),  # Prop. 14 with Remark 8's damping
    "r-sync": (True, False),  # Remark 9 (no V given in the text)
    "adaptive": (True, True),  # Prop. 16: V̇ = −Σ[vᵀKv + ½ėᵀBė] ≤ 0
    "adaptive-r-sync": (True, False),  # Remark 12 (no V given in the text)
    "adaptive-scattering": (True, True),  # Remarks 13–14: V̇ = −K|r_l − r_ls|² − K|r_r − r_rs|²
}

#: the scenario each law's claim runs on (default ``push-release``)
SCENARIO: dict[str, str] = {
    name: "push-release-wrong-model"
    for name in ("r-sync", "adaptive", "adaptive-r-sync", "adaptive-scattering")
}

#: laws whose proposition gives no Lyapunov function (the text states the result only)
NO_V: frozenset[str] = frozenset({"r-sync", "adaptive-r-sync"})

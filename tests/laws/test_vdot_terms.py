"""V̇ term by term for P+d (30) and PD+d (29): the simulated V against the proofs' closed form.

The dissipation inequality (``test_dissipation``) leaves slack (Young's inequality, Lemma 2):
a law that dissipates less than it should, or whose cross terms do not cancel, can still pass it.
This test leaves none. Along a lockstep trajectory (free motion after the hand's release,
constant delays, A2), it rebuilds every increment of V = V₁ + V₂ + V₃ ((3), (5), (28)) from the
logged positions and velocities and the law's *gains* — never from the logged torques — and
compares the sum with the energy monitor's V(t) − V(t₀) (``Trace.dV``, Pinocchio's kinetic
energies), to round-off.

The exact sampled form. Over tick k the torque is held (ZOH) and the arm integrates
``M q̈ + C q̇ + g(q) = u`` with ``u = ∓τ + g(q_k)`` (A2 evaluated at the tick), so with P2
(``Ṁ = C + Cᵀ``) the kinetic energy changes by exactly ``uᵀΔq − ΔP`` (P: the potential energy,
``∂P/∂q = g``): (4)'s ``V̇₁ = −q̇_lᵀτ_l + β_r q̇_rᵀτ_r`` integrated over the tick, plus the
sampling residual of A2, ``ρ = g(q_k)ᵀΔq − ΔP`` (O(dt²), ≈ −5e-7 J over 3 s here). With
Δq_i = q_i(k+1) − q_i(k), delayed samples ``q_r^d = q_r(k − D_r)`` (the packet the local applies,
D = the delay in ticks), β_r = K_l/K_r (proofs of Props. 10, 12) and V₂ constant (free motion):

- damping (continuous ``−B_l|q̇_l|² − β_rB_r|q̇_r|²``): ``−B_l q̇_lᵀΔq_l − β_rB_r q̇_rᵀΔq_r``;
- delayed-position cross terms, the springs' part of V̇₁ plus V₃'s ``½K_l|q_l − q_r|²``
  (continuous ``−K_l q̇_lᵀ∫_{−T_r}^0 q̇_r − K_l q̇_rᵀ∫_{−T_l}^0 q̇_l``, what Lemma 2 bounds):
  ``K_l(q_r^d − q_r)ᵀΔq_l + K_l(q_l^d − q_l)ᵀΔq_r + ½K_l|Δq_l − Δq_r|²`` (the last: sampling);
- PD+d's K_d terms with the windows of (28) as the energy monitor sums them
  (``W_i = dt Σ |q̇_i|²`` over the D_i samples in flight), continuous
  ``−½K_d|q̇_l − q̇_r^d|² − ½K_d|q̇_r − q̇_l^d|²`` at β_r = 1:
  ``−K_d(q̇_l − q̇_r^d)ᵀΔq_l − β_rK_d(q̇_r − q̇_l^d)ᵀΔq_r
  + ½K_d dt[β_r(|q̇_l|² − |q̇_l^d|²) + |q̇_r|² − |q̇_r^d|²]`` (γ = 1: on a constant delay the
  sites' γ estimate is exactly 1; any other γ would show here);
- the A2 residuals ``ρ_l + β_r ρ_r``.

Tolerance :data:`TOL` = 1e-10 J on the running sum over 3 s: the sampled identity is exact for
the ZOH dynamics, so what is left is RK4's local error at dt = 1 ms (O(dt⁵) per tick: ~1e-16 J
at these speeds; ``Arm.step`` measures 2.5e-8 relative energy error over 10 s of an undamped
swing) and the round-off of V's evaluations (|V| < 1 J, 2e-16 relative): measured 2–3e-15 J.
The law's terms each move V by 1e-4–2e-3 J here (the sampling terms 1e-6–1e-5 J), 6 orders
above it. The mutations the issue names each fail it:
P+d's remote damping × 0.7 leaves 0.3·β_rB_r Σq̇_rᵀΔq_r, PD+d's remote K_d sign flipped
2β_rK_d Σ(q̇_r − q̇_l^d)ᵀΔq_r.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from netem.channel import DirectionSpec
from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.laws import get_law
from teleopnet.scenario import Scenario, load_scenario

TOL = 1e-10  # J, see module
D_L2R, D_R2L = 0.1, 0.15  # s: unequal, so T_l and T_r are not confused

#: unequal stiffnesses (β_r = 2/3 ≠ 1) and dampings, inside the proofs' conditions
CASES = [
    ("p+d", {"K_l": 10.0, "K_r": 15.0, "B_l": 3.0, "B_r": 3.5}),
    ("pd+d", {"K_l": 10.0, "K_r": 15.0, "B_l": 3.0, "B_r": 3.5, "K_d": 1.0}),
]


def _scenario(law: str, gains: dict[str, float]) -> Scenario:
    sc = load_scenario("push-release")

    def const(d: float) -> DirectionSpec:
        return DirectionSpec.from_spec({"delay": {"model": "constant", "delay_s": d}}, "test")

    table = dict(sc.gains)
    table[law] = {**table.get(law, {}), **gains}
    return sc.with_overrides(local_to_remote=const(D_L2R), remote_to_local=const(D_R2L),
                             gains=table, duration_s=5.0)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def vdot_terms(sc: Scenario, law_name: str, tr: Any) -> dict[str, np.ndarray]:
    """Per tick k of the free motion: V(k+1) − V(k) by the closed form, term by term (module)."""
    law = get_law(law_name)
    g = lockstep.make_gains(law, sc)
    b = law.beta_r(g)
    dt = sc.dt_s
    # a packet sent at tick j is applied from the first tick at or after j·dt + d (lockstep)
    D_l = math.ceil((D_L2R - lockstep.RELEASE_EPS_S) / dt - 1e-9)
    D_r = math.ceil((D_R2L - lockstep.RELEASE_EPS_S) / dt - 1e-9)
    k0 = round(sc.human.release_s / dt)  # the first tick without the hand
    ks = np.arange(k0, len(tr.t) - 1)
    ql, qr, vl, vr = tr.q_l, tr.q_r, tr.dq_l, tr.dq_r
    dql, dqr = ql[ks + 1] - ql[ks], qr[ks + 1] - qr[ks]
    qrd, qld, vrd, vld = qr[ks - D_r], ql[ks - D_l], vr[ks - D_r], vl[ks - D_l]
    arm_l, arm_r = Arm.load(sc.arm_local), Arm.load(sc.arm_remote)

    def rho(arm: Arm, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        P = np.array([arm.potential_energy(x) for x in q[k0:]])
        grav = np.array([arm.gravity(x) for x in q[ks]])
        return _dot(grav, dq) - np.diff(P)

    Kd = float(getattr(g, "K_d", 0.0))
    terms = {
        "damping_l": -g.B_l * _dot(vl[ks], dql),
        "damping_r": -b * g.B_r * _dot(vr[ks], dqr),
        "cross_l": g.K_l * _dot(qrd - qr[ks], dql),
        "cross_r": g.K_l * _dot(qld - ql[ks], dqr),
        "spring_sampling": 0.5 * g.K_l * _dot(dql - dqr, dql - dqr),
        "K_d_l": -Kd * _dot(vl[ks] - vrd, dql),
        "K_d_r": -b * Kd * _dot(vr[ks] - vld, dqr),
        "K_d_windows": 0.5 * Kd * dt * (b * (_dot(vl[ks], vl[ks]) - _dot(vld, vld))
                                        + _dot(vr[ks], vr[ks]) - _dot(vrd, vrd)),
        "A2_sampling": rho(arm_l, ql, dql) + b * rho(arm_r, qr, dqr),
    }
    terms["k0"] = np.array([k0])
    return terms


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def run(request: pytest.FixtureRequest) -> tuple[str, Scenario, Any, dict[str, np.ndarray]]:
    name, gains = request.param
    sc = _scenario(name, gains)
    tr = lockstep.run(sc, name).trace
    return name, sc, tr, vdot_terms(sc, name, tr)


def test_simulated_v_follows_the_closed_form_to_round_off(
        run: tuple[str, Scenario, Any, dict[str, np.ndarray]]) -> None:
    name, _, tr, terms = run
    k0 = int(terms["k0"][0])
    dv = sum(v for k, v in terms.items() if k != "k0")
    pred = np.concatenate(([0.0], np.cumsum(dv)))  # V(k0 + i) − V(k0)
    ev = np.flatnonzero(~np.isnan(tr.dV))  # dV after tick k is V at state k + 1
    ev = ev[(ev + 1 >= k0) & (ev + 1 < len(tr.t))]
    sim = tr.dV[ev] - tr.dV[ev[0]]
    want = pred[ev + 1 - k0] - pred[ev[0] + 1 - k0]
    err = float(np.abs(sim - want).max())
    assert err < TOL, f"{name}: simulated V departs from the closed-form V̇ by {err:.3g} J"


def test_every_term_is_far_above_the_tolerance(
        run: tuple[str, Scenario, Any, dict[str, np.ndarray]]) -> None:
    """The check bites: each of the law's terms moves V by orders more than TOL."""
    name, _, _, terms = run
    names = ["damping_l", "damping_r", "cross_l", "cross_r"] + (
        ["K_d_l", "K_d_r", "K_d_windows"] if name == "pd+d" else [])
    for t in names:
        assert np.abs(np.cumsum(terms[t])).max() > 1e4 * TOL, (name, t)

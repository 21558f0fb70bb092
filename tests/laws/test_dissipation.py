"""The dissipation inequality each proof ends with, on real runs, in the free motion after the
release (``lockstep.dissipation_metrics``):

``V(t) − V(t₀) ≤ −λ_l‖q̇_l‖²_{[t₀,t]} − λ_r‖q̇_r‖²_{[t₀,t]} + (Lemma 2's reach back one delay)``

with the λ's of the proof for the law's gains and the α's that maximise min(λ_l, λ_r).
``V(t) ≤ V(0)`` alone cannot fail for the delay-coupled laws (V₂ holds the hand's work, which
only lowers V) nor for the wave laws without position terms (E(t) is the integral of the same
port powers): this one can. Where the gains leave the proof's condition, no α gives positive
λ's, and the run shows it: the inequality with any positive rate fails.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from netem.channel import DirectionSpec
from teleopnet import lockstep
from teleopnet.laws import get_law
from teleopnet.laws.base import Dissipation, supported
from teleopnet.scenario import Scenario, load_scenario

#: J. The wave laws' V̇ = −B|q̇|² holds to the sampling error of a held torque (measured up to
#: 8e-6 J for Prop. 4, whose port power uses q̇(t_k) while the arm moves over the tick)
DISS_TOL = 2e-5

DELAY_COUPLED = ["p+d", "pd+d", "scattering-tracking", "scattering-symmetric-tracking",
                 "scattering-tracking-vtd"]
DAMPED = ["scattering", "scattering-matched", "scattering-vtd", "scattering-matched-vtd",
          "output-sync"]


def test_every_law_with_a_dissipation_is_tested() -> None:
    from teleopnet.laws import REGISTRY

    sc = load_scenario("push-release")
    with_d = {n for n, law in REGISTRY.items()
              if law.dissipation(lockstep.make_gains(law, sc), lockstep.delay_bounds(sc))}
    assert with_d == set(DELAY_COUPLED) | set(DAMPED)


CASES = [(n, "push-release") for n in DELAY_COUPLED + DAMPED] + [
    (n, "push-release-vtd") for n in DELAY_COUPLED + DAMPED if get_law(n).INFO.variable_delay]


@pytest.mark.parametrize(("name", "scenario"), CASES)
def test_proof_dissipation_holds(sim: Callable[..., Any], name: str, scenario: str) -> None:
    m = sim(name, scenario).metrics
    rates = m["dissipation_rates"]
    assert rates["feasible"], rates  # the default gains meet the proof's hypothesis
    assert m["dissipation_excess_max"] <= DISS_TOL, (m["dissipation_excess_max"], rates)


def _long_delay(law: str, delay_s: float, **gains: float) -> Scenario:
    sc = load_scenario("push-release")
    d = DirectionSpec.from_spec({"delay": {"model": "constant", "delay_s": delay_s}}, "test")
    table = dict(sc.gains)
    table[law] = {**table.get(law, {}), **gains}
    return sc.with_overrides(local_to_remote=d, remote_to_local=d, gains=table, duration_s=8.0)


#: one case per family, 0.2 s each way: gains outside the proof's condition (measured: the arms
#: still move at 0.42, 35 and 2.1 rad/s after 6 s of free motion)
OUTSIDE = [
    ("p+d", {"B_l": 1.3, "B_r": 1.3}),
    ("pd+d", {"B_l": 0.5, "B_r": 0.5, "K_d": 0.2}),
    ("scattering-tracking", {"B_l": 0.5, "B_r": 0.5}),
]


@pytest.mark.parametrize(("name", "gains"), OUTSIDE)
def test_dissipation_fails_outside_the_condition(name: str, gains: dict[str, float]) -> None:
    """The test bites: outside the supported condition the proof's λ's are negative for every
    α, and the inequality with a small positive rate (λ = 0.01 N·m·s/rad each side) fails."""
    sc = _long_delay(name, 0.2, **gains)
    law = get_law(name)
    g = lockstep.make_gains(law, sc)
    bounds = lockstep.delay_bounds(sc)
    assert not all(c.holds for c in supported(law.conditions(g, bounds)))
    d = law.dissipation(g, bounds)
    assert d is not None and not d.feasible
    res = lockstep.run(sc, name)
    k_free = round(sc.human.release_s / sc.dt_s)
    eps = lockstep.dissipation_metrics(Dissipation(0.01, 0.01), bounds, res.trace, sc.dt_s,
                                       k_free)
    assert eps["dissipation_excess_max"] > 10 * DISS_TOL, eps
    # the proof's own (negative) rates still bound it: Lemma 2 holds for any α
    assert res.metrics["dissipation_excess_max"] <= DISS_TOL


def test_inside_the_condition_the_same_delay_dissipates() -> None:
    """The same 0.2 s delay with B = 2.5 (the proof's condition needs B > 2.01): positive λ's
    exist and the inequality holds with them."""
    sc = _long_delay("p+d", 0.2, B_l=2.5, B_r=2.5)
    res = lockstep.run(sc, "p+d")
    assert res.metrics["dissipation_rates"]["feasible"]
    assert res.metrics["dissipation_excess_max"] <= DISS_TOL

"""Study 4, the arm's inertia: the scaled arm ``NAME*S``, PD+d's difference mode, the study's
declaration, and (slow) the runs that show the printed condition admitting a diverging run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleopnet.arm import Arm
from teleopnet.errors import ArmError
from teleopnet.sweep.difference_mode import critical_damping, rightmost_root
from teleopnet.sweep.lines import eigen_inertias
from teleopnet.sweep.plan import build_plan
from teleopnet.sweep.runner import run_point
from teleopnet.sweep.studies import STUDIES

K = 10.0


def test_a_scaled_arm_has_its_mass_matrix_and_gravity_times_the_scale() -> None:
    base, heavy = Arm.load("planar2"), Arm.load("planar2*10")
    assert heavy.name == "planar2*10" and heavy.nq == base.nq
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(heavy.mass_matrix(q), 10 * base.mass_matrix(q), rtol=1e-12)
        np.testing.assert_allclose(heavy.coriolis_matrix(q, v), 10 * base.coriolis_matrix(q, v),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(heavy.gravity(q), 10 * base.gravity(q), rtol=1e-12)
    np.testing.assert_array_equal(heavy.effort_limit, base.effort_limit)
    s6 = Arm.load("sample6*0.5")
    np.testing.assert_allclose(s6.mass_matrix(np.zeros(6)),
                               0.5 * Arm.load("sample6").mass_matrix(np.zeros(6)), rtol=1e-12)


@pytest.mark.parametrize("spec", ["planar2*0", "planar2*-2", "planar2*x", "planar2*nan"])
def test_a_bad_scale_is_a_one_line_arm_error(spec: str) -> None:
    with pytest.raises(ArmError, match=r"inertia scale after '\*' must be a number > 0") as e:
        Arm.load(spec)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(("m", "T"), [(0.32, 0.2), (0.32, 0.3), (3.2, 0.25), (16.6, 0.3),
                                      (1.0, 0.45)])
def test_pdd_difference_mode_boundary_matches_its_roots(m: float, T: float) -> None:
    """B* with K_d (PD+d) from the crossing frequencies against the rightmost root (Padé +
    Newton on f(s) = m s² + B s + (K + K_d s)(1 + e^{−sT})): unstable just below, stable just
    above; and ≈ K·T − 2K_d on a heavy arm (the K_d term's low-frequency damping)."""
    b = critical_damping(m, K, T, K_d=1.0)
    assert b > 0.05
    assert rightmost_root(m, 0.97 * b, K, T, K_d=1.0).real > 0
    assert rightmost_root(m, 1.03 * b, K, T, K_d=1.0).real < 0
    if m > 10:
        assert b == pytest.approx(K * T - 2.0, abs=0.05)


def test_pdd_on_a_heavy_arm_at_a_short_delay_is_stable_at_every_damping() -> None:
    assert critical_damping(16.6, K, 0.1, K_d=1.0) < 0
    assert rightmost_root(16.6, 0.0, K, 0.1, K_d=1.0).real < 0
    assert critical_damping(16.6, K, 0.1) == pytest.approx(K * 0.1, rel=0.01)  # P+d: ≈ K·T


def test_the_study_sweeps_light_and_heavy_arms_long_enough_for_their_slowest_mode() -> None:
    st = STUDIES["inertia"]
    assert set(st.controllers) == {"p+d", "pd+d"}
    plan = build_plan(st.scenario, list(st.controllers), list(st.grids),
                      duration_s=st.duration_s)
    arms = next(a for a in plan.axes if a.name == "arm").values
    assert set(arms) == {"planar2", "planar2*10", "planar2*50", "sample6"}
    m = {a: max(eigen_inertias(a, plan.scenario.q_local)) for a in arms}
    assert m["planar2*50"] == pytest.approx(50 * m["planar2"]) and m["sample6"] > 15
    # the slowest oscillation at the boundary (ω* of K(1 + cos ωT) = mω² at the largest T):
    # 8 of its periods after the release (the outcome's run-length rule)
    T = max(next(a for a in plan.axes if a.name == "delay_s").values) + plan.scenario.dt_s
    w = math.sqrt(2 * K / m["sample6"])
    for _ in range(50):
        w = math.sqrt(K * (1 + math.cos(w * T)) / m["sample6"])
    assert st.duration_s - plan.scenario.human.release_s >= 7.9 * 2 * math.pi / w


@pytest.mark.slow
def test_printed_condition_admits_a_diverging_run_on_sample6_not_the_proofs() -> None:
    """The audit's case: P+d on sample6, K = 10, T = 0.2 s, 48 s. B = 1.5 satisfies the printed
    4B² > 2T̄²K² (9 > 8.08) and not the proof's (9 < 16.2) and diverges; B = 2.4 (both hold)
    does not."""
    def one(b: float) -> dict[str, object]:
        plan = build_plan("push-release", ["p+d"], [f"B={b}", "delay_s=0.2"],
                          duration_s=48.0, arm="sample6")
        return run_point(plan.scenario, plan.jobs[0])

    bad, good = one(1.5), one(2.4)
    assert bad["printed.holds"] and not bad["supported.holds"]
    assert bad["outcome"] == "diverged" and not bad["growth.short"]
    assert good["supported.holds"] and good["outcome"] in ("decaying", "converged")

"""The Slotine–Li regressor: Y(q, x, y, a) θ = M(q) a + C(q, x) y + g(q) for any θ."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.arm import Arm
from teleopnet.errors import ArmError

ARMS = {"planar2": Arm.load("planar2"), "sample6": Arm.load("sample6")}
FAST = settings(max_examples=40, deadline=None, derandomize=True)


def vec(n: int, bound: float) -> st.SearchStrategy[np.ndarray]:
    return st.lists(
        st.floats(-bound, bound, allow_nan=False, allow_infinity=False), min_size=n, max_size=n
    ).map(np.array)


def perturbed_theta(arm: Arm, mass_k: list[float], inertia_k: list[float]) -> np.ndarray:
    """Dynamic parameters with each body's mass scaled by mass_k[i] and its inertia about the
    centre of mass by inertia_k[i] (the centre of mass stays put): still physically valid."""
    parts = []
    for i in range(arm.nq):
        body = arm.model.inertias[i + 1]
        new = pin.Inertia(body.mass * mass_k[i], body.lever, body.inertia * inertia_k[i])
        parts.append(new.toDynamicParameters())
    return np.concatenate(parts)


@st.composite
def case(draw: st.DrawFn) -> tuple[Arm, np.ndarray, list[np.ndarray]]:
    arm = ARMS[draw(st.sampled_from(sorted(ARMS)))]
    n = arm.nq
    factors = st.lists(st.floats(0.5, 2.0), min_size=n, max_size=n)
    theta = perturbed_theta(arm, draw(factors), draw(factors))
    q = draw(vec(n, math.pi))
    x, y, a = draw(vec(n, 5.0)), draw(vec(n, 5.0)), draw(vec(n, 10.0))
    return arm, theta, [q, x, y, a]


@FAST
@given(case())
def test_regressor_times_theta_is_the_dynamics(c: tuple[Arm, np.ndarray, list[np.ndarray]]) -> None:
    arm, theta, (q, x, y, a) = c
    other = arm.with_parameters(theta)
    np.testing.assert_allclose(other.dynamic_parameters(), theta, rtol=1e-12, atol=1e-15)
    Y = arm.regressor(q, x, x, y, a)
    assert Y.shape == (arm.nq, 10 * arm.nq)
    # Y does not depend on the parameters
    np.testing.assert_allclose(other.regressor(q, x, x, y, a), Y, atol=1e-9)
    Ma = other.mass_matrix(q) @ a
    Cy = other.coriolis_matrix(q, x) @ y
    g = other.gravity(q)
    scale = 1.0 + float(np.abs(Ma).max() + np.abs(Cy).max() + np.abs(g).max())
    np.testing.assert_allclose(Y @ theta, Ma + Cy + g, rtol=0, atol=1e-10 * scale)
    Y0 = arm.regressor(q, None, x, y, a, with_gravity=False)
    np.testing.assert_allclose(Y0 @ theta, Ma + Cy, rtol=0, atol=1e-10 * scale)
    # the v argument is unused
    np.testing.assert_array_equal(arm.regressor(q, y, x, y, a), Y)


@FAST
@given(case())
def test_regressor_reduces_to_pinocchio_when_x_equals_y(
    c: tuple[Arm, np.ndarray, list[np.ndarray]],
) -> None:
    arm, theta, (q, x, _, a) = c
    ref = pin.computeJointTorqueRegressor(arm.model, arm.data, q, x, a)
    np.testing.assert_allclose(arm.regressor(q, x, x, x, a), ref, atol=1e-9)
    other = arm.with_parameters(theta)
    np.testing.assert_allclose(
        arm.regressor(q, x, x, x, a) @ theta, pin.rnea(other.model, other.data, q, x, a), atol=1e-8
    )


@pytest.mark.parametrize("spec", sorted(ARMS))
def test_dynamic_parameters_roundtrip_and_wrong_model(spec: str) -> None:
    arm = ARMS[spec]
    theta = arm.dynamic_parameters()
    assert theta.shape == (10 * arm.nq,)
    q = np.linspace(-1.0, 1.0, arm.nq)
    same = arm.with_parameters(theta)
    np.testing.assert_allclose(same.mass_matrix(q), arm.mass_matrix(q), atol=1e-14)
    assert same.name == arm.name and same.ee_frame_id == arm.ee_frame_id
    np.testing.assert_array_equal(same.effort_limit, arm.effort_limit)
    # masses (and everything else) 30 % too large: g and M scale by 1.3; the original is untouched
    wrong = arm.with_parameters(1.3 * theta)
    np.testing.assert_allclose(wrong.gravity(q), 1.3 * arm.gravity(q), rtol=1e-12)
    np.testing.assert_allclose(wrong.mass_matrix(q), 1.3 * arm.mass_matrix(q), rtol=1e-12)
    np.testing.assert_array_equal(arm.dynamic_parameters(), theta)
    assert wrong.data is not arm.data and wrong.model is not arm.model


def test_with_parameters_rejects_bad_theta() -> None:
    arm = ARMS["planar2"]
    theta = arm.dynamic_parameters()
    with pytest.raises(ArmError, match=r"theta must have shape \(20,\)"):
        arm.with_parameters(theta[:-1])
    with pytest.raises(ArmError, match="not finite"):
        arm.with_parameters(np.where(np.arange(20) == 3, np.nan, theta))
    bad = theta.copy()
    bad[10] = -0.8
    with pytest.raises(ArmError, match="body 2 mass must be > 0"):
        arm.with_parameters(bad)
    bad = theta.copy()
    bad[6] = -1.0  # I_yy of body 1 about its origin
    with pytest.raises(ArmError, match="not positive semi-definite"):
        arm.with_parameters(bad)


@st.composite
def random_body(draw: st.DrawFn) -> pin.Inertia:
    """A physically valid rigid body: mass, centre of mass and an SPD rotational inertia (about
    the centre of mass) all drawn at random."""
    mass = draw(st.floats(0.05, 5.0))
    lever = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3)))
    A = np.array(draw(st.lists(st.floats(-0.2, 0.2), min_size=9, max_size=9))).reshape(3, 3)
    return pin.Inertia(mass, lever, A @ A.T + 1e-4 * np.eye(3))


@st.composite
def random_model_case(draw: st.DrawFn) -> tuple[Arm, Arm, list[np.ndarray]]:
    arm = ARMS[draw(st.sampled_from(sorted(ARMS)))]
    n = arm.nq
    theta = np.concatenate([draw(random_body()).toDynamicParameters() for _ in range(n)])
    other = arm.with_parameters(theta)
    q = draw(vec(n, math.pi))
    dq, y, a = draw(vec(n, 5.0)), draw(vec(n, 5.0)), draw(vec(n, 10.0))
    return arm, other, [q, dq, y, a]


@FAST
@given(random_model_case())
def test_adaptive_regressor_is_M_a_plus_C_y_minus_g(c: tuple[Arm, Arm, list[np.ndarray]]) -> None:
    """The regressor of (35) the adaptive laws use: ``Y θ = M(q) λa + C(q, q̇) λy − g(q)`` for
    random configurations and random (valid) dynamic parameters, on planar2 and sample6;
    without gravity (A2 schemes) ``Y θ = M λa + C λy``."""
    from teleopnet.laws._adaptive import ParameterEstimate

    arm, other, (q, dq, y, a) = c
    theta = other.dynamic_parameters()
    lam = 1.7
    Ma = other.mass_matrix(q) @ (lam * a)
    Cy = other.coriolis_matrix(q, dq) @ (lam * y)
    g = other.gravity(q)
    scale = 1.0 + float(np.abs(Ma).max() + np.abs(Cy).max() + np.abs(g).max())
    with_g = ParameterEstimate(arm, 1.0, 1.0, lam, 1e-3, with_gravity=True)
    np.testing.assert_allclose(with_g.regressor(q, dq, y, a) @ theta, Ma + Cy - g,
                               rtol=0, atol=1e-10 * scale)
    no_g = ParameterEstimate(arm, 1.0, 1.0, lam, 1e-3, with_gravity=False)
    np.testing.assert_allclose(no_g.regressor(q, dq, y, a) @ theta, Ma + Cy,
                               rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(arm.gravity_regressor(q) @ theta, g, rtol=0, atol=1e-10 * scale)

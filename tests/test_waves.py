"""The scattering transformation (13): invertible, power identity, and §4.3's channel energy."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from teleopnet import waves

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
vec = arrays(np.float64, 3, elements=finite)
impedance = st.floats(1e-2, 1e2)


@given(vec, vec, impedance)
def test_transform_is_invertible(tau: np.ndarray, dq: np.ndarray, b: float) -> None:
    sp, sm = waves.encode(tau, dq, b)
    tau2, dq2 = waves.decode(sp, sm, b)
    np.testing.assert_allclose(tau2, tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(dq2, dq, rtol=1e-9, atol=1e-9)


@given(vec, vec, impedance)
def test_power_identity(tau: np.ndarray, dq: np.ndarray, b: float) -> None:
    """τᵀq̇ = ½(|s⁺|² − |s⁻|²)."""
    sp, sm = waves.encode(tau, dq, b)
    assert math.isclose(waves.wave_power(sp, sm), float(tau @ dq), rel_tol=1e-9, abs_tol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 200), st.integers(1, 200))
def test_channel_energy_identity_constant_delay(seed: int, T_l_ticks: int, T_r_ticks: int) -> None:
    """§4.3: 2∫(q̇_lsᵀτ_ls − q̇_rsᵀτ_rs) = ∫_{t−T_l}^t|s_l⁺|² + ∫_{t−T_r}^t|s_r⁻|² on a constant
    delay (here sampled: the waves in flight are exactly those sent in the last T ticks)."""
    rng = np.random.default_rng(seed)
    N = 600
    s_l_plus = rng.normal(size=(N, 2))
    s_r_minus = rng.normal(size=(N, 2))
    dt = 1e-3
    E = 0.0
    for k in range(N):
        s_l_minus = s_r_minus[k - T_r_ticks] if k >= T_r_ticks else np.zeros(2)  # (9)
        s_r_plus = s_l_plus[k - T_l_ticks] if k >= T_l_ticks else np.zeros(2)
        p_local = waves.wave_power(s_l_plus[k], s_l_minus)  # q̇_lsᵀτ_ls
        p_remote = waves.wave_power(s_r_plus, s_r_minus[k])  # q̇_rsᵀτ_rs
        E += dt * (p_local - p_remote)
    in_flight = dt * (np.sum(s_l_plus[N - T_l_ticks:] ** 2)
                      + np.sum(s_r_minus[N - T_r_ticks:] ** 2))
    assert math.isclose(2 * E, in_flight, rel_tol=1e-9)

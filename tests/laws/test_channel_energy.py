"""The channel energy (25) on real runs of every wave law: E(t) = ∫(q̇_lsᵀτ_ls − q̇_rsᵀτ_rs)
against the right-hand side of (25), the wave energy in flight
``½∫_{t−T_l(t)}^t|s_l⁺|² + ½∫_{t−T_r(t)}^t|s_r⁻|²`` (``Trace.E_flight``: the waves each side sent
that the peer has not applied yet) plus (25)'s last terms, which in sampled form are
``½Σ|s|²(delivered) − ½Σ|γ s|²(applied)``: 0 with γ = 1 on a constant lossless delay, ≥ 0
where γ² ≤ 1 − Ṫ (Prop. 8's point: under a variable delay γ keeps them near 0 and the
constant-delay channel, γ = 1, creates energy)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from teleopnet.laws import REGISTRY

E_TOL = 1e-6  # J

WAVE = [n for n, law in REGISTRY.items() if law.has_channel_energy()]
GAMMA = [n for n in WAVE if REGISTRY[n].USES_GAMMA]
NO_GAMMA = [n for n in WAVE if not REGISTRY[n].USES_GAMMA]


def _beyond_flight(res: Any) -> np.ndarray:
    return np.asarray(res.trace.E - res.trace.E_flight)


def test_the_wave_laws() -> None:
    assert set(NO_GAMMA) == {"scattering", "scattering-matched", "scattering-tracking",
                             "scattering-symmetric-tracking"}
    assert set(GAMMA) == {"scattering-vtd", "scattering-matched-vtd", "scattering-tracking-vtd",
                          "adaptive-scattering"}


@pytest.mark.parametrize("name", NO_GAMMA)
def test_constant_delay_energy_is_the_waves_in_flight(sim: Callable[..., Any],
                                                      name: str) -> None:
    """(25) with Ṫ = 0, γ = 1: E(t) equals the wave energy in flight at every tick (measured
    within 4e-15 J of up to 0.69 J)."""
    res = sim(name)
    assert res.trace.E_flight.max() > 0.05  # the waves carry something
    assert np.abs(_beyond_flight(res)).max() <= 1e-12


@pytest.mark.parametrize("name", GAMMA)
def test_gamma_laws_on_a_constant_delay(sim: Callable[..., Any], name: str) -> None:
    """The γ laws on a constant delay: (25)'s last terms ≥ 0 (the Ṫ estimate's warm-up keeps
    γ < 1 for the first 0.1 s of packets: 0.02–0.14 J of waves absorbed, never created)."""
    res = sim(name, "push-release-wrong-model" if name == "adaptive-scattering"
              else "push-release")
    assert res.trace.E_flight.max() > 0.05
    assert _beyond_flight(res).min() >= -1e-12


@pytest.mark.parametrize("name", GAMMA)
@pytest.mark.parametrize("scenario", ["push-release-vtd", "lossy"])
def test_vtd_schemes_keep_channel_passive(
    sim: Callable[..., Any], name: str, scenario: str
) -> None:
    """With γ² = 1 − Ṫ̂ from the estimate the last terms of (25) stay within 2 % of the largest
    in-flight energy (measured ≥ −1.2 %) and E(t) ≥ 0; zeroed lost waves only absorb."""
    if name == "adaptive-scattering":
        scenario = {"push-release-vtd": "push-release-wrong-model-vtd"}.get(scenario, scenario)
    res = sim(name, scenario, duration=4.0)  # two periods of the delay's sinusoid
    assert res.metrics["channel_energy_min"] >= -E_TOL
    assert _beyond_flight(res).min() >= -0.02 * res.trace.E_flight.max()


@pytest.mark.parametrize("name", NO_GAMMA)
def test_constant_delay_schemes_create_energy_under_variable_delay(
    sim: Callable[..., Any], name: str
) -> None:
    """Without γ, under variable delay, the waves applied exceed those delivered: (25)'s last
    terms reach −25 % to −28 % of the in-flight energy and E(t) < 0 (measured −0.18 J for
    scattering, −0.087 J for scattering-tracking, −0.015 J for the symmetric one)."""
    res = sim(name, "push-release-vtd")
    assert _beyond_flight(res).min() < -0.1 * res.trace.E_flight.max()
    assert res.metrics["channel_energy_min"] < -0.01


def test_channel_energy_is_null_for_non_wave_laws(sim: Callable[..., Any]) -> None:
    for name in ("pd+d", "p+d", "output-sync"):
        assert sim(name).metrics["channel_energy_min"] is None

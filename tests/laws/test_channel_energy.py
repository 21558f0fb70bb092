"""Prop. 8's point: under variable delay the γ-scaled wave channel keeps E(t) ≥ 0 and the
constant-delay channel (γ = 1) creates energy."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

E_TOL = 1e-6  # J


@pytest.mark.parametrize("name", ["scattering-vtd", "scattering-tracking-vtd"])
@pytest.mark.parametrize("scenario", ["push-release-vtd", "lossy"])
def test_vtd_schemes_keep_channel_passive(
    sim: Callable[..., Any], name: str, scenario: str
) -> None:
    assert sim(name, scenario).metrics["channel_energy_min"] >= -E_TOL


@pytest.mark.parametrize("name", ["scattering", "scattering-tracking"])
def test_constant_delay_schemes_create_energy_under_variable_delay(
    sim: Callable[..., Any], name: str
) -> None:
    """Measured: −0.18 J (scattering) and −0.087 J (scattering-tracking) on push-release-vtd."""
    assert sim(name, "push-release-vtd").metrics["channel_energy_min"] < -0.05


@pytest.mark.parametrize("name", ["scattering", "scattering-matched", "scattering-tracking",
                                  "scattering-symmetric-tracking"])
def test_constant_delay_channel_is_passive(sim: Callable[..., Any], name: str) -> None:
    """§4.3: on a constant delay E(t) = ½∫(waves in flight) ≥ 0 (exact up to rounding)."""
    assert sim(name).metrics["channel_energy_min"] >= -1e-12


def test_channel_energy_is_null_for_non_wave_laws(sim: Callable[..., Any]) -> None:
    for name in ("pd+d", "p+d", "output-sync"):
        assert sim(name).metrics["channel_energy_min"] is None

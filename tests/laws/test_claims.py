"""Each law against its proposition's claims on push-release (see ``_claims``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from teleopnet.laws import REGISTRY

from ._claims import CLAIMS, LYAP_TOL, NO_V, POS_TOL, SCENARIO, VEL_TOL


def test_every_registered_law_has_a_claim() -> None:
    assert set(CLAIMS) == set(REGISTRY)


@pytest.mark.parametrize("name", list(CLAIMS))
def test_velocities_converge(sim: Callable[..., Any], name: str) -> None:
    m = sim(name, SCENARIO.get(name, "push-release")).metrics
    assert m["diverged"] is None
    assert m["final_velocity_norm"] < VEL_TOL, m


@pytest.mark.parametrize("name", [n for n, (tracks, _) in CLAIMS.items() if tracks])
def test_position_tracking(sim: Callable[..., Any], name: str) -> None:
    m = sim(name, SCENARIO.get(name, "push-release")).metrics
    assert m["final_position_error"] < POS_TOL, m


@pytest.mark.parametrize("name", [n for n in CLAIMS if n not in NO_V])
def test_lyapunov_never_above_start(sim: Callable[..., Any], name: str) -> None:
    """V(t) − V(0) ≤ tolerance. A bookkeeping check, not the proofs' claim: it holds by
    construction for the wave laws without position terms (V₃ holds E(t), the integral of the
    same port powers) and for the delay-coupled laws whatever their gains (V₂ holds the hand's
    work, which only lowers V). The proofs' dissipation inequality, which can fail, is
    ``test_dissipation``; the channel's passivity, E(t) against (25), ``test_channel_energy``."""
    m = sim(name, SCENARIO.get(name, "push-release")).metrics
    assert m["lyapunov_increase_max"] is not None
    assert m["lyapunov_increase_max"] <= LYAP_TOL


@pytest.mark.parametrize("name", [n for n, (_, mono) in CLAIMS.items() if mono])
def test_lyapunov_non_increasing_where_vdot_le_0(sim: Callable[..., Any], name: str) -> None:
    m = sim(name, SCENARIO.get(name, "push-release")).metrics
    assert m["lyapunov_rise_max"] <= LYAP_TOL


def test_output_sync_drifts_without_position_coupling(sim: Callable[..., Any]) -> None:
    """Prop. 14 synchronises velocities only: the arms come to rest apart (the recorded drift)."""
    m = sim("output-sync").metrics
    assert m["final_velocity_norm"] < VEL_TOL
    assert m["final_position_error"] > 0.05  # measured 0.146 rad


def test_classical_scattering_drifts_under_variable_delay(sim: Callable[..., Any]) -> None:
    """Remark 1: the wave schemes without position terms cannot ensure tracking; under variable
    delay the drift is large (measured 0.076 rad with γ, 0.135 rad without)."""
    for name in ("scattering", "scattering-vtd"):
        m = sim(name, "push-release-vtd").metrics
        assert m["final_velocity_norm"] < VEL_TOL
        assert m["final_position_error"] > 0.02, (name, m["final_position_error"])


@pytest.mark.parametrize("name", ["pd+d", "scattering-tracking-vtd", "p+d"])
def test_position_tracking_under_variable_delay(sim: Callable[..., Any], name: str) -> None:
    """Props. 9, 10, 12 hold for variable delays (the ε of (27) use the newest position)."""
    m = sim(name, "push-release-vtd").metrics
    assert m["final_velocity_norm"] < VEL_TOL
    assert m["final_position_error"] < POS_TOL

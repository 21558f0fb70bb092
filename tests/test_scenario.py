"""Scenarios: every shipped one runs, runs are deterministic, bad values get one-line errors."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet import lockstep
from teleopnet.errors import ConfigError, ScenarioError
from teleopnet.laws import REGISTRY, get_law
from teleopnet.laws.base import supported
from teleopnet.scenario import load_scenario, parse_scenario, shipped_names

SHIPPED = ["contact", "lossy", "push-release", "push-release-vtd"]


def test_the_required_scenarios_ship() -> None:
    assert set(SHIPPED) <= set(shipped_names())


@pytest.mark.parametrize("name", shipped_names())
def test_every_shipped_scenario_runs_with_its_controller(
    sim: Callable[..., Any], name: str
) -> None:
    sc = load_scenario(name)
    m = sim(sc.controller, name).metrics
    assert m["diverged"] is None and m["final_velocity_norm"] < 1e-2


@pytest.mark.parametrize("name", shipped_names())
@pytest.mark.parametrize("controller", list(REGISTRY))
def test_default_gains_satisfy_every_condition(name: str, controller: str) -> None:
    """Printed and proof-supported alike, for the delay bound with the loss hold included; where
    the tutorial prints a condition its proof does not support, the supported one is there."""
    sc = load_scenario(name)
    law = get_law(controller)
    conds = [c for c in law.conditions(lockstep.make_gains(law, sc), lockstep.delay_bounds(sc))
             if c.gain]  # not §6's constant-delay assumption: no gain can meet that
    assert all(c.holds for c in conds), [(c.text, c.margin) for c in conds if not c.holds]
    if any(c.basis == "printed" for c in conds):
        assert any(c.basis == "proof" for c in supported(conds))


def test_same_seed_same_result() -> None:
    sc = load_scenario("lossy").with_overrides(duration_s=2.0)
    a = lockstep.run(sc, "scattering-tracking-vtd")
    b = lockstep.run(sc, "scattering-tracking-vtd")
    assert (a.trace.q_r == b.trace.q_r).all() and (a.trace.E == b.trace.E).all()
    c = lockstep.run(sc.with_overrides(seed=2), "scattering-tracking-vtd")
    assert not (a.trace.q_r == c.trace.q_r).all()


def test_contact_scenario_pushes_into_the_wall(sim: Callable[..., Any]) -> None:
    res = sim("pd+d", "contact")
    held = res.trace.t < 4.0
    q0 = res.trace.q_r[held, 0]
    assert q0.max() > 0.5  # reached the wall at 0.5 rad
    assert q0.max() < 0.52  # and the stiff wall held it (2000 N·m/rad)
    assert res.metrics["channel_energy_min"] is None and res.metrics["diverged"] is None


BAD = [
    ("duration_s = -1", "duration_s = -1.0: must be in (0, 3600] seconds"),
    ("seed = 1.5", "seed = 1.5: must be an integer"),
    ("rate_hz = 'fast'", "rate_hz = 'fast': must be a number"),
    ("colour = 'red'", "unknown key 'colour'"),
    ("[human]\nprofile = 'shove'", "human.profile = 'shove'"),
    ("[human]\nstiffness_Nm_rad = -3", "human.stiffness_Nm_rad = -3.0"),
    ("[environment]\nkind = 'lava'", "environment.kind = 'lava'"),
    ("[channel.local_to_remote]\ndelay = { model = 'constant', delay_s = -0.1 }",
     "channel.local_to_remote.delay.delay_s"),
    ("[channel.sideways]\ndelay = {}", "channel: unknown key 'sideways'"),
    ("[initial]\nq_local = ['a']", "initial.q_local"),
    ("[site]\nwave_loss = 'maybe'", "site.wave_loss = 'maybe'"),
    ("[site.delay_rate]\nwindow_s = 0", "window_s"),
    ("this is not toml", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_values_get_one_line_errors(text: str, message: str) -> None:
    with pytest.raises(ScenarioError) as e:
        parse_scenario(text, source="t.toml")
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_bad_gain_names_and_values() -> None:
    sc = parse_scenario('[gains."p+d"]\nB_l = -1\n')
    with pytest.raises(ConfigError, match=r"gains\.p\+d: gain B_l = -1.0: must be"):
        lockstep.run(sc, "p+d")
    sc = parse_scenario('[gains."p+d"]\nbeta = 1\n')
    with pytest.raises(ConfigError, match="unknown gain 'beta'; this law takes B_l, B_r, K_l, K_r"):
        lockstep.run(sc, "p+d")


def test_unknown_names_and_missing_files() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'; choose one of: contact"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("missing/dir/x.toml")


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["duration_s", "seed", "rate_hz", "human", "channel",
                                        "environment", "initial", "site", "arms", "gains"]),
                       st.one_of(st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=5),
                                 st.dictionaries(st.text(max_size=8), st.integers(-3, 3),
                                                 max_size=3)),
                       max_size=4))
def test_garbage_only_raises_scenario_errors(doc: dict[str, Any]) -> None:
    import tomli_w

    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return
    try:
        parse_scenario(text)
    except ScenarioError as e:
        assert "\n" not in str(e)

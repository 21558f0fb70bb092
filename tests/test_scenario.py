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
    ("duration_s = -1", "t.toml: duration_s = -1: must be in (0, 3600] (s, simulated)"),
    ("duration_s = nan", "t.toml: duration_s = nan: must be a finite number in (0, 3600]"),
    ("seed = 1.5", "t.toml: seed = 1.5: must be an integer, got float"),
    ("rate_hz = 'fast'", 't.toml: rate_hz = "fast": must be a number, got str (Hz)'),
    ("rate_hz = 5", "t.toml: rate_hz = 5: must be in [10, 20000] (Hz)"),
    ("colour = 'red'", 't.toml: colour = "red": unknown key; allowed: arms, channel, '),
    ("[human]\nprofile = 'shove'", 't.toml: human.profile = "shove": must be one of: '),
    ("[human]\nstiffness_Nm_rad = -3",
     "t.toml: human.stiffness_Nm_rad = -3: must be >= 0 (N·m/rad)"),
    ("[human]\nstart_s = 2\nrelease_s = 1",
     "t.toml: human.release_s = 1: must be later than start_s = 2 (s)"),
    ("[human]\nstart_s = 2\nrelease_s = 2",
     "t.toml: human.release_s = 2: must be later than start_s = 2 (s)"),
    ("[human]\nrelease_s = nan", "t.toml: human.release_s = nan: must be later than start_s = 0"),
    ("[human]\noffset_rad = [0.1, inf]",
     "t.toml: human.offset_rad[1] = inf: must be a finite number"),
    ("[environment]\nkind = 'lava'",
     't.toml: environment.kind = "lava": must be one of: free, joint-wall, plane'),
    ("[environment]\nstiffness = -1",
     "t.toml: environment.stiffness = -1: must be >= 0 (N·m/rad on a joint-wall, N/m on a plane)"),
    ("[environment]\ndamping = nan", "t.toml: environment.damping = nan: must be a finite number "
     ">= 0 (N·m·s/rad on a joint-wall, N·s/m on a plane)"),
    ("[environment]\njoint = -1", "t.toml: environment.joint = -1: must be >= 0 (joint index, "
     "from 0)"),
    ("[environment]\njoint = 1.5",
     "t.toml: environment.joint = 1.5: must be an integer, got float"),
    ("[environment]\nposition_rad = 'up'",
     't.toml: environment.position_rad = "up": must be a number, got str (rad)'),
    ("[environment]\nside = 'left'",
     't.toml: environment.side = "left": must be one of: lower, upper'),
    ("[environment]\nnormal = [0, 0, 0]",
     "t.toml: environment.normal = [0, 0, 0]: must be non-zero (x, y, z; any length > 0)"),
    ("[environment]\nnormal = [1e200, 0, 0]",
     "t.toml: environment.normal = [1e+200, 0, 0]: must have a length below 1e154"),
    ("[environment]\nnormal = [1, 0]",
     "t.toml: environment.normal = [1, 0]: must have 3 entries (x, y, z; any length > 0)"),
    ("[environment]\npoint_m = [0, 0, inf]",
     "t.toml: environment.point_m[2] = inf: must be a finite number (m)"),
    ("[environment]\nwall = 1", "t.toml: environment.wall = 1: unknown key; allowed: boxes, "
     "damping, joint, kind, normal, point_m, position_rad, side, stiffness"),
    ("[environment]\nboxes = 3", "t.toml: environment.boxes = 3: must be a list, got int"),
    ("[channel.local_to_remote]\ndelay = { model = 'constant', delay_s = -0.1 }",
     "channel.local_to_remote.delay.delay_s"),
    ("[channel.sideways]\ndelay = {}",
     "t.toml: channel.sideways = {'delay': {}}: unknown key; allowed: local_to_remote, "
     "remote_to_local"),
    ("[initial]\nq_local = ['a']", 't.toml: initial.q_local[0] = "a": must be a number, got str'),
    ("[initial]\nq_local = [0.1, 200]",
     "t.toml: initial.q_local[1] = 200: must be in [-100, 100] (rad"),
    ("[arms]\nlocal = 1", "t.toml: arms.local = 1: must be a string, got int"),
    ('[gains]\n"p+d" = 3', 't.toml: gains."p+d" = 3: must be a table of keys, got int'),
    ("[site]\nwave_loss = 'maybe'", 't.toml: site.wave_loss = "maybe": must be one of: '),
    ("[site]\nwave_hold_s = 0", "t.toml: site.wave_hold_s = 0: must be > 0 (s)"),
    ("[site]\ntdpa = 1", "t.toml: site.tdpa = 1: must be true or false, got int"),
    ("[site.delay_rate]\nwindow_s = 0", "t.toml: site.delay_rate.window_s = 0: must be > 0 (s)"),
    ("[site.delay_rate]\ngamma_min = 0.9\ngamma_max = 0.5",
     "t.toml: site.delay_rate.gamma_max = 0.5: must be >= gamma_min = 0.9"),
    ("[safety]\nwatchdog_timeout_s = -1",
     "t.toml: safety.watchdog_timeout_s = -1: must be >= 0 (s)"),
    ("[safety]\ntorque_limit_Nm = [1, 0]",
     "t.toml: safety.torque_limit_Nm[1] = 0: must be > 0 (N·m)"),
    ("[safety]\nbrakes = true", "t.toml: safety.brakes = true: unknown key; allowed: enabled, "),
    ("[operator]\nmax_force_N = 1000",
     "t.toml: operator.max_force_N = 1000: must be in [0, 200] (N)"),
    ("[operator]\nmax_force_N = 10", "t.toml: [operator] is only used with [human] profile"),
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
    with pytest.raises(ConfigError, match=r"^gains\.p\+d\.B_l = -1: must be > 0 \(N·m·s/rad\)$"):
        lockstep.run(sc, "p+d")
    sc = parse_scenario('[gains."p+d"]\nbeta = 1\n')
    with pytest.raises(ConfigError,
                       match=r"^gains\.p\+d\.beta = 1: unknown key; allowed: B_l, B_r, K_l, K_r$"):
        lockstep.run(sc, "p+d")
    sc = parse_scenario('[gains."r-sync"]\nB_l = -1\n')  # B_l may be 0 here (NONNEGATIVE)
    with pytest.raises(ConfigError, match=r"^gains\.r-sync\.B_l = -1: must be >= 0 \(N·m·s/rad\)$"):
        lockstep.run(sc, "r-sync")
    sc = parse_scenario('[gains."pd+d"]\nuse_gamma = 1\n')
    with pytest.raises(ConfigError, match=r"^gains\.pd\+d\.use_gamma = 1: must be true or false"):
        lockstep.run(sc, "pd+d")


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


def test_an_empty_file_gets_every_default() -> None:
    """The schemas' defaults are the documented ones (a changed default changes every run)."""
    from teleopnet.environment import EnvironmentSpec
    from teleopnet.human import HumanSpec
    from teleopnet.operator.hand import OperatorSpec
    from teleopnet.site import ReceivePolicy

    sc = parse_scenario("", source="dir/empty.toml")
    assert (sc.name, sc.description, sc.duration_s, sc.rate_hz, sc.seed, sc.controller) == \
        ("empty", "", 8.0, 1000.0, 1, "pd+d")
    assert (sc.arm_local, sc.arm_remote, sc.q_local, sc.q_remote, sc.gains) == \
        ("planar2", "planar2", None, None, {})
    assert sc.human == HumanSpec() and sc.human.release_s == float("inf")
    assert sc.policy == ReceivePolicy() and sc.policy.delay_rate.window_s == 0.2
    assert sc.safety is None and sc.operator == OperatorSpec()
    assert sc.environment == EnvironmentSpec() and sc.environment.boxes == ()
    assert (sc.environment.kind, sc.environment.stiffness, sc.environment.damping,
            sc.environment.joint, sc.environment.position_rad, sc.environment.side,
            sc.environment.point_m, sc.environment.normal) == \
        ("free", 2000.0, 20.0, 0, 0.3, "upper", (0.5, 0.0, 0.0), (-1.0, 0.0, 0.0))
    assert sc.wave_loss_source == "default"
    sc = parse_scenario('[arms]\nlocal = "sample6"\n[initial]\nq_local = []\n[safety]\n'
                        '[site]\nwave_loss = "zero"\n')
    assert (sc.arm_remote, sc.q_local, sc.q_remote) == ("sample6", (), None)
    assert parse_scenario('[arms]\nlocal = "sample6"\nremote = "planar2"\n').arm_remote == "planar2"
    assert sc.safety is not None and sc.safety.enabled and sc.wave_loss_source == "scenario"


def test_overrides_and_flags_are_checked_against_the_schema() -> None:
    sc = parse_scenario("")
    with pytest.raises(ConfigError,
                       match=r"^duration_s = 1000000000000\.0: must be in \(0, 3600\] \(s"):
        sc.with_overrides(duration_s=1e12)
    with pytest.raises(ConfigError, match=r"^seed = -1: must be in \[0, "):
        sc.with_overrides(seed=-1)
    with pytest.raises(ConfigError, match=r'^site\.wave_loss = "maybe": must be one of: '):
        sc.with_site_policy(wave_loss="maybe")
    rt = sc.with_site_policy(realtime=True, tdpa=True)
    assert rt.policy.wave_loss == "energy-bounded" and rt.policy.tdpa
    assert rt.wave_loss_source == "real-time default"
    assert sc.with_overrides(duration_s=2).duration_s == 2


def test_the_environment_table_decodes_to_its_spec() -> None:
    """``[environment]`` and ``[[environment.boxes]]`` as typed values (ints become floats, lists
    tuples), equal to the spec built in code (``EnvironmentSpec(...)``, as the scene tests do)."""
    from teleopnet.environment import BoxSpec, EnvironmentSpec

    env = parse_scenario('[environment]\nkind = "plane"\nstiffness = 100\npoint_m = [1, 0, 0]\n'
                         "normal = [0, 0, 2]\n[[environment.boxes]]\nposition_m = [1, 2, 3]\n"
                         "size_m = [0.5, 0.5, 1]\n").environment
    assert env == EnvironmentSpec(kind="plane", stiffness=100.0, point_m=(1.0, 0.0, 0.0),
                                  normal=(0.0, 0.0, 2.0),
                                  boxes=(BoxSpec((1.0, 2.0, 3.0), (0.5, 0.5, 1.0)),))
    assert isinstance(env.stiffness, float) and isinstance(env.boxes[0].size_m[2], float)
    assert load_scenario("contact").environment == EnvironmentSpec(
        kind="joint-wall", joint=0, position_rad=0.5, side="upper")

"""Contact in the MuJoCo plant: the scenario's environment is MuJoCo geometry.

On ``contact`` (a wall on joint 0 at 0.5 rad, upper side) the plant's arm, pushed by effort
commands ``τ = push + g(q)`` (the site's A2) answering each of its states, stops at the wall,
and the ``tau_ext`` its states carry matches the push at rest.

The bound. The equation of motion ``M q̈ + C(q, q̇) q̇ + g(q) = τ − τ_e`` gives
``τ_e − (τ − g(q)) = −M q̈ − C q̇``; at rest it is zero up to the residual motion: with
``|q̇| ≤ V`` and ``|q̈| ≤ A`` (measured over the last ticks), ``|τ_e − (τ − g)| ≤ ‖M‖ A +
‖C‖ V``. The test holds the arm to V = 1e-9 rad/s, A = 1e-6 rad/s² (‖M‖ < 0.2 kg·m²,
‖C‖/|q̇| < 0.1 kg·m² on planar2: a bound under 1e-6 N·m) and allows :data:`FORCE_TOL` =
1e-6 N·m (measured: ~1e-12). At rest the wall holds the arm within :data:`PENETRATION` =
1e-4 rad of 0.5 rad (MuJoCo's soft contact at a time constant τ_c of two periods; measured
2e-6 rad under 5 N·m at 1 kHz, 9e-6 at 500 Hz; the scenario's spring wall of 2000 N·m/rad
would give 2.5e-3 rad). At the impact, a critically damped contact of time constant τ_c stops
an arm arriving at speed v within ``v τ_c / e``; the test allows ``v τ_c`` (the factor e for
MuJoCo's impedance, which softens it: measured 1.1e-3 rad at 1.76 rad/s and 1 kHz, against
3.5e-3). Without the geometry the same push carries the arm far past the wall (the mutation
test below).
"""

from __future__ import annotations

import numpy as np
import pytest

from teleopnet.arm import Arm
from teleopnet.environment import EnvironmentSpec
from teleopnet.errors import ConfigError
from teleopnet.plant.core import PlantCore
from teleopnet.plant.messages import (
    PlantDecoder,
    PlantStateMessage,
    encode_command,
)
from teleopnet.plant.mujoco_arm import MujocoArm
from teleopnet.scenario import load_scenario, parse_scenario

FORCE_TOL = 1e-6  # N·m (module doc)
PENETRATION = 1e-4  # rad (module doc)
PUSH = np.array([5.0, 0.0])  # N·m on joint 0, towards the wall (upper side)


def push_run(env: EnvironmentSpec | None, ticks: int = 3000, dt_s: float = 1e-3,
             push: np.ndarray = PUSH, k_elbow: float = 0.0) -> tuple[list, Arm]:
    """The decoded states of a plant pushed by ``push + g(q) − 2 q̇`` answering each state
    (``k_elbow``: a spring holding joint 1 at its initial 0.4 rad, N·m/rad)."""
    arm = Arm.load("planar2")
    sim = MujocoArm(arm, dt_s, environment=env)
    sim.set_state(np.array([0.3, 0.4]), np.zeros(2))
    core = PlantCore(sim, "s", "remote", 1)
    dec = PlantDecoder(PlantStateMessage, "s", "remote", 2)
    st = dec.decode(core.state())
    out = [st]
    for k in range(ticks):
        q, dq = np.array(st.q), np.array(st.dq)
        tau = push + arm.gravity(q) - 2.0 * dq + np.array([0.0, k_elbow * (0.4 - q[1])])
        st = dec.decode(core.tick([encode_command("s", "remote", 2, k, k * dt_s, st.seq, tau)]))
        out.append(st)
    return out, arm


def at_rest(states: list, dt_s: float = 1e-3) -> None:
    v = np.array([s.dq for s in states[-50:]])
    assert np.abs(v).max() < 1e-9
    assert np.abs(np.diff(v, axis=0)).max() / dt_s < 1e-6


@pytest.mark.parametrize("dt_s", [1e-3, 2e-3])
def test_the_arm_stops_at_the_wall_and_mujoco_reports_the_push(dt_s: float) -> None:
    env = load_scenario("contact").environment
    states, arm = push_run(env, round(3.0 / dt_s), dt_s)
    v_impact = max(s.dq[0] for s in states)
    peak = max(s.q[0] for s in states)
    assert peak <= 0.5 + v_impact * 2 * dt_s  # the impact (module doc)
    assert 0.5 <= states[-1].q[0] <= 0.5 + PENETRATION  # at rest on the wall
    at_rest(states, dt_s)
    last = states[-1]
    pushed = np.array(last.tau) - arm.gravity(np.array(last.q))  # the push the plant applied
    assert np.abs(pushed - PUSH).max() < 1e-6
    assert np.abs(np.array(last.tau_ext) - pushed).max() < FORCE_TOL
    assert all(not any(s.tau_ext) for s in states[:10])  # free space before the wall


def test_without_the_geometry_the_push_passes_the_wall() -> None:
    """The mutation: the plant in free space (no geometry) — the arm goes far past 0.5 rad and
    MuJoCo reports no contact."""
    states, _ = push_run(None, 1500)
    assert max(s.q[0] for s in states) > 0.5 + 0.1
    assert all(not any(s.tau_ext) for s in states)


BOX_SCENE = """
name = "box"
[environment]
kind = "free"
[[environment.boxes]]
position_m = [0.6, 0.0, -0.45]
size_m = [0.4, 0.2, 0.1]
"""


def test_a_declared_box_stops_the_arm_and_its_force_is_the_push() -> None:
    env = parse_scenario(BOX_SCENE).environment
    assert env.boxes is not None and len(env.boxes) == 1
    free, _ = push_run(None, 2000, k_elbow=50.0)
    states, arm = push_run(env, 3000, k_elbow=50.0)
    # the box's top is at z = -0.4: the end effector's sphere (r = 0.02) rests on it
    ee = arm.ee_position(np.array(states[-1].q))
    assert abs(ee[2] - (-0.4 + 0.02)) < 1e-3
    assert max(s.q[0] for s in free) > max(s.q[0] for s in states) + 0.1
    at_rest(states)
    last = states[-1]
    pushed = np.array(last.tau) - arm.gravity(np.array(last.q))
    assert np.abs(np.array(last.tau_ext) - pushed).max() < FORCE_TOL
    assert np.abs(np.array(last.tau_ext)).max() > 1.0


@pytest.mark.parametrize(("box", "words"), [
    ("position_m = [0.6, 0.0]\nsize_m = [0.1, 0.1, 0.1]",
     "environment.boxes[0].position_m = [0.6, 0.0]: must have 3 entries (x, y, z in m)"),
    ("position_m = [0.6, 0.0, 0.0]\nsize_m = [0.1, -0.1, 0.1]",
     "environment.boxes[0].size_m[1] = -0.1: must be > 0 (m)"),
    ("position_m = [0.6, 0.0, 0.0]",
     "environment.boxes[0].size_m: missing; it is required (x, y, z in m)"),
    ("position_m = [0.6, 0.0, 0.0]\nsize_m = [0.1, 0.1, 0.1]\ncolour = 1",
     "environment.boxes[0].colour = 1: unknown key; allowed: position_m, size_m"),
    ("position_m = [0.6, 0.0, nan]\nsize_m = [0.1, 0.1, 0.1]",
     "environment.boxes[0].position_m[2] = nan: must be a finite number (m)"),
])
def test_a_bad_box_is_a_one_line_error(box: str, words: str) -> None:
    text = f'name = "b"\n[environment]\nkind = "free"\n[[environment.boxes]]\n{box}\n'
    with pytest.raises(ConfigError) as e:
        parse_scenario(text)
    assert str(e.value) == f"<string>: {words}"


def test_on_contact_the_remote_site_presses_on_the_mujoco_wall() -> None:
    """Both sites of ``contact`` in lockstep (0.1 s each way), the remote's arm the MuJoCo
    plant (``--plant external``'s pieces, every message encoded and decoded): the site adds
    no spring wall of its own (the plant is the arm's world), the remote stops at 0.5 rad, at
    rest (3.5–4 s, the human still pushing) MuJoCo's contact torque is the push the remote
    commands (τ − g) and the local's law torque — what the operator feels — is that push.
    Tolerances: 1e-3 N·m (the elbow is still settling at 1e-4 rad/s: ``M q̈ + C q̇`` of that
    motion, module doc) and 1 % for the felt torque (the pd+d gains are symmetric, and the
    remaining damping terms vanish at rest)."""
    from collections import deque
    from types import SimpleNamespace

    from teleopnet.plant.external import external_site, plant_tick
    from teleopnet.rt_site import build_site

    sc, _, local = build_site("local", "contact", None, None, None)
    _, _, remote = build_site("remote", "contact", None, None, None)
    flags = SimpleNamespace(plant_mode="effort", plant_stiffness=0.0, plant_damping=0.0,
                            plant_timeout_s=None, plant_tdpa=False)
    clock = external_site(remote, "s", "remote", None, flags)
    assert remote.environment is None  # the site's spring wall is off: MuJoCo's is the wall
    sim = MujocoArm(remote.arm, remote.dt_s, environment=sc.environment)
    sim.set_state(remote.q, remote.dq)
    plant = PlantCore(sim, "s", "remote", 2)
    commands: list[bytes] = []
    remote.arm.put = commands.append
    tick = plant_tick(remote, clock, remote.arm, remote.tick)
    clock.seen = True
    state = plant.state()
    delay = round(0.1 / remote.dt_s)
    to_remote: deque[list] = deque([[]] * delay)
    to_local: deque[list] = deque([[]] * delay)
    peak = 0.0
    for k in range(4000):
        t = k * remote.dt_s
        to_remote.append([local.tick(t, to_local.popleft())])
        clock.state = clock.decoder.decode(state)
        to_local.append([tick(t, to_remote.popleft(), None)])
        state = plant.tick(commands)
        commands.clear()
        peak = max(peak, float(sim.q[0]))
    st = clock.decoder.decode(state)
    q = np.array(st.q)
    assert peak <= 0.5 + 2e-3 and abs(q[0] - 0.5) < PENETRATION  # stopped at the wall
    pushed = np.array(st.tau) - remote.arm.gravity(q)
    assert pushed[0] > 1.0  # the remote presses on the wall
    assert np.abs(np.array(st.tau_ext) - pushed).max() < 1e-3
    assert abs(local.tau[0] - st.tau_ext[0]) < 0.01 * st.tau_ext[0]  # the felt force

"""Free motion: the remote arm run by the MuJoCo plant, stepped by the site's commands through
the plant messages, follows the in-process arm's trajectory.

Both sites of ``push-release`` (pd+d, Prop. 10) tick in lockstep with a constant delay; the
remote runs once with its in-process Pinocchio arm and once with ``--plant external``'s pieces
(``ExternalArm``, ``plant_tick``, ``PlantDecoder``) and a ``PlantCore`` around MuJoCo in this
process, every command and state encoded and decoded on the way, each command arriving
within its period (age 0).

The bound. Both integrate ``M q̈ + C q̇ + g = τ`` with one RK4 step per period and the torque
held, so they differ only by rounding: in the dynamics (``M``, ``g`` agree to ~1e-14,
test_mujoco_dynamics) and in the order of RK4's floating-point operations, ~1e-16 relative per
step. The closed loop is exponentially stable (Prop. 10 with the damping of the gains), so a
per-step error does not grow over the run: the accumulated difference stays at a few thousand
steps × ~1e-15 rad ≈ 1e-12 rad (measured: 1e-16). The test allows :data:`BOUND` = 1e-9 rad,
three orders above that and more than two below what a modelling difference makes (the first
link 1 ppm heavier in MuJoCo: 4e-7 rad).
"""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace

import numpy as np

from teleopnet.envelope import PROCESS_EPOCH
from teleopnet.plant.core import PlantCore
from teleopnet.plant.external import external_site, plant_tick
from teleopnet.plant.mujoco_arm import MujocoArm
from teleopnet.rt_site import build_site

BOUND = 1e-9  # rad (module doc)
TICKS = 3000
DELAY = 20  # ticks each way


def _flags(mode: str = "effort") -> SimpleNamespace:
    return SimpleNamespace(plant_mode=mode, plant_stiffness=50.0, plant_damping=1.0,
                           plant_timeout_s=None)


def run(external: bool, mode: str = "effort", scale: float = 1.0) -> np.ndarray:
    """The remote arm's q per tick, its arm in-process or a MuJoCo plant (``scale``: the
    MuJoCo arm's first link's mass × scale, a modelling error)."""
    _, _, local = build_site("local", "push-release", None, None, None)
    _, _, remote = build_site("remote", "push-release", None, None, None)
    tick = remote.tick
    if external:
        clock = external_site(remote, "s", "remote", None, _flags(mode))
        model_arm = remote.arm
        if scale != 1.0:
            model_arm = model_arm.with_parameters(np.concatenate(
                [scale * model_arm.dynamic_parameters()[:10],
                 model_arm.dynamic_parameters()[10:]]))
        sim = MujocoArm(model_arm, remote.dt_s)
        sim.set_state(remote.q, remote.dq)
        plant = PlantCore(sim, "s", "remote", PROCESS_EPOCH + 1)
        commands: list[bytes] = []
        remote.arm.put = commands.append
        tick = plant_tick(remote, clock, remote.arm, remote.tick)
        clock.seen = True
        state = plant.state()
    to_remote: deque[list] = deque([[]] * DELAY)
    to_local: deque[list] = deque([[]] * DELAY)
    out = np.zeros((TICKS, remote.n))
    for k in range(TICKS):
        t = k * remote.dt_s
        to_remote.append([local.tick(t, to_local.popleft())])
        if external:
            clock.state = clock.decoder.decode(state)
        to_local.append([tick(t, to_remote.popleft(), None)])
        if external:
            state = plant.tick(commands)
            commands.clear()
        out[k] = plant.sim.q if external else remote.q  # q after the tick's step
    if external:
        assert plant.age_summary()["age_max_ticks"] == 0
        assert plant.dec.stats.rejected == 0 and clock.decoder.stats.rejected == 0
    return out


def test_the_mujoco_plant_follows_the_in_process_arm() -> None:
    ref = run(False)
    assert np.abs(ref - ref[0]).max() > 0.1  # the arm moved (the push)
    assert np.abs(run(True) - ref).max() < BOUND


def test_a_modelling_difference_shows_above_the_bound() -> None:
    ref = run(False)
    assert np.abs(run(True, scale=1.0 + 1e-6) - ref).max() > 100 * BOUND


def test_impedance_around_the_ticks_state_is_the_effort_when_on_time() -> None:
    """An impedance command around the state it answers (q_d = q, q̇_d = q̇) adds nothing
    when the plant steps from that state: the same trajectory, within the bound."""
    assert np.abs(run(True, "impedance") - run(False)).max() < BOUND


def test_a_laws_model_of_the_external_arm_is_an_in_process_arm() -> None:
    """A law that builds a model from the site's arm (``with_parameters``, the adaptive laws'
    wrong model) gets a plain Pinocchio arm, not a second commander of the plant."""
    from teleopnet.arm import Arm
    from teleopnet.plant.external import ExternalArm

    arm = Arm.load("planar2")
    model = ExternalArm.of(arm, "s", "remote", 1).with_parameters(2 * arm.dynamic_parameters())
    assert type(model) is Arm
    q = np.array([0.1, 0.2])
    assert np.allclose(model.mass_matrix(q), 2 * arm.mass_matrix(q), rtol=1e-12)

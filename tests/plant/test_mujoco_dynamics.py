"""MuJoCo's model of an arm (``teleopnet.plant.mujoco_arm``) has the in-process arm's
dynamics: ``M(q)`` and ``g(q)`` agree with Pinocchio's to 1e-12 at random configurations, for
the shipped URDF arm and for ``sample6`` (built by Pinocchio, no URDF file)."""

from __future__ import annotations

import numpy as np
import pytest

from teleopnet.arm import Arm
from teleopnet.plant.mujoco_arm import MujocoArm

TOL = 1e-12


@pytest.mark.parametrize("name", ["planar2", "sample6"])
def test_mass_matrix_and_gravity_agree_with_pinocchio(name: str) -> None:
    arm = Arm.load(name)
    sim = MujocoArm(arm, 1e-3)
    rng = np.random.default_rng(7)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, arm.nq)
        M = arm.mass_matrix(q)
        assert np.abs(sim.mass_matrix(q) - M).max() <= TOL * max(1.0, np.abs(M).max())
        g = arm.gravity(q)
        assert np.abs(sim.gravity(q) - g).max() <= TOL * max(1.0, np.abs(g).max())


def test_its_integrator_is_rk4_at_the_period() -> None:
    import mujoco

    sim = MujocoArm(Arm.load("planar2"), 2e-3)
    assert sim.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert sim.model.opt.timestep == 2e-3


def test_gravity_compensation_is_the_plants_own() -> None:
    arm = Arm.load("planar2")
    q0 = np.array([0.3, 0.4])
    for on in (False, True):
        sim = MujocoArm(arm, 1e-3, gravity_compensated=on)
        sim.set_state(q0, np.zeros(2))
        for _ in range(200):
            sim.step(np.zeros(2))
        moved = float(np.abs(sim.q - q0).max())
        assert (moved < 1e-12) if on else (moved > 0.01)

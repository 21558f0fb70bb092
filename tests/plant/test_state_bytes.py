"""The plant's per-tick paths give what the reference code gives, bit for bit.

``PlantCore.state`` encodes through its own ``messages.StateWriter`` (the map built once, each
tick's values overwritten), reading MuJoCo's arrays without a copy; ``messages.encode_state``
(a fresh writer per call) from the arm's copied state is the reference. The applied torque is
computed on lists (``command.command_torque_floats``); the reference is the module's formula
with numpy. Over running, hold and resumed ticks, unsigned and signed, planar2 and sample6
(gravity compensated by the plant): the bytes and the torque are equal."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from teleopnet.arm import Arm
from teleopnet.auth import Authenticator, new_nonce
from teleopnet.envelope import PROCESS_EPOCH
from teleopnet.plant.core import PlantCore
from teleopnet.plant.messages import encode_command, encode_state
from teleopnet.plant.mujoco_arm import MujocoArm

TICKS = 300
SILENT = range(100, 200)  # no command: the plant holds, then resumes


def _reference_state(core: PlantCore, sim: MujocoArm) -> bytes:
    return encode_state(core.session, core.side, core.epoch, core.seq, sim.t_s, sim.dt_s,
                        sim.q, sim.dq, np.array(core.tau), sim.external_torque(),
                        sim.gravity_compensated, core.status, core.auth,
                        plant_nonce=core.nonce, nonce=core.site_nonce)


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
@pytest.mark.parametrize("arm_name", ["planar2", "sample6"])
def test_state_bytes_and_torque_equal_the_reference(arm_name: str, signed: bool) -> None:
    rng = np.random.default_rng(1)
    key = Authenticator(b"k" * 32) if signed else None
    arm = Arm.load(arm_name)
    sim = MujocoArm(arm, 1e-3, gravity_compensated=arm_name == "sample6")
    sim.set_state(rng.normal(size=arm.nq), rng.normal(size=arm.nq))
    core = PlantCore(sim, "sess", "remote", PROCESS_EPOCH, auth=key)
    core.site_nonce = new_nonce()
    assert core.state() == _reference_state(core, sim)
    statuses = set()
    for k in range(TICKS):
        samples = []
        if k not in SILENT:
            imp = None if k % 2 else (rng.normal(size=arm.nq), rng.normal(size=arm.nq),
                                      rng.uniform(0, 5, arm.nq), rng.uniform(0, 5, arm.nq))
            samples.append(encode_command("sess", "remote", PROCESS_EPOCH + 5, k, 0.001 * k,
                                          core.seq, rng.normal(size=arm.nq), imp, key,
                                          nonce=core.nonce))
        q0, dq0 = sim.q.copy(), sim.dq.copy()
        out = core.tick(samples)
        assert out == _reference_state(core, sim), k
        statuses.add(core.status)
        cmd = core.newest
        if core.status == "running":
            assert cmd is not None
            want = np.array(cmd.tau)
            if cmd.mode == "impedance":
                want = (want + np.array(cmd.K) * (np.array(cmd.q_d) - q0)
                        + np.array(cmd.B) * (np.array(cmd.dq_d) - dq0))
        else:
            want = -core.hold_damping * dq0
        assert np.array_equal(np.array(core.tau), want), (k, core.tau, want)
    assert statuses == {"running", "hold"}
    assert core.dec.stats.as_dict()["accepted"] == TICKS - len(SILENT)

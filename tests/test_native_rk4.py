"""The compiled RK4 step (teleopnet/_rk4.cpp) against its Python reference ``Arm._rk4``.

The contract is agreement to 1e-12 relative; the tests hold the two to the same bits, which is
stronger: the C++ repeats the Python operations in the same order, without fused multiply-add,
over the aba that libpinocchio_default.so exports. Skipped when the extension was not built (no
C++ compiler at install time); then Arm uses the Python step.
"""

from __future__ import annotations

import importlib
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet import arm as arm_module
from teleopnet.arm import Arm
from teleopnet.errors import ArmError

try:
    _rk4: Any = importlib.import_module("teleopnet._rk4")
except ImportError:  # pragma: no cover - a machine without a compiler
    _rk4 = None

pytestmark = pytest.mark.skipif(
    _rk4 is None, reason="teleopnet._rk4 not built (install a C++ compiler, pip install -e .)"
)

# Three joints the loader accepts beside planar2's and sample6's: an unaligned revolute axis, a
# prismatic joint and a revolute about y, with off-diagonal inertias and offset centres of mass.
USER_URDF = """<?xml version="1.0"?>
<robot name="mixed3">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.1 0.02 0.3" rpy="0.1 0 0.2"/><mass value="1.7"/>
      <inertia ixx="0.03" ixy="0.002" ixz="-0.001" iyy="0.025" iyz="0.003" izz="0.01"/>
    </inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0 0.05 0.1"/><mass value="0.9"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0.001" izz="0.004"/></inertial>
  </link>
  <link name="l3">
    <inertial><origin xyz="0.2 0 0"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0.3 0"/><axis xyz="0.3 0.5 0.8"/>
    <limit effort="40" velocity="4" lower="-3" upper="3"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0.4"/><axis xyz="0 0 1"/>
    <limit effort="60" velocity="1" lower="-0.5" upper="0.5"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.1 0.2" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit effort="20" velocity="6" lower="-3" upper="3"/></joint>
</robot>
"""


@pytest.fixture(params=["planar2", "sample6", "user"])
def arm(request: pytest.FixtureRequest, tmp_path: Path) -> Arm:
    if request.param == "user":
        path = tmp_path / "mixed3.urdf"
        path.write_text(USER_URDF)
        return Arm.load(str(path))
    return Arm.load(request.param)


def test_native_is_used_by_default(arm: Arm) -> None:
    assert arm.native, "teleopnet._rk4 is built but Arm does not use it (pin version mismatch?)"
    assert _rk4.PINOCCHIO_VERSION == arm_module.pin.__version__


def test_native_matches_python_on_random_states(arm: Arm) -> None:
    rng = np.random.default_rng(20261217)
    n = arm.nq
    for _ in range(500):
        q = rng.uniform(-3.0, 3.0, n)
        v = rng.normal(0.0, 3.0, n)
        tau = rng.normal(0.0, 1.0, n) * arm.effort_limit
        dt = float(10.0 ** rng.uniform(-5.0, -1.5))
        qn, vn = arm.step(q, v, tau, dt)
        qp, vp = arm._rk4(q, v, tau, dt)
        np.testing.assert_allclose(qn, qp, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(vn, vp, rtol=1e-12, atol=0.0)
        # the same bits: the same operations in the same order
        assert np.array_equal(qn, qp) and np.array_equal(vn, vp), (q, v, tau, dt)


def test_native_matches_python_along_a_closed_loop(arm: Arm) -> None:
    """10 s at 1 kHz under a PD law: the states feed back, so any difference would grow."""
    n = arm.nq
    target = np.linspace(0.4, -0.4, n)
    qn = qp = np.zeros(n)
    vn = vp = np.zeros(n)
    for _ in range(10_000):
        qn, vn = arm.step(qn, vn, 30.0 * (target - qn) - 2.0 * vn, 1e-3)
        qp, vp = arm._rk4(qp, vp, 30.0 * (target - qp) - 2.0 * vp, 1e-3)
    assert np.array_equal(qn, qp) and np.array_equal(vn, vp)
    assert np.all(np.isfinite(qn)) and not np.array_equal(qn, np.zeros(n))


def test_native_returns_fresh_arrays_and_leaves_inputs() -> None:
    arm = Arm.load("sample6")
    q, v, tau = np.full(6, 0.2), np.full(6, -0.1), np.ones(6)
    keep = q.copy(), v.copy(), tau.copy()
    q1, v1 = arm.step(q, v, tau, 1e-3)
    q2, v2 = arm.step(q, v, tau, 1e-3)
    assert q1 is not q2 and v1 is not v2 and q1 is not q and np.array_equal(q1, q2)
    assert q1.dtype == np.float64 and q1.shape == (6,) and v1.flags.c_contiguous
    for before, after in zip(keep, (q, v, tau), strict=True):
        assert np.array_equal(before, after)


def test_native_input_checks_match_python() -> None:
    arm = Arm.load("planar2")
    ref = arm._rk4(np.array([0.5, 0.25]), np.zeros(2), np.zeros(2), 1e-3)
    for q in ([0.5, 0.25], np.array([0.5, 0.25], dtype=np.float32), np.array([0.5, 0, 0.25])[::2]):
        out = arm.step(q, [0, 0], (0, 0), 1e-3)  # lists, tuples, float32, strided views
        assert np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1])
    with pytest.raises(ArmError, match=r"tau must have shape \(2,\)"):
        arm.step(np.zeros(2), np.zeros(2), np.zeros(3), 1e-3)
    with pytest.raises(ArmError, match=r"q must have shape \(2,\)"):
        arm.step(np.zeros((2, 1)), np.zeros(2), np.zeros(2), 1e-3)
    with pytest.raises(ValueError, match=r"v must have shape \(nq,\)"):
        arm._native.step(np.zeros(2), np.zeros(3), np.zeros(2), 1e-3)


def test_env_zero_forces_python(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TELEOPNET_NATIVE", "0")
    arm = Arm.load("planar2")
    assert not arm.native
    q, _ = arm.step(np.array([0.5, -0.3]), np.zeros(2), np.zeros(2), 1e-3)
    assert np.array_equal(q, arm._rk4(np.array([0.5, -0.3]), np.zeros(2), np.zeros(2), 1e-3)[0])


def test_falls_back_when_built_for_another_pin(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_rk4, "PINOCCHIO_VERSION", "0.0.0")
    assert not Arm.load("planar2").native


def test_falls_back_when_the_extension_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> Any:
        raise ImportError(f"No module named {name!r}")

    monkeypatch.setattr(importlib, "import_module", missing)
    arm = Arm.load("sample6")
    assert not arm.native
    q, v = arm.step(np.zeros(6), np.zeros(6), np.zeros(6), 1e-3)
    assert q.shape == v.shape == (6,)


def test_pickled_arm_keeps_the_native_step() -> None:
    arm = Arm.load("sample6").with_parameters(Arm.load("sample6").dynamic_parameters() * 1.1)
    copy = pickle.loads(pickle.dumps(arm))
    assert copy.native
    q, v, tau = np.full(6, 0.3), np.full(6, 0.5), np.full(6, 2.0)
    assert np.array_equal(copy.step(q, v, tau, 1e-3)[1], arm._rk4(q, v, tau, 1e-3)[1])
    # with_parameters' model, not the original one, reached the C++ copy
    assert not np.array_equal(copy.step(q, v, tau, 1e-3)[1],
                              Arm.load("sample6").step(q, v, tau, 1e-3)[1])


@pytest.mark.parametrize("name", ["planar2", "sample6"])
def test_native_gravity_is_the_python_sum(name: str) -> None:
    """``Arm.add_gravity`` through the extension: the same bits as ``u += g(q)`` by the bindings;
    anything but the caller's own writable float64 (nq,) array takes the Python path."""
    import pinocchio as pin

    arm = Arm.load(name)
    assert arm.native
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-3, 3, arm.nq)
        u = rng.normal(size=arm.nq)
        want = u.copy()
        want += pin.computeGeneralizedGravity(arm.model, arm.data, q)
        arm.add_gravity(u, q)
        assert np.array_equal(u, want)
    q = np.full(arm.nq, 0.4)
    g = arm.gravity(q)
    strided = np.zeros(2 * arm.nq)[::2]  # not contiguous: the extension refuses, Python adds
    arm.add_gravity(strided, q)
    assert np.array_equal(strided, g)
    with pytest.raises(ValueError, match="read-only"):
        ro = np.zeros(arm.nq)
        ro.flags.writeable = False
        arm.add_gravity(ro, q)  # never a silent no-op on a copy
    ints = np.zeros(arm.nq, dtype=np.int64)
    with pytest.raises(TypeError):  # NumPy refuses to add floats into ints in place
        arm.add_gravity(ints, q)

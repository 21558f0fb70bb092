"""Arm dynamics: P1 (M SPD), P2 (Ṁ = C + Cᵀ), planar2's closed form, energy conservation of the
integrator, loading errors and end-effector kinematics."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.arm import Arm
from teleopnet.errors import ArmError

ARMS = {"planar2": Arm.load("planar2"), "sample6": Arm.load("sample6")}
HINT = "use planar2, sample6 or a path to a .urdf file"

FAST = settings(max_examples=40, deadline=None, derandomize=True)


def vec(n: int, bound: float) -> st.SearchStrategy[np.ndarray]:
    return st.lists(
        st.floats(-bound, bound, allow_nan=False, allow_infinity=False), min_size=n, max_size=n
    ).map(np.array)


@st.composite
def arm_q_v(draw: st.DrawFn) -> tuple[Arm, np.ndarray, np.ndarray]:
    arm = ARMS[draw(st.sampled_from(sorted(ARMS)))]
    return arm, draw(vec(arm.nq, math.pi)), draw(vec(arm.nq, 5.0))


# ---------------------------------------------------------------- P1, P2
@FAST
@given(arm_q_v())
def test_p1_mass_matrix_symmetric_positive_definite(
    case: tuple[Arm, np.ndarray, np.ndarray],
) -> None:
    arm, q, _ = case
    M = arm.mass_matrix(q)
    assert M.shape == (arm.nq, arm.nq)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M)[0] > 0.0
    np.linalg.cholesky(M)


@FAST
@given(arm_q_v())
def test_p2_mdot_equals_c_plus_ct(case: tuple[Arm, np.ndarray, np.ndarray]) -> None:
    arm, q, v = case
    eps = 1e-6
    Mdot = (arm.mass_matrix(q + eps * v) - arm.mass_matrix(q - eps * v)) / (2 * eps)
    C = arm.coriolis_matrix(q, v)
    scale = 1.0 + float(np.abs(Mdot).max())
    np.testing.assert_allclose(C + C.T, Mdot, rtol=0, atol=1e-6 * scale)


# ---------------------------------------------------------------- planar2 closed form
M1, M2, L1, L2, LC1, LC2, G0 = 1.0, 0.8, 0.40, 0.30, 0.20, 0.15, 9.81
I1, I2 = M1 * L1**2 / 12, M2 * L2**2 / 12


def closed_form(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spong's two-link arm. Joint axes are +y, so a positive angle turns the arm towards −z:
    M and C are the textbook ones, g has the opposite sign of the textbook's (angles from +x
    towards +z)."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    d11 = M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I1 + I2
    d12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
    d22 = M2 * LC2**2 + I2
    M = np.array([[d11, d12], [d12, d22]])
    h = -M2 * L1 * LC2 * s2
    C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    g = -G0 * np.array([(M1 * LC1 + M2 * L1) * c1 + M2 * LC2 * c12, M2 * LC2 * c12])
    return M, C, g


@FAST
@given(vec(2, math.pi), vec(2, 5.0))
def test_planar2_matches_closed_form(q: np.ndarray, v: np.ndarray) -> None:
    arm = ARMS["planar2"]
    M, C, g = closed_form(q, v)
    np.testing.assert_allclose(arm.mass_matrix(q), M, atol=1e-5)  # 1e-6 rod-axis inertia
    np.testing.assert_allclose(arm.coriolis_matrix(q, v), C, atol=1e-9)
    np.testing.assert_allclose(arm.gravity(q), g, atol=1e-12)


def test_planar2_description() -> None:
    arm = ARMS["planar2"]
    assert arm.name == "planar2" and arm.nq == 2
    np.testing.assert_array_equal(arm.effort_limit, [20.0, 20.0])
    np.testing.assert_array_equal(arm.velocity_limit, [10.0, 10.0])
    np.testing.assert_allclose(arm.model.upperPositionLimit, [math.pi, math.pi])
    np.testing.assert_allclose(arm.model.lowerPositionLimit, [-math.pi, -math.pi])
    assert arm.model.frames[arm.ee_frame_id].name == "ee"
    np.testing.assert_allclose(arm.ee_position(np.zeros(2)), [0.7, 0.0, 0.0], atol=1e-15)
    # positive q1 turns the arm down (towards −z)
    np.testing.assert_allclose(
        arm.ee_position(np.array([math.pi / 2, 0.0])), [0, 0, -0.7], atol=1e-12
    )
    np.testing.assert_allclose(
        arm.ee_position(np.array([0.0, math.pi / 2])), [0.4, 0, -0.3], atol=1e-12
    )
    assert ARMS["sample6"].name == "sample6" and ARMS["sample6"].nq == 6
    assert ARMS["sample6"].effort_limit.shape == (6,)


@FAST
@given(arm_q_v())
def test_potential_energy_gradient_is_gravity(case: tuple[Arm, np.ndarray, np.ndarray]) -> None:
    arm, q, v = case
    eps = 1e-6
    grad = np.array(
        [
            (arm.potential_energy(q + eps * e) - arm.potential_energy(q - eps * e)) / (2 * eps)
            for e in np.eye(arm.nq)
        ]
    )
    np.testing.assert_allclose(grad, arm.gravity(q), atol=1e-6)
    assert arm.kinetic_energy(q, v) == pytest.approx(0.5 * v @ arm.mass_matrix(q) @ v, rel=1e-12)


# ---------------------------------------------------------------- integrator
@pytest.mark.parametrize(
    ("spec", "q0"),
    [("planar2", [0.5, -0.3]), ("sample6", [0.5, -0.3, 0.4, 0.2, -0.6, 0.3])],
)
def test_energy_conserved_over_10s_without_torque(spec: str, q0: list[float]) -> None:
    arm = ARMS[spec]
    q, v, tau = np.array(q0), np.zeros(arm.nq), np.zeros(arm.nq)
    E0 = arm.potential_energy(q)
    worst, ke_max = 0.0, 0.0
    for k in range(10_000):  # 10 s at 1 kHz
        q, v = arm.step(q, v, tau, 1e-3)
        if k % 10 == 9:
            ke = arm.kinetic_energy(q, v)
            ke_max = max(ke_max, ke)
            worst = max(worst, abs(ke + arm.potential_energy(q) - E0))
    assert ke_max > 0.5  # it did swing: the energy exchanged is substantial
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    # 0.1 % of the energy exchanged and of the total energy (the latter depends on the zero of P)
    assert worst < 1e-3 * ke_max
    assert worst < 1e-3 * abs(E0)


@pytest.mark.parametrize("spec", sorted(ARMS))
def test_step_holds_torque_and_is_accurate(spec: str) -> None:
    arm = ARMS[spec]
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-2, 2, arm.nq), rng.uniform(-2, 2, arm.nq)
    tau = rng.uniform(-5, 5, arm.nq)
    q1, v1 = arm.step(q, v, tau, 1e-3)
    qr, vr = q.copy(), v.copy()
    for _ in range(100):
        qr, vr = arm.step(qr, vr, tau, 1e-5)
    np.testing.assert_allclose(q1, qr, atol=1e-12)
    np.testing.assert_allclose(v1, vr, atol=1e-9)
    # first order consistency with forward dynamics
    np.testing.assert_allclose(
        (v1 - v) / 1e-3, arm.forward_dynamics(q, v, tau), rtol=0.05, atol=0.05
    )
    # inputs are not modified, outputs are fresh
    q_copy = q.copy()
    arm.step(q, v, tau, 1e-3)
    np.testing.assert_array_equal(q, q_copy)
    q2, _ = arm.step(q, v, tau, 1e-3)
    assert q2 is not q1


def test_step_input_checks() -> None:
    arm = ARMS["planar2"]
    q, v = arm.step([0.1, 0.2], [0, 0], (0, 0), 1e-3)  # non-arrays take the slow path
    assert q.dtype == np.float64 and q.shape == (2,) and v.shape == (2,)
    with pytest.raises(ArmError, match=r"tau must have shape \(2,\)"):
        arm.step(np.zeros(2), np.zeros(2), np.zeros(3), 1e-3)
    with pytest.raises(ArmError, match=r"q must have shape \(2,\)"):
        arm.step(np.zeros((2, 1)), np.zeros(2), np.zeros(2), 1e-3)
    with pytest.raises(ArmError, match="dt_s must be > 0"):
        arm.step(np.zeros(2), np.zeros(2), np.zeros(2), 0.0)
    with pytest.raises(ArmError, match=r"q must have shape"):
        arm.mass_matrix(np.zeros(3))


# ---------------------------------------------------------------- loading
def _planar2_text() -> str:
    return resources.files("teleopnet").joinpath("data/planar2.urdf").read_text()


def test_load_unknown_name() -> None:
    with pytest.raises(ArmError) as err:
        Arm.load("planar3")
    assert str(err.value) == f"cannot load arm 'planar3': unknown arm name; {HINT}"
    assert isinstance(err.value, ValueError)


def test_load_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.urdf"
    with pytest.raises(ArmError) as err:
        Arm.load(str(path))
    assert str(err.value) == f"cannot load arm '{path}': no such file; {HINT}"


@pytest.mark.parametrize("text", ["<robot name='x'><link name='a'/>", "not xml", ""])
def test_load_malformed_urdf(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ArmError) as err:
        Arm.load(str(path))
    msg = str(err.value)
    assert msg.startswith(f"cannot load arm '{path}': not a valid URDF") and msg.endswith(HINT)
    assert "\n" not in msg


def test_load_rejects_unsupported_joints(tmp_path: Path) -> None:
    path = tmp_path / "free.urdf"
    path.write_text(
        "<robot name='f'><link name='a'/><link name='b'><inertial><mass value='1'/>"
        "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
        "<joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(ArmError, match="joint 'j' is JointModelFreeFlyer; only 1-DOF") as err:
        Arm.load(str(path))
    assert "\n" not in str(err.value)
    path.write_text(_planar2_text().replace('type="revolute"', 'type="continuous"'))
    with pytest.raises(ArmError, match="continuous joint"):
        Arm.load(str(path))


def test_load_urdf_path(tmp_path: Path) -> None:
    path = tmp_path / "myarm.urdf"
    path.write_text(_planar2_text())
    arm = Arm.load(str(path))
    assert arm.name == "myarm" and arm.nq == 2
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(arm.mass_matrix(q), ARMS["planar2"].mass_matrix(q))
    np.testing.assert_allclose(arm.ee_position(q), ARMS["planar2"].ee_position(q))


def test_load_ee_frame() -> None:
    arm = Arm.load("planar2", ee_frame="link2")
    np.testing.assert_allclose(arm.ee_position(np.zeros(2)), [0.4, 0.0, 0.0], atol=1e-15)
    with pytest.raises(ArmError, match="no frame named 'hand'"):
        Arm.load("planar2", ee_frame="hand")


# ---------------------------------------------------------------- end effector
@FAST
@given(arm_q_v())
def test_ee_jacobian_matches_finite_differences(case: tuple[Arm, np.ndarray, np.ndarray]) -> None:
    arm, q, v = case
    J = arm.ee_jacobian(q)
    assert J.shape == (3, arm.nq)
    eps = 1e-6
    fd = np.column_stack(
        [
            (arm.ee_position(q + eps * e) - arm.ee_position(q - eps * e)) / (2 * eps)
            for e in np.eye(arm.nq)
        ]
    )
    np.testing.assert_allclose(J, fd, atol=1e-7)
    # directional derivative: d ee / dt = J q̇
    d = (arm.ee_position(q + eps * v) - arm.ee_position(q - eps * v)) / (2 * eps)
    np.testing.assert_allclose(J @ v, d, atol=1e-6)

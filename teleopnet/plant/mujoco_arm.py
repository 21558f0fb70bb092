"""The arm as a MuJoCo model: the external robot of ``teleop-plant``.

The model is written (MJCF) from the site's own Pinocchio model (``teleopnet.arm.Arm``:
``planar2``, ``sample6`` — which has no URDF file, Pinocchio builds it —, or a user's URDF):
per joint its placement in the parent joint's frame (``pos``, ``quat``), its axis (``hinge``
or ``slide``), and its body's mass, centre of mass and full inertia tensor about the centre of
mass, every number written with 17 significant digits (it reads back to the same float). So
MuJoCo integrates ``M(q) q̈ + C(q, q̇) q̇ + g(q) = τ`` with the same ``M`` and ``g`` as the
in-process arm (``tests/plant/test_mujoco_dynamics.py`` holds them to 1e-12), without what
MuJoCo's URDF importer adds or drops (it fuses fixed links, reads only collision geometry and
cannot load ``sample6``). No joint limits, no armature, no joint damping or friction: the
in-process arm has none either. Gravity is Pinocchio's ``model.gravity``.

Integrator: MuJoCo's classical RK4 (``mjINT_RK4``) at the site's period, the applied torque
(``qfrc_applied``) held over the step — the same scheme as ``Arm.step``.

Gravity per plant: MuJoCo does not compensate gravity; with ``gravity_compensated=True`` every
body gets ``gravcomp = 1`` (MuJoCo then adds ``g(q)`` at each RK4 stage), the way a torque-
controlled robot such as a Franka compensates gravity itself (the site then sends its command
without ``g``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
import pinocchio as pin

from teleopnet.errors import ArmError

if TYPE_CHECKING:
    from teleopnet.arm import Arm, Vec

__all__ = ["MujocoArm", "mjcf_of"]

_HINGE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
          "JointModelRZ": (0.0, 0.0, 1.0)}
_SLIDE = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0),
          "JointModelPZ": (0.0, 0.0, 1.0)}


def _num(*xs: float) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _joint(model: pin.Model, j: int) -> str:
    """The ``<joint>`` element of Pinocchio joint ``j`` (type and axis)."""
    joint = model.joints[j]
    kind = joint.shortname()
    if kind in _HINGE or kind in _SLIDE:
        typ, axis = ("hinge", _HINGE[kind]) if kind in _HINGE else ("slide", _SLIDE[kind])
    else:  # the unaligned kinds carry their axis
        typ = "hinge" if "Revolute" in kind else "slide"
        axis = tuple(np.asarray(joint.extract().axis, dtype=float))
    name = model.names[j]
    return f'<joint name="{name}" type="{typ}" axis="{_num(*axis)}" limited="false"/>'


def _body(model: pin.Model, j: int, children: dict[int, list[int]], depth: int) -> str:
    """The ``<body>`` of joint ``j`` and, nested, those of its children."""
    placement = model.jointPlacements[j]
    quat = pin.Quaternion(placement.rotation)  # MuJoCo's order: w, x, y, z
    inertia = model.inertias[j]
    mass = float(inertia.mass)
    if not mass > 0.0:
        raise ArmError(f"joint '{model.names[j]}' moves a massless link: MuJoCo needs a mass "
                       "> 0 on every moving body (give the URDF link an <inertial>)")
    c = np.asarray(inertia.lever, dtype=float)
    i3 = np.asarray(inertia.inertia, dtype=float)
    pad = "  " * depth
    inner = "".join(_body(model, k, children, depth + 1) for k in children.get(j, []))
    return (f'{pad}<body name="{model.names[j]}_body" '
            f'pos="{_num(*placement.translation)}" '
            f'quat="{_num(quat.w, quat.x, quat.y, quat.z)}">\n'
            f'{pad}  {_joint(model, j)}\n'
            f'{pad}  <inertial pos="{_num(*c)}" mass="{_num(mass)}" fullinertia="'
            f'{_num(i3[0, 0], i3[1, 1], i3[2, 2], i3[0, 1], i3[0, 2], i3[1, 2])}"/>\n'
            f'{inner}{pad}</body>\n')


def mjcf_of(arm: Arm, dt_s: float) -> str:
    """The MJCF document of ``arm`` (module doc), integrated by RK4 at ``dt_s``."""
    model = arm.model
    children: dict[int, list[int]] = {}
    for j in range(1, model.njoints):
        children.setdefault(int(model.parents[j]), []).append(j)
    g = np.asarray(model.gravity.linear, dtype=float)
    bodies = "".join(_body(model, j, children, 2) for j in children.get(0, []))
    # every body is compiled with gravity compensation (MuJoCo counts the bodies that have it
    # when it compiles) and then set to 0 or 1 (``MujocoArm.compensate_gravity``)
    gravcomp = ' gravcomp="1"'
    return (f'<mujoco model="{arm.name}">\n'
            '  <compiler angle="radian" autolimits="false"/>\n'
            f'  <option timestep="{_num(dt_s)}" integrator="RK4" gravity="{_num(*g)}"/>\n'
            f'  <default><joint damping="0" armature="0" frictionloss="0"/></default>\n'
            f'  <worldbody>\n{bodies}  </worldbody>\n'
            '</mujoco>\n').replace("<body ", f"<body{gravcomp} ")


class MujocoArm:
    """``arm`` simulated by MuJoCo: its state, one RK4 step with a held joint torque, and the
    quantities the tests compare (``M(q)``, ``g(q)``). Not thread-safe (one ``MjData``)."""

    def __init__(self, arm: Arm, dt_s: float, *, gravity_compensated: bool = False) -> None:
        if not dt_s > 0.0:
            raise ArmError(f"the plant's period must be > 0 s, got {dt_s!r}")
        self.name = arm.name
        self.dt_s = dt_s
        self.gravity_compensated = gravity_compensated
        self.xml = mjcf_of(arm, dt_s)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as e:
            raise ArmError(f"MuJoCo cannot load arm '{arm.name}': "
                           f"{' '.join(str(e).split())[:200]}") from None
        if self.model.nv != arm.nq or self.model.nq != arm.nq:
            raise ArmError(f"MuJoCo's model of arm '{arm.name}' has {self.model.nv} DOF, the "
                           f"arm {arm.nq}")
        self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.data = mujoco.MjData(self.model)
        self.n = arm.nq
        self.compensate_gravity(gravity_compensated)
        self._M = np.zeros((self.n, self.n))

    def compensate_gravity(self, on: bool) -> None:
        """MuJoCo adds ``g(q)`` at every stage (``on``), or not (its gravity acts in full; a
        body's zero compensation adds exactly 0.0: the dynamics are the uncompensated ones)."""
        self.model.body_gravcomp[1:] = 1.0 if on else 0.0

    @property
    def q(self) -> Vec:
        return self.data.qpos.copy()

    @property
    def dq(self) -> Vec:
        return self.data.qvel.copy()

    @property
    def t_s(self) -> float:
        return float(self.data.time)

    def set_state(self, q: Vec, dq: Vec) -> None:
        """Put the arm at ``(q, q̇)`` (and recompute what depends on it)."""
        self.data.qpos[:] = q
        self.data.qvel[:] = dq
        mujoco.mj_forward(self.model, self.data)

    def step(self, tau: Vec) -> None:
        """One RK4 step of ``dt_s`` with the joint torque ``tau`` held (gravity compensation,
        when on, is MuJoCo's, at every stage)."""
        self.data.qfrc_applied[:] = tau
        mujoco.mj_step(self.model, self.data)

    def external_torque(self) -> Vec:
        """τ_e, the environment's joint torque in the sign of eq. (1) (``M q̈ = τ − τ_e``):
        minus MuJoCo's constraint force (contacts; zero in free space)."""
        return -self.data.qfrc_constraint

    def mass_matrix(self, q: Vec) -> Vec:
        """``M(q)`` as MuJoCo computes it (the state is left at ``q``, at rest)."""
        self.set_state(q, np.zeros(self.n))
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M.copy()

    def gravity(self, q: Vec) -> Vec:
        """``g(q)``: MuJoCo's bias force at rest (the state is left at ``q``, at rest)."""
        self.set_state(q, np.zeros(self.n))
        out = np.zeros(self.n)
        mujoco.mj_rne(self.model, self.data, 0, out)
        return out

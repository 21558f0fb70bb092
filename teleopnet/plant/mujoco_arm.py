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

The environment (``environment=``, the scenario's ``teleopnet.environment.EnvironmentSpec``)
is MuJoCo geometry, with contacts only between the pairs declared (the arm never collides with
itself): each moving link is a capsule from its joint to its child's (the last one to the end
effector) with a sphere at its end, and

- ``joint-wall`` (hinge joint ``j``): a thin box fixed to the parent of link ``j``, whose face
  stands where link ``j``'s end sphere touches it exactly at ``q_j = position_rad`` (the face is
  parallel to the link at that angle, offset by the sphere's radius); only that sphere touches
  it, frictionless: the contact's joint torque is on joint ``j`` alone, as the spring wall's;
- ``plane``: MuJoCo's half-space through ``point_m`` shifted by the end effector's sphere
  radius along ``−normal``, so that the sphere touches it when the end effector's origin reaches
  the plane (the spring plane's onset); it touches only that sphere, frictionless;
- ``boxes``: every box touches every link (capsules and spheres), frictionless too (MuJoCo's
  soft friction lets a pushed contact creep, so an arm pressed on a box would never come to
  rest, and its push would not be the contact's normal force alone).

The contacts are MuJoCo's soft constraints at a time constant of two periods (the stiffest
MuJoCo integrates stably; :data:`CONTACT_SOLREF`): rigid-body contact, not the scenario's spring
(its ``stiffness``/``damping`` are the site's spring wall's only). :meth:`MujocoArm.external_torque`
is minus MuJoCo's constraint force at the current state (``qfrc_constraint``, evaluated by
``mj_forward``): ``τ_e`` in the sign of eq. (1).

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
    from teleopnet.environment import EnvironmentSpec

__all__ = ["CONTACT_SOLREF", "LINK_RADIUS_M", "MujocoArm", "mjcf_of"]

#: the radius of a link's capsule and end sphere, m
LINK_RADIUS_M = 0.02
#: the wall's half-thickness and half-extent along the link and along the axis, m
WALL_HALF_M = (0.02, 0.05, 0.05)
#: the contacts' ``solref`` (time constant in periods, damping ratio): MuJoCo's stiffest stable
CONTACT_SOLREF = (2.0, 1.0)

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


def _quat(R: np.ndarray) -> str:
    q = pin.Quaternion(np.asarray(R, dtype=float))  # MuJoCo's order: w, x, y, z
    return _num(q.w, q.x, q.y, q.z)


def _link_end(arm: Arm, j: int, children: dict[int, list[int]]) -> np.ndarray | None:
    """Where link ``j`` ends in its joint's frame: its (first) child joint, else the end
    effector's frame when it hangs on ``j``; None for a link of no length."""
    model = arm.model
    kids = children.get(j, [])
    if kids:
        end = np.asarray(model.jointPlacements[kids[0]].translation, dtype=float)
    else:
        frame = model.frames[arm.ee_frame_id]
        if int(frame.parentJoint) != j:
            return None
        end = np.asarray(frame.placement.translation, dtype=float)
    return end if float(np.linalg.norm(end)) > 1e-9 else None


def _geoms(arm: Arm, j: int, children: dict[int, list[int]], pad: str) -> str:
    """Link ``j``'s capsule and end sphere (``link<j>``, ``tip<j>``), mass-less: the body's
    ``<inertial>`` is its mass."""
    end = _link_end(arm, j, children)
    r = _num(LINK_RADIUS_M)
    if end is None:
        return f'{pad}  <geom name="tip{j}" type="sphere" size="{r}"/>\n'
    return (f'{pad}  <geom name="link{j}" type="capsule" size="{r}" '
            f'fromto="0 0 0 {_num(*end)}"/>\n'
            f'{pad}  <geom name="tip{j}" type="sphere" size="{r}" pos="{_num(*end)}"/>\n')


def _wall(arm: Arm, env: EnvironmentSpec, children: dict[int, list[int]]) -> tuple[int, str]:
    """The joint-wall's box (module doc): the parent joint it is fixed to and its ``<geom>``."""
    model = arm.model
    j = env.joint + 1  # Pinocchio's joint index (0 is the universe)
    if not 1 <= j < model.njoints:
        raise ArmError(f"environment.joint = {env.joint}: the arm has joints "
                       f"0..{model.njoints - 2}")
    kind = model.joints[j].shortname()
    if kind in _HINGE:
        axis = np.array(_HINGE[kind])
    elif "Revolute" in kind and "Unaligned" in kind:
        axis = np.asarray(model.joints[j].extract().axis, dtype=float)
    else:
        raise ArmError(f"environment.joint = {env.joint} is a {kind} joint: the MuJoCo plant "
                       "builds a joint-wall on a revolute joint only")
    end = _link_end(arm, j, children)
    if end is None:
        raise ArmError(f"environment.joint = {env.joint}: that link has no length, the MuJoCo "
                       "plant cannot place a wall for it")
    a = axis / np.linalg.norm(axis)
    radial0 = end - a * float(a @ end)  # the link's lever about the axis
    lever = float(np.linalg.norm(radial0))
    if lever < 2 * LINK_RADIUS_M:
        raise ArmError(f"environment.joint = {env.joint}: the link's end is {lever:.3g} m from "
                       "its axis, too close for a wall")
    R = pin.AngleAxis(env.position_rad, a).toRotationMatrix()
    c = R @ end  # the end sphere's centre at q_j = position_rad
    u = R @ (radial0 / lever)  # radial
    t = np.cross(a, u)  # the sphere's motion for increasing q_j
    sign = 1.0 if env.side == "upper" else -1.0
    half = WALL_HALF_M
    centre = c + sign * (LINK_RADIUS_M + half[0]) * t
    # box x: the thickness (along the motion), y: radial, z: along the axis (right-handed)
    rot = np.column_stack([t, u, np.cross(t, u)])
    place = model.jointPlacements[j]
    Rp, tp = np.asarray(place.rotation), np.asarray(place.translation)
    return int(model.parents[j]), (
        f'<geom name="wall" type="box" size="{_num(*half)}" pos="{_num(*(tp + Rp @ centre))}" '
        f'quat="{_quat(Rp @ rot)}" rgba="0.8 0.3 0.3 1"/>')


def _body(arm: Arm, j: int, children: dict[int, list[int]], depth: int,
          fixed: dict[int, str]) -> str:
    """The ``<body>`` of joint ``j`` and, nested, those of its children (``fixed``: the scene's
    geoms carried by a joint's body, e.g. the wall)."""
    model = arm.model
    placement = model.jointPlacements[j]
    inertia = model.inertias[j]
    mass = float(inertia.mass)
    if not mass > 0.0:
        raise ArmError(f"joint '{model.names[j]}' moves a massless link: MuJoCo needs a mass "
                       "> 0 on every moving body (give the URDF link an <inertial>)")
    c = np.asarray(inertia.lever, dtype=float)
    i3 = np.asarray(inertia.inertia, dtype=float)
    pad = "  " * depth
    inner = "".join(_body(arm, k, children, depth + 1, fixed) for k in children.get(j, []))
    extra = f"{pad}  {fixed[j]}\n" if j in fixed else ""
    frame = model.frames[arm.ee_frame_id]
    if int(frame.parentJoint) == j:  # the end effector's sphere (the plane touches it)
        extra += (f'{pad}  <geom name="ee" type="sphere" size="{_num(LINK_RADIUS_M)}" '
                  f'pos="{_num(*frame.placement.translation)}"/>\n')
    return (f'{pad}<body name="{model.names[j]}_body" '
            f'pos="{_num(*placement.translation)}" '
            f'quat="{_quat(placement.rotation)}">\n'
            f'{pad}  {_joint(model, j)}\n'
            f'{pad}  <inertial pos="{_num(*c)}" mass="{_num(mass)}" fullinertia="'
            f'{_num(i3[0, 0], i3[1, 1], i3[2, 2], i3[0, 1], i3[0, 2], i3[1, 2])}"/>\n'
            f'{_geoms(arm, j, children, pad)}{extra}{inner}{pad}</body>\n')


def _plane(env: EnvironmentSpec) -> str:
    """The plane's half-space (module doc), its z axis the plane's normal."""
    n = np.asarray(env.normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, n)
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(n, x), n])
    pos = np.asarray(env.point_m, dtype=float) - LINK_RADIUS_M * n
    return (f'<geom name="plane" type="plane" size="0 0 1" pos="{_num(*pos)}" '
            f'quat="{_quat(rot)}" rgba="0.3 0.8 0.3 0.5"/>')


def mjcf_of(arm: Arm, dt_s: float, environment: EnvironmentSpec | None = None) -> str:
    """The MJCF document of ``arm`` (module doc), integrated by RK4 at ``dt_s``, in the scene
    of ``environment`` (None: free space)."""
    model = arm.model
    children: dict[int, list[int]] = {}
    for j in range(1, model.njoints):
        children.setdefault(int(model.parents[j]), []).append(j)
    links = [j for j in range(1, model.njoints)]
    env = environment
    fixed: dict[int, str] = {}
    world: list[str] = []
    pairs: list[tuple[str, str, int]] = []  # (geom, geom, condim)
    if env is not None and env.kind == "joint-wall":
        parent, geom = _wall(arm, env, children)
        if parent == 0:
            world.append(geom)
        else:
            fixed[parent] = geom
        pairs.append(("wall", f"tip{env.joint + 1}", 1))
    elif env is not None and env.kind == "plane":
        if int(model.frames[arm.ee_frame_id].parentJoint) == 0:
            raise ArmError("environment.kind = 'plane': the end effector hangs on no moving "
                           "link, the MuJoCo plant cannot touch the plane with it")
        world.append(_plane(env))
        pairs.append(("plane", "ee", 1))
    for i, box in enumerate(env.boxes or () if env is not None else ()):
        half = [0.5 * x for x in box.size_m]
        world.append(f'<geom name="box{i}" type="box" size="{_num(*half)}" '
                     f'pos="{_num(*box.position_m)}" rgba="0.6 0.5 0.3 1"/>')
        for j in links:
            if _link_end(arm, j, children) is not None:
                pairs.append((f"box{i}", f"link{j}", 1))
            pairs.append((f"box{i}", f"tip{j}", 1))
    g = np.asarray(model.gravity.linear, dtype=float)
    bodies = "".join(_body(arm, j, children, 2, fixed) for j in children.get(0, []))
    scene = "".join(f"    {x}\n" for x in world)
    tc = CONTACT_SOLREF[0] * dt_s
    contact = "".join(f'    <pair geom1="{a}" geom2="{b}" condim="{k}" '
                      f'solref="{_num(tc, CONTACT_SOLREF[1])}"/>\n' for a, b, k in pairs)
    contact = f"  <contact>\n{contact}  </contact>\n" if pairs else ""
    # every body is compiled with gravity compensation (MuJoCo counts the bodies that have it
    # when it compiles) and then set to 0 or 1 (``MujocoArm.compensate_gravity``); no geom
    # collides but the declared pairs (contype = conaffinity = 0), none has mass
    gravcomp = ' gravcomp="1"'
    return (f'<mujoco model="{arm.name}">\n'
            '  <compiler angle="radian" autolimits="false" inertiafromgeom="false"/>\n'
            f'  <option timestep="{_num(dt_s)}" integrator="RK4" gravity="{_num(*g)}"/>\n'
            '  <default><joint damping="0" armature="0" frictionloss="0"/>'
            '<geom contype="0" conaffinity="0" mass="0"/></default>\n'
            f'  <worldbody>\n{scene}{bodies}  </worldbody>\n'
            f'{contact}'
            '</mujoco>\n').replace("<body ", f"<body{gravcomp} ")


class MujocoArm:
    """``arm`` simulated by MuJoCo: its state, one RK4 step with a held joint torque, and the
    quantities the tests compare (``M(q)``, ``g(q)``). Not thread-safe (one ``MjData``)."""

    def __init__(self, arm: Arm, dt_s: float, *, gravity_compensated: bool = False,
                 environment: EnvironmentSpec | None = None) -> None:
        if not dt_s > 0.0:
            raise ArmError(f"the plant's period must be > 0 s, got {dt_s!r}")
        self.name = arm.name
        self.dt_s = dt_s
        self.gravity_compensated = gravity_compensated
        self.environment = environment
        self.xml = mjcf_of(arm, dt_s, environment)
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
        #: the scene has contacts: the external torque needs the constraint at the new state
        self.has_contacts = self.model.npair > 0
        self._zero = np.zeros(self.n)
        self._zero.flags.writeable = False  # shared: handed out by external_torque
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

    def step(self, tau: Vec | list[float]) -> None:
        """One RK4 step of ``dt_s`` with the joint torque ``tau`` held (gravity compensation,
        when on, is MuJoCo's, at every stage)."""
        self.data.qfrc_applied[:] = tau
        mujoco.mj_step(self.model, self.data)

    def external_torque(self) -> Vec:
        """τ_e, the environment's joint torque in the sign of eq. (1) (``M q̈ = τ − τ_e``):
        minus MuJoCo's constraint force at the current state (contacts; zero in free space,
        where no constraint is evaluated). With the applied torque of the last step held."""
        if not self.has_contacts:
            return self._zero  # free space: no constraint, nothing evaluated
        mujoco.mj_forward(self.model, self.data)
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

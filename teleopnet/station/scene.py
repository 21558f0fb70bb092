"""The operator station's 3-D scene: both arms, the remote's environment, the hand's set-point
and the two force arrows, on a viser server.

Each arm is drawn by Pinocchio's own :class:`pinocchio.visualize.ViserVisualizer` from the arm's
*visual* geometry model (:func:`visual_model`): ``planar2`` from the ``<visual>`` tags of its
packaged URDF, ``sample6`` from Pinocchio's ``buildSampleGeometryModelManipulator`` (its capsules
become a cylinder and two spheres each, :func:`capsules_to_primitives`: ``ViserVisualizer`` raises
on capsules), a user's URDF with its meshes as it is (package paths resolved from the URDF's
directory). We draw no robot ourselves.

Placement (``layout``): ``side`` (default) puts the remote beside the local, shifted along +x by
twice the arm's reach so the two never overlap from the default camera (which looks along +y, at
the x–z plane ``planar2`` moves in); ``ghost`` draws the remote translucent over the local, so the
tracking error is the gap between the two. Each arm hangs under its own root node (``/local``,
``/remote``); ``ViserVisualizer`` places the geometry relative to that root, so moving the root
moves the whole arm. ``loadViewerModel`` takes a root name but no colour per arm for meshes, so
the remote's nodes are coloured here (:data:`REMOTE_RGBA`, on a copy of its geometry model).

Forces: ``felt`` is the force the person's hand feels at the local end effector, the reaction
``−force`` of the operator feedback's ``force`` (what a haptic device renders: pushing the remote
into the wall, it points out of the wall); ``contact`` is the environment's force on the remote
end effector, the least-squares Cartesian force ``F`` with ``J(q_r)ᵀ F = −τ_e`` (τ_e from the
remote's telemetry; eq. (1): the remote feels ``−τ_e``). Arrows are ``force_scale_m_per_N`` long
per newton, capped at ``arrow_max_m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.arm import Arm
from teleopnet.environment import EnvironmentSpec
from teleopnet.errors import ConfigError

__all__ = [
    "LAYOUTS",
    "LOCAL_RGBA",
    "REMOTE_RGBA",
    "ArmView",
    "Scene",
    "capsules_to_primitives",
    "contact_force",
    "tinted",
    "visual_model",
]

LAYOUTS = ("side", "ghost")
#: colours of the two arms (RGBA): the local keeps its URDF's own materials when it has them
#: (planar2: blue links); sample6, which has none, and every remote node are tinted
LOCAL_RGBA = (0.25, 0.5, 0.85, 1.0)
REMOTE_RGBA = (0.95, 0.5, 0.1, 1.0)
GHOST_OPACITY = 0.45
SETPOINT_RGB = (0.1, 0.8, 0.3)
FELT_RGB = (0.85, 0.1, 0.75)
CONTACT_RGB = (0.9, 0.1, 0.1)
WALL_RGB = (0.55, 0.55, 0.6)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())[:200]


def capsules_to_primitives(gm: Any) -> Any:
    """A copy of the geometry model ``gm`` in which every capsule (radius r, half-length h along
    its local z) is a cylinder of the same radius and length plus a sphere of radius r at each
    end: the same shape, in the primitives ``ViserVisualizer`` draws."""
    import coal
    import pinocchio as pin

    out = pin.GeometryModel()
    for o in gm.geometryObjects:
        g = o.geometry
        if not isinstance(g, coal.Capsule):
            out.addGeometryObject(pin.GeometryObject(o))
            continue
        r, h = float(g.radius), float(g.halfLength)
        parts = [("cyl", coal.Cylinder(r, 2.0 * h), pin.SE3.Identity())]
        for tag, z in (("end0", -h), ("end1", h)):
            parts.append((tag, coal.Sphere(r), pin.SE3(np.eye(3), np.array([0.0, 0.0, z]))))
        for tag, geom, offset in parts:
            obj = pin.GeometryObject(f"{o.name}_{tag}", o.parentJoint, o.parentFrame,
                                     o.placement * offset, geom)
            obj.meshColor = np.array(o.meshColor)
            out.addGeometryObject(obj)
    return out


def tinted(gm: Any, rgba: Sequence[float]) -> Any:
    """A copy of ``gm`` with every object's colour set to ``rgba`` (meshes loaded from files
    keep their own materials when the file has them, e.g. ``.dae``)."""
    import pinocchio as pin

    out = pin.GeometryModel()
    for o in gm.geometryObjects:
        c = pin.GeometryObject(o)
        c.meshColor = np.array(rgba, dtype=float)
        c.overrideMaterial = True
        out.addGeometryObject(c)
    return out


def visual_model(arm: Arm, spec: str) -> Any:
    """The visual geometry model of ``arm``, loaded as ``spec`` (planar2, sample6, a .urdf; a
    scaled-inertia ``NAME*S`` has the geometry of ``NAME``)."""
    import pinocchio as pin

    base, star, _ = spec.rpartition("*")
    if star and base and not Path(spec).exists():
        spec = base

    try:
        if spec == "sample6":
            return tinted(capsules_to_primitives(
                pin.buildSampleGeometryModelManipulator(arm.model)), LOCAL_RGBA)
        if spec == "planar2":
            xml = resources.files("teleopnet").joinpath("data/planar2.urdf").read_text()
            return pin.buildGeomFromUrdfString(arm.model, xml, pin.GeometryType.VISUAL)
        path = Path(spec).resolve()
        dirs = [str(p) for p in (path.parent, *path.parents)][:4]  # package:// roots
        return capsules_to_primitives(
            pin.buildGeomFromUrdf(arm.model, str(path), pin.GeometryType.VISUAL, None, dirs))
    except (ValueError, RuntimeError, OSError) as e:
        raise ConfigError(f"cannot load the visual geometry of arm {spec!r}: {_one_line(e)}; "
                          "check the URDF's <visual> meshes (paths relative to the URDF or "
                          "package://)") from None


def contact_force(arm: Arm, q: np.ndarray, tau_e: np.ndarray) -> np.ndarray:
    """The Cartesian force (N) on the end effector whose joint torques are ``−τ_e`` (least
    squares: ``J(q)ᵀ F = −τ_e``; exact for the ``plane`` wall, the nearest EE force for a joint
    wall)."""
    J = arm.ee_jacobian(q)
    F, *_ = np.linalg.lstsq(J.T, -np.asarray(tau_e, dtype=float), rcond=None)
    return np.asarray(F, dtype=float)


def arm_reach(arm: Arm) -> float:
    """An upper bound of the arm's reach (m): the sum of its joints' and EE frame's offsets."""
    m = arm.model
    reach = sum(float(np.linalg.norm(m.jointPlacements[j].translation))
                for j in range(1, m.njoints))
    reach += float(np.linalg.norm(m.frames[arm.ee_frame_id].placement.translation))
    return max(reach, 0.1)


def _wxyz(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.Quaternion(R).coeffs())[[3, 0, 1, 2]]


class ArmView:
    """One arm on the server under ``/<root>``: a ``ViserVisualizer`` of its visual model."""

    def __init__(self, server: Any, root: str, arm: Arm, spec: str, *,
                 offset: Sequence[float] = (0.0, 0.0, 0.0),
                 rgba: Sequence[float] | None = None) -> None:
        from pinocchio.visualize import ViserVisualizer

        self.server = server
        self.root = root
        self.arm = Arm(arm.name, arm.model.copy())  # its own pin.Data: not shared with callers
        self.arm.ee_frame_id = arm.ee_frame_id
        self.offset = np.asarray(offset, dtype=float)
        gm = visual_model(arm, spec)
        if rgba is not None:
            gm = tinted(gm, rgba)
        self.geometry = gm
        self.root_frame = server.scene.add_frame(f"/{root}", show_axes=False,
                                                 position=tuple(self.offset))
        import pinocchio as pin

        self.viz = ViserVisualizer(self.arm.model, pin.GeometryModel(), gm, data=self.arm.data)
        self.viz.initViewer(viewer=server)
        self.viz.loadViewerModel(rootNodeName=f"/{root}")
        self.q = np.zeros(arm.nq)
        self.show(self.q)

    def show(self, q: Sequence[float] | np.ndarray) -> None:
        """Place the arm at ``q`` (forward kinematics, then the nodes' poses)."""
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.arm.nq,) or not np.isfinite(qa).all():
            return
        self.q = qa
        self.viz.display(qa)

    def ee_world(self, q: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """The end effector in the scene (the arm's world frame + the root's offset)."""
        return self.arm.ee_position(self.q if q is None else np.asarray(q, float)) + self.offset

    def node_names(self) -> list[str]:
        return [n for n in self.viz.frames if "/visual/" in n]


@dataclass(frozen=True, slots=True)
class SceneOptions:
    layout: str = "side"
    force_scale_m_per_N: float = 0.01
    arrow_max_m: float = 0.5

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ConfigError(f"--layout {self.layout!r}: choose one of {', '.join(LAYOUTS)}")


class Scene:
    """Both arms, the environment, the set-point marker and the force arrows."""

    def __init__(self, server: Any, arm_local: str, arm_remote: str,
                 environment: EnvironmentSpec | None, options: SceneOptions | None = None
                 ) -> None:
        self.server = server
        self.options = opts = options or SceneOptions()
        la, ra = Arm.load(arm_local), Arm.load(arm_remote)
        reach = max(arm_reach(la), arm_reach(ra))
        self.reach_m = reach
        dx = 0.0 if opts.layout == "ghost" else 1.6 * reach + 0.2
        server.scene.set_up_direction("+z")
        self.local = ArmView(server, "local", la, arm_local)
        self.remote = ArmView(server, "remote", ra, arm_remote, offset=(dx, 0.0, 0.0),
                              rgba=REMOTE_RGBA if opts.layout == "side"
                              else (*REMOTE_RGBA[:3], GHOST_OPACITY))
        self.labels = [
            server.scene.add_label("/labels/local", "local (you)",
                                   position=(0.0, 0.0, 0.25 * reach + 0.15)),
            server.scene.add_label("/labels/remote", "remote",
                                   position=(dx, 0.0, 0.25 * reach + 0.15 + (0.1 if dx == 0
                                                                            else 0.0))),
        ]
        server.scene.add_grid("/grid", width=dx + 3 * reach, height=3 * reach,
                              position=(dx / 2, 0.0, -1.05 * reach), cell_size=0.1,
                              section_size=0.5)
        self.environment = environment
        self.wall: Any = None
        self._wall_joint = -1
        if environment is not None and environment.kind != "free":
            self._add_wall(environment)
        self.setpoint = server.scene.add_icosphere("/local/setpoint", radius=0.03,
                                                   color=SETPOINT_RGB, opacity=0.8,
                                                   visible=False)
        z = np.zeros((1, 2, 3))
        self.felt = server.scene.add_arrows("/forces/felt", z, FELT_RGB, shaft_radius=0.008,
                                            head_radius=0.02, head_length=0.04, visible=False)
        self.contact = server.scene.add_arrows("/forces/contact", z, CONTACT_RGB,
                                               shaft_radius=0.008, head_radius=0.02,
                                               head_length=0.04, visible=False)
        mid = dx / 2
        server.initial_camera.position = (mid, -(0.9 * (dx + 2 * reach) + 0.3), 0.35 * reach)
        server.initial_camera.look_at = (mid, 0.0, -0.15 * reach)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    # -- the environment --------------------------------------------------------------------
    def _add_wall(self, env: EnvironmentSpec) -> None:
        r = self.reach_m
        if env.kind == "plane":
            n = np.asarray(env.normal, float)
            n = n / np.linalg.norm(n)
            # a thin box whose local z is the normal; its face on the plane
            a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            a /= np.linalg.norm(a)
            R = np.column_stack([a, np.cross(n, a), n])
            self.wall = self.server.scene.add_box(
                "/remote/wall", dimensions=(2 * r, 2 * r, 0.01), color=WALL_RGB, opacity=0.5,
                wxyz=tuple(_wxyz(R)), position=tuple(np.asarray(env.point_m) - 0.005 * n))
            return
        m = self.remote.arm.model
        j = env.joint + 1  # Pinocchio joint index
        kind = m.joints[j].shortname()
        if not kind.startswith("JointModelR"):
            return  # a prismatic stop: nothing to draw but the arm itself
        self._wall_joint = j
        # the stop is the half-plane the child link sweeps to at q_j = position_rad: it contains
        # the joint axis and the direction to the next joint (or the end effector)
        child = next((k for k in range(j + 1, m.njoints) if m.parents[k] == j), None)
        d = (np.asarray(m.jointPlacements[child].translation) if child is not None
             else np.asarray(m.frames[self.remote.arm.ee_frame_id].placement.translation))
        length = max(float(np.linalg.norm(d)), 0.1) * 1.15
        self._wall_len = length
        self._wall_dir = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0, 0])
        self.wall = self.server.scene.add_box(
            "/remote/wall", dimensions=(length, 0.12, 0.02), color=WALL_RGB, opacity=0.6)
        self._place_joint_wall(self.remote.q)

    def _axis(self, j: int) -> np.ndarray:
        jm = self.remote.arm.model.joints[j]
        name = jm.shortname()
        if name == "JointModelRevoluteUnaligned":
            return np.asarray(jm.extract().axis, dtype=float)
        return np.eye(3)["XYZ".index(name[-1])]

    def _place_joint_wall(self, q: np.ndarray) -> None:
        import pinocchio as pin

        env = self.environment
        if self.wall is None or self._wall_joint < 0 or env is None:
            return
        arm = self.remote.arm
        m, d = arm.model, arm.data
        j = self._wall_joint
        pin.forwardKinematics(m, d, q)
        parent = d.oMi[m.parents[j]]
        axis = self._axis(j)
        stop = parent * m.jointPlacements[j] * pin.SE3(
            pin.AngleAxis(env.position_rad, axis).matrix(), np.zeros(3))
        u = self._wall_dir
        R_local = np.column_stack([u, axis, np.cross(u, axis)])  # x along the link, y the axis
        R = stop.rotation @ R_local
        centre = stop.translation + stop.rotation @ (u * self._wall_len / 2)
        self.wall.wxyz = tuple(_wxyz(R))
        self.wall.position = tuple(centre)

    # -- per-frame updates ------------------------------------------------------------------
    def show_local(self, q: Sequence[float]) -> None:
        self.local.show(q)

    def show_remote(self, q: Sequence[float]) -> None:
        self.remote.show(q)
        if self._wall_joint > 1:  # a stop after the first joint moves with its parent
            self._place_joint_wall(self.remote.q)

    def show_setpoint(self, mode: str | None, target: Sequence[float] | None) -> None:
        """The hand's set-point (a green sphere at its end-effector position), or hide it."""
        if not mode or target is None or len(target) == 0:
            self.setpoint.visible = False
            return
        t = np.asarray(target, dtype=float)
        if mode == "cartesian" and t.shape == (3,):
            x = t
        elif mode == "joint" and t.shape == (self.local.arm.nq,):
            x = self.local.arm.ee_position(t)
        else:
            self.setpoint.visible = False
            return
        if not np.isfinite(x).all():
            return
        self.setpoint.position = tuple(x)
        self.setpoint.visible = True

    def _arrow(self, handle: Any, origin: np.ndarray, force: np.ndarray | None) -> float:
        if force is None or not np.isfinite(force).all():
            handle.visible = False
            return 0.0
        mag = float(np.linalg.norm(force))
        if mag < 1e-3:
            handle.visible = False
            return mag
        length = min(mag * self.options.force_scale_m_per_N, self.options.arrow_max_m)
        tip = origin + force / mag * max(length, 0.02)
        handle.points = np.array([[origin, tip]], dtype=np.float32)
        handle.visible = True
        return mag

    def show_felt_force(self, feedback_force: Sequence[float] | None) -> float:
        """The arrow of the force the hand feels, ``−force`` of the feedback, at the local EE;
        returns |F| (N)."""
        f = None if feedback_force is None else -np.asarray(feedback_force, dtype=float)
        return self._arrow(self.felt, self.local.ee_world(), f)

    def show_contact_force(self, tau_e: Sequence[float] | None) -> float:
        """The arrow of the environment's force on the remote EE (from τ_e); returns |F|."""
        if tau_e is None or len(tau_e) != self.remote.arm.nq:
            self.contact.visible = False
            return 0.0
        te = np.asarray(tau_e, dtype=float)
        if not np.isfinite(te).all() or not te.any():
            self.contact.visible = False
            return 0.0
        F = contact_force(self.remote.arm, self.remote.q, te)
        return self._arrow(self.contact, self.remote.ee_world(), F)


def joint_ranges(arm: Arm) -> list[tuple[float, float]]:
    """Slider ranges per joint: the model's position limits, capped to ±π (rad) or ±1 m."""
    out = []
    for j in range(arm.nq):
        lo, hi = float(arm.model.lowerPositionLimit[j]), float(arm.model.upperPositionLimit[j])
        cap = math.pi if arm.model.joints[j + 1].shortname().startswith("JointModelR") else 1.0
        lo = lo if math.isfinite(lo) and lo > -cap else -cap
        hi = hi if math.isfinite(hi) and hi < cap else cap
        if not hi > lo:
            lo, hi = -cap, cap
        out.append((lo, hi))
    return out

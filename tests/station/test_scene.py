"""The station's scene: visual models (planar2's URDF visuals, sample6's capsules converted),
both arms drawn by Pinocchio's ViserVisualizer, the remote coloured, the wall and the arrows."""

from __future__ import annotations

from typing import Any

import coal
import numpy as np
import pinocchio as pin
import pytest

from teleopnet.arm import Arm
from teleopnet.environment import EnvironmentSpec
from teleopnet.station.scene import (
    REMOTE_RGBA,
    Scene,
    SceneOptions,
    capsules_to_primitives,
    contact_force,
    visual_model,
)


def _kinds(gm: Any) -> list[str]:
    return [type(o.geometry).__name__ for o in gm.geometryObjects]


def test_planar2_has_visual_geometry_and_the_same_dynamics() -> None:
    arm = Arm.load("planar2")
    gm = visual_model(arm, "planar2")
    assert sorted(set(_kinds(gm))) == ["Box", "Cylinder", "Sphere"]
    # the visual tags change nothing of the model: the documented inertial values
    m = arm.model
    assert [m.inertias[j].mass for j in (1, 2)] == [1.0, 0.8]
    assert m.inertias[1].lever[0] == 0.20 and m.inertias[2].lever[0] == 0.15
    assert m.jointPlacements[2].translation[0] == 0.40


def test_sample6_capsules_become_a_cylinder_and_two_spheres() -> None:
    arm = Arm.load("sample6")
    raw = pin.buildSampleGeometryModelManipulator(arm.model)
    caps = [o for o in raw.geometryObjects if isinstance(o.geometry, coal.Capsule)]
    assert caps, "the sample geometry has capsules (what ViserVisualizer cannot draw)"
    out = capsules_to_primitives(raw)
    assert "Capsule" not in _kinds(out)
    assert len(out.geometryObjects) == len(raw.geometryObjects) + 2 * len(caps)
    for c in caps:
        cyl = out.geometryObjects[out.getGeometryId(f"{c.name}_cyl")]
        assert isinstance(cyl.geometry, coal.Cylinder)
        assert cyl.geometry.radius == c.geometry.radius
        assert cyl.geometry.halfLength == c.geometry.halfLength
        assert cyl.parentJoint == c.parentJoint
        for tag, sign in (("end0", -1.0), ("end1", 1.0)):
            sph = out.geometryObjects[out.getGeometryId(f"{c.name}_{tag}")]
            assert isinstance(sph.geometry, coal.Sphere)
            expect = c.placement.act(np.array([0.0, 0.0, sign * c.geometry.halfLength]))
            np.testing.assert_allclose(sph.placement.translation, expect, atol=1e-12)
    # and the converted model loads in Pinocchio's viser visualizer (visual_model does this)
    assert "Capsule" not in _kinds(visual_model(arm, "sample6"))


def test_viser_visualizer_raises_on_the_raw_capsules(server: Any) -> None:
    """Why the conversion exists (if a future Pinocchio draws capsules, it can go)."""
    from pinocchio.visualize import ViserVisualizer

    arm = Arm.load("sample6")
    raw = pin.buildSampleGeometryModelManipulator(arm.model)
    viz = ViserVisualizer(arm.model, pin.GeometryModel(), raw)
    viz.initViewer(viewer=server)
    with pytest.raises(RuntimeError, match="Unsupported geometry"):
        viz.loadViewerModel(rootNodeName="/raw")


@pytest.mark.parametrize("arm", ["planar2", "sample6"])
def test_scene_draws_both_arms_with_the_remote_coloured(server: Any, arm: str) -> None:
    sc = Scene(server, arm, arm, None)
    local, remote = sc.local.node_names(), sc.remote.node_names()
    assert local and len(local) == len(remote)
    assert all(n.startswith("/local/visual/") for n in local)
    assert all(n.startswith("/remote/visual/") for n in remote)
    rgb = np.array(REMOTE_RGBA[:3]) * 255
    for n in remote:
        np.testing.assert_allclose(np.asarray(sc.remote.viz.frames[n].color, float), rgb,
                                   atol=1.0)
    if arm == "planar2":  # the local keeps its URDF materials (blue links)
        link = sc.local.viz.frames["/local/visual/link1_1"]
        assert np.asarray(link.color)[2] > np.asarray(link.color)[0] + 100
    # side by side: the remote's root is shifted along +x by more than the arm's reach
    assert sc.remote.offset[0] > sc.reach_m


def test_show_places_the_nodes_at_the_forward_kinematics(server: Any) -> None:
    sc = Scene(server, "planar2", "planar2", None)
    q = np.array([0.4, -0.7])
    sc.show_remote(q)
    arm = Arm.load("planar2")
    gm = visual_model(arm, "planar2")
    gd = gm.createData()
    pin.forwardKinematics(arm.model, arm.data, q)
    pin.updateGeometryPlacements(arm.model, arm.data, gm, gd)
    k = gm.getGeometryId("ee_0")
    node = sc.remote.viz.frames["/remote/visual/ee_0"]
    np.testing.assert_allclose(node.position, gd.oMg[k].translation, atol=1e-6)
    # the scene position of the remote EE is the arm's EE plus the root's offset
    np.testing.assert_allclose(sc.remote.ee_world(), arm.ee_position(q) + sc.remote.offset)


def test_ghost_layout_overlays_the_remote_translucent(server: Any) -> None:
    sc = Scene(server, "planar2", "planar2", None, SceneOptions(layout="ghost"))
    assert not sc.remote.offset.any()
    assert all(sc.remote.viz.frames[n].opacity < 1.0 for n in sc.remote.node_names())


def test_joint_wall_lies_along_the_stop_angle(server: Any) -> None:
    env = EnvironmentSpec(kind="joint-wall", joint=0, position_rad=0.5, side="upper")
    sc = Scene(server, "planar2", "planar2", env)
    assert sc.wall is not None
    # the wall's centre is on the ray the first link points along at q1 = 0.5 rad
    # (planar2: +y axis, positive q turns +x toward −z)
    c = np.asarray(sc.wall.position)
    ray = np.array([np.cos(0.5), 0.0, -np.sin(0.5)])
    np.testing.assert_allclose(c / np.linalg.norm(c), ray, atol=1e-9)


def test_contact_force_is_the_walls_force_at_the_end_effector() -> None:
    arm = Arm.load("planar2")
    q = np.array([0.3, 0.4])
    F = np.array([-12.0, 0.0, 3.0])  # the plane wall's force on the EE (x–z plane)
    tau_e = -(arm.ee_jacobian(q).T @ F)  # teleopnet.environment's τ_e
    np.testing.assert_allclose(contact_force(arm, q, tau_e), F, atol=1e-9)


def test_arrows_felt_is_the_reaction_of_the_feedback_force(server: Any) -> None:
    sc = Scene(server, "planar2", "planar2", None)
    sc.show_local([0.3, 0.4])
    assert sc.show_felt_force([10.0, 0.0, 0.0]) == pytest.approx(10.0)
    p = np.asarray(sc.felt.points)[0]
    assert p[1][0] < p[0][0]  # felt = −force: points along −x
    np.testing.assert_allclose(p[0], sc.local.ee_world(), atol=1e-6)
    assert sc.felt.visible
    sc.show_felt_force(None)
    assert not sc.felt.visible
    assert sc.show_contact_force([0.0, 0.0]) == 0.0 and not sc.contact.visible

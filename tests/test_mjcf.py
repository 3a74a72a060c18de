"""The generated MJCF: torque motors only, no constraints that hold the robot, contact geometry from the spec."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from upright.errors import SceneError, SimulationError
from upright.model import RobotModel
from upright.sim.mjcf import ENV_CONAFFINITY, ENV_CONTYPE, SOLE_THICKNESS, PhysicsConfig, build_mjcf
from upright.sim.scene import ChairScene, FloorScene, WallScene, default_scene


@pytest.mark.parametrize("kind", ["floor", "wall", "chair"])
def test_only_plain_motors_and_no_equality(robot: RobotModel, kind: str) -> None:
    xml = build_mjcf(robot, default_scene(kind))
    root = ET.fromstring(xml)
    assert root.find("equality") is None
    assert not {e.tag for e in root.iter()} & {"weld", "connect", "position", "velocity", "general", "mocap"}
    actuators = list(root.find("actuator"))  # type: ignore[arg-type]
    assert {a.tag for a in actuators} == {"motor"}
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.neq == 0
    assert m.nu == m.nv - 6 == robot.n_joints
    assert m.njnt == robot.n_joints + 1 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    np.testing.assert_array_equal(m.actuator_gaintype, mujoco.mjtGain.mjGAIN_FIXED)
    np.testing.assert_array_equal(m.actuator_biastype, mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_array_equal(m.actuator_dyntype, mujoco.mjtDyn.mjDYN_NONE)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_allclose(m.actuator_biasprm, 0.0)
    np.testing.assert_allclose(m.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_trntype, mujoco.mjtTrn.mjTRN_JOINT)


def test_soles_and_hands_match_the_spec(robot: RobotModel) -> None:
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot, FloorScene()))
    d = mujoco.MjData(m)
    for sole in robot.spec.soles:
        g = m.geom(sole.name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        lx, ly = sole.size
        np.testing.assert_allclose(g.size, [lx / 2, ly / 2, SOLE_THICKNESS / 2])
    for hand in robot.spec.hands:
        g = m.geom(hand.name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        np.testing.assert_allclose(g.size[0], hand.radius)
    # At the standing pose the sole boxes' bottom faces lie on the floor and span the spec's rectangles.
    from upright.sim.simulator import Simulator

    sim = Simulator(robot, FloorScene())
    sim.reset(robot.standing_configuration())
    d = sim.data
    for sole in robot.spec.soles:
        g = m.geom(sole.name).id
        corners = []
        for sx in (-1, 1):
            for sy in (-1, 1):
                local = np.array([sx, sy, -1.0]) * m.geom_size[g]
                corners.append(d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ local)
        corners_arr = np.array(corners)
        # within 5 um: iCub's URDF legs differ by 2e-5 rad at the standing pose (its right sole is pitched by
        # that when the left is level), 1.7 um at the toe
        np.testing.assert_allclose(corners_arr[:, 2], 0.0, atol=5e-6)
        site = d.site(sole.name).xpos
        np.testing.assert_allclose(corners_arr[:, 0].min() - site[0], sole.x_range[0], atol=1e-6)
        np.testing.assert_allclose(corners_arr[:, 0].max() - site[0], sole.x_range[1], atol=1e-6)


def test_robot_does_not_collide_with_itself(robot: RobotModel) -> None:
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot, ChairScene()))
    robot_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and (m.geom_contype[g] or m.geom_conaffinity[g])]
    env_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    assert len(robot_geoms) > 2 * robot.n_joints // 3  # links carry collision shapes, not only feet and hands
    for a in robot_geoms:
        for b in robot_geoms:
            assert not (m.geom_contype[a] & m.geom_conaffinity[b])
        for b in env_geoms:
            assert m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]
    visual = [g for g in range(m.ngeom) if m.geom_group[g] == 2]
    assert visual and all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in visual)


def test_scene_dimensions_come_from_the_config(talos: RobotModel) -> None:
    wall = WallScene(wall_distance=0.65, hand_friction=0.45)
    m = mujoco.MjModel.from_xml_string(build_mjcf(talos, wall))
    g = m.geom("wall")
    assert g.pos[0] - g.size[0] == pytest.approx(0.65)
    assert g.friction[0] == pytest.approx(0.45)
    assert m.geom_contype[g.id] == ENV_CONTYPE and m.geom_conaffinity[g.id] == ENV_CONAFFINITY
    chair = ChairScene(seat_height=0.5, seat_front=-0.2, armrests=False)
    m = mujoco.MjModel.from_xml_string(build_mjcf(talos, chair))
    seat = m.geom("seat")
    assert seat.pos[2] + seat.size[2] == pytest.approx(0.5)
    assert seat.pos[0] + seat.size[0] == pytest.approx(-0.2)
    with pytest.raises(KeyError):
        m.geom("armrest_left")


def test_a_tilted_seat_has_its_front_edge_where_asked_and_legs_up_to_it(talos: RobotModel) -> None:
    tilt = np.radians(20.0)
    chair = ChairScene(seat_height=0.4, seat_front=-0.15, seat_tilt=20.0, armrests=False)
    m = mujoco.MjModel.from_xml_string(build_mjcf(talos, chair))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    seat = m.geom("seat")
    rot = d.geom_xmat[seat.id].reshape(3, 3)
    np.testing.assert_allclose(rot[:, 2], [np.sin(tilt), 0.0, np.cos(tilt)], atol=1e-9)  # the top's normal
    front_top = d.geom_xpos[seat.id] + rot @ (seat.size * np.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(front_top[[0, 2]], [-0.15, 0.4], atol=1e-9)
    back_top = d.geom_xpos[seat.id] + rot @ (seat.size * np.array([-1.0, 0.0, 1.0]))
    assert back_top[0] == pytest.approx(chair.seat_back) and back_top[2] == pytest.approx(chair.seat_top(back_top[0]))
    for fb in ("front", "back"):
        leg = m.geom(f"chair_leg_{fb}_left")
        x, top = leg.pos[0], leg.pos[2] + leg.size[2]
        underside = chair.seat_top(x) - chair.seat_thickness / np.cos(tilt)
        assert leg.pos[2] - leg.size[2] == pytest.approx(0.0)  # on the floor
        assert top == pytest.approx(underside)  # up to the slab's underside above its centre line


def test_physics_config_is_applied_and_checked(talos: RobotModel) -> None:
    physics = PhysicsConfig(timestep=0.0005, joint_friction_scale=0.0, mass_scale=1.1)
    m = mujoco.MjModel.from_xml_string(build_mjcf(talos, FloorScene(), physics))
    assert m.opt.timestep == pytest.approx(0.0005)
    np.testing.assert_allclose(m.dof_frictionloss, 0.0)
    assert float(np.sum(m.body_mass)) == pytest.approx(1.1 * talos.mass)
    with pytest.raises(SimulationError, match="timestep"):
        PhysicsConfig(timestep=0.002)
    with pytest.raises(SceneError, match=r"scene.wall_distance must be in \[0.2, 3\], got -1"):
        WallScene(wall_distance=-1.0)
    with pytest.raises(SceneError, match="unknown scene"):
        default_scene("ramp")
    with pytest.raises(SceneError, match=r"scene.seat_friction must be in \(0, 2\], got 0"):
        ChairScene(seat_friction=0.0)


def test_link_perturbation_is_seeded_bounded_and_per_link(talos: RobotModel) -> None:
    scene = FloorScene()
    nominal = build_mjcf(talos, scene)
    assert build_mjcf(talos, scene, PhysicsConfig(perturbation_seed=5)) == nominal  # no spread: the URDF's values
    config = PhysicsConfig(link_mass_spread=0.05, link_com_spread=0.01, perturbation_seed=3)
    xml = build_mjcf(talos, scene, config)
    assert xml == build_mjcf(talos, scene, config)
    assert xml != build_mjcf(
        talos, scene, PhysicsConfig(link_mass_spread=0.05, link_com_spread=0.01, perturbation_seed=4)
    )
    m0, m1 = mujoco.MjModel.from_xml_string(nominal), mujoco.MjModel.from_xml_string(xml)
    heavy = m0.body_mass > 1e-6
    ratio = m1.body_mass[heavy] / m0.body_mass[heavy]
    assert 0.95 <= ratio.min() and ratio.max() <= 1.05
    assert ratio.std() > 0.015  # each link its own factor (uniform on +-5 %: std 2.9 %)
    np.testing.assert_allclose(m1.body_inertia[heavy], m0.body_inertia[heavy] * ratio[:, None], rtol=1e-6)
    shift = np.abs(m1.body_ipos - m0.body_ipos)[heavy]
    assert shift.max() <= 0.01 + 1e-9 and shift.max() > 0.008
    assert abs(m1.body_mass.sum() / m0.body_mass.sum() - 1.0) < 0.05
    with pytest.raises(SimulationError, match="link_mass_spread"):
        PhysicsConfig(link_mass_spread=1.0)


SHANKS = {
    "talos": ("leg_left_4_link", "leg_right_4_link"),
    "g1": ("left_knee_link", "right_knee_link"),
    "icub": ("l_lower_leg", "r_lower_leg"),
}


def test_capsule_links_get_the_capsule_of_their_box(robot: RobotModel) -> None:
    """Each robot's shanks as `RobotSpec.collision_capsule_links`: the capsule spans the fitted box's length
    along its long axis, and its rounded ends leave out the box's corners (G1's shank box's corners reach the
    floor as the shank tilts forward from a sitting pose)."""
    links = SHANKS[robot.spec.name]
    capsuled = RobotModel(dataclasses.replace(robot.spec, collision_capsule_links=links), with_geometry=True)
    boxed = RobotModel(dataclasses.replace(robot.spec, collision_capsule_links=()), with_geometry=True)
    boxes = mujoco.MjModel.from_xml_string(build_mjcf(boxed, FloorScene()))
    capsules = mujoco.MjModel.from_xml_string(build_mjcf(capsuled, FloorScene()))
    assert capsules.ngeom == boxes.ngeom
    changed = [g for g in range(boxes.ngeom) if capsules.geom_type[g] != boxes.geom_type[g]]
    assert len(changed) == len(links)
    for g in changed:
        c, b = capsules.geom(g), boxes.geom(g)
        assert c.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE and b.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        assert capsules.body(c.bodyid[0]).name in links
        np.testing.assert_allclose(c.pos, b.pos, atol=1e-9)
        radius, half_length = c.size[:2]
        assert radius + half_length == pytest.approx(b.size.max(), rel=1e-6)  # the box's length
        corner = b.size  # a corner of the box, in the shared principal frame (the capsule along z)
        axial = max(abs(corner[2]) - half_length, 0.0)
        assert np.hypot(np.hypot(corner[0], corner[1]), axial) > radius  # outside the capsule

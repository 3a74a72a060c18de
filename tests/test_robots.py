"""Robot specs: they describe the URDF they name, and bad names or files give clear errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from upright.errors import RobotSpecError
from upright.model import RobotModel
from upright.robots import get_robot_spec
from upright.robots.spec import SoleSpec


def test_groups_partition_the_actuated_joints(robot: RobotModel) -> None:
    spec = robot.spec
    grouped = spec.actuated_joints
    assert len(grouped) == len(set(grouped)) == robot.n_joints
    assert set(grouped) == set(robot.joint_names)
    assert not set(spec.locked_joints) & set(grouped)
    assert {"legs", "torso", "arms"} <= set(spec.joint_groups)
    assert set(spec.elbows) <= set(spec.joint_groups["arms"])
    assert np.all(robot.effort_limit > 0) and np.all(robot.position_lower < robot.position_upper)


def test_talos_model_matches_the_urdf_facts(talos: RobotModel) -> None:
    assert talos.mass == pytest.approx(90.27, abs=0.01)
    assert talos.n_joints == 28  # 32 URDF joints less 2 grippers and 2 head joints
    assert talos.effort_limit[talos.joint_index("arm_left_2_joint")] == pytest.approx(22.32)
    assert talos.effort_limit[talos.joint_index("leg_left_4_joint")] == pytest.approx(300.0)
    sole = talos.spec.soles[0]
    assert sole.size == pytest.approx((0.213, 0.134))
    com = talos.com(talos.standing_configuration())
    assert 0.85 < com[2] < 0.90 and abs(com[0]) < 0.02


def test_elbow_straight_angle_is_where_the_arm_is_longest(robot: RobotModel) -> None:
    """The spec's straight-elbow angle maximizes the shoulder-centre to hand-contact distance."""
    spec = robot.spec
    for elbow, shoulder, hand in zip(spec.elbows, spec.shoulder_links, spec.hands, strict=True):
        i = robot.joint_index(elbow)
        q = pin.neutral(robot.model)
        angles = np.linspace(robot.position_lower[i], robot.position_upper[i], 1201)
        lengths = []
        for angle in angles:
            q[7 + i] = angle
            lengths.append(
                np.linalg.norm(
                    robot.frame_placement(q, shoulder).translation - robot.frame_placement(q, hand.name).translation
                )
            )
        assert angles[int(np.argmax(lengths))] == pytest.approx(spec.elbow_straight, abs=0.01)


def test_unknown_robot_names_the_known_ones() -> None:
    with pytest.raises(RobotSpecError, match=r"unknown robot 'toro' \(known: g1, icub, talos\)"):
        get_robot_spec("toro")


def test_missing_urdf_is_one_clear_error(tmp_path: Path) -> None:
    spec = dataclasses.replace(get_robot_spec("talos"), urdf=tmp_path / "nope.urdf")
    with pytest.raises(RobotSpecError, match="URDF not found at .*nope.urdf"):
        RobotModel(spec)


def test_spec_joint_that_is_not_in_the_urdf_is_named() -> None:
    spec = get_robot_spec("talos")
    groups = dict(spec.joint_groups)
    groups["arms"] = (*groups["arms"], "arm_left_8_joint")
    with pytest.raises(RobotSpecError, match="arm_left_8_joint"):
        RobotModel(dataclasses.replace(spec, joint_groups=groups))


def test_sole_ranges_are_checked() -> None:
    with pytest.raises(RobotSpecError, match="min < max"):
        SoleSpec("foot", "link", (0, 0, 0), x_range=(0.1, -0.1), y_range=(-0.05, 0.05))


def test_a_contact_on_the_base_has_no_limb_and_a_thigh_its_leg() -> None:
    pelvis = SoleSpec(
        name="pelvis_seat", parent_link="pelvis", offset=(0.0, 0.0, -0.16), x_range=(-0.06, 0.06), y_range=(-0.06, 0.06)
    )
    g1 = RobotModel(dataclasses.replace(get_robot_spec("g1"), seat=(pelvis,)), with_seat=True)
    assert g1.limb_joints("pelvis_seat").size == 0
    talos = RobotModel(get_robot_spec("talos"), with_seat=True)
    names = [talos.joint_names[j] for j in talos.limb_joints("left_thigh")]
    assert names == ["leg_left_1_joint", "leg_left_2_joint", "leg_left_3_joint"]

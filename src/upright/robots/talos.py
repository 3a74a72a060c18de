"""PAL Robotics Talos (``talos_reduced.urdf`` of `example-robot-data`): 1.75 m, 90 kg, torque-controlled.

Choices, with their reasons:

- **Locked joints.** The two gripper joints (1 Nm motors driving the fingers) are locked closed at 0 rad: the
  fingers take no part in standing up, and the sphere of the hand contact replaces the gripper geometry. The two
  head joints are locked at 0 rad: the head is a sensor mount whose 8 and 4 Nm motors would only add free
  degrees of freedom to the joint impedance. Locking removes the joint from both models alike (Pinocchio's
  ``buildReducedModel`` and the generated MJCF); it is not a weld to the world. 28 actuated joints remain.
- **Sole.** 0.213 m x 0.134 m, x from -0.113 to +0.100 m and y ±0.067 m around the sole frame
  ``left_sole_link`` (0.107 m below the ankle), measured from the foot collision mesh
  (``shared/notes/talos-static-feasibility.md``).
- **Hand contact.** 8 cm beyond ``gripper_*_base_link`` along its local -z, i.e. on the forearm axis, so that a
  push along the arm loads the shoulder and elbow and not the 6.6 Nm wrist. A 2 cm sphere there.
- **Elbow.** ``arm_*_4_joint`` (range [-2.356, 0] rad). The arm is singular (it can no longer lengthen) where
  the distance from the shoulder centre (``arm_*_3_link`` origin) to the hand contact point peaks: at
  -0.119 rad, not 0, because of the elbow's link offsets (checked in ``tests/test_robots.py``).
- **Seat.** The backs of the thighs: on each ``leg_*_3_link`` a 0.15 m x 0.12 m rectangle 8 mm outside the
  rear face of the thigh's fitted collision box (at x = -0.067 m in the link frame), centred on the box along y
  (y = ±0.041 m) and from 5 cm above to 10 cm below the hip axis along the thigh: the buttock end, so that a
  seat can carry the robot behind its CoM (what lets the push accelerate it toward the feet) and its front
  edge can stay clear of the calves. Its frame's x points along
  the thigh toward the knee, its z out of the seat into the thigh. (The pelvis box cannot be the seat: the hip
  axes lie 8 cm below it, so a sitting Talos rests on its thighs.)
- **Hip links.** ``leg_*_1_link`` and ``leg_*_2_link`` (hip yaw and roll, inside the pelvis) get no collision
  box: their fitted boxes reach 3 cm below their meshes, below the thighs of a sitting Talos, and the pelvis and
  thigh boxes cover the region anyway.
- **Armature.** 0.1 kg m² on every joint: the SRDF's rotor parameters (rotor inertia 1e-5 kg m², gear
  ratio 100, reflected as 1e-5 x 100²).
- **Standing pose.** The SRDF's ``half_sitting`` configuration without its ankle roll of -0.0017 rad, which
  has the same sign on both legs and so cannot leave both soles flat on the floor at once.
"""

from __future__ import annotations

from upright.robots.data import package_dirs, robot_file
from upright.robots.spec import HandSpec, RobotSpec, SoleSpec

_LEGS = tuple(f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7))
_ARMS = tuple(f"arm_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 8))

_HALF_SITTING = {
    **{f"leg_{s}_3_joint": -0.411354 for s in ("left", "right")},
    **{f"leg_{s}_4_joint": 0.859395 for s in ("left", "right")},
    **{f"leg_{s}_5_joint": -0.448041 for s in ("left", "right")},
    "torso_2_joint": 0.006761,  # ankle roll (leg_*_6) of the SRDF dropped: see the module docstring
    "arm_left_1_joint": 0.25847,
    "arm_left_2_joint": 0.173046,
    "arm_left_3_joint": -0.0002,
    "arm_left_4_joint": -0.525366,
    "arm_left_7_joint": 0.1,
    "arm_right_1_joint": -0.25847,
    "arm_right_2_joint": -0.173046,
    "arm_right_3_joint": 0.0002,
    "arm_right_4_joint": -0.525366,
    "arm_right_7_joint": 0.1,
}


def _sole(side: str) -> SoleSpec:
    return SoleSpec(
        name=f"{side}_foot",
        parent_link=f"leg_{side}_6_link",
        offset=(0.0, 0.0, -0.107),
        x_range=(-0.113, 0.100),
        y_range=(-0.067, 0.067),
    )


# Seat frame axes in the thigh link: x = -z_link (toward the knee), y = y_link, z = x_link (out of the seat).
_THIGH_SEAT_ROTATION = (0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0)


def _thigh(side: str) -> SoleSpec:
    sign = 1.0 if side == "left" else -1.0
    return SoleSpec(
        name=f"{side}_thigh",
        parent_link=f"leg_{side}_3_link",
        offset=(-0.0746, sign * 0.041, -0.10),
        x_range=(-0.15, 0.0),
        y_range=(-0.06, 0.06),
        rotation=_THIGH_SEAT_ROTATION,
    )


def _hand(side: str) -> HandSpec:
    gripper_links = tuple(
        f"gripper_{side}_{part}"
        for part in (
            "base_link",
            "inner_double_link",
            "fingertip_1_link",
            "fingertip_2_link",
            "inner_single_link",
            "fingertip_3_link",
            "motor_double_link",
            "motor_single_link",
        )
    )
    return HandSpec(
        name=f"{side}_hand",
        parent_link=f"gripper_{side}_base_link",
        offset=(0.0, 0.0, -0.08),
        radius=0.02,
        replaces_collision_of=gripper_links,
    )


def talos() -> RobotSpec:
    return RobotSpec(
        name="talos",
        urdf=robot_file("talos_data/robots/talos_reduced.urdf"),
        package_dirs=package_dirs(),
        soles=(_sole("left"), _sole("right")),
        hands=(_hand("left"), _hand("right")),
        seat=(_thigh("left"), _thigh("right")),
        sitting_pose={
            **{f"leg_{s}_3_joint": -1.6 for s in ("left", "right")},
            **{f"leg_{s}_4_joint": 1.9 for s in ("left", "right")},
            **{f"leg_{s}_5_joint": -0.35 for s in ("left", "right")},
        },
        locked_joints={
            "gripper_left_joint": 0.0,
            "gripper_right_joint": 0.0,
            "head_1_joint": 0.0,
            "head_2_joint": 0.0,
        },
        joint_groups={
            "legs": _LEGS,
            "torso": ("torso_1_joint", "torso_2_joint"),
            "arms": _ARMS,
        },
        elbows=("arm_left_4_joint", "arm_right_4_joint"),
        elbow_straight=-0.119,
        shoulder_links=("arm_left_3_link", "arm_right_3_link"),
        torso_link="torso_2_link",
        standing_pose=_HALF_SITTING,
        armature=0.1,
        collision_skip_links=tuple(f"leg_{s}_{i}_link" for s in ("left", "right") for i in (1, 2)),
    )

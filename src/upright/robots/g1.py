"""Unitree G1 (``g1_29dof_rev_1_0.urdf`` of `example-robot-data`): 1.3 m, 33 kg, 29 joints (25 actuated here).

The second shipped robot (scenarios ``g1-wall``, ``g1-chair``, ``g1-wall-50n``), and the check that nothing
downstream is Talos-specific: it passes the same consistency tests. Choices:

- **Locked joints.** The wrist pitch and yaw joints (5 N m motors) are locked at 0 rad: a hand pushing on a
  wall with 60 N through the contact point 15 cm beyond them would need 9 N m, more than their 3.75 N m
  (75 %); the run's wrench QP had to relax their torque rows for 50 ms at every hand release. Locked, the push
  loads the 25 N m elbow and shoulder joints, as on Talos (whose point lies on the forearm axis). Locking
  removes the joint from both models alike; 25 actuated joints remain.
- **Sole.** The URDF models each foot by four 5 mm spheres at x ∈ {-0.05, 0.12}, y = ±0.025..0.03, z = -0.03
  in ``*_ankle_roll_link``; the sole frame is put 0.035 m below that link (the spheres' bottom) and 0.035 m
  ahead of it, at the middle of the spheres, so that the rectangle x ±0.085 m, y ±0.03 m is centred on it: the
  paper's x_cor (half the foot length) is then 0.085 m toward the toes and the heel alike, and the world
  origin (midway between the sole frames) is the middle of the feet, 3.5 cm ahead of the ankles.
- **Hand contact.** The origin of ``*_wrist_yaw_link`` shifted 0.15 m along its x axis (the forearm axis), a 2 cm
  sphere whose surface is where the rubber hand ends (0.173 m: its visual mesh), so that the hand's tip, not a
  point inside the hand, meets the wall; the hand links' collision geometry is replaced by it.
- **Elbow.** ``*_elbow_joint`` (range [-1.047, 2.094] rad); the shoulder-centre (``*_shoulder_yaw_link``
  origin) to hand-contact distance peaks at 1.342 rad, the straight arm (checked in ``tests/test_robots.py``).
- **Seat.** G1 sits on its pelvis, not on its thighs: the underside of ``pelvis_contour_link`` (its mesh 0.152 m
  below the pelvis origin, 5 cm below the hip axes) is the lowest point of the hips with the thighs level (the
  hip roll link's mesh then ends 4 cm above it, the thigh's at the same height but 0.33 m forward, at the knee).
  The seat surface is the underside of the box MuJoCo fits to that mesh (0.154 m below the origin, x
  -0.059..0.063 m, y ±0.068 m in the pelvis frame), so a sitting G1 leans forward by its waist, its pelvis flat
  on the seat.
- **Hip links.** ``*_hip_pitch_link`` and ``*_hip_roll_link`` get no collision box: with the thigh level, the box
  MuJoCo fits to the hip roll link's mesh reaches about 10 cm below the mesh, 6 cm below the pelvis's underside,
  and would carry a sitting G1 on its corners; the pelvis and thigh boxes cover the region. The shanks
  (``*_knee_link``) get capsules, not boxes: a bent shank's box corners reach the floor while the foot is flat.
- **Sitting pose** (the sitting inverse kinematics' start): knees 1.9 rad, hips -1.5, ankles -0.4, the waist
  pitched forward by 0.3 rad, the shoulders pitched by 0.8 rad, the elbows at -0.1 rad. From the standing
  arms the solver lands in a twisted posture (waist yaw -0.3 to -0.6 rad) with the hands on low armrests.
- **Armature.** 0.01 kg m² (no rotor data ships with the URDF; a typical reflected inertia of its actuators).
- **Standing pose.** Knees bent by 0.3 rad, hip and ankle pitch sharing the bend.
"""

from __future__ import annotations

from upright.robots.data import package_dirs, robot_file
from upright.robots.spec import HandSpec, RobotSpec, SoleSpec

_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll")


def _sole(side: str) -> SoleSpec:
    return SoleSpec(
        name=f"{side}_foot",
        parent_link=f"{side}_ankle_roll_link",
        offset=(0.035, 0.0, -0.035),
        x_range=(-0.085, 0.085),
        y_range=(-0.03, 0.03),
    )


def _hand(side: str) -> HandSpec:
    return HandSpec(
        name=f"{side}_hand",
        parent_link=f"{side}_wrist_yaw_link",
        offset=(0.15, 0.0, 0.0),
        radius=0.02,
        replaces_collision_of=(f"{side}_wrist_yaw_link", f"{side}_hand_palm_link"),
    )


def _pelvis_seat() -> SoleSpec:
    return SoleSpec(
        name="pelvis_seat",
        parent_link="pelvis",
        offset=(0.0, 0.0, -0.154),
        x_range=(-0.059, 0.063),
        y_range=(-0.068, 0.068),
    )


def g1() -> RobotSpec:
    standing = {}
    for side in ("left", "right"):
        standing[f"{side}_hip_pitch_joint"] = -0.15
        standing[f"{side}_knee_joint"] = 0.3
        standing[f"{side}_ankle_pitch_joint"] = -0.15
        standing[f"{side}_elbow_joint"] = 0.5
    standing["left_shoulder_roll_joint"] = 0.15
    standing["right_shoulder_roll_joint"] = -0.15
    return RobotSpec(
        name="g1",
        urdf=robot_file("g1_description/urdf/g1_29dof_rev_1_0.urdf"),
        package_dirs=package_dirs(),
        soles=(_sole("left"), _sole("right")),
        hands=(_hand("left"), _hand("right")),
        locked_joints={f"{side}_wrist_{j}_joint": 0.0 for side in ("left", "right") for j in ("pitch", "yaw")},
        joint_groups={
            "legs": tuple(f"{s}_{j}_joint" for s in ("left", "right") for j in _LEG),
            "torso": ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"),
            "arms": tuple(f"{s}_{j}_joint" for s in ("left", "right") for j in _ARM),
        },
        elbows=("left_elbow_joint", "right_elbow_joint"),
        elbow_straight=1.342,
        shoulder_links=("left_shoulder_yaw_link", "right_shoulder_yaw_link"),
        torso_link="torso_link",
        standing_pose=standing,
        seat=(_pelvis_seat(),),
        sitting_pose={
            **{f"{s}_hip_pitch_joint": -1.5 for s in ("left", "right")},
            **{f"{s}_knee_joint": 1.9 for s in ("left", "right")},
            **{f"{s}_ankle_pitch_joint": -0.4 for s in ("left", "right")},
            **{f"{s}_shoulder_pitch_joint": 0.8 for s in ("left", "right")},
            **{f"{s}_elbow_joint": -0.1 for s in ("left", "right")},
            "waist_pitch_joint": 0.3,
        },
        armature=0.01,
        collision_skip_links=tuple(f"{s}_hip_{j}_link" for s in ("left", "right") for j in ("pitch", "roll")),
        collision_capsule_links=("left_knee_link", "right_knee_link"),
    )

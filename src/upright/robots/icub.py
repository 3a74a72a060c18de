"""IIT iCub (``icub_reduced.urdf`` of `example-robot-data`): 1.04 m, 28 kg, torque-controlled (the robot whole-body
torque control was developed on), 29 joints (23 actuated here). The third shipped robot, added with this spec
and nothing iCub-specific elsewhere (scenario ``icub-wall``).

Choices, with their reasons:

- **Locked joints.** The wrists (``*_wrist_prosup``, ``*_wrist_pitch``, ``*_wrist_yaw``: 0.45-0.65 N m motors)
  are locked at 0 rad: a hand pushing on a wall with 30 N through a point 5 cm beyond them would need 1.5 N m.
  Locked, the push loads the 20 N m elbow and the shoulders, as on Talos and G1.
- **Base.** iCub's ``root_link`` has its x axis pointing backward; nothing depends on it: the standing pose is
  grounded on the sole frames (x forward), which turns the base by 180 deg about z.
- **Sole.** The URDF's ``*_sole`` frame (x forward, z up) lies under the heel: the foot's collision mesh spans
  x from -0.029 to +0.127 m and y ±0.03 m in it. The sole frame here is that frame moved 0.049 m forward, to
  the middle of that rectangle (x ±0.078 m), so that the paper's x_cor is half the foot length toward the toes
  and the heel alike; it is given on ``*_foot``, the link that carries the foot's mesh (which the sole's box
  replaces), as its pose there: 2.27 cm ahead, 1.43 cm below, turned 180 deg about x (``*_foot``'s z points
  down).
- **Hand contact.** A 2 cm sphere on the forearm axis 5 cm beyond the wrist (``*_hand`` origin), whose surface
  is where the hand's mesh ends (0.069 m); the hand links' collision meshes are replaced by it.
- **Elbow.** ``*_elbow`` (range [0.10, 1.85] rad, bent positive); the shoulder-to-hand distance is largest at
  0.179 rad (the elbow axis lies 1.5 cm off the forearm axis), inside the range (checked in ``tests/test_robots.py``).
- **Inertias.** The URDF gives the right leg's hip, thigh, shank and ankle-pitch links no rotational inertia
  (zeros, with their masses and CoMs); they take their left twins' mirrored (`RobotSpec.mirrored_inertias`).
  Its ``root_link`` (4.7 kg) has 1e-6 kg m^2; it is kept: the rest of the body gives the base its inertia.
- **Meshes.** Collada files declaring ``Y_UP``: `upright.sim.meshes` writes them into the MJCF turned z-up.
- **Armature.** 0.01 kg m^2 (no rotor data ships with the URDF; as on G1).
- **Standing pose.** Knees bent by 0.4 rad, hip and ankle pitch sharing the bend; the arms 0.25 rad out.
"""

from __future__ import annotations

from upright.robots.data import package_dirs, robot_file
from upright.robots.spec import HandSpec, RobotSpec, SoleSpec

_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
_WRIST = ("wrist_prosup", "wrist_pitch", "wrist_yaw")
_BARE = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch")  # right-leg joints whose links lack inertia


def _sole(side: str) -> SoleSpec:
    return SoleSpec(
        name=f"{side}_foot",
        parent_link=f"{side[0]}_foot",
        offset=(0.0227, 0.0, -0.0143),
        rotation=(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        x_range=(-0.078, 0.078),
        y_range=(-0.03, 0.03),
    )


def _hand(side: str) -> HandSpec:
    return HandSpec(
        name=f"{side}_hand",
        parent_link=f"{side[0]}_hand",
        offset=(0.05, 0.0, 0.0),
        radius=0.02,
        replaces_collision_of=(f"{side[0]}_hand",),
    )


def icub() -> RobotSpec:
    standing: dict[str, float] = {}
    for s in "lr":
        standing[f"{s}_hip_pitch"] = 0.2
        standing[f"{s}_knee"] = -0.4
        standing[f"{s}_ankle_pitch"] = -0.2
        standing[f"{s}_shoulder_roll"] = 0.25
        standing[f"{s}_elbow"] = 0.5
    return RobotSpec(
        name="icub",
        urdf=robot_file("icub_description/robots/icub_reduced.urdf"),
        package_dirs=package_dirs(),
        soles=(_sole("left"), _sole("right")),
        hands=(_hand("left"), _hand("right")),
        locked_joints={f"{s}_{j}": 0.0 for s in "lr" for j in _WRIST},
        joint_groups={
            "legs": tuple(f"{s}_{j}" for s in "lr" for j in _LEG),
            "torso": ("torso_pitch", "torso_roll", "torso_yaw"),
            "arms": tuple(f"{s}_{j}" for s in "lr" for j in _ARM),
        },
        elbows=("l_elbow", "r_elbow"),
        elbow_straight=0.179,
        shoulder_links=("l_shoulder_1", "r_shoulder_1"),
        torso_link="chest",
        standing_pose=standing,
        armature=0.01,
        mirrored_inertias={f"r_{j}": f"l_{j}" for j in _BARE},
    )

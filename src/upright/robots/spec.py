"""What `upright` needs to know about a humanoid beyond its URDF.

A `RobotSpec` names the URDF, the contact geometry (foot soles as rectangles in the sole frame, hand contact
points on the forearm axis), the joints locked out of the model, the joint groups, and a nominal standing pose.
Everything downstream (control model, MuJoCo model, controllers) reads the robot through this spec, so a new
humanoid is one new spec, not new code paths.

Frames: a sole frame has z along the sole normal pointing up out of the ground when standing and x pointing
forward; the sole rectangle is given in that frame. A hand contact point is given in the frame of a URDF link.
Units: metres, radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from upright.errors import RobotSpecError


@dataclass(frozen=True)
class SoleSpec:
    """A flat contact surface: a rectangle in the plane z = 0 of its frame, z the outward normal. A foot sole,
    or the back of a thigh that sits on a seat.

    Attributes:
        name: contact name, e.g. ``"left_foot"``.
        parent_link: URDF link the sole is rigidly attached to.
        offset: position of the sole frame origin in ``parent_link``'s frame (m).
        x_range: (min, max) extent of the sole along the sole frame's x axis (m).
        y_range: (min, max) extent along y (m).
        rotation: the sole frame's axes in ``parent_link``'s frame, as the columns of a rotation matrix given
            row by row (9 numbers); the identity for feet (Talos and G1 ankle frames are level at zero angle).
    """

    name: str
    parent_link: str
    offset: tuple[float, float, float]
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if not (self.x_range[0] < self.x_range[1] and self.y_range[0] < self.y_range[1]):
            raise RobotSpecError(f"sole {self.name!r}: ranges must be (min, max) with min < max")
        if len(self.rotation) != 9:
            raise RobotSpecError(f"sole {self.name!r}: rotation must have 9 entries (3x3, row by row)")

    @property
    def corners(self) -> tuple[tuple[float, float], ...]:
        """The four corners (x, y) in the sole frame, counter-clockwise from (x_min, y_min)."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.x_range[0] + self.x_range[1]), 0.5 * (self.y_range[0] + self.y_range[1]))

    @property
    def x_cor(self) -> float:
        """The paper's x_cor (m): the sole's reach from its frame origin along x on the shorter side (half the
        foot length for a centred sole), the CoP range (20) and the switch (17) take as the foot's edge."""
        return min(-self.x_range[0], self.x_range[1])

    @property
    def size(self) -> tuple[float, float]:
        return (self.x_range[1] - self.x_range[0], self.y_range[1] - self.y_range[0])


@dataclass(frozen=True)
class HandSpec:
    """A hand contact: a sphere whose centre is the point that pushes on a wall, chair or armrest.

    Attributes:
        name: contact name, e.g. ``"left_hand"``.
        parent_link: URDF link the point is rigidly attached to.
        offset: sphere centre in ``parent_link``'s frame (m); on the forearm axis so that a push along the
            arm does not load the weak wrist joints.
        radius: sphere radius (m). The physical contact is on the sphere surface, one radius from the point.
        replaces_collision_of: links whose URDF collision meshes are dropped from the MuJoCo model, because
            the sphere stands for them (a gripper would otherwise touch the wall before the sphere does).
    """

    name: str
    parent_link: str
    offset: tuple[float, float, float]
    radius: float
    replaces_collision_of: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.radius <= 0.0:
            raise RobotSpecError(f"hand {self.name!r}: radius must be positive")
        if math.hypot(*self.offset) < 1e-3:
            raise RobotSpecError(
                f"hand {self.name!r}: the offset must put the point on the forearm axis, beyond the wrist"
            )

    @property
    def wrist_axis(self) -> tuple[float, float, float]:
        """The forearm's axis at the hand, in the hand's frame (the parent link's axes): the unit vector from the
        contact point back to ``parent_link``'s origin. A hand pushing straight down along its forearm has it
        pointing up."""
        norm = math.hypot(*self.offset)
        return (-self.offset[0] / norm, -self.offset[1] / norm, -self.offset[2] / norm)


@dataclass(frozen=True)
class RobotSpec:
    """Everything `upright` needs about one humanoid.

    Attributes:
        name: registry name (``"talos"``).
        urdf: path of the URDF file.
        package_dirs: folders that ``package://`` mesh paths resolve against.
        soles: (left, right) foot soles.
        hands: (left, right) hand contact points.
        seat: the surfaces the robot sits on, e.g. the backs of both thighs (empty: the robot cannot sit).
        sitting_pose: joint name -> angle (rad) of a rough sitting pose, over the standing pose: where the
            inverse kinematics of a sitting posture starts.
        locked_joints: joint name -> locked angle (rad). These joints are removed from both the Pinocchio and
            the MuJoCo model (their links become rigid parts of the parent link); see each spec for why.
        joint_groups: group name -> joint names, for the groups ``legs``, ``torso``, ``arms``, ``head``, and any
            other the robot has. Every actuated joint belongs to exactly one group.
        elbows: (left, right) elbow joint names.
        elbow_straight: elbow angle (rad) at which the arm is straight: the distance from the shoulder centre to
            the hand contact point is largest there, and the arm cannot push further (the singularity).
        shoulder_links: (left, right) links whose origin is the shoulder's centre of rotation.
        torso_link: the upper-body link that external pushes act on.
        standing_pose: joint name -> angle (rad) of the nominal standing pose; joints left out are at 0.
        armature: rotor inertia reflected to every actuated joint (kg m^2), used by both models alike.
        collision_skip_links: links that get no collision geometry in MuJoCo (besides those replaced by the
            soles and hands), e.g. tiny sensor links.
        mirrored_inertias: joint name -> joint name: the body the first joint moves takes the rotational
            inertia (about its CoM) of the second's, mirrored across the base's x-z plane at the neutral
            configuration; its mass and CoM stay the URDF's. For a URDF that gives one side's links no
            rotational inertia (iCub's right leg), applied to both models alike.
        collision_capsule_links: links whose collision meshes MuJoCo replaces by the capsule it fits to their
            bounding box rather than by the box itself: long links (a shank) whose box's corners reach far
            beyond the mesh, into the floor as the shank tilts.
    """

    name: str
    urdf: Path
    package_dirs: tuple[Path, ...]
    soles: tuple[SoleSpec, SoleSpec]
    hands: tuple[HandSpec, HandSpec]
    locked_joints: Mapping[str, float]
    joint_groups: Mapping[str, tuple[str, ...]]
    elbows: tuple[str, str]
    elbow_straight: float
    shoulder_links: tuple[str, str]
    torso_link: str
    standing_pose: Mapping[str, float] = field(default_factory=dict)
    seat: tuple[SoleSpec, ...] = ()
    sitting_pose: Mapping[str, float] = field(default_factory=dict)
    armature: float = 0.0
    collision_skip_links: tuple[str, ...] = ()
    collision_capsule_links: tuple[str, ...] = ()
    mirrored_inertias: Mapping[str, str] = field(default_factory=dict)

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """All joints of all groups, in group order."""
        return tuple(j for group in self.joint_groups.values() for j in group)

    def check_files(self) -> None:
        """Raise `RobotSpecError` with one clear line when the URDF is missing."""
        if not self.urdf.is_file():
            raise RobotSpecError(f"robot {self.name!r}: URDF not found at {self.urdf}")

"""A whole-body recovery (`upright.linear_body.least_base_tilt`) played through the robot's nonlinear kinematics
and dynamics with the soles held (`upright capture --whole-body --nonlinear`): can the legs hold each of its
poses, and which ground wrench and joint torques does Pinocchio's dynamics ask for its motion?

The linear program keeps its bounds on the dynamics linearized at standing, which the fast recoveries of hard
shoves leave far behind (the base turning at several rad/s, tens of degrees from standing). Here each of the
recovery's instants ``phi(t)`` (the exact quadratic between its steps) becomes a pose by Gauss-Newton on the
legs and the base alone (`pose_at`): both soles where they stand, the CoM ``com_x`` ahead of the feet centre
and ``com_z`` above its standing height (its lateral place standing's), the base pitched by ``base`` about
world y, each joint flywheel's joints turned by its coordinate (signed as in `upright.capture.JointMotion`),
every other joint at its standing angle: the motions' own coordinates, as `upright.linear_body.state_coordinates`
reads them. The poses' rates and accelerations are central differences `CHECK_STEP` apart within a step; the
ground wrench is the centroidal momentum's rate plus the weight (Pinocchio's
`computeCentroidalMomentumTimeVariation`), its CoP along x about the feet centre on the soles' plane; the
torques are Pinocchio's inverse dynamics less that wrench, split evenly between the two soles (the motion is
left-right symmetric). A pose is lost where the legs cannot reach it, where a joint passes its range, or where
the legs' solution jumps (a singularity, such as the knees straight).

The program counts the CoM's place from the feet centre, over which the standing balance holds it, but is
linearized at the spec's standing posture, whose CoM may lie off that centre (Talos 0.6 cm ahead, G1 1.2 cm
and iCub 1.5 cm behind); the poses here put the CoM where the program counts it. So for G1 and iCub the two
differ at first order in the shove, not only at second (a 2 N s shove on the pelvis: 7 mm of CoP on G1, 0.3 mm
on Talos).

A recovery *holds* when every pose is held with its joints in their ranges, the CoP stays on the soles (the
program's CoP margin is the controller's slack, not physics), the normal force positive and every actuated
joint's torque within its URDF effort (the program's bound is 75 % of it, and on its own joints only: the
others, held, are not bounded there). A gentle recovery reproduces the linear model (its CoP within
millimetres, tests/test_recovery_check.py); where a recovery does not hold, the program's least tilt is that
of no motion the real body can make, and the true least tilt may be larger or smaller: only a nonlinear
program would tell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from upright.capture import CaptureError, standing_support
from upright.linear_body import BodyRecovery, LinearBody
from upright.model import RobotModel
from upright.physics import GRAVITY

POSE_TOLERANCE = 1e-9  # the pose's residual (m, rad) below which it is held
POSE_ITERATIONS = 30
POSE_JUMP = 0.05  # rad or m between consecutive poses (at most 2.5 ms apart) beyond which the legs' solution jumps
CHECK_STEP = 0.001  # s between the poses whose differences give a checked instant's rates and accelerations
# rad a joint may pass its limit: the program bounds the angles at its steps, and between them a joint turning at
# several rad/s passes them by up to its acceleration times step^2 / 8 (5 mrad at 400 rad/s^2 and 10 ms)
ANGLE_SLACK = 0.01


@dataclass(frozen=True)
class RecoveryCheck:
    """A recovery played through the nonlinear dynamics, per checked instant (SI units), up to the first pose
    that cannot be held.

    Attributes:
        t: the instants checked (s from the recovery's start): a quarter, a half and three quarters into each
            of its steps.
        cop: the ground wrench's CoP along x from the feet centre (m).
        normal_force: its vertical force (N; the linear program's is m g throughout).
        torque_ratio: the largest |tau_j| / effort_j over the actuated joints; ``torque_joint`` the URDF name
            of the joint where it is largest over the whole recovery (empty with no instant checked).
        sole_range: the soles' x range about the feet centre (m), their edges.
        lost_at: the first instant (s) whose pose cannot be held, or None; ``lost_because`` why (empty where
            none): the legs cannot reach it, their solution jumps (a singularity), or a joint is beyond its
            range.
    """

    t: np.ndarray
    cop: np.ndarray
    normal_force: np.ndarray
    torque_ratio: np.ndarray
    torque_joint: str
    sole_range: tuple[float, float]
    lost_at: float | None
    lost_because: str

    @property
    def cop_excursion(self) -> float:
        """How far (m) the CoP leaves the soles at worst (0 where it stays on them)."""
        lo, hi = self.sole_range
        if not len(self.cop):
            return 0.0
        return float(max(0.0, lo - self.cop.min(), self.cop.max() - hi))

    @property
    def holds(self) -> bool:
        """Every pose held, the CoP on the soles, the normal force positive, no torque beyond its effort."""
        return (
            self.lost_at is None
            and self.cop_excursion == 0.0
            and bool(np.all(self.normal_force > 0.0))
            and bool(np.all(self.torque_ratio <= 1.0))
        )


class _Poses:
    """`pose_at`'s fixed parts of one robot: the standing pose, its soles, CoM and base, the joints it solves
    (the base's and the legs') and each joint flywheel's joints."""

    def __init__(self, body: LinearBody, robot: RobotModel) -> None:
        model = robot.model
        self.robot, self.body, self.data = robot, body, model.createData()
        self.q0 = robot.standing_configuration()
        self.soles = [model.getFrameId(s.name) for s in robot.spec.soles]
        pin.framesForwardKinematics(model, self.data, self.q0)
        self.sole_placements = [self.data.oMf[f].copy() for f in self.soles]
        self.centre = np.mean([p.translation for p in self.sole_placements], axis=0)
        self.com0 = pin.centerOfMass(model, self.data, self.q0).copy()
        self.base0 = pin.Quaternion(self.q0[6], self.q0[3], self.q0[4], self.q0[5]).matrix()
        legs = [6 + int(j) for s in robot.spec.soles for j in robot.limb_joints(s.name)]
        self.free = np.r_[0:6, legs]
        self.wheels = [(i, [(iq, sign) for iq, _, sign in joints]) for i, joints in enumerate(body.wheel_joints, 3)]

    def pose(self, phi: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, float]:
        """``(q, residual)``: `pose_at` from ``start``."""
        model, data = self.robot.model, self.data
        q = start.copy()
        for i, joints in self.wheels:
            for iq, sign in joints:
                q[iq] = self.q0[iq] + sign * phi[i]
        ix, iz, ib = (self.body.index(m) for m in ("com_x", "com_z", "base"))
        com = np.array([self.centre[0] + phi[ix], self.com0[1], self.com0[2] + phi[iz]])
        base = pin.exp3(np.array([0.0, phi[ib], 0.0])) @ self.base0
        residual = np.inf
        for _ in range(POSE_ITERATIONS):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            placed = zip(self.soles, self.sole_placements, strict=True)
            errors = [pin.log6(p.inverse() * data.oMf[f]).vector for f, p in placed]
            rows = [pin.getFrameJacobian(model, data, f, pin.LOCAL) for f in self.soles]
            errors.append(pin.centerOfMass(model, data, q) - com)
            rows.append(pin.jacobianCenterOfMass(model, data, q))
            rotation = data.oMi[1].rotation
            errors.append(pin.log3(rotation @ base.T))  # the base's orientation error, world axes
            rows.append(np.hstack([np.zeros((3, 3)), rotation, np.zeros((3, model.nv - 6))]))
            error = np.concatenate(errors)
            residual = float(np.linalg.norm(error))
            if residual < POSE_TOLERANCE:
                break
            step = np.zeros(model.nv)
            step[self.free] = -np.linalg.lstsq(np.vstack(rows)[:, self.free], error, rcond=None)[0]
            q = pin.integrate(model, q, step)
        return q, residual


def pose_at(body: LinearBody, robot: RobotModel, phi: np.ndarray, start: np.ndarray | None = None) -> np.ndarray | None:
    """The pose (Pinocchio's q) whose motions' coordinates are ``phi`` (r; the module docstring), solved from
    ``start`` (default: standing), or None where the legs cannot hold it."""
    poses = _Poses(body, robot)
    q, residual = poses.pose(np.asarray(phi, float), poses.q0 if start is None else start)
    return q if residual < POSE_TOLERANCE else None


def check_recovery(body: LinearBody, robot: RobotModel, recovery: BodyRecovery) -> RecoveryCheck:
    """``recovery`` (feasible, of ``body``) played through ``robot``'s nonlinear dynamics (the module docstring):
    in each of its steps, where the acceleration is constant, at a quarter, half and three quarters of it, with
    the rates and accelerations from poses `CHECK_STEP` before and after (inside the same step: across a step's
    end the program's acceleration jumps), each pose warm-started from the one before."""
    model = robot.model
    poses = _Poses(body, robot)
    step, h = float(recovery.t[1] - recovery.t[0]), CHECK_STEP
    if h >= step / 4.0:
        raise CaptureError(f"the recovery's steps ({step} s) must be longer than {4 * h} s to be checked")
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    effort = np.asarray(model.effortLimit[6:], float)
    rows: list[tuple[float, float, float, float, int]] = []
    lost_at, because, q = None, "", poses.q0
    for k in range(len(recovery.t) - 1):
        for t in recovery.t[k] + step * np.array([0.25, 0.5, 0.75]):
            trio = []
            for s in (t - h, t, t + h):
                last = q
                q, residual = poses.pose(_phi(recovery, s), last)
                outside = np.flatnonzero((q[7:] < lower - ANGLE_SLACK) | (q[7:] > upper + ANGLE_SLACK))
                if residual >= POSE_TOLERANCE:
                    lost_at, because = float(s), "the legs cannot hold the soles, the CoM and the base there"
                elif rows and np.abs(pin.difference(model, last, q)).max() > POSE_JUMP:
                    lost_at, because = float(s), "the legs pass a singularity there (the pose jumps)"
                elif len(outside):
                    j = int(outside[0])
                    lost_at, because = float(s), f"{robot.joint_names[j]} beyond its range ({q[7 + j]:+.2f} rad)"
                if lost_at is not None:
                    return _check(rows, robot, lost_at, because)
                trio.append(q)
            v = pin.difference(model, trio[0], trio[2]) / (2.0 * h)
            a = (pin.difference(model, trio[1], trio[2]) - pin.difference(model, trio[0], trio[1])) / (h * h)
            cop, normal, tau = _wrench_and_torque(poses, trio[1], v, a)
            ratio = np.abs(tau[6:]) / effort
            rows.append((float(t), cop, normal, float(ratio.max()), int(ratio.argmax())))
    return _check(rows, robot, lost_at, because)


def _check(
    rows: list[tuple[float, float, float, float, int]], robot: RobotModel, lost_at: float | None, because: str
) -> RecoveryCheck:
    """The `RecoveryCheck` of ``rows`` (t, cop, f_z, the largest torque ratio and its joint's index)."""
    table = np.array(rows, float).reshape(-1, 5)
    worst = robot.joint_names[int(table[table[:, 3].argmax(), 4])] if len(table) else ""
    _, edges = standing_support(robot, robot.standing_configuration(), 0.0)
    return RecoveryCheck(table[:, 0], table[:, 1], table[:, 2], table[:, 3], worst, edges, lost_at, because)


def _phi(recovery: BodyRecovery, t: float) -> np.ndarray:
    """The recovery's coordinates at ``t`` (s): the exact quadratic of its step."""
    step = float(recovery.t[1] - recovery.t[0])
    k = min(int(t / step + 1e-9), len(recovery.t) - 1)
    s = t - recovery.t[k]
    return recovery.phi[k] + recovery.rate[k] * s + 0.5 * recovery.acceleration[k] * s * s


def _wrench_and_torque(poses: _Poses, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[float, float, np.ndarray]:
    """``(cop, f_z, tau)`` of the motion ``(q, v, a)`` with the soles held (the module docstring): the ground
    wrench's CoP along x from the feet centre (m), its normal force (N) and the generalized forces left to the
    motors (nv; its base's six vanish, the wrench being the momentum's rate)."""
    model, data, robot = poses.robot.model, poses.data, poses.robot
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    force = data.dhg.linear + np.array([0.0, 0.0, robot.mass * GRAVITY])
    moment = data.dhg.angular + np.cross(data.com[0] - poses.centre, force)  # about the feet centre
    tau = pin.rnea(model, data, q, v, a).copy()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    for f in poses.soles:  # half the wrench at each sole, moved to its frame's origin (world axes)
        wrench = 0.5 * np.r_[force, moment + np.cross(poses.centre - data.oMf[f].translation, force)]
        tau -= pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED).T @ wrench
    return float(-moment[1] / force[2]), float(force[2]), tau

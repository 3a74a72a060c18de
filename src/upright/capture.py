"""How hard a shove a standing robot can take without a step: the linear inverted pendulum with flywheels
(Pratt et al. 2006, "Capture point"; Stephens 2007, "Humanoid push recovery") along one horizontal axis, as a
linear program. A bound on what any balance controller can do, to hold the measured push recovery against.

The model is the robot's sagittal motion linearized at its standing posture with the feet still. A few
velocities then fix it: the CoM's ``c'`` (m/s, world x), the base's pitch rate ``theta'`` and the rates
``phi_j'`` (rad/s) of the joints that pitch a part of the upper body (the waist's pitch; the elbows, both
together), and the centroidal angular momentum about y is

    L = J theta' + sum_j J_j phi_j' + K c'

with ``J`` (kg m^2) that of the base turning with the CoM still (the legs move the hips to hold it), ``J_j``
that of joint ``j`` turning with the base and the CoM still (the rest of the body rigid), and ``K`` (N m s per
m/s) that of the CoM moving with the trunk upright (the upper body, above the CoM, moving with it). Each
``J theta'`` and ``J_j phi_j'`` is a flywheel driven by its motors (``|u| <=`` the hips' pitch effort, the
joint's), each joint within its range; the CoM is the pendulum, with ``omega = sqrt(g / h)``, the normal force
``m g``, the CoP ``p`` in the usable range and the moment about the CoM ``tau = L'``: its DCM ``xi = c + c' /
omega`` and convergent component ``zeta = c - c' / omega`` follow

    xi_{k+1}   = e^{omega dt} xi_k + (1 - e^{omega dt}) (p_k + tau_k / (m g))     (exact for constant inputs)
    zeta_{k+1} = e^{-omega dt} zeta_k + (1 - e^{-omega dt}) (p_k + tau_k / (m g))
    L_{k+1}    = L_k + dt tau_k,   l_{k+1} = l_k + dt u_k,   theta_{k+1} = theta_k + dt (l_k + l_{k+1}) / (2 J)

for each flywheel's momentum ``l`` (``l = J theta'``; the joints' alike), with ``L = l + sum_j l_j + K c'`` at
every step. A shove of impulse ``I`` (N s) at a height ``d`` above the CoM on a robot standing still with its CoM
over the feet centre starts it at ``c' = I / m``, ``L = I d`` (the shove's duration neglected), the joints at
rest. It is recovered when by the horizon the robot stands still again upright: every flywheel at
rest at its start angle, the CoM at rest where the CoP holds it. `least_trunk_excursion` finds the recovery
with the least peak ``|theta|`` (the base's tilt, what a fall criterion reads); its value bounds what any
controller needs (a real one also has the legs' joint limits, tracking errors and a nonlinear body), and
infeasibility (or a base past horizontal, beyond the model) means no controller recovers that shove without a
step.

With ``K = 0`` and no joints this is the single flywheel of Pratt and Stephens, with the whole upper body's
``J``; a turn of the trunk with the legs still (the textbook flywheel) moves the CoM, so its angular momentum
is not the flywheel's alone: `robot_flywheel` takes the turn that holds the CoM.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from upright.errors import UprightError
from upright.linear_program import LinearProgram
from upright.model import RobotModel
from upright.physics import GRAVITY


class CaptureError(UprightError):
    """A flywheel model or a shove that means nothing."""


@dataclass(frozen=True)
class JointWheel:
    """A part of the body turning on joints that pitch it (the upper body on the waist; the forearms on the
    elbows, both together): a flywheel with a joint range.

    Attributes:
        name: what turns (``waist``, ``arms``).
        inertia: J_j, angular momentum about y per unit joint rate with the base and the CoM still (kg m^2).
        max_moment: the joints' motor effort it may use, summed over them (N m).
        angle_range: the joint's range about its standing angle (rad, ``low <= 0 <= high``; of a pair, the
            range both share).
    """

    name: str
    inertia: float
    max_moment: float
    angle_range: tuple[float, float]

    def __post_init__(self) -> None:
        lo, hi = self.angle_range
        if self.inertia <= 0.0 or self.max_moment < 0.0 or not lo <= 0.0 <= hi:
            raise CaptureError(f"{self.name}: inertia must be > 0, max_moment >= 0, angle_range (low <= 0 <= high)")


@dataclass(frozen=True)
class RateLimits:
    """Joint velocity limits on the model's velocities: each limited joint's rate is linear in them,
    ``rate_i = A_i0 theta' + A_i1 c' + sum_j A_i(2+j) phi_j'`` (the joints' order the `Flywheel`'s), and
    ``|rate_i| <= limit_i``.

    Attributes:
        names: the limited joints.
        rates: ``A`` (len(names) x (2 + the Flywheel's joints); rad/s per rad/s, per m/s for the CoM's column).
        limits: rad/s, > 0.
    """

    names: tuple[str, ...]
    rates: np.ndarray
    limits: np.ndarray

    def __post_init__(self) -> None:
        if self.rates.ndim != 2 or self.rates.shape[0] != len(self.names) or self.limits.shape != (len(self.names),):
            raise CaptureError("rate limits: one row of rates and one limit per joint name")
        if not np.all(self.limits > 0.0):
            raise CaptureError("rate limits must be > 0 rad/s")


@dataclass(frozen=True)
class Flywheel:
    """The robot's sagittal motion of the module docstring along one axis.

    Attributes:
        mass: kg.
        height: CoM height above the soles (m).
        inertia: J, angular momentum per unit base pitch rate with the CoM still (kg m^2).
        cop_range: the usable CoP range (m, from the feet centre, back to front).
        max_moment: the largest moment the hips' pitch motors give the trunk (N m).
        com_momentum: K, angular momentum per unit CoM velocity with the trunk upright (N m s per m/s).
        joints: the joints' flywheels (none: the body rigid on the base), each with its own name.
        rate_limits: the joints' velocity limits, or None for none.
    """

    mass: float
    height: float
    inertia: float
    cop_range: tuple[float, float]
    max_moment: float
    com_momentum: float = 0.0
    joints: tuple[JointWheel, ...] = ()
    rate_limits: RateLimits | None = None

    def __post_init__(self) -> None:
        lo, hi = self.cop_range
        if min(self.mass, self.height, self.inertia) <= 0.0 or self.max_moment < 0.0 or not lo < hi:
            raise CaptureError("mass, height and inertia must be > 0, max_moment >= 0, cop_range (low, high)")
        if not math.isfinite(self.com_momentum):
            raise CaptureError("com_momentum must be finite")
        names = [j.name for j in self.joints]
        if "base" in names or len(set(names)) < len(names):
            raise CaptureError(f"the joints' flywheels need names of their own other than 'base', got {names}")
        if self.rate_limits is not None and self.rate_limits.rates.shape[1] != 2 + len(self.joints):
            raise CaptureError("rate limits need a column for the base, the CoM and each joint's flywheel")

    @property
    def omega(self) -> float:
        return math.sqrt(GRAVITY / self.height)

    def shove(self, impulse: float, lever: float) -> Start:
        """The state just after a shove of ``impulse`` (N s) ``lever`` (m) above the CoM of the robot at rest."""
        return Start(0.0, impulse / self.mass, impulse * lever)

    def dcm(self, com_x: float, com_velocity_x: float) -> float:
        """``xi = x + xdot / omega`` (m) of a CoM at ``com_x`` (m, from the feet centre) moving at ``com_velocity_x``
        (m/s): the state a recorded run reached, in this model's pendulum."""
        return com_x + com_velocity_x / self.omega


@dataclass(frozen=True)
class Start:
    """Where a recovery starts: the CoM's x (m, from the feet centre) and velocity (m/s), the centroidal angular
    momentum about y (N m s); the trunk upright and the joints at rest."""

    com: float
    com_velocity: float
    angular_momentum: float


@dataclass(frozen=True)
class Recovery:
    """The least-excursion recovery (arrays per step, SI units), or ``feasible`` False and empty arrays: per
    state (``n + 1``) the time, the DCM, the CoM's velocity, the centroidal angular momentum ``L``, the base's
    angle ``theta`` and momentum ``l``, each joint's angle and momentum by its name; per step (``n``) the CoP
    and the moment about the CoM."""

    feasible: bool
    peak_angle: float
    t: np.ndarray
    dcm: np.ndarray
    com_velocity: np.ndarray
    angular_momentum: np.ndarray
    angle: np.ndarray
    base_momentum: np.ndarray
    joint_angles: dict[str, np.ndarray]
    joint_momenta: dict[str, np.ndarray]
    cop: np.ndarray
    moment: np.ndarray


MAX_TRUNK_ANGLE = math.pi / 2  # rad: beyond it the trunk would turn past horizontal, outside the model
CAPTURE_HORIZON = 2.5  # s: by then the robot stands still again, upright
PEAK_SLACK = 1e-3  # rad: how far the returned trajectory's peak may exceed the least one (see least_trunk_excursion)


def margin_fits(model: Flywheel, dcm_margin: float, margin_after: float, horizon: float = CAPTURE_HORIZON) -> bool:
    """Whether `least_trunk_excursion` takes ``dcm_margin`` (m) from ``margin_after`` (s) on: at least 0 and
    less than half the usable CoP range, from within the horizon."""
    lo, hi = model.cop_range
    return 0.0 <= dcm_margin < (hi - lo) / 2.0 and 0.0 <= margin_after <= horizon


def least_trunk_excursion(
    model: Flywheel,
    start: Start,
    *,
    horizon: float = CAPTURE_HORIZON,
    dt: float = 0.01,
    max_angle: float = MAX_TRUNK_ANGLE,
    dcm_margin: float = 0.0,
    margin_after: float = 0.3,
) -> Recovery:
    """The recovery of the module docstring from ``start``, the base upright, that keeps its largest ``|theta|``
    least (the linear program, solved by HiGHS); none (``feasible`` False) when that needs more than
    ``max_angle`` (rad). ``peak_angle`` is that least peak; the trajectory returned is the second stage's,
    within `PEAK_SLACK` of it with the least motor effort.

    ``dcm_margin`` (m): from ``margin_after`` (s) on, the DCM stays that far inside the usable CoP range (by
    default only its end lies in the range, and the least recovery may park it at the edge): the room a
    controller's tracking errors would need."""
    if horizon <= 0.0 or dt <= 0.0 or horizon < 10 * dt:
        raise CaptureError("horizon and dt must be > 0, with at least 10 steps")
    lo, hi = model.cop_range
    if not margin_fits(model, dcm_margin, margin_after, horizon):
        raise CaptureError("dcm_margin must be >= 0 and less than half the CoP range, margin_after within the horizon")
    n = int(round(horizon / dt))
    wheels = ["base"] + [j.name for j in model.joints]
    sizes = {"xi": n + 1, "zeta": n + 1, "L": n + 1, "p": n, "tau": n}
    for w in wheels:
        sizes |= {f"l_{w}": n + 1, f"theta_{w}": n + 1, f"u_{w}": n, f"effort_{w}": n}
    lp = LinearProgram(sizes | {"peak": 1})
    k, kn = np.arange(n), np.arange(n + 1)
    a, mg = math.exp(model.omega * dt), model.mass * GRAVITY
    for name, grow in (("xi", a), ("zeta", 1.0 / a)):  # the CoM's components, driven by the CMP p + tau / (m g)
        lp.equal([(name, k + 1, 1.0), (name, k, -grow), ("p", k, grow - 1.0), ("tau", k, (grow - 1.0) / mg)])
    lp.equal([("L", k + 1, 1.0), ("L", k, -1.0), ("tau", k, -dt)])
    inertia = {"base": model.inertia} | {j.name: j.inertia for j in model.joints}
    for w in wheels:
        lp.equal([(f"l_{w}", k + 1, 1.0), (f"l_{w}", k, -1.0), (f"u_{w}", k, -dt)])
        half = dt / (2.0 * inertia[w])
        lp.equal([(f"theta_{w}", k + 1, 1.0), (f"theta_{w}", k, -1.0), (f"l_{w}", k, -half), (f"l_{w}", k + 1, -half)])
    rate = model.com_momentum * model.omega / 2.0  # K c' = K omega (xi - zeta) / 2
    total: list[tuple[str, np.ndarray | int, float]] = [("L", kn, 1.0), ("xi", kn, -rate), ("zeta", kn, rate)]
    lp.equal(total + [(f"l_{w}", kn, -1.0) for w in wheels])
    c0, v0 = start.com, start.com_velocity
    lp.equal([("xi", 0, 1.0)], c0 + v0 / model.omega)
    lp.equal([("zeta", 0, 1.0)], c0 - v0 / model.omega)
    lp.equal([("L", 0, 1.0)], start.angular_momentum)
    for w in wheels:
        lp.equal([(f"theta_{w}", 0, 1.0)])
        lp.equal([(f"theta_{w}", n, 1.0)])  # at rest at the start angles at the horizon
        lp.equal([(f"l_{w}", n, 1.0)])
    for j in model.joints:
        lp.equal([(f"l_{j.name}", 0, 1.0)])  # at rest after the shove
    lp.equal([("xi", n, 1.0), ("zeta", n, -1.0)])  # the CoM at rest at the horizon
    lp.at_most([("theta_base", kn, 1.0), ("peak", 0, -1.0)])  # |theta_k| <= peak
    lp.at_most([("theta_base", kn, -1.0), ("peak", 0, -1.0)])
    if model.rate_limits is not None:  # |rate_i| <= limit_i, with theta' = l / J, c' = omega (xi - zeta) / 2
        per_momentum = [1.0 / model.inertia] + [1.0 / j.inertia for j in model.joints]
        for row, limit in zip(model.rate_limits.rates, model.rate_limits.limits, strict=True):
            com = row[1] * model.omega / 2.0
            terms: list[tuple[str, np.ndarray | int, float]] = [("xi", kn, com), ("zeta", kn, -com)]
            for w, coefficient, inverse in zip(wheels, np.r_[row[0], row[2:]], per_momentum, strict=True):
                terms.append((f"l_{w}", kn, float(coefficient * inverse)))
            lp.at_most(terms, limit)
            lp.at_most([(name, i, -c) for name, i, c in terms], limit)
    for w in wheels:  # |u_k| <= effort_k, for the second stage's cost
        lp.at_most([(f"u_{w}", k, 1.0), (f"effort_{w}", k, -1.0)])
        lp.at_most([(f"u_{w}", k, -1.0), (f"effort_{w}", k, -1.0)])
    bounds = np.empty((lp.size, 2))
    bounds[:, 0], bounds[:, 1] = -np.inf, np.inf
    bounds[lp.at("xi", n)] = lo, hi  # the DCM ends where the CoP can hold it
    if dcm_margin > 0.0:
        bounds[lp.at("xi", np.arange(int(math.ceil(margin_after / dt - 1e-9)), n + 1))] = (
            lo + dcm_margin,
            hi - dcm_margin,
        )
    bounds[lp.block["p"]] = lo, hi
    bounds[lp.block["u_base"]] = -model.max_moment, model.max_moment
    for j in model.joints:
        bounds[lp.block[f"u_{j.name}"]] = -j.max_moment, j.max_moment
        bounds[lp.block[f"theta_{j.name}"]] = j.angle_range
    peak = lp.block["peak"]
    bounds[peak] = 0.0, max_angle
    first = lp.solve({"peak": 1.0}, bounds)
    if first is None:
        e = np.empty(0)
        return Recovery(False, math.inf, e, e, e, e, e, e, {}, {}, e, e)
    # The least peak leaves the motors' moments free where the peak does not bind, and an LP's vertex then
    # chatters between their bounds at every step (a square wave whose second-order effect on the DCM holds the
    # last fraction of a degree): the second stage lets the peak grow by `PEAK_SLACK` and takes the least sum
    # of |u| dt, a trajectory a motor could follow. The bound stays the first's.
    bounds[peak] = 0.0, first[peak][0] + PEAK_SLACK
    second = lp.solve({f"effort_{w}": dt for w in wheels}, bounds)
    x = first if second is None else second
    return Recovery(
        True,
        float(first[peak][0]),
        dt * kn,
        x[lp.block["xi"]],
        model.omega * (x[lp.block["xi"]] - x[lp.block["zeta"]]) / 2.0,
        x[lp.block["L"]],
        x[lp.block["theta_base"]],
        x[lp.block["l_base"]],
        {j.name: x[lp.block[f"theta_{j.name}"]] for j in model.joints},
        {j.name: x[lp.block[f"l_{j.name}"]] for j in model.joints},
        x[lp.block["p"]],
        x[lp.block["tau"]],
    )


HIP_AXIS_TOLERANCE = math.radians(10.0)  # a leg's or the waist's joint whose axis is this close to world y pitches
# An arm's, standing: its pitch axis tilts by the arm's carrying angle (Talos's elbows by 17.8 deg); the two
# arms turning together, mirrored, cancel the tilt's roll and yaw momentum.
ARM_AXIS_TOLERANCE = math.radians(20.0)


def _pitch_joint(data: pin.Data, joints: list[int], tolerance: float = HIP_AXIS_TOLERANCE) -> tuple[int, float] | None:
    """``(velocity index, sign)`` of the first of ``joints`` (velocity indices, ``data.J`` computed) whose world
    axis lies within ``tolerance`` (rad) of ``sign * y``, or None."""
    for idx in joints:
        axis = data.J[3:, idx]
        if abs(axis[1]) >= math.cos(tolerance) * np.linalg.norm(axis):
            return idx, math.copysign(1.0, axis[1])
    return None


def hip_pitch_joints(robot: RobotModel, q: np.ndarray) -> list[tuple[int, float]]:
    """For each sole, ``(velocity index, sign)`` of the first joint from the base whose world axis lies within
    `HIP_AXIS_TOLERANCE` of ``sign * y``: the hip's pitch."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    out = []
    for sole in robot.spec.soles:
        hip = _pitch_joint(data, [6 + int(j) for j in robot.limb_joints(sole.name)])
        if hip is None:
            raise CaptureError(f"{robot.spec.name}: no joint of the leg of {sole.name!r} pitches about y")
        out.append(hip)
    return out


def waist_pitch_joint(robot: RobotModel, q: np.ndarray) -> tuple[int, float] | None:
    """``(velocity index, sign)`` of the joint of the ``torso`` group whose world axis lies within
    `HIP_AXIS_TOLERANCE` of ``sign * y`` (the waist's pitch), or None for a robot without one."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    torso = robot.spec.joint_groups.get("torso", ())
    return _pitch_joint(data, [6 + robot.joint_index(name) for name in torso])


def arm_pitch_joints(robot: RobotModel, q: np.ndarray) -> list[tuple[int, float]]:
    """For each hand, ``(velocity index, sign)`` of the first joint from the trunk whose world axis lies within
    `ARM_AXIS_TOLERANCE` of ``sign * y`` (Talos standing: the elbows, its shoulders yaw and roll there), or
    none at all where an arm has none."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    found = [
        _pitch_joint(data, [6 + int(j) for j in robot.limb_joints(hand.name)], ARM_AXIS_TOLERANCE)
        for hand in robot.spec.hands
    ]
    return [] if None in found else [j for j in found if j is not None]


@dataclass(frozen=True)
class JointMotion:
    """A `JointWheel`'s motion: its ``joints`` (``(velocity index, sign)``) each at 1 rad/s about world y, with
    the base not turning and the CoM still; ``velocity`` the generalized velocity (nv, Pinocchio's)."""

    name: str
    joints: tuple[tuple[int, float], ...]
    velocity: np.ndarray


@dataclass(frozen=True)
class SagittalMotions:
    """The generalized velocities (nv, Pinocchio's) of the module docstring at a posture, each with the soles
    still and the joints not named at rest: ``base`` turns the base at 1 rad/s about world y with the CoM still,
    ``com`` moves the CoM at 1 m/s along x with the base not turning, ``height`` the same along z, and ``joints``
    the `JointMotion` of the waist's pitch (`waist_pitch_joint`) and of the arms' (`arm_pitch_joints`), where the
    robot has them."""

    base: np.ndarray
    com: np.ndarray
    height: np.ndarray
    joints: tuple[JointMotion, ...]


def sagittal_motions(robot: RobotModel, q: np.ndarray, *, arms: bool = True) -> SagittalMotions:
    """`SagittalMotions` of ``robot`` at ``q`` (without the arms' where ``arms`` is False): the base's twist and
    the legs' joint rates solved from the soles' velocities (zero), the CoM's velocity and the base's angular
    velocity (world), the rest given."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    legs = [6 + int(j) for sole in robot.spec.soles for j in robot.limb_joints(sole.name)]
    free = np.r_[0:6, legs]
    rotation = data.oMi[1].rotation  # the base's angular velocity in the world: R w_local
    rows = np.vstack(
        [pin.getFrameJacobian(model, data, model.getFrameId(s.name), pin.LOCAL_WORLD_ALIGNED) for s in robot.spec.soles]
        + [
            pin.jacobianCenterOfMass(model, data, q),
            np.hstack([np.zeros((3, 3)), rotation, np.zeros((3, model.nv - 6))]),
        ]
    )
    if np.linalg.matrix_rank(rows[:, free]) < rows.shape[0]:
        raise CaptureError(f"{robot.spec.name}: the legs cannot hold the soles still while the base and CoM move")

    def solve(target: np.ndarray, given: Sequence[tuple[int, float]] = ()) -> np.ndarray:
        v = np.zeros(model.nv)
        for idx, rate in given:
            v[idx] = rate
        x, *_ = np.linalg.lstsq(rows[:, free], target - rows @ v, rcond=None)
        v[free] = x
        return v

    y, x, zero = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)
    soles = np.zeros(6 * len(robot.spec.soles))
    waist = waist_pitch_joint(robot, q)
    pitching = {"waist": [] if waist is None else [waist], "arms": arm_pitch_joints(robot, q) if arms else []}
    return SagittalMotions(
        base=solve(np.r_[soles, zero, y]),
        com=solve(np.r_[soles, x, zero]),
        height=solve(np.r_[soles, np.array([0.0, 0.0, 1.0]), zero]),
        joints=tuple(
            JointMotion(name, tuple(joints), solve(np.r_[soles, zero, zero], joints))
            for name, joints in pitching.items()
            if joints
        ),
    )


def robot_flywheel(
    robot: RobotModel,
    cop_margin: float,
    torque_limit_fraction: float = 0.75,
    *,
    arms: bool = True,
    velocity_limits: bool = False,
) -> Flywheel:
    """The model of the module docstring for ``robot`` standing (`RobotModel.standing_configuration`), along x:
    its mass, the CoM height above the soles, ``J``, ``K`` and each ``J_j`` the centroidal angular momentum
    about y (Pinocchio's ``ccrba``) of `sagittal_motions` (the arms rigid on the trunk where ``arms`` is
    False), the soles' x range shrunk by ``cop_margin`` (m; `RobotModel.support_box`) about the feet centre,
    the moments the hips' and each joint's pitch motors give at ``torque_limit_fraction`` of their URDF
    effort, and each joint's range about its standing angle (of the two arms', the range both share); with
    ``velocity_limits`` every joint that moves in `sagittal_motions` within its URDF velocity limit
    (`RateLimits`; the simulator does not enforce them, a real motor does)."""
    model, data = robot.model, robot.model.createData()
    q = robot.standing_configuration()
    motions = sagittal_motions(robot, q, arms=arms)

    def momentum(v: np.ndarray) -> float:
        pin.ccrba(model, data, q, v)
        return float(data.hg.angular[1])

    def room(idx: int, sign: float) -> tuple[float, float]:
        iq = model.joints[_joint_of(model, idx)].idx_q
        lo, hi = sign * (model.lowerPositionLimit[iq] - q[iq]), sign * (model.upperPositionLimit[iq] - q[iq])
        return float(min(lo, hi)), float(max(lo, hi))

    def wheel(motion: JointMotion) -> JointWheel:
        rooms = [room(idx, sign) for idx, sign in motion.joints]
        effort = sum(float(model.effortLimit[idx]) for idx, _ in motion.joints)
        shared = (max(lo for lo, _ in rooms), min(hi for _, hi in rooms))
        return JointWheel(motion.name, momentum(motion.velocity), torque_limit_fraction * effort, shared)

    height, cop_range = standing_support(robot, q, cop_margin)
    moment = torque_limit_fraction * sum(float(model.effortLimit[idx]) for idx, _ in hip_pitch_joints(robot, q))
    return Flywheel(
        robot.mass,
        height,
        momentum(motions.base),
        cop_range,
        moment,
        com_momentum=momentum(motions.com),
        joints=tuple(wheel(m) for m in motions.joints),
        rate_limits=_rate_limits(robot, motions) if velocity_limits else None,
    )


MOVING = 1e-3  # rad/s per unit of a motion: a joint that moves less in every motion is not one of the model's


def moving_joints(rates: np.ndarray) -> np.ndarray:
    """The actuated joints (indices into `RobotModel.joint_names`) that move in some column of ``rates``
    (actuated joints x motions) by more than `MOVING`: slower, no limit of rad/s or N m binds within a model."""
    return np.flatnonzero(np.abs(rates).max(axis=1) > MOVING)


def standing_support(robot: RobotModel, q: np.ndarray, cop_margin: float) -> tuple[float, tuple[float, float]]:
    """The CoM's height above the soles at ``q`` (m) and the soles' x range shrunk by ``cop_margin`` (m;
    `RobotModel.support_box`) about the feet centre."""
    centre = np.mean([robot.frame_placement(q, s.name).translation for s in robot.spec.soles], axis=0)
    (lo, hi), _ = robot.support_box(cop_margin)
    return float(robot.com(q)[2] - centre[2]), (float(lo - centre[0]), float(hi - centre[0]))


def _rate_limits(robot: RobotModel, motions: SagittalMotions) -> RateLimits:
    """`RateLimits` of every actuated joint that moves in ``motions`` (`moving_joints`) and has a URDF velocity
    limit, at that limit."""
    rates = np.column_stack([motions.base[6:], motions.com[6:]] + [m.velocity[6:] for m in motions.joints])
    limits = robot.rate_limit
    moving = np.intersect1d(moving_joints(rates), np.flatnonzero(np.isfinite(limits)))
    return RateLimits(tuple(robot.joint_names[i] for i in moving), rates[moving], limits[moving])


def _joint_of(model: pin.Model, velocity_index: int) -> int:
    """The joint whose velocity coordinate is ``velocity_index``."""
    return next(j for j in range(1, model.njoints) if model.joints[j].idx_v == velocity_index)


def push_point(robot: RobotModel, link: str | None = None) -> np.ndarray:
    """Where a push on ``link`` (default ``RobotSpec.torso_link``) acts on the standing robot (m, world): the
    push of ``disturbance.push_*`` acts at that body's CoM in MuJoCo (``xipos``)."""
    import mujoco

    from upright.sim.scene import FloorScene
    from upright.sim.simulator import Simulator

    q = robot.standing_configuration()
    sim = Simulator(robot, FloorScene())
    sim.reset(q)
    body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, link or robot.spec.torso_link)
    return np.array(sim.data.xipos[body], float)


def push_lever(robot: RobotModel) -> float:
    """How far above the whole body's CoM (m) a push on ``RobotSpec.torso_link`` acts, standing (`push_point`)."""
    return float(push_point(robot)[2] - robot.com(robot.standing_configuration())[2])

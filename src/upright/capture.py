"""How hard a shove a standing robot can take without a step: the linear inverted pendulum with flywheels
(Pratt et al. 2006, "Capture point"; Stephens 2007, "Humanoid push recovery") along one horizontal axis, as a
linear program. A bound on what any balance controller can do, to hold the measured push recovery against.

The model is the robot's sagittal motion linearized at its standing posture with the feet still and the arms
rigid on the trunk. Three velocities then fix it: the CoM's ``c'`` (m/s, world x), the base's pitch rate
``theta'`` and the waist's pitch joint rate ``phi'`` (rad/s), and the centroidal angular momentum about y is

    L = J theta' + J_w phi' + K c'

with ``J`` (kg m^2) that of the base turning with the CoM still (the legs move the hips to hold it), ``J_w``
that of the upper body turning on the waist with the base and the CoM still, and ``K`` (N m s per m/s) that of
the CoM moving with the trunk upright (the upper body, above the CoM, moving with it). ``J theta'`` and
``J_w phi'`` are two flywheels, each driven by its motors (``|u| <=`` the hips' and the waist's pitch effort)
and the waist within its joint range; the CoM is the pendulum, with ``omega = sqrt(g / h)``, the normal force
``m g``, the CoP ``p`` in the usable range and the moment about the CoM ``tau = L'``: its DCM ``xi = c + c' /
omega`` and convergent component ``zeta = c - c' / omega`` follow

    xi_{k+1}   = e^{omega dt} xi_k + (1 - e^{omega dt}) (p_k + tau_k / (m g))     (exact for constant inputs)
    zeta_{k+1} = e^{-omega dt} zeta_k + (1 - e^{-omega dt}) (p_k + tau_k / (m g))
    L_{k+1}    = L_k + dt tau_k,   l_{k+1} = l_k + dt u_k,   theta_{k+1} = theta_k + dt (l_k + l_{k+1}) / (2 J)

for each flywheel's momentum ``l`` (``l = J theta'``; the waist's alike), with ``L = l + l_w + K c'`` at every
step. A shove of impulse ``I`` (N s) at a height ``d`` above the CoM on a robot standing still with its CoM
over the feet centre starts it at ``c' = I / m``, ``L = I d`` (the shove's duration neglected), the waist at
rest on the base. It is recovered when by the horizon the robot stands still again upright: both flywheels at
rest at their start angles, the CoM at rest where the CoP holds it. `least_trunk_excursion` finds the recovery
with the least peak ``|theta|`` (the base's tilt, what a fall criterion reads); its value bounds what any
controller needs (a real one also has the legs' joint limits, tracking errors and a nonlinear body), and
infeasibility (or a base past horizontal, beyond the model) means no controller recovers that shove without a
step.

With ``K = 0`` and no waist this is the single flywheel of Pratt and Stephens, with the whole upper body's
``J``; a turn of the trunk with the legs still (the textbook flywheel) moves the CoM, so its angular momentum
is not the flywheel's alone: `robot_flywheel` takes the turn that holds the CoM.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.optimize
import scipy.sparse as sp

from upright.errors import UprightError
from upright.model import RobotModel
from upright.physics import GRAVITY


class CaptureError(UprightError):
    """A flywheel model or a shove that means nothing."""


@dataclass(frozen=True)
class Waist:
    """The upper body turning on the waist's pitch joint: a second flywheel with a joint range.

    Attributes:
        inertia: J_w, angular momentum per unit waist rate with the base and the CoM still (kg m^2).
        max_moment: the waist's pitch motor effort it may use (N m).
        angle_range: the joint's range about its standing angle (rad, ``low <= 0 <= high``).
    """

    inertia: float
    max_moment: float
    angle_range: tuple[float, float]

    def __post_init__(self) -> None:
        lo, hi = self.angle_range
        if self.inertia <= 0.0 or self.max_moment < 0.0 or not lo <= 0.0 <= hi:
            raise CaptureError("waist: inertia must be > 0, max_moment >= 0, angle_range (low <= 0 <= high)")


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
        waist: the waist's flywheel, or None for an upper body rigid on the base.
    """

    mass: float
    height: float
    inertia: float
    cop_range: tuple[float, float]
    max_moment: float
    com_momentum: float = 0.0
    waist: Waist | None = None

    def __post_init__(self) -> None:
        lo, hi = self.cop_range
        if min(self.mass, self.height, self.inertia) <= 0.0 or self.max_moment < 0.0 or not lo < hi:
            raise CaptureError("mass, height and inertia must be > 0, max_moment >= 0, cop_range (low, high)")
        if not math.isfinite(self.com_momentum):
            raise CaptureError("com_momentum must be finite")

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
    momentum about y (N m s); the trunk upright and the waist at rest on the base."""

    com: float
    com_velocity: float
    angular_momentum: float


@dataclass(frozen=True)
class Recovery:
    """The least-excursion recovery (arrays per step, SI units), or ``feasible`` False and empty arrays: per
    state (``n + 1``) the time, the DCM, the CoM's velocity, the centroidal angular momentum ``L``, the base's
    angle ``theta`` and momentum ``l``, the waist's angle (empty for a model without a waist); per step
    (``n``) the CoP and the moment about the CoM."""

    feasible: bool
    peak_angle: float
    t: np.ndarray
    dcm: np.ndarray
    com_velocity: np.ndarray
    angular_momentum: np.ndarray
    angle: np.ndarray
    base_momentum: np.ndarray
    waist_angle: np.ndarray
    cop: np.ndarray
    moment: np.ndarray


MAX_TRUNK_ANGLE = math.pi / 2  # rad: beyond it the trunk would turn past horizontal, outside the model
CAPTURE_HORIZON = 2.5  # s: by then the robot stands still again, upright
PEAK_SLACK = 1e-3  # rad: how far the returned trajectory's peak may exceed the least one (see least_trunk_excursion)


class _Rows:
    """Sparse linear rows ``sum coefficient * x[index] (= or <=) rhs`` over a `_Program`'s vector."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.rhs: list[np.ndarray] = []
        self.count = 0

    def add(self, terms: Sequence[tuple[np.ndarray, float]], rhs: float | np.ndarray) -> None:
        n = len(terms[0][0])
        r = self.count + np.arange(n)
        for index, coefficient in terms:
            self.rows.append(r)
            self.cols.append(index)
            self.vals.append(np.full(n, coefficient))
        self.rhs.append(np.broadcast_to(np.asarray(rhs, float), (n,)))
        self.count += n

    def matrix(self, size: int) -> tuple[sp.csr_matrix, np.ndarray]:
        a = sp.csr_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
            shape=(self.count, size),
        )
        return a, np.concatenate(self.rhs)


class _Program:
    """The linear program's variables as named blocks of one vector, its equality and its ``<=`` rows."""

    def __init__(self, sizes: dict[str, int]) -> None:
        self.block: dict[str, slice] = {}
        start = 0
        for name, size in sizes.items():
            self.block[name] = slice(start, start + size)
            start += size
        self.size = start
        self.equalities, self.inequalities = _Rows(), _Rows()

    def at(self, name: str, k: np.ndarray | int) -> np.ndarray:
        """The vector indices of block ``name``'s entries ``k``."""
        return self.block[name].start + np.atleast_1d(np.asarray(k))

    def _terms(self, terms: Sequence[tuple[str, np.ndarray | int, float]]) -> list[tuple[np.ndarray, float]]:
        indices = [self.at(name, k) for name, k, _ in terms]
        n = max(len(i) for i in indices)
        return [(np.broadcast_to(i, (n,)), c) for i, (_, _, c) in zip(indices, terms, strict=True)]

    def equal(self, terms: Sequence[tuple[str, np.ndarray | int, float]], rhs: float | np.ndarray = 0.0) -> None:
        """Rows ``sum coefficient * block[k] = rhs``, one per entry of the index arrays (a scalar index repeats)."""
        self.equalities.add(self._terms(terms), rhs)

    def at_most(self, terms: Sequence[tuple[str, np.ndarray | int, float]], rhs: float | np.ndarray = 0.0) -> None:
        """Rows ``sum coefficient * block[k] <= rhs``, as `equal`."""
        self.inequalities.add(self._terms(terms), rhs)

    def solve(self, cost: dict[str, float], bounds: np.ndarray) -> np.ndarray | None:
        """The vector minimizing ``sum cost[name] * sum(block)`` within the rows and ``bounds`` (size x 2), by
        HiGHS; None where there is none."""
        c = np.zeros(self.size)
        for name, weight in cost.items():
            c[self.block[name]] = weight
        a_eq, b_eq = self.equalities.matrix(self.size)
        a_ub, b_ub = self.inequalities.matrix(self.size)
        res = scipy.optimize.linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
        return res.x if res.status == 0 else None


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
    wheels = ["base"] if model.waist is None else ["base", "waist"]
    sizes = {"xi": n + 1, "zeta": n + 1, "L": n + 1, "p": n, "tau": n}
    for w in wheels:
        sizes |= {f"l_{w}": n + 1, f"theta_{w}": n + 1, f"u_{w}": n, f"effort_{w}": n}
    lp = _Program(sizes | {"peak": 1})
    k, kn = np.arange(n), np.arange(n + 1)
    a, mg = math.exp(model.omega * dt), model.mass * GRAVITY
    for name, grow in (("xi", a), ("zeta", 1.0 / a)):  # the CoM's components, driven by the CMP p + tau / (m g)
        lp.equal([(name, k + 1, 1.0), (name, k, -grow), ("p", k, grow - 1.0), ("tau", k, (grow - 1.0) / mg)])
    lp.equal([("L", k + 1, 1.0), ("L", k, -1.0), ("tau", k, -dt)])
    inertia = {"base": model.inertia} | ({} if model.waist is None else {"waist": model.waist.inertia})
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
    if model.waist is not None:
        lp.equal([("l_waist", 0, 1.0)])  # the waist at rest on the base after the shove
    lp.equal([("xi", n, 1.0), ("zeta", n, -1.0)])  # the CoM at rest at the horizon
    lp.at_most([("theta_base", kn, 1.0), ("peak", 0, -1.0)])  # |theta_k| <= peak
    lp.at_most([("theta_base", kn, -1.0), ("peak", 0, -1.0)])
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
    if model.waist is not None:
        bounds[lp.block["u_waist"]] = -model.waist.max_moment, model.waist.max_moment
        bounds[lp.block["theta_waist"]] = model.waist.angle_range
    peak = lp.block["peak"]
    bounds[peak] = 0.0, max_angle
    first = lp.solve({"peak": 1.0}, bounds)
    if first is None:
        e = np.empty(0)
        return Recovery(False, math.inf, e, e, e, e, e, e, e, e, e)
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
        x[lp.block["theta_waist"]] if model.waist is not None else np.empty(0),
        x[lp.block["p"]],
        x[lp.block["tau"]],
    )


HIP_AXIS_TOLERANCE = math.radians(10.0)  # a joint whose axis is this close to the world y axis pitches


def _pitch_joint(data: pin.Data, joints: list[int]) -> tuple[int, float] | None:
    """``(velocity index, sign)`` of the first of ``joints`` (velocity indices, ``data.J`` computed) whose world
    axis lies within `HIP_AXIS_TOLERANCE` of ``sign * y``, or None."""
    for idx in joints:
        axis = data.J[3:, idx]
        if abs(axis[1]) >= math.cos(HIP_AXIS_TOLERANCE) * np.linalg.norm(axis):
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


@dataclass(frozen=True)
class SagittalMotions:
    """The three generalized velocities (nv, Pinocchio's) of the module docstring at a posture, each with the
    soles still and the arms still on the trunk: ``base`` turns the base at 1 rad/s about world y with the CoM
    still, ``com`` moves the CoM at 1 m/s along x with the base not turning, ``waist`` turns the waist's pitch
    joint at 1 rad/s about world y with the base not turning and the CoM still (None without a waist), and
    ``waist_joint`` that joint's ``(velocity index, sign)`` (`waist_pitch_joint`)."""

    base: np.ndarray
    com: np.ndarray
    waist: np.ndarray | None
    waist_joint: tuple[int, float] | None


def sagittal_motions(robot: RobotModel, q: np.ndarray) -> SagittalMotions:
    """`SagittalMotions` of ``robot`` at ``q``: the base's twist and the legs' joint rates solved from the soles'
    velocities (zero), the CoM's velocity and the base's angular velocity (world), the rest given."""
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

    def solve(target: np.ndarray, given: dict[int, float]) -> np.ndarray:
        v = np.zeros(model.nv)
        for idx, rate in given.items():
            v[idx] = rate
        x, *_ = np.linalg.lstsq(rows[:, free], target - rows @ v, rcond=None)
        v[free] = x
        return v

    y, x, zero = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)
    soles = np.zeros(6 * len(robot.spec.soles))
    waist = waist_pitch_joint(robot, q)
    return SagittalMotions(
        base=solve(np.r_[soles, zero, y], {}),
        com=solve(np.r_[soles, x, zero], {}),
        waist=None if waist is None else solve(np.r_[soles, zero, zero], {waist[0]: waist[1]}),
        waist_joint=waist,
    )


def robot_flywheel(robot: RobotModel, cop_margin: float, torque_limit_fraction: float = 0.75) -> Flywheel:
    """The model of the module docstring for ``robot`` standing (`RobotModel.standing_configuration`), along x:
    its mass, the CoM height above the soles, ``J``, ``K`` and ``J_w`` the centroidal angular momentum about y
    (Pinocchio's ``ccrba``) of `sagittal_motions`, the soles' x range shrunk by ``cop_margin`` (m;
    `RobotModel.support_box`) about the feet centre, the moments the hips' and the waist's pitch motors give at
    ``torque_limit_fraction`` of their URDF effort, and the waist's joint range about its standing angle."""
    model, data = robot.model, robot.model.createData()
    q = robot.standing_configuration()
    motions = sagittal_motions(robot, q)

    def momentum(v: np.ndarray) -> float:
        pin.ccrba(model, data, q, v)
        return float(data.hg.angular[1])

    com = pin.centerOfMass(model, data, q)
    centre = np.mean([robot.frame_placement(q, s.name).translation for s in robot.spec.soles], axis=0)
    (lo, hi), _ = robot.support_box(cop_margin)
    moment = torque_limit_fraction * sum(float(model.effortLimit[idx]) for idx, _ in hip_pitch_joints(robot, q))
    waist = None
    if motions.waist_joint is not None and motions.waist is not None:
        idx, sign = motions.waist_joint
        iq = model.joints[_joint_of(model, idx)].idx_q
        room = (model.lowerPositionLimit[iq] - q[iq], model.upperPositionLimit[iq] - q[iq])
        angle_range = (min(sign * room[0], sign * room[1]), max(sign * room[0], sign * room[1]))
        waist = Waist(momentum(motions.waist), torque_limit_fraction * float(model.effortLimit[idx]), angle_range)
    return Flywheel(
        robot.mass,
        float(com[2] - centre[2]),
        momentum(motions.base),
        (lo - centre[0], hi - centre[0]),
        moment,
        com_momentum=momentum(motions.com),
        waist=waist,
    )


def _joint_of(model: pin.Model, velocity_index: int) -> int:
    """The joint whose velocity coordinate is ``velocity_index``."""
    return next(j for j in range(1, model.njoints) if model.joints[j].idx_v == velocity_index)


def push_lever(robot: RobotModel) -> float:
    """How far above the whole body's CoM (m) a push on ``RobotSpec.torso_link`` acts, standing: the push
    of ``disturbance.push_*`` acts at that body's CoM in MuJoCo (``xipos``)."""
    import mujoco

    from upright.sim.scene import FloorScene
    from upright.sim.simulator import Simulator

    q = robot.standing_configuration()
    sim = Simulator(robot, FloorScene())
    sim.reset(q)
    body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, robot.spec.torso_link)
    return float(sim.data.xipos[body][2] - robot.com(q)[2])

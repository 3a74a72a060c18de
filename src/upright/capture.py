"""How hard a shove a standing robot can take without a step: the linear inverted pendulum with a flywheel
(Pratt et al. 2006, "Capture point"; Stephens 2007, "Humanoid push recovery") along one horizontal axis, as a
linear program. A bound on what any balance controller can do, to hold the measured push recovery against.

The model, with ``omega = sqrt(g / h)`` and the normal force ``m g``: the DCM ``xi`` (m, world, from the feet
centre), the centroidal angular momentum ``L`` (N m s) and the trunk's angle ``theta`` (rad, ``theta' = L / J``,
``J`` the whole body's angular momentum per unit trunk rate about the hips); inputs the CoP ``p`` in the usable
range and the moment about the CoM ``tau`` (N m, ``|tau| <= max_moment``, what the hips can give), held over
steps of ``dt``:

    xi_{k+1}    = e^{omega dt} xi_k + (1 - e^{omega dt}) (p_k + tau_k / (m g))     (exact for constant inputs)
    L_{k+1}     = L_k + dt tau_k
    theta_{k+1} = theta_k + dt (L_k + L_{k+1}) / (2 J)

A shove of impulse ``I`` (N s) at a height ``d`` above the CoM on a robot standing still with its CoM over the
feet centre starts it at ``xi_0 = I / (m omega)``, ``L_0 = I d`` (the shove's duration neglected). It is
recovered when by the horizon the robot stands still again upright: ``L = 0``, ``theta = 0`` and the DCM in the
usable range (where the CoP then holds it). `least_trunk_excursion` finds the recovery with the least peak
``|theta|``; its value is a lower bound for any controller (a real one also has joint limits and tracking
errors), and infeasibility (or a trunk past horizontal, beyond the model) means no controller recovers that
shove without a step.
"""

from __future__ import annotations

import math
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
class Flywheel:
    """A linear inverted pendulum with a flywheel along one axis.

    Attributes:
        mass: kg.
        height: CoM height above the soles (m).
        inertia: J, angular momentum per unit trunk rate (kg m^2).
        cop_range: the usable CoP range (m, from the feet centre, back to front).
        max_moment: the largest moment about the CoM the trunk can take (N m).
    """

    mass: float
    height: float
    inertia: float
    cop_range: tuple[float, float]
    max_moment: float

    def __post_init__(self) -> None:
        lo, hi = self.cop_range
        if min(self.mass, self.height, self.inertia) <= 0.0 or self.max_moment < 0.0 or not lo < hi:
            raise CaptureError("mass, height and inertia must be > 0, max_moment >= 0, cop_range (low, high)")

    @property
    def omega(self) -> float:
        return math.sqrt(GRAVITY / self.height)

    def shove(self, impulse: float, lever: float) -> tuple[float, float]:
        """``(xi_0, L_0)`` after a shove of ``impulse`` (N s) ``lever`` (m) above the CoM."""
        return impulse / (self.mass * self.omega), impulse * lever

    def dcm(self, com_x: float, com_velocity_x: float) -> float:
        """``xi = x + xdot / omega`` (m) of a CoM at ``com_x`` (m, from the feet centre) moving at ``com_velocity_x``
        (m/s): the state a recorded run reached, in this model's pendulum."""
        return com_x + com_velocity_x / self.omega


@dataclass(frozen=True)
class Recovery:
    """The least-excursion recovery (arrays per step, SI units), or ``feasible`` False and empty arrays."""

    feasible: bool
    peak_angle: float
    t: np.ndarray
    dcm: np.ndarray
    angular_momentum: np.ndarray
    angle: np.ndarray
    cop: np.ndarray
    moment: np.ndarray


MAX_TRUNK_ANGLE = math.pi / 2  # rad: beyond it the trunk would turn past horizontal, outside the model


def least_trunk_excursion(
    model: Flywheel,
    dcm0: float,
    angular_momentum0: float,
    *,
    horizon: float = 2.5,
    dt: float = 0.01,
    max_angle: float = MAX_TRUNK_ANGLE,
) -> Recovery:
    """The recovery of the module docstring from ``xi_0 = dcm0`` (m), ``L_0 = angular_momentum0`` (N m s),
    the trunk upright, that keeps the largest ``|theta|`` least (the linear program, solved by HiGHS); none
    (``feasible`` False) when that needs more than ``max_angle`` (rad)."""
    if horizon <= 0.0 or dt <= 0.0 or horizon < 10 * dt:
        raise CaptureError("horizon and dt must be > 0, with at least 10 steps")
    n = int(round(horizon / dt))
    # Variables: xi (n+1), L (n+1), theta (n+1), p (n), tau (n), s (the peak |theta|).
    ix, il, it = 0, n + 1, 2 * (n + 1)
    ip, iu, i_s = 3 * (n + 1), 3 * (n + 1) + n, 3 * (n + 1) + 2 * n
    nv = i_s + 1
    a = math.exp(model.omega * dt)
    k = np.arange(n)
    rows, cols, vals = [], [], []

    def put(r: np.ndarray, c: np.ndarray, v: float | np.ndarray) -> None:
        rows.append(r)
        cols.append(c)
        vals.append(np.broadcast_to(v, r.shape).astype(float))

    put(k, ix + k + 1, 1.0)  # xi_{k+1} - a xi_k - (1 - a) p_k - (1 - a) tau_k / (m g) = 0
    put(k, ix + k, -a)
    put(k, ip + k, -(1.0 - a))
    put(k, iu + k, -(1.0 - a) / (model.mass * GRAVITY))
    put(n + k, il + k + 1, 1.0)  # L_{k+1} - L_k - dt tau_k = 0
    put(n + k, il + k, -1.0)
    put(n + k, iu + k, -dt)
    half = dt / (2.0 * model.inertia)  # theta_{k+1} - theta_k - dt (L_k + L_{k+1}) / (2 J) = 0
    put(2 * n + k, it + k + 1, 1.0)
    put(2 * n + k, it + k, -1.0)
    put(2 * n + k, il + k, -half)
    put(2 * n + k, il + k + 1, -half)
    start = 3 * n + np.arange(3)
    put(start, np.array([ix, il, it]), 1.0)  # the state after the shove
    end = 3 * n + 3 + np.arange(2)
    put(end, np.array([il + n, it + n]), 1.0)  # at rest and upright at the horizon
    a_eq = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n + 5, nv))
    b_eq = np.zeros(3 * n + 5)
    b_eq[3 * n : 3 * n + 3] = dcm0, angular_momentum0, 0.0
    m = n + 1
    j = np.arange(m)
    peak = sp.csr_matrix(  # theta_k - s <= 0 and -theta_k - s <= 0
        (
            np.concatenate([np.ones(m), -np.ones(m), -np.ones(2 * m)]),
            (np.concatenate([j, m + j, j, m + j]), np.concatenate([it + j, it + j, np.full(2 * m, i_s)])),
        ),
        shape=(2 * m, nv),
    )
    lo, hi = model.cop_range
    bounds = np.empty((nv, 2))
    bounds[:, 0], bounds[:, 1] = -np.inf, np.inf
    bounds[ix + n] = lo, hi  # the DCM ends where the CoP can hold it
    bounds[ip : ip + n] = lo, hi
    bounds[iu : iu + n] = -model.max_moment, model.max_moment
    bounds[i_s] = 0.0, max_angle
    cost = np.zeros(nv)
    cost[i_s] = 1.0
    res = scipy.optimize.linprog(
        cost, A_ub=peak, b_ub=np.zeros(2 * m), A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs"
    )
    if res.status != 0:
        e = np.empty(0)
        return Recovery(False, math.inf, e, e, e, e, e, e)
    x = res.x
    return Recovery(
        True,
        float(x[i_s]),
        dt * np.arange(n + 1),
        x[ix : ix + n + 1],
        x[il : il + n + 1],
        x[it : it + n + 1],
        x[ip : ip + n],
        x[iu : iu + n],
    )


HIP_AXIS_TOLERANCE = math.radians(10.0)  # a leg joint whose axis is this close to the world y axis pitches the hip


def hip_pitch_joints(robot: RobotModel, q: np.ndarray) -> list[tuple[int, float]]:
    """For each sole, ``(velocity index, sign)`` of the first joint from the base whose world axis lies within
    `HIP_AXIS_TOLERANCE` of ``sign * y``: the hip's pitch."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    out = []
    for sole in robot.spec.soles:
        for j in robot.limb_joints(sole.name):
            idx = 6 + int(j)
            axis = data.J[3:, idx]
            if abs(axis[1]) >= math.cos(HIP_AXIS_TOLERANCE) * np.linalg.norm(axis):
                out.append((idx, math.copysign(1.0, axis[1])))
                break
        else:
            raise CaptureError(f"{robot.spec.name}: no joint of the leg of {sole.name!r} pitches about y")
    return out


def trunk_turn(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The generalized velocity (nv, Pinocchio's) that turns the trunk about the hips' pitch axes
    (`hip_pitch_joints`, through their mean centre) at 1 rad/s about world y with the legs still."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q)
    hips = hip_pitch_joints(robot, q)
    pivot = np.mean([data.oMi[_joint_of(model, i)].translation for i, _ in hips], axis=0)
    base = data.oMi[1]
    w = np.array([0.0, 1.0, 0.0])
    v = np.zeros(model.nv)
    v[3:6] = base.rotation.T @ w  # the base's twist in its own frame
    v[0:3] = base.rotation.T @ np.cross(w, base.translation - pivot)
    for idx, sign in hips:
        v[idx] = -sign  # the legs turn back: still in the world
    return v


def robot_flywheel(robot: RobotModel, cop_margin: float, torque_limit_fraction: float = 0.75) -> Flywheel:
    """The flywheel model of ``robot`` standing (`RobotModel.standing_configuration`), along x: its mass, the
    CoM height above the soles, ``J`` the centroidal angular momentum about y of `trunk_turn` (Pinocchio's
    ``ccrba``), the soles' x range shrunk by ``cop_margin`` (m; `RobotModel.support_box`) about the feet
    centre, and the largest moment the hips' pitch motors give at ``torque_limit_fraction`` of their URDF
    effort."""
    model, data = robot.model, robot.model.createData()
    q = robot.standing_configuration()
    pin.ccrba(model, data, q, trunk_turn(robot, q))
    inertia = float(data.hg.angular[1])
    com = pin.centerOfMass(model, data, q)
    centre = np.mean([robot.frame_placement(q, s.name).translation for s in robot.spec.soles], axis=0)
    (lo, hi), _ = robot.support_box(cop_margin)
    moment = torque_limit_fraction * sum(float(model.effortLimit[idx]) for idx, _ in hip_pitch_joints(robot, q))
    return Flywheel(robot.mass, float(com[2] - centre[2]), inertia, (lo - centre[0], hi - centre[0]), moment)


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

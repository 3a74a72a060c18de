"""A whole-body optimal push recovery without a step, solved over the nonlinear dynamics and played in MuJoCo.

Beyond the paper. `upright.linear_body` bounds a recovery with a linear model of a few sagittal motions, and
`upright.recovery_check` shows that at 25 N s and more its motions are not ones the real body can make. This
module asks the question over the whole body instead: an optimal-control problem over the robot's nonlinear
rigid-body dynamics (Pinocchio's, through Crocoddyl) with both soles held by 6D contacts, every joint free.

**The problem.** From the state ``x_0`` a shove left (`shove`: the standing balance holds the robot through
it on the floor), torques ``u_k`` over ``horizon`` s in RK4 steps of ``dt`` minimise

    sum_k  || W (x_k (-) x_s) ||^2  +  w_u || u_k - u_s ||^2      and, at the end,  || W_T (x_N (-) x_s) ||^2

(``x_s`` standing at rest, ``u_s`` its quasi-static torques; W weights the base's pitch most, the posture and
rates little, W_T asks to be at rest). The limits enter as Crocoddyl's quadratic barriers, heavily weighted:
each sole's CoP inside its rectangle shrunk by ``cop_margin`` (so the feet stay flat), the friction cone, every
joint's position within its URDF range and its rate within its URDF velocity limit; the torques are boxed at
``torque_fraction`` of their URDF effort (box-FDDP). A barrier is a penalty, not a hard constraint: the result
reports how far each limit was passed (`OptimalRecovery`), and the MuJoCo play is the judge.

**The play.** One MuJoCo run from standing: the standing balance (`standing_balance`) through the shove, then the
plan's torques with its own feedback, ``u = u_k - K_k (x (-) x_k) + D qdot + F tanh(qdot / 0.02)`` (K the solver's
Riccati gains; D and F the URDF's joint damping and Coulomb friction, which the simulator has and the problem does
not), clipped by the motors to the effort, then the standing balance again from ``handover``. The robot's
armature, which the simulator has, is in the problem's mass matrix (Pinocchio's ``model.armature``).

Crocoddyl is optional (`make ocp-venv`): its wheels are built against one Pinocchio release. Import errors
become `OcpUnavailable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from upright.control.arm_swing import ArmSwingMotion
from upright.control.balance import BalanceController, foot_contacts
from upright.control.cmp import CmpLimitConfig
from upright.control.contacts import SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcReference
from upright.errors import UprightError
from upright.metrics import tilt_degrees
from upright.model import RobotModel, tilt_from_vertical
from upright.run import RunLog, simulate
from upright.sim.scene import FloorScene
from upright.sim.simulator import Push, Simulator

FRICTION_SMOOTHING = 0.02  # rad/s: tanh width of the Coulomb friction compensation
BARRIER_WEIGHT = 1e4  # CoP, joint positions and rates
CONE_WEIGHT = 1e2
TORQUE_WEIGHT = 1e-4
PITCH_WEIGHT = 10.0  # on the base's pitch (rad) in W; its roll and yaw and its place are free
POSTURE_WEIGHT = 0.01  # on each joint's angle (rad) and rate (rad/s) in W; 0.1 on the base's rates
FOOT_FRICTION = 0.8


class OcpUnavailable(UprightError):
    """Crocoddyl is missing or does not load with this Pinocchio."""


@dataclass(frozen=True)
class OcpConfig:
    """The problem of the module docstring (SI units)."""

    horizon: float = 1.5
    dt: float = 0.01
    cop_margin: float = 0.01
    torque_fraction: float = 0.75
    velocity_limits: bool = True
    iterations: int = 600

    def __post_init__(self) -> None:
        if not (self.dt > 0.0 and self.horizon >= 10 * self.dt and self.iterations > 0):
            raise UprightError("the recovery's horizon must be at least 10 steps of dt > 0, iterations > 0")
        if not (0.0 < self.torque_fraction <= 1.0 and self.cop_margin >= 0.0):
            raise UprightError("the recovery's torque fraction must be in (0, 1] and its CoP margin >= 0")


@dataclass(frozen=True)
class Shove:
    """``impulse`` (N s along world x) on ``body`` (a link; default the spec's torso) over ``duration`` s,
    starting at ``start`` s of a run in which the robot stands on the floor under the standing balance."""

    impulse: float
    body: str | None = None
    duration: float = 0.1
    start: float = 0.3

    def push(self, robot: RobotModel) -> Push:
        return Push(
            force=(self.impulse / self.duration, 0.0, 0.0),
            start=self.start,
            duration=self.duration,
            body=self.body or robot.spec.torso_link,
        )

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class OptimalRecovery:
    """A solve: states ``xs`` (N+1 x nq+nv, Pinocchio's), torques ``us`` (N x joints), gains ``gains`` (N x
    joints x 2 nv), from ``t0`` s of the shoved run; what it promises and how far it passes its limits.

    Attributes:
        converged: the solver's own verdict (its stopping test met within the iterations).
        max_pitch: the base's largest pitch from standing along the plan (deg, signed).
        cop_excess: how far (m) a sole's CoP passes its shrunk rectangle at worst (0: never).
        limit_excess: how far (rad) a joint passes its position range at worst.
        rate_excess: how far (rad/s) a joint passes its velocity limit at worst (with ``velocity_limits``).
        min_normal_force: the smaller sole's least normal force (N).
        sole_wrenches: (N x soles x 6) each sole's force and moment (N, N m) at its rectangle's centre, in
            world-aligned axes, at each knot.
    """

    config: OcpConfig
    t0: float
    xs: np.ndarray
    us: np.ndarray
    gains: np.ndarray
    converged: bool
    iterations: int
    cost: float
    max_pitch: float
    cop_excess: float
    limit_excess: float
    rate_excess: float
    min_normal_force: float
    sole_wrenches: np.ndarray

    def summary(self) -> str:
        """The solver's verdict in words: converged or not, after how many iterations, at what cost."""
        verdict = "converged" if self.converged else "not converged"
        return f"{verdict} after {self.iterations} iterations (cost {self.cost:.3g})"


@dataclass(frozen=True)
class PlayedRecovery:
    """What the MuJoCo play did (angles in deg, lengths in m, times in s of the run).

    Attributes:
        max_base_tilt, max_base_tilt_time: the base's largest tilt from vertical and when.
        max_sole_tilt: the soles' largest tilt; ``sole_lift``: the soles' largest height change.
        touched: every body that touched the environment; ``feet``: the soles' bodies.
        final_offset: the CoM's final distance from the standing one.
        settled_motion: how far the CoM moved over the last 0.2 s.
        saturated: the fraction of the policy's ticks in which a torque reached its effort.
        tracking: the CoM's largest distance from the plan's while the policy acted.
    """

    max_base_tilt: float
    max_base_tilt_time: float
    max_sole_tilt: float
    sole_lift: float
    touched: frozenset[str]
    feet: frozenset[str]
    final_offset: float
    settled_motion: float
    saturated: float
    tracking: float

    def recovered(self, fall_tilt: float = 45.0, flat: float = 1.0) -> bool:
        """Standing still again at home (within 2 cm, moving less than 5 mm in the last 0.2 s) on the feet
        alone, the base within ``fall_tilt`` and the soles within ``flat`` (deg) throughout: the push table's
        criteria."""
        return (
            self.touched == self.feet
            and self.max_base_tilt < fall_tilt
            and self.max_sole_tilt <= flat
            and self.final_offset < 0.02
            and self.settled_motion < 0.005
        )


def require_crocoddyl() -> Any:
    try:
        import crocoddyl
    except ImportError as exc:
        raise OcpUnavailable(
            f"the optimal recovery needs crocoddyl, which does not load here ({exc}); `make ocp-venv` makes "
            ".venv-ocp with it (its wheel is built against pin 4.0.0)"
        ) from None
    return crocoddyl


def standing_balance(robot: RobotModel, cop_margin: float = 0.01) -> BalanceController:
    """The standing balance holding the standing posture and CoM, on both feet with friction 0.8 and the CoP
    ``cop_margin`` (m) inside the soles: `upright.control.cmp`'s limit with the DCM alone (`CmpLimitConfig`'s
    default, as the floor shoves of tests/test_push_recovery.py; the scenarios ship it with the angular
    momentum)."""
    wbc = PassivityWbc(robot)
    for contact in foot_contacts(robot, FOOT_FRICTION, SurfaceContactConfig(cop_margin=cop_margin)):
        wbc.add_contact(contact)
    wbc.set_cmp_limit(CmpLimitConfig())
    standing = robot.standing_configuration()
    home = robot.com(standing)
    return BalanceController(wbc, lambda t: WbcReference.hold(home, np.eye(3), standing[7:]))


def _shoved(robot: RobotModel, shove: Shove) -> tuple[Simulator, RunLog]:
    """The robot standing on the floor at rest, shoved as ``shove`` says, simulated under the standing
    balance until the shove ends; the simulator there and the run's log."""
    sim = Simulator(robot, FloorScene(), pushes=(shove.push(robot),))
    sim.reset(robot.standing_configuration())
    return sim, simulate(sim, robot, standing_balance(robot), shove.end)


def shoved_state(robot: RobotModel, shove: Shove) -> np.ndarray:
    """x_0 = (q, v) (Pinocchio's) where the shove ends (`_shoved`)."""
    state = _shoved(robot, shove)[0].state
    return np.r_[state.q, state.v]


def _sole_centre_frames(model: pin.Model, robot: RobotModel) -> list[int]:
    """A frame at each sole rectangle's centre, axes the sole's, added to ``model`` (a copy)."""
    ids = []
    for sole in robot.spec.soles:
        frame = model.frames[model.getFrameId(sole.name)]
        centre = pin.SE3(np.eye(3), np.array([*sole.centre, 0.0]))
        ids.append(
            model.addFrame(
                pin.Frame(f"{sole.name}_centre", frame.parentJoint, frame.placement * centre, pin.FrameType.OP_FRAME)
            )
        )
    return ids


def solve(
    robot: RobotModel,
    x0: np.ndarray,
    config: OcpConfig | None = None,
    t0: float = 0.0,
    warm: tuple[np.ndarray, np.ndarray] | None = None,
) -> OptimalRecovery:
    """The problem of the module docstring from ``x0`` (at ``t0`` s of the shoved run). Cold-started (every
    state x_0, every torque the standing ones), or from ``warm`` = (xs, us) of another plan (`load`), its first
    state replaced by x_0 and its last knot repeated or its tail cut to this horizon: continuation from an
    easier shove, which finds plans a cold start does not."""
    croc = require_crocoddyl()
    c = config or OcpConfig()
    model = pin.Model(robot.model)
    frames = _sole_centre_frames(model, robot)
    data = model.createData()
    nq, nv = model.nq, model.nv
    q_stand = robot.standing_configuration()
    pin.framesForwardKinematics(model, data, x0[:nq])
    state = croc.StateMultibody(model)
    actuation = croc.ActuationModelFloatingBase(state)
    nu = actuation.nu
    x_stand = np.r_[q_stand, np.zeros(nv)]
    effort = robot.effort_limit
    rate = robot.rate_limit if c.velocity_limits else np.full(nv - 6, np.inf)
    room_lo = np.r_[np.full(6, -np.inf), robot.position_lower - q_stand[7:], np.full(6, -np.inf), -rate]
    room_hi = np.r_[np.full(6, np.inf), robot.position_upper - q_stand[7:], np.full(6, np.inf), rate]
    soles = list(zip(frames, robot.spec.soles, strict=True))

    def costs_and_contacts(terminal: bool, u_ref: np.ndarray) -> Any:
        contacts = croc.ContactModelMultiple(state, nu)
        costs = croc.CostModelSum(state, nu)

        def barrier(name: str, residual: Any, lower: np.ndarray, upper: np.ndarray, weight: float) -> None:
            activation = croc.ActivationModelQuadraticBarrier(croc.ActivationBounds(lower, upper))
            costs.addCost(name, croc.CostModelResidual(state, activation, residual), weight)

        for i, (fid, sole) in enumerate(soles):
            contact = croc.ContactModel6D(
                state, fid, data.oMf[fid].copy(), pin.LOCAL_WORLD_ALIGNED, nu, np.array([0.0, 30.0])
            )
            contacts.addContact(f"sole{i}", contact)
            support = croc.CoPSupport(np.eye(3), np.array(sole.size) - 2.0 * c.cop_margin)
            cop = croc.ResidualModelContactCoPPosition(state, fid, support, nu)
            barrier(f"cop{i}", cop, support.lb, support.ub, BARRIER_WEIGHT)
            cone = croc.FrictionCone(np.eye(3), FOOT_FRICTION, 4, False)
            friction = croc.ResidualModelContactFrictionCone(state, fid, cone, nu)
            barrier(f"cone{i}", friction, cone.lb, cone.ub, CONE_WEIGHT)
        if terminal:
            w = np.r_[np.full(6, 10.0), np.full(nv - 6, 1.0), np.full(nv, 10.0)]
        else:
            w = np.r_[
                np.zeros(4),
                PITCH_WEIGHT,
                0.0,
                np.full(nv - 6, POSTURE_WEIGHT),
                np.full(6, 0.1),
                np.full(nv - 6, POSTURE_WEIGHT),
            ]
        posture = croc.ResidualModelState(state, x_stand, nu)
        costs.addCost("posture", croc.CostModelResidual(state, croc.ActivationModelWeightedQuad(w**2), posture), 1.0)
        barrier("limits", croc.ResidualModelState(state, x_stand, nu), room_lo, room_hi, BARRIER_WEIGHT)
        if not terminal:
            costs.addCost(
                "torque", croc.CostModelResidual(state, croc.ResidualModelControl(state, u_ref)), TORQUE_WEIGHT
            )
        return croc.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs, 0.0, True)

    probe = croc.IntegratedActionModelEuler(costs_and_contacts(False, np.zeros(nu)), c.dt)
    u_stand = probe.quasiStatic(probe.createData(), x_stand)
    running = croc.IntegratedActionModelRK(costs_and_contacts(False, u_stand), croc.RKType.four, c.dt)
    running.u_lb, running.u_ub = -c.torque_fraction * effort, c.torque_fraction * effort
    terminal = croc.IntegratedActionModelEuler(costs_and_contacts(True, u_stand), 0.0)
    n = int(round(c.horizon / c.dt))
    problem = croc.ShootingProblem(np.asarray(x0, float), [running] * n, terminal)
    solver = croc.SolverBoxFDDP(problem)
    xs_init, us_init = [np.asarray(x0, float)] * (n + 1), [u_stand] * n
    if warm is not None:
        xs_w, us_w = list(warm[0]), list(warm[1])
        if len(xs_w) != len(us_w) + 1 or np.shape(xs_w[0]) != (nq + nv,) or np.shape(us_w[0]) != (nu,):
            raise UprightError("the warm start is not a plan of this robot (xs: N+1 states, us: N torques)")
        xs_w, us_w = xs_w + [xs_w[-1]] * (n + 1 - len(xs_w)), us_w + [us_w[-1]] * (n - len(us_w))
        xs_init, us_init = [np.asarray(x0, float)] + xs_w[1 : n + 1], us_w[:n]
    converged = bool(solver.solve(xs_init, us_init, c.iterations))
    xs, us = np.array(solver.xs), np.array(solver.us)
    forces = []
    for step in problem.runningDatas:
        contacts = step.differential[0].multibody.contacts.contacts
        forces.append([np.r_[contacts[f"sole{i}"].f.linear, contacts[f"sole{i}"].f.angular] for i in range(len(soles))])
    return _summarise(
        robot, c, t0, xs, us, np.array(solver.K), converged, int(solver.iter), float(solver.cost), np.array(forces)
    )


def _summarise(
    robot: RobotModel,
    c: OcpConfig,
    t0: float,
    xs: np.ndarray,
    us: np.ndarray,
    gains: np.ndarray,
    converged: bool,
    iterations: int,
    cost: float,
    forces: np.ndarray,
) -> OptimalRecovery:
    """`OptimalRecovery` of a solution; ``forces`` (N x soles x 6): each sole's wrench in its centre frame."""
    nq = robot.nq
    q_stand = robot.standing_configuration()
    rot0 = pin.Quaternion(q_stand[6], q_stand[3], q_stand[4], q_stand[5]).matrix()
    pitch = [math.degrees(pin.log3(pin.Quaternion(x[6], x[3], x[4], x[5]).matrix() @ rot0.T)[1]) for x in xs]
    fz = forces[:, :, 2]
    cop = np.stack([-forces[:, :, 4] / np.maximum(fz, 1e-9), forces[:, :, 3] / np.maximum(fz, 1e-9)], axis=-1)
    half = np.array([0.5 * np.array(s.size) - c.cop_margin for s in robot.spec.soles])
    cop_excess = float(np.max(np.abs(cop) - half[None]).clip(min=0.0))
    q = xs[:, 7:nq]
    limit_excess = float(np.max([robot.position_lower - q, q - robot.position_upper]).clip(min=0.0))
    rate_excess = 0.0
    if c.velocity_limits:
        rate_excess = float((np.abs(xs[:, nq + 6 :]) - robot.rate_limit).max().clip(min=0.0))
    return OptimalRecovery(
        config=c,
        t0=t0,
        xs=xs,
        us=us,
        gains=gains,
        converged=converged,
        iterations=iterations,
        cost=cost,
        max_pitch=float(pitch[int(np.argmax(np.abs(pitch)))]),
        cop_excess=cop_excess,
        limit_excess=limit_excess,
        rate_excess=rate_excess,
        min_normal_force=float(fz.min()),
        sole_wrenches=forces,
    )


def arm_swing(robot: RobotModel, plan: OptimalRecovery, source: str = "") -> ArmSwingMotion:
    """The plan's arm motion (the spec's ``arms`` group) as an `ArmSwingMotion` (offsets from the standing pose
    every 0.02 s), answering the CAM about y the plan starts from."""
    nq = robot.model.nq
    x0 = plan.xs[0]
    cam = pin.computeCentroidalMomentum(robot.model, robot.model.createData(), x0[:nq], x0[nq:]).angular
    standing = robot.standing_configuration()[7:]
    arms = robot.spec.joint_groups["arms"]
    return ArmSwingMotion.from_plan(
        robot.joint_names, arms, standing, plan.xs[:, 7:nq], plan.config.dt, cam=float(cam[1]), source=source
    )


def save(plan: OptimalRecovery, path: Path) -> None:
    """Write ``plan``'s states, torques and gains (.npz), readable by `load`."""
    np.savez(path, xs=plan.xs, us=plan.us, gains=plan.gains, t0=plan.t0)


def load(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(xs, us) of a plan `save` wrote, for ``solve(..., warm=...)``."""
    try:
        with np.load(path) as data:
            return np.asarray(data["xs"], float), np.asarray(data["us"], float)
    except (OSError, ValueError, KeyError) as exc:
        raise UprightError(f"cannot read a plan from {path}: {exc}") from None


def play(
    robot: RobotModel, recovery: OptimalRecovery, shove: Shove, handover: float | None = None, tail: float = 3.0
) -> PlayedRecovery:
    """The MuJoCo play of the module docstring: the policy from the shove's end to ``handover`` s (default the
    plan's end), then ``tail`` s of the standing balance."""
    if abs(recovery.t0 - shove.end) > 1e-9:
        raise UprightError(f"the plan starts at {recovery.t0:g} s, this shove ends at {shove.end:g} s")
    model = robot.model
    nq = model.nq
    sim, before = _shoved(robot, shove)
    times, qs = list(before.t), list(before.q)
    touched = before.touched
    effort = robot.effort_limit
    damping, friction = np.asarray(model.damping[6:], float), np.asarray(model.friction[6:], float)
    dt = recovery.config.dt
    n = len(recovery.us)
    end = shove.end + n * dt if handover is None else handover
    saturated = ticks = 0
    tracking = 0.0
    state = sim.state
    while sim.t < end - 1e-9:
        k = min(int((sim.t - shove.end) / dt + 1e-9), n - 1)
        plan = recovery.xs[k]
        dx = np.r_[pin.difference(model, plan[:nq], state.q), state.v - plan[nq:]]
        tau = recovery.us[k] - recovery.gains[k] @ dx
        tau += damping * state.v[6:] + friction * np.tanh(state.v[6:] / FRICTION_SMOOTHING)
        saturated += bool(np.any(np.abs(tau) >= effort))
        ticks += 1
        tracking = max(tracking, float(np.linalg.norm(robot.com(state.q) - robot.com(plan[:nq]))))
        times.append(sim.t)
        qs.append(state.q)
        state = sim.step(np.clip(tau, -effort, effort))
        touched |= sim.touching_bodies()
    log = simulate(sim, robot, standing_balance(robot), tail)
    touched |= log.touched
    times.extend(log.t)
    qs.extend(log.q)
    base = tilt_degrees(np.array(qs))
    placements = [[robot.frame_placement(q, s.name) for s in robot.spec.soles] for q in qs]
    sole_tilt = max(tilt_from_vertical(p.rotation) for row in placements for p in row)
    heights = np.array([[p.translation[2] for p in row] for row in placements])
    home = robot.com(robot.standing_configuration())
    i = int(np.argmax(base))
    return PlayedRecovery(
        max_base_tilt=float(base[i]),
        max_base_tilt_time=float(times[i]),
        max_sole_tilt=float(sole_tilt),
        sole_lift=float(np.ptp(heights)),
        touched=frozenset(touched),
        feet=frozenset(sim.body_of_contact(sole.name) for sole in robot.spec.soles),
        final_offset=float(np.linalg.norm(log.com[-1] - home)),
        settled_motion=float(np.linalg.norm(log.com[-200] - log.com[-1])),
        saturated=saturated / max(ticks, 1),
        tracking=tracking,
    )

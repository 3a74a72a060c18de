"""Initial postures by inverse kinematics: feet flat where they stand, hands on a surface, the CoM where asked.

Each iteration solves, with DAQP, the step

    minimize    w_p || dq_joints - (q_ref - q)_joints ||^2 + lambda ||dq||^2
    subject to  J_k dq = e_k                                 for every hard task k
                q_min + margin <= q_joints + dq_joints <= q_max - margin

and, when joint limits make those equalities infeasible, the weighted least-squares step
``sum_k || J_k dq - e_k ||^2 + w_p || ... ||^2`` under the same bounds; when their rows are linearly dependent
(a seated thigh's and its foot's) or a seated posture meets its limits, the damped least-squares step
``sum_k || J_k dq - e_k ||^2 + mu ||dq||^2``. The tasks are: each foot's sole frame
at its target placement (6D, error ``log6``), each hand's contact point at its target position (3D), the CoM
at its target (the axes asked for), each seat surface flat on its seat (3D: the height of its frame and the
tilt of its normal, leaving where it sits on the seat free) or perched on the seat's front edge (4D: a point
of the surface on the edge line, 2D across it, and the surface's y axis along the edge, leaving the thigh's
slope free), frames asked to point up (2D: the tilt of their z axis), and the joints near a reference posture (small
weight, it settles the redundancy). The step is applied with ``pin.integrate`` and the loop stops when
every hard task (feet, hands, CoM) is met to ``tolerance``. When it has not by ``iterations`` (near the arms'
straight singularity or the shoulders' limits its exact steps grow, get clipped and cycle), a
Levenberg-Marquardt refinement on the hard tasks alone takes over from where it stopped (`_refine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import daqp
import numpy as np
import pinocchio as pin

from upright.errors import UprightError
from upright.model import RobotModel

UP = np.array([0.0, 0.0, 1.0])
_Z = UP  # a frame's own z axis, in the frame
_Y = np.array([0.0, 1.0, 0.0])
LIMIT_MARGIN = 0.02  # rad kept from each joint limit
LSQ_DAMPING = 1e-4  # Levenberg-Marquardt damping of the least-squares step on dependent rows
DAQP_DEPENDENT_ROWS = -6  # DAQP's exit flag for linearly dependent equality constraints


class PostureError(UprightError):
    """The inverse kinematics did not reach its targets; ``task`` names the one that missed most (a contact
    frame, ``com``, or a frame's ``... tilt``), None when not known."""

    def __init__(self, message: str, task: str | None = None) -> None:
        super().__init__(message)
        self.task = task


@dataclass(frozen=True)
class SeatPlane:
    """A seat's top: the points p (world, m) with ``normal . p = offset``; ``normal`` is a unit vector pointing
    up out of the seat (`UP` for a level seat, whose ``offset`` is then its height)."""

    normal: np.ndarray
    offset: float

    @staticmethod
    def tilted(height: float, tilt: float, x: float = 0.0) -> SeatPlane:
        """A seat tilted forward (toward +x, front edge lower) by ``tilt`` (rad) whose top is at ``height`` (m)
        above the line x = ``x`` (m)."""
        normal = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
        return SeatPlane(normal, float(normal @ np.array([x, 0.0, height])))

    def tangents(self) -> np.ndarray:
        """Two unit vectors (rows) spanning the plane, the first in the x-z plane."""
        t1 = np.cross([0.0, 1.0, 0.0], self.normal)
        t1 /= np.linalg.norm(t1)
        return np.vstack([t1, np.cross(self.normal, t1)])


@dataclass(frozen=True)
class SeatEdge:
    """A seat's front edge, the line along y through (``x``, 0, ``height``) (world, m), and the point of a
    surface perched on it that touches it: the surface frame's local (``at``, 0, 0) (m). The surface's y axis
    lies along the edge (a line contact across the thigh); its slope is left to the rest of the posture."""

    x: float
    height: float
    at: float


@dataclass(frozen=True)
class PostureTargets:
    """What the posture must satisfy (world frame, m).

    Attributes:
        soles: sole name -> placement of its sole frame.
        hands: hand name -> position of its contact point (the sphere centre).
        seated: seat surface name -> the seat plane its frame must lie on, its normal along the plane's.
        perched: seat surface name -> the seat edge it rests on (`SeatEdge`), instead of a plane.
        vertical: frame name -> an axis of that frame (unit, in the frame) that must point straight up (e.g. a
            hand's `HandSpec.wrist_axis`: the hand pushes straight down on an armrest along its forearm).
        com: CoM target; ``com_axes`` says which of its components are imposed.
        com_axes: indices of the imposed CoM axes, e.g. (0, 1) for the horizontal position only.
        posture: reference configuration for the joints (nq); the regularization pulls toward it.
        posture_weight: weight of the posture task relative to the hard tasks (1).
    """

    soles: dict[str, pin.SE3]
    hands: dict[str, np.ndarray] = field(default_factory=dict)
    seated: dict[str, SeatPlane] = field(default_factory=dict)
    perched: dict[str, SeatEdge] = field(default_factory=dict)
    vertical: dict[str, np.ndarray] = field(default_factory=dict)
    com: np.ndarray | None = None
    com_axes: tuple[int, ...] = (0, 1)
    posture: np.ndarray | None = None
    posture_weight: float = 1e-3


@dataclass(frozen=True)
class PostureSolution:
    """Result of `solve_posture`: the configuration, the residual of each hard task (m or rad), convergence."""

    q: np.ndarray
    residuals: dict[str, float]
    converged: bool
    iterations: int

    @property
    def max_residual(self) -> float:
        return max(self.residuals.values()) if self.residuals else 0.0


def solve_posture(
    robot: RobotModel,
    targets: PostureTargets,
    q_init: np.ndarray,
    *,
    iterations: int = 300,
    tolerance: float = 1e-6,
    damping: float = 1e-6,
    limit_margin: float = LIMIT_MARGIN,
) -> PostureSolution:
    """Solve the posture of the module docstring from ``q_init``."""
    model, data = robot.model, robot.model.createData()
    q = np.array(q_init, dtype=float)
    posture = targets.posture if targets.posture is not None else q_init
    lower = robot.position_lower + limit_margin
    upper = robot.position_upper - limit_margin
    q[7:] = np.clip(q[7:], lower, upper)
    frame_ids = {
        name: model.getFrameId(name)
        for name in (*targets.soles, *targets.hands, *targets.seated, *targets.perched, *targets.vertical)
    }
    residuals: dict[str, float] = {}
    for it in range(1, iterations + 1):
        jacs, errs, weights, residuals = _hard_tasks(model, data, q, targets, frame_ids)
        if max(residuals.values(), default=0.0) < tolerance:
            return PostureSolution(q, residuals, True, it - 1)
        posture_jac = np.zeros((robot.n_joints, robot.nv))
        posture_jac[:, 6:] = np.eye(robot.n_joints)
        jacs.append(posture_jac)
        errs.append(posture[7:] - q[7:])
        weights.append(np.full(robot.n_joints, targets.posture_weight))
        hard_jac = np.vstack(jacs[:-1])
        hard_err = np.concatenate(errs[:-1])
        wp = targets.posture_weight
        step_hi, step_lo = _step_bounds(q, lower, upper)
        bu = np.concatenate([step_hi, hard_err])
        bl = np.concatenate([step_lo, hard_err])
        sense = np.concatenate([np.zeros(robot.nv), np.full(len(hard_err), 5)]).astype(np.int32)
        hess = wp * posture_jac.T @ posture_jac + damping * np.eye(robot.nv)
        grad = -wp * posture_jac.T @ errs[-1]
        step, _, exitflag, _ = daqp.solve(hess, grad, hard_jac, bu, bl, sense)
        if exitflag != 1 and (exitflag == DAQP_DEPENDENT_ROWS or targets.seated or targets.perched):
            # dependent rows (a seated thigh's against its foot's), or a seated closed chain against its limits:
            # least squares on the hard tasks, damped (exact where they are consistent; the posture's pull would
            # leave millimetres)
            w = np.concatenate(weights[:-1])
            hess = hard_jac.T @ (w[:, None] * hard_jac) + LSQ_DAMPING * np.eye(robot.nv)
            step, _, exitflag, _ = daqp.solve(
                hess, -hard_jac.T @ (w * hard_err), np.zeros((0, robot.nv)), bu[: robot.nv], bl[: robot.nv]
            )
            if exitflag != 1:
                break
        elif exitflag != 1:  # the hard tasks conflict with the joint limits: trade them off instead
            jac = np.vstack(jacs)
            w = np.concatenate(weights)
            err = np.concatenate(errs)
            hess = jac.T @ (w[:, None] * jac) + damping * np.eye(robot.nv)
            step, _, exitflag, _ = daqp.solve(
                hess, -jac.T @ (w * err), np.zeros((0, robot.nv)), bu[: robot.nv], bl[: robot.nv]
            )
            if exitflag != 1:
                break
        step = np.asarray(step)
        norm = np.linalg.norm(step)
        if norm > 0.2:
            step *= 0.2 / norm
        q = pin.integrate(model, q, step)
        q[7:] = np.clip(q[7:], robot.position_lower, robot.position_upper)
    q, residuals, converged = _refine(robot, data, targets, q, frame_ids, (lower, upper), iterations, tolerance)
    return PostureSolution(q, residuals, converged, iterations)


def _hard_tasks(
    model: pin.Model, data: pin.Data, q: np.ndarray, targets: PostureTargets, frame_ids: dict[str, int]
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], dict[str, float]]:
    """The hard tasks of the module docstring at ``q``: their Jacobians (rows x nv), errors, per-row weights
    and residual norms (m or rad) by task name."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jacs, errs, weights = [], [], []
    residuals: dict[str, float] = {}
    for name, target in targets.soles.items():
        fid = frame_ids[name]
        err = pin.log6(data.oMf[fid].actInv(target)).vector
        jacs.append(pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL))
        errs.append(err)
        weights.append(np.ones(6))
        residuals[name] = float(np.linalg.norm(err))
    for name, target in targets.hands.items():
        fid = frame_ids[name]
        err = np.asarray(target) - data.oMf[fid].translation
        jacs.append(pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3])
        errs.append(err)
        weights.append(np.ones(3))
        residuals[name] = float(np.linalg.norm(err))
    aligned = {name: (_Z, plane.normal, plane.tangents()) for name, plane in targets.seated.items()}
    aligned.update({name: (axis, UP, np.eye(3)[:2]) for name, axis in targets.vertical.items()})
    aligned.update({name: (_Y, _Y, np.eye(3)[[0, 2]]) for name in targets.perched})  # the y axis along the edge
    for name, plane in targets.seated.items():
        fid = frame_ids[name]
        err = np.array([plane.offset - plane.normal @ data.oMf[fid].translation])
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        jacs.append((plane.normal @ jac)[None])
        errs.append(err)
        weights.append(np.ones(1))
        residuals[name] = float(abs(err[0]))
    for name, edge in targets.perched.items():
        fid = frame_ids[name]
        placement = data.oMf[fid]
        lever = placement.rotation[:, 0] * edge.at  # from the frame origin to the point on the edge (world)
        point = placement.translation + lever
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        point_jac = jac[:3] - pin.skew(lever) @ jac[3:]  # v + w x lever
        err = np.array([edge.x - point[0], edge.height - point[2]])
        jacs.append(point_jac[[0, 2]])
        errs.append(err)
        weights.append(np.ones(2))
        residuals[name] = float(np.linalg.norm(err))
    for name, (axis, normal, tangents) in aligned.items():
        fid = frame_ids[name]
        tilt = np.cross(data.oMf[fid].rotation @ axis, normal)  # the rotation (world) that turns its axis to normal
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        jacs.append(tangents @ jac)
        errs.append(tangents @ tilt)
        weights.append(np.ones(2))
        residuals[f"{name} tilt"] = float(np.linalg.norm(tangents @ tilt))
    if targets.com is not None:
        axes = list(targets.com_axes)
        com = pin.centerOfMass(model, data, q)
        err = (np.asarray(targets.com) - com)[axes]
        jacs.append(pin.jacobianCenterOfMass(model, data, q)[axes])
        errs.append(err)
        weights.append(np.ones(len(axes)))
        residuals["com"] = float(np.linalg.norm(err))
    return jacs, errs, weights, residuals


def _squared_error(weights: list[np.ndarray], errors: list[np.ndarray]) -> float:
    """sum_k w_k . e_k^2 over the hard tasks."""
    return float(sum(w @ e**2 for w, e in zip(weights, errors, strict=True)))


def _step_bounds(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(upper, lower) bounds of a step dq (nv): the base free, the joints kept in [lower, upper]."""
    return np.concatenate([np.full(6, 1e30), upper - q[7:]]), np.concatenate([np.full(6, -1e30), lower - q[7:]])


def _refine(
    robot: RobotModel,
    data: pin.Data,
    targets: PostureTargets,
    q: np.ndarray,
    frame_ids: dict[str, int],
    bounds: tuple[np.ndarray, np.ndarray],
    iterations: int,
    tolerance: float,
) -> tuple[np.ndarray, dict[str, float], bool]:
    """Levenberg-Marquardt on the hard tasks alone, under the joint bounds, from where the main loop stopped:
    a step is taken only when it lowers the squared task error, and the damping grows tenfold when it does
    not (and shrinks when it does). Near the arms' straight singularity the main loop's exact steps are large,
    get clipped and cycle; this converges there (and leaves the posture term behind, which is only a
    tie-breaker). Returns (q, residuals, converged)."""
    model = robot.model
    lower, upper = bounds
    jacs, errs, weights, residuals = _hard_tasks(model, data, q, targets, frame_ids)
    cost = _squared_error(weights, errs)
    mu = 1e-3
    for _ in range(iterations):
        if max(residuals.values(), default=0.0) < tolerance or mu > 1e6:
            break
        jac, err, w = np.vstack(jacs), np.concatenate(errs), np.concatenate(weights)
        hess = jac.T @ (w[:, None] * jac) + mu * np.eye(robot.nv)
        step, _, exitflag, _ = daqp.solve(
            hess, -jac.T @ (w * err), np.zeros((0, robot.nv)), *_step_bounds(q, lower, upper)
        )
        if exitflag != 1:
            break
        trial = pin.integrate(model, q, np.asarray(step))
        trial[7:] = np.clip(trial[7:], robot.position_lower, robot.position_upper)
        t_jacs, t_errs, t_weights, t_residuals = _hard_tasks(model, data, trial, targets, frame_ids)
        t_cost = _squared_error(t_weights, t_errs)
        if t_cost < cost:
            q, jacs, errs, weights, residuals, cost, mu = trial, t_jacs, t_errs, t_weights, t_residuals, t_cost, mu / 3
        else:
            mu *= 10.0
    return q, residuals, max(residuals.values(), default=0.0) < tolerance


def wall_lean_posture(
    robot: RobotModel,
    *,
    wall_distance: float,
    hand_height: float,
    hand_spacing: float,
    com_x: float,
    max_base_tilt: float | None = None,
) -> PostureSolution:
    """Feet where they stand, both hands on a wall whose face is the plane x = ``wall_distance``, CoM at
    x = ``com_x`` (m, world). The hands are at height ``hand_height``, ``hand_spacing`` apart along y, each
    sphere touching the wall. Raises `PostureError` when the targets cannot be met.

    With ``max_base_tilt`` (rad): where the posture found tilts the base further forward than that, or where
    none is found, the targets are solved again with the base pitched forward by exactly ``max_base_tilt``
    (`base_pitched`; from the posture found, else from standing): the leans at the arms' reach, where the
    posture found pitches the base to within a few degrees of the fall criterion and the push's first tenth of
    a second pitches it past. When that second solve does not converge the posture found stands (or its
    `PostureError`)."""
    q0 = robot.standing_configuration()
    soles = {s.name: robot.frame_placement(q0, s.name) for s in robot.spec.soles}
    hands = {}
    for hand, sign in zip(robot.spec.hands, (1.0, -1.0), strict=True):
        hands[hand.name] = np.array([wall_distance - hand.radius, sign * 0.5 * hand_spacing, hand_height])
    targets = PostureTargets(soles=soles, hands=hands, com=np.array([com_x, 0.0, 0.0]), posture=q0)
    what = (
        f"no posture puts the hands on the wall at x = {wall_distance} m, height {hand_height} m with the CoM at "
        f"x = {com_x} m"
    )
    found = solve_posture(robot, targets, q0)
    if max_base_tilt is not None and not (found.converged and base_pitch(robot, found.q) <= max_base_tilt + 1e-9):
        pitched = replace(targets, vertical={robot.base_link: base_pitched(max_base_tilt)})
        second = solve_posture(robot, pitched, found.q if found.converged else q0)
        if second.converged:
            return second
    return _converged(robot, found, what)


def base_pitched(pitch: float) -> np.ndarray:
    """The axis of the base frame that points straight up (a `PostureTargets.vertical` task) when the base is
    pitched forward, about the world's y axis, by ``pitch`` (rad): ``R_y(pitch)^T z``. The task fixes the base's
    tilt from the vertical and leaves its yaw about the vertical free."""
    return np.array([-math.sin(pitch), 0.0, math.cos(pitch)])


def base_pitch(robot: RobotModel, q: np.ndarray) -> float:
    """How far forward (rad, toward +x) the base's z axis leans from the vertical in posture ``q``, signed."""
    z = robot.frame_placement(q, robot.base_link).rotation[:, 2]
    return math.atan2(float(z[0]), float(z[2]))


def _solved(robot: RobotModel, targets: PostureTargets, start: np.ndarray, what: str) -> PostureSolution:
    """`solve_posture` from ``start``; `PostureError` ("``what``: <task> misses its target by ... mm") when it
    does not converge."""
    return _converged(robot, solve_posture(robot, targets, start), what)


def _converged(robot: RobotModel, solution: PostureSolution, what: str) -> PostureSolution:
    """``solution`` when it converged, else the `PostureError` of `_solved`."""
    if not solution.converged:
        worst = max(solution.residuals, key=lambda k: solution.residuals[k])
        joints = solution.q[7:]
        margin = LIMIT_MARGIN + 1e-6
        at_limit = [
            name
            for name, q, lo, hi in zip(
                robot.joint_names, joints, robot.position_lower, robot.position_upper, strict=True
            )
            if q <= lo + margin or q >= hi - margin
        ]
        limits = f" (at their joint limits: {', '.join(at_limit)})" if at_limit else ""
        raise PostureError(
            f"{what}: {worst} misses its target by {solution.residuals[worst] * 1000:.1f} mm{limits}", task=worst
        )
    return solution


def chair_sit_posture(
    robot: RobotModel,
    *,
    seat_height: float,
    com_x: float,
    hand_positions: tuple[np.ndarray, np.ndarray] | None = None,
    seat_tilt: float = 0.0,
    seat_front: float = 0.0,
    forearms_vertical: bool = True,
    perch_at: float | None = None,
) -> PostureSolution:
    """Feet where they stand, the seat surfaces (`RobotSpec.seat`, the backs of the thighs) flat on a seat whose
    top is at ``seat_height`` (m) at its front edge x = ``seat_front`` (m) and tilted forward by ``seat_tilt``
    (rad, front edge lower), the CoM at x = ``com_x`` (m, world, negative: behind the feet), and the hand
    contact points at ``hand_positions`` (left, right; m, world) when given, each forearm vertical (unless
    ``forearms_vertical`` is false) so that the hand pushes straight down along it (and the wrist stays clear
    of the armrest). With ``perch_at`` (m) the seat surfaces are not flat on the seat but perched on its front
    edge, each touching it at its local x = ``perch_at``, the thighs free to slope down toward the knees (a
    seat too high for the feet to reach the floor with the thighs flat: people sit on its front edge). Raises
    `PostureError` when the targets cannot be met."""
    if not robot.spec.seat or robot.spec.seat[0].name not in robot.contact_specs:
        raise PostureError(
            f"robot {robot.spec.name!r} cannot sit: no seat surfaces in its spec, or its model was built without them"
        )
    q0 = robot.standing_configuration()
    soles = {s.name: robot.frame_placement(q0, s.name) for s in robot.spec.soles}
    guess = robot.sitting_configuration()
    hands = {}
    if hand_positions is not None:
        hands = {h.name: np.asarray(p, dtype=float) for h, p in zip(robot.spec.hands, hand_positions, strict=True)}
    targets = PostureTargets(
        soles=soles,
        hands=hands,
        vertical={h.name: np.array(h.wrist_axis) for h in robot.spec.hands if h.name in hands and forearms_vertical},
        seated={}
        if perch_at is not None
        else {s.name: SeatPlane.tilted(seat_height, seat_tilt, seat_front) for s in robot.spec.seat},
        perched={s.name: SeatEdge(seat_front, seat_height, perch_at) for s in robot.spec.seat}
        if perch_at is not None
        else {},
        com=np.array([com_x, 0.0, 0.0]),
        posture=guess,
    )
    how = "" if perch_at is None else " perched on its front edge"
    return _solved(
        robot, targets, guess, f"no sitting posture on a seat {seat_height} m high{how} with the CoM at x = {com_x} m"
    )

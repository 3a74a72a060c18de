"""The whole body's sagittal dynamics linearized at standing: how hard a shove any controller could take
without a step when every joint's torque is bounded (`upright capture --whole-body`), beside the flywheel model
of `upright.capture`, whose moments are each motion's own motors'.

The motions ``V`` (nv x r, `upright.capture.sagittal_motions` at the standing posture, each with the soles
still): the CoM along x and along z (the base not turning), the base's pitch (the CoM still), the waist's
pitch and the elbows' (both together; the rest of the body still). For a left-right symmetric robot with its
other joints held they span every symmetric sagittal motion with the soles still. Along them, where the soles'
constraint wrenches do no work, the dynamics linearized about standing at rest are

    M_r phi'' + K phi = B (tau - tau_0),    M_r = V^T M V,  B = V_q^T,  K = d/dphi [V(q)^T (g(q) - S^T tau_0)]

with ``M`` Pinocchio's mass matrix, ``V_q`` the joints' rows of ``V``, ``tau_0`` the standing torques (the
least-norm ones that hold the standing posture with some contact wrenches) and ``K`` by central differences
(the standing torques held while the body moves: gravity's and the torques' lever arms change). Each joint
moving in ``V`` keeps ``|tau| <=`` its bound and stays within its position limits. The contact wrench is what
the centroidal dynamics ask, ``f = m (c'' + g)`` and the angular momentum's rate ``L' = A phi''`` about the CoM
(``A`` Pinocchio's centroidal momentum about y per motion). Its CoP, linearized at standing, stays in the usable
range about the feet centre (the CoM standing over it): ``lo m g <= m g c_x - h m c_x'' - L' <= hi m g``, with
the CoM's height held (``f_z = m g``, the linear inverted pendulum's; the height's equation still binds the
torques), and ``|f_x| <= mu m g``.

A shove of impulse ``I`` on a body point starts the robot at ``M_r phi'_0 = V^T J_p^T I`` (the impulse's
projection; the shove's duration neglected). It is recovered when by the horizon the robot stands still again,
base, waist and elbows at their standing angles, held within the bounds. `least_base_tilt` finds the recovery
with the least peak base pitch (at the steps and half-way between them), as a linear program (HiGHS) that
integrates ``phi`` exactly for accelerations constant over each step; a second stage takes the least torque
effort within `upright.capture.PEAK_SLACK` of that peak.

What it leaves out, each a way a real controller could do better or worse: the motions outside V (the CoM's
height, asymmetric and lateral ones; the other joints held at their standing angles), the nonlinear terms
(tests/test_linear_body.py: within 1.5 % of Pinocchio's dynamics with the soles held for small motions, the
error of second order), the joints' velocity limits (unless ``velocity_limits``: `upright capture --whole-body
--velocity-limits`) and the shove's duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from upright.capture import (
    CAPTURE_HORIZON,
    MAX_TRUNK_ANGLE,
    PEAK_SLACK,
    CaptureError,
    SagittalMotions,
    _joint_of,
    moving_joints,
    push_point,
    sagittal_motions,
    standing_support,
)
from upright.linear_program import LinearProgram
from upright.model import RobotModel
from upright.physics import GRAVITY

FINITE_DIFFERENCE_STEP = 1e-5  # rad or m along each motion, for K


@dataclass(frozen=True)
class LinearBody:
    """The model of the module docstring (SI units; motions in the order of ``motions``).

    Attributes:
        motions: their names: ``com_x``, ``com_z``, ``base``, then the joints' flywheels (``waist``, ``arms``).
        velocity: V (nv x r).
        mass_matrix: M_r (r x r).
        stiffness: K (r x r).
        joints: the joints moving in V, by URDF name; ``actuation`` B (r x len(joints)), ``standing_torque``
            tau_0 of each, ``torque_limit`` its bound, ``angle_room`` (len(joints) x 2) its position limits about
            its standing angle, ``velocity_limit`` its rate's bound (rad/s; inf: none).
        wheel_joints: per joint flywheel (the motions after ``base``, in their order) its joints as
            ``(q index, v index, sign)`` in Pinocchio's vectors, each turning by ``sign`` times the motion's
            coordinate (`upright.capture.JointMotion`).
        momentum: A, the centroidal angular momentum about y per unit rate of each motion (N m s).
        mass, height: the robot's (kg) and its CoM above the soles (m).
        cop_range: the usable CoP range along x about the feet centre (m), over which the CoM stands (as
            the standing balance holds it; the standing posture's own CoM may lie a few mm off).
        friction: mu.
    """

    motions: tuple[str, ...]
    velocity: np.ndarray
    mass_matrix: np.ndarray
    stiffness: np.ndarray
    joints: tuple[str, ...]
    actuation: np.ndarray
    standing_torque: np.ndarray
    torque_limit: np.ndarray
    angle_room: np.ndarray
    velocity_limit: np.ndarray
    wheel_joints: tuple[tuple[tuple[int, int, float], ...], ...]
    momentum: np.ndarray
    mass: float
    height: float
    cop_range: tuple[float, float]
    friction: float

    def index(self, motion: str) -> int:
        return self.motions.index(motion)


def linear_body(
    robot: RobotModel,
    cop_margin: float,
    torque_limit_fraction: float = 0.75,
    friction: float = 1.0,
    *,
    velocity_limits: bool = False,
) -> LinearBody:
    """`LinearBody` of ``robot`` at `RobotModel.standing_configuration`, the soles' CoP range shrunk by
    ``cop_margin`` (m), each joint's torque bounded by ``torque_limit_fraction`` of its URDF effort and, with
    ``velocity_limits``, its rate by its URDF velocity limit (a real motor's; the simulator does not enforce
    them)."""
    model, data = robot.model, robot.model.createData()
    q0 = robot.standing_configuration()

    def columns(mo: SagittalMotions) -> np.ndarray:
        return np.column_stack([mo.com, mo.height, mo.base] + [j.velocity for j in mo.joints])

    def basis(q: np.ndarray) -> np.ndarray:
        return columns(sagittal_motions(robot, q))

    standing = sagittal_motions(robot, q0)
    names = ("com_x", "com_z", "base") + tuple(j.name for j in standing.joints)
    v = columns(standing)
    wheels = tuple(
        tuple((model.joints[_joint_of(model, idx)].idx_q, idx, sign) for idx, sign in j.joints) for j in standing.joints
    )
    nv, n = model.nv, model.nv - 6
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    soles = np.vstack(
        [pin.getFrameJacobian(model, data, model.getFrameId(s.name), pin.LOCAL_WORLD_ALIGNED) for s in robot.spec.soles]
    )
    select = np.hstack([np.zeros((n, 6)), np.eye(n)])
    gravity = pin.computeGeneralizedGravity(model, data, q0)
    # The least-norm standing torques: S^T tau + J_c^T lambda = g, the contact wrenches nearly free.
    stacked = np.hstack([select.T, soles.T])
    scale = np.r_[np.ones(n), np.full(soles.shape[0], 1e-3)]
    tau0 = (np.linalg.lstsq(stacked / scale, gravity, rcond=None)[0] / scale)[:n]

    def generalized(q: np.ndarray) -> np.ndarray:
        return basis(q).T @ (pin.computeGeneralizedGravity(model, data, q) - select.T @ tau0)

    h = FINITE_DIFFERENCE_STEP
    stiffness = np.column_stack(
        [
            (generalized(pin.integrate(model, q0, h * v[:, j])) - generalized(pin.integrate(model, q0, -h * v[:, j])))
            / (2.0 * h)
            for j in range(v.shape[1])
        ]
    )
    moving = moving_joints(v[6:])
    iq = [model.joints[_joint_of(model, 6 + int(i))].idx_q for i in moving]
    room = np.column_stack([model.lowerPositionLimit[iq] - q0[iq], model.upperPositionLimit[iq] - q0[iq]])
    rate_limit = robot.rate_limit[moving] if velocity_limits else np.full(len(moving), np.inf)
    pin.ccrba(model, data, q0, np.zeros(nv))
    height, cop_range = standing_support(robot, q0, cop_margin)
    return LinearBody(
        motions=names,
        velocity=v,
        mass_matrix=v.T @ robot.mass_matrix(q0) @ v,
        stiffness=stiffness,
        joints=tuple(robot.joint_names[i] for i in moving),
        actuation=v[6:][moving].T,
        standing_torque=tau0[moving],
        torque_limit=torque_limit_fraction * np.asarray(model.effortLimit[6:][moving], float),
        angle_room=room,
        velocity_limit=rate_limit,
        wheel_joints=wheels,
        momentum=data.Ag[4] @ v,
        mass=robot.mass,
        height=height,
        cop_range=cop_range,
        friction=friction,
    )


def shove_rate(body: LinearBody, robot: RobotModel, impulse: float, link: str | None = None) -> np.ndarray:
    """phi'_0 (r) after a shove of ``impulse`` (N s, along world x) on ``link`` (default
    ``RobotSpec.torso_link``) of the standing robot at that body's CoM (`upright.capture.push_point`, where
    scenario pushes act): ``M_r phi'_0 = V^T J_p^T I``."""
    model, data = robot.model, robot.model.createData()
    q0 = robot.standing_configuration()
    link = link or robot.spec.torso_link
    point = push_point(robot, link)
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    frame = model.getFrameId(link)
    jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    at_point = jac[:3] - pin.skew(point - data.oMf[frame].translation) @ jac[3:]  # v_p = v_o + w x (p - o)
    return np.linalg.solve(body.mass_matrix, body.velocity.T @ at_point.T @ np.array([impulse, 0.0, 0.0]))


def state_coordinates(
    body: LinearBody, robot: RobotModel, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, phi')`` (r each) of a state ``(q, v)`` of ``robot`` on its soles (a recorded run's), read off
    what each motion moves: ``com_x`` the CoM's x from the feet centre (m), ``com_z`` its height's change
    from standing, ``base`` the base's pitch about world y from standing's (rad), and each joint flywheel the
    mean of its joints' signed angles from standing (rad), their rates alike (the CoM's velocity, the base's
    angular velocity in the world, the joint rates). These are the motions' own coordinates: in V each moves
    only its own reading (tests/test_linear_body.py). The rest of the state (the other joints, the legs'
    posture, lateral motion) is left out, as the model leaves it out; ``body.momentum @ phi'`` against the
    state's centroidal angular momentum shows how much that is."""
    model, data = robot.model, robot.model.createData()
    q0 = robot.standing_configuration()

    def pitch(rotation: np.ndarray) -> float:
        return float(pin.log3(rotation @ pin.Quaternion(q0[6], q0[3], q0[4], q0[5]).matrix().T)[1])

    com, com_rate = pin.centerOfMass(model, data, q, v), data.vcom[0]  # after its kinematics pass: the frames
    pin.updateFramePlacements(model, data)
    centre = np.mean([data.oMf[model.getFrameId(s.name)].translation for s in robot.spec.soles], axis=0)
    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).matrix()
    phi, rate = np.zeros(len(body.motions)), np.zeros(len(body.motions))
    phi[:3] = com[0] - centre[0], com[2] - centre[2] - body.height, pitch(rotation)
    rate[:3] = com_rate[0], com_rate[2], (rotation @ v[3:6])[1]
    for i, joints in enumerate(body.wheel_joints, start=3):
        phi[i] = float(np.mean([sign * (q[iq] - q0[iq]) for iq, _, sign in joints]))
        rate[i] = float(np.mean([sign * v[iv] for _, iv, sign in joints]))
    return phi, rate


@dataclass(frozen=True)
class BodyRecovery:
    """The least-tilt recovery of `least_base_tilt` (per step, SI units), or ``feasible`` False: ``phi`` and
    ``rate`` (n + 1 x r), ``acceleration`` (n + 1 x r), ``torque`` (n + 1 x joints, tau_0 included)."""

    feasible: bool
    peak_angle: float
    t: np.ndarray
    phi: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray


def least_base_tilt(
    body: LinearBody,
    start_rate: np.ndarray,
    *,
    start_phi: np.ndarray | None = None,
    horizon: float = CAPTURE_HORIZON,
    dt: float = 0.01,
    max_angle: float = MAX_TRUNK_ANGLE,
) -> BodyRecovery:
    """The recovery of the module docstring with the motions' rates ``start_rate`` (r) that keeps the base's
    largest ``|pitch|`` least; none (``feasible`` False) beyond ``max_angle`` (rad). It starts from standing,
    or from the motions' coordinates ``start_phi`` (r; `state_coordinates`), the CoM's height and its rate
    held at standing's either way."""
    r, nj = len(body.motions), len(body.joints)
    phi0 = np.zeros(r) if start_phi is None else np.asarray(start_phi, float)
    if start_rate.shape != (r,) or phi0.shape != (r,) or horizon < 10 * dt or dt <= 0.0:
        raise CaptureError(f"start_rate and start_phi must have {r} entries; horizon and dt > 0, at least 10 steps")
    n = int(round(horizon / dt))
    k, kn = np.arange(n), np.arange(n + 1)
    sizes = {f"{b}_{mo}": n + 1 for b in ("phi", "rate", "acc") for mo in body.motions}
    sizes |= {f"{b}_{j}": n + 1 for b in ("tau", "effort") for j in range(nj)}
    lp = LinearProgram(sizes | {"peak": 1})
    for mo in body.motions:  # exact for an acceleration constant over the step
        phi, rate, acc = f"phi_{mo}", f"rate_{mo}", f"acc_{mo}"
        lp.equal([(phi, k + 1, 1.0), (phi, k, -1.0), (rate, k, -dt), (acc, k, -dt * dt / 2.0)])
        lp.equal([(rate, k + 1, 1.0), (rate, k, -1.0), (acc, k, -dt)])
    for i in range(r):  # M_r phi'' + K phi - B tau = -B tau_0
        terms: list[tuple[str, np.ndarray | int, float]] = []
        for j, mo in enumerate(body.motions):
            terms += [(f"acc_{mo}", kn, float(body.mass_matrix[i, j])), (f"phi_{mo}", kn, float(body.stiffness[i, j]))]
        terms += [(f"tau_{j}", kn, -float(body.actuation[i, j])) for j in range(nj)]
        lp.equal(terms, -float(body.actuation[i] @ body.standing_torque))
    mg, m, h = body.mass * GRAVITY, body.mass, body.height
    lo, hi = body.cop_range
    # The CoP: lo m g <= m g c_x - h m c_x'' - L' <= hi m g (the CoM's height held: f_z = m g); L' = A phi''.
    moment = [("phi_com_x", kn, mg), ("acc_com_x", kn, -h * m)]
    moment += [(f"acc_{mo}", kn, -float(body.momentum[j])) for j, mo in enumerate(body.motions)]
    lp.at_most(moment, hi * mg)
    lp.at_most([(name, i, -c) for name, i, c in moment], -lo * mg)
    bounds_fx = body.friction * mg  # |m c_x''| <= mu m g
    for j in range(nj):  # each joint within its position limits: q_0 + V_q phi
        angle = [(f"phi_{mo}", kn, float(body.actuation[i, j])) for i, mo in enumerate(body.motions)]
        lp.at_most(angle, float(body.angle_room[j, 1]))
        lp.at_most([(name, i, -c) for name, i, c in angle], -float(body.angle_room[j, 0]))
    # |joint rate| <= its limit: the rates are linear over a step, so their bounds at the steps hold between.
    for j in [int(i) for i in np.flatnonzero(np.isfinite(body.velocity_limit))]:
        joint_rate = [(f"rate_{mo}", kn, float(body.actuation[i, j])) for i, mo in enumerate(body.motions)]
        lp.at_most(joint_rate, float(body.velocity_limit[j]))
        lp.at_most([(name, i, -c) for name, i, c in joint_rate], float(body.velocity_limit[j]))
    lp.at_most([("phi_base", kn, 1.0), ("peak", 0, -1.0)])  # |pitch| <= peak at each step and half-way
    lp.at_most([("phi_base", kn, -1.0), ("peak", 0, -1.0)])
    half = [("phi_base", k, 1.0), ("rate_base", k, dt / 2.0), ("acc_base", k, dt * dt / 8.0)]
    lp.at_most(half + [("peak", 0, -1.0)])
    lp.at_most([(name, i, -c) for name, i, c in half] + [("peak", 0, -1.0)])
    for j in range(nj):  # |tau - tau_0| <= effort, for the second stage's cost
        lp.at_most([(f"tau_{j}", kn, 1.0), (f"effort_{j}", kn, -1.0)], float(body.standing_torque[j]))
        lp.at_most([(f"tau_{j}", kn, -1.0), (f"effort_{j}", kn, -1.0)], -float(body.standing_torque[j]))
    bounds = np.empty((lp.size, 2))
    bounds[:, 0], bounds[:, 1] = -np.inf, np.inf
    bounds[lp.block["acc_com_x"]] = -bounds_fx / m, bounds_fx / m
    for b in ("phi", "rate", "acc"):
        bounds[lp.block[f"{b}_com_z"]] = 0.0, 0.0  # the CoM's height held (its row still binds the torques)
    for i, mo in enumerate(body.motions):
        if mo != "com_z":
            bounds[lp.at(f"phi_{mo}", 0)] = phi0[i], phi0[i]
            bounds[lp.at(f"rate_{mo}", 0)] = start_rate[i], start_rate[i]
        bounds[lp.at(f"rate_{mo}", n)] = 0.0, 0.0  # at rest, held, at the horizon
        bounds[lp.at(f"acc_{mo}", n)] = 0.0, 0.0
        if mo not in ("com_x", "com_z"):
            bounds[lp.at(f"phi_{mo}", n)] = 0.0, 0.0  # upright again
    for j in range(nj):
        bounds[lp.block[f"tau_{j}"]] = -body.torque_limit[j], body.torque_limit[j]
    bounds[lp.block["peak"]] = 0.0, max_angle
    first = lp.solve({"peak": 1.0}, bounds)
    if first is None:
        e = np.empty((0, r))
        return BodyRecovery(False, math.inf, np.empty(0), e, e, e, np.empty((0, nj)))
    # As `upright.capture`'s: the least peak leaves the torques free where it does not bind, and the second
    # stage takes, within PEAK_SLACK of it, the least sum of |tau - tau_0| dt.
    bounds[lp.block["peak"]] = 0.0, first[lp.block["peak"]][0] + PEAK_SLACK
    second = lp.solve({f"effort_{j}": dt for j in range(nj)}, bounds)
    x = first if second is None else second

    def table(prefix: str) -> np.ndarray:
        return np.column_stack([x[lp.block[f"{prefix}_{mo}"]] for mo in body.motions])

    return BodyRecovery(
        True,
        float(first[lp.block["peak"]][0]),
        dt * kn,
        table("phi"),
        table("rate"),
        table("acc"),
        np.column_stack([x[lp.block[f"tau_{j}"]] for j in range(nj)]),
    )

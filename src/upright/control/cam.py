"""Centroidal angular momentum: the reference of Sec. III-D and the whole-body motion optimizer of Sec. II-C.

**Reference (19)-(21).** In the push phase ``l_c^ref = 0`` (19). In the rising phase only the y component is
shaped, from the DCM's x:

- ``|xi_x| >= x_cor - x_off`` (DCM outside the shrunk support): ``tau_y^ref = -sign(xi_x) (x_cor - x_off -
  |xi_x|) w_c^z`` (20). The paper prints ``-(x_cor - x_off - xi_x) w_c^z``, which is this for ``xi_x > 0`` (the
  wall) but jumps at the boundary for ``xi_x < 0`` (the chair); the symmetric form is continuous on both sides.
- ``x_th <= |xi_x| < x_cor - x_off``: ``tau_y^ref = 0``, the CAM stays.
- ``|xi_x| < x_th``: ``taudot_y^ref = -K_d^l tau_y^ref - K_p^l l_c,y^ref`` (21), Euler-integrated.

``l_c,y^ref`` integrates ``tau_y^ref`` (Euler); x and z are regulated to zero the same way as (21).

**Optimizer (8)-(10).** The task velocity ``xdot`` is split into the adjusted ``xdot_a`` (the waist angular
velocity from the start; the joint rates of an arm once its hand has let go) and the unchanged ``xdot_u`` (the
CoM velocity, the other free joints). With ``Abar = A J^{-1}`` (8), where the joints of contact chains follow
the contacts through (3), the QP

    minimize    || xdot_a - xdot_a^d ||^2,   xdot_a^d = xdot_a^ref + K_p (x_a^ref - x_a^opt)      (10)
    subject to  Abar_a xdot_a = l_c^ref - Abar_u xdot_u^ref                                         (9)
                |xdot_a| <= rate limits

is solved with DAQP; (10) is the paper's posture law written as a velocity. The optimized posture ``x_a^opt``
integrates ``xdot_a^opt`` (clamped to the joint limits); it is the state the two problems (full contact, double
support) share, so the commanded trajectory is continuous when the arms join (IV-A). Should (9) and the rate
limits be incompatible, the equality is relaxed into a heavily weighted cost, and the result says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import daqp
import numpy as np
import pinocchio as pin

from upright.control.motion import motion_solver
from upright.errors import UprightError
from upright.jit import kernel, matvec
from upright.linalg import cholesky, cholesky_solve
from upright.model import ModelTerms
from upright.records import record


@dataclass(frozen=True)
class CamReferenceConfig:
    """Gains of (21) (1/s, 1/s^2) and the support geometry (m) of (20)."""

    x_cor: float
    x_off: float
    x_th: float
    kd: float = 20.0
    kp: float = 100.0


class CamReference:
    """l_c^ref and tau_y^ref of the module docstring."""

    def __init__(self, config: CamReferenceConfig) -> None:
        self.config = config
        self.l_ref = np.zeros(3)
        self.tau_ref = np.zeros(3)
        self.regime = "push"

    def update(self, rising: bool, xi_x: float, force_z: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt``; returns (l_c^ref, its rate tau^ref)."""
        c = self.config
        if not rising:
            self.regime = "push"
            self.l_ref[:] = 0.0  # (19)
            self.tau_ref[:] = 0.0
            return self.l_ref.copy(), self.tau_ref.copy()
        edge = c.x_cor - c.x_off
        if abs(xi_x) >= edge:
            self.regime = "outside"
            self.tau_ref[1] = -math.copysign(1.0, xi_x) * (edge - abs(xi_x)) * force_z  # (20)
        elif abs(xi_x) >= c.x_th:
            self.regime = "margin"
            self.tau_ref[1] = 0.0
        else:
            self.regime = "inside"
            self.tau_ref[1] += dt * (-c.kd * self.tau_ref[1] - c.kp * self.l_ref[1])  # (21)
        for axis in (0, 2):  # regulated to zero by the same law
            self.tau_ref[axis] += dt * (-c.kd * self.tau_ref[axis] - c.kp * self.l_ref[axis])
        self.l_ref += dt * self.tau_ref
        return self.l_ref.copy(), self.tau_ref.copy()


class CamError(UprightError):
    """A CAM configuration that cannot be used."""


PLANNED_ACCELERATION = ("off", "rising", "always")  # CamConfig.planned_acceleration
RELAXED_CAM_WEIGHT = 1e4  # (rad/s)^2 per (N m s)^2: (9) as a cost where its equality conflicts with the rate limits


@dataclass(frozen=True)
class CamConfig:
    """The CAM's configuration, the scenario's ``[cam]`` section: the whole-body motion optimizer's posture gains
    K_p of (10) (1/s) and the rate limits (rad/s) of the adjusted DoFs, and K_d^l (1/s) and K_p^l (1/s^2) of the
    CAM reference (21) (``reference_kd``, ``reference_kp``; its geometry comes from the robot's soles).

    ``arms``: the arms whose hands have let go join the waist among the adjusted DoFs, as printed; false leaves
    them on their planned way to the standing pose (the optimizer adjusts only the waist), beyond the paper. The
    optimizer is kinematic: where the arms cannot execute its motion (Talos's shoulders at their torque bound
    after the hands let go) the plan is a fiction and the arms held out load the waist joint.
    ``weight``: negative keeps (9) as an equality, as printed. A weight w >= 0 ((rad/s)^2 per (N m s)^2) makes
    (9) a cost ``w ||Abar_a xdot_a - (l_c^ref - Abar_u xdot_u^ref)||^2`` beside the posture's (10), beyond the
    paper: the waist and arms then return toward their reference also where (9) alone would fix them.
    ``rising_weight``: a weighted (9)'s weight from the switch on (None: ``weight`` throughout), beyond the
    paper; a negative ``weight`` (the equality) holds throughout, whatever ``rising_weight``.
    ``inside_weight``: a weighted (9)'s weight from the switch on while (20) does not act, the DCM inside the
    shrunk support (the CAM reference's regimes ``margin`` and ``inside``; None: ``rising_weight``), beyond the
    paper. There (21) only brings l_c^ref back to zero, and holding the CAM to it keeps the trunk from pitching
    back as the plan does: on Talos's wall grid that made the rise slower than with no optimizer at all.
    ``planned_acceleration``: when the optimized trajectory's acceleration feedforward is the plan's (the
    base's angular acceleration, the adjusted arm joints'), its departure from the plan followed by the
    impedance alone: ``"off"`` (the default), never, the feedforward is zero; ``"rising"``, from the switch on;
    ``"always"``, push and rise. The paper does not say which. Differencing the optimizer's rates instead
    would turn every change of regime of the CAM reference into a torque spike; with zero, where the plan
    pitches the trunk back quickly (the far leans on the wall) the hips do not start it, the knees stay locked
    straight under a CoP on the toes and the rise waits for the impedance's error to grow. In the push the
    plan's acceleration brought nothing and cost: on the wall (with ``inside_weight`` 0 and
    `StandUpConfig.standing_height_time` 1 s) ``"always"`` lost 4 of the 189 ``wide`` trials and put a relaxed
    wrench QP in 142 of 500 ``lab`` trials, at the torque bound before the switch; ``"rising"`` has neither.
    On the chair's map ``"always"`` settled three cells 0.3-0.4 s later (README, CAM)."""

    waist_gain: float = 10.0
    arm_gain: float = 10.0
    waist_rate_limit: float = 3.0
    arm_rate_limit: float = 3.0
    weight: float = -1.0
    rising_weight: float | None = None
    inside_weight: float | None = None
    arms: bool = True
    planned_acceleration: str = "off"
    reference_kd: float = CamReferenceConfig.kd
    reference_kp: float = CamReferenceConfig.kp

    def __post_init__(self) -> None:
        if self.planned_acceleration not in PLANNED_ACCELERATION:
            raise CamError(
                f"cam.planned_acceleration must be one of {', '.join(PLANNED_ACCELERATION)}, "
                f"got {self.planned_acceleration!r}"
            )

    def planned_acceleration_in(self, rising: bool) -> bool:
        """Whether the plan's acceleration is the feedforward in the push (``rising`` false) or the rise."""
        return self.planned_acceleration == "always" or (rising and self.planned_acceleration == "rising")

    def weight_of(self, rising: bool, acting: bool = True) -> float:
        """(9)'s weight in the push (``rising`` false) or from the switch on, where (20) acts (``acting``) or
        not; negative: the equality."""
        if not rising or self.weight < 0.0:
            return self.weight
        if not acting and self.inside_weight is not None:
            return self.inside_weight
        return self.weight if self.rising_weight is None else self.rising_weight


@dataclass(frozen=True)
class CamSolution:
    """One solve: the optimized waist orientation and rate (world), arm joints, and how well (9) holds."""

    base_rotation: np.ndarray
    base_angular_velocity: np.ndarray
    arm_positions: np.ndarray
    arm_velocities: np.ndarray
    adjusted_arm_joints: np.ndarray
    cam: np.ndarray
    cam_ref: np.ndarray
    equality_residual: float
    relaxed: bool


@dataclass(frozen=True)
class _Layout:
    """Where the adjusted and unchanged task coordinates lie, for one set of free joints and adjusted arms."""

    adjusted: np.ndarray  # columns of Abar moved by the optimizer: the waist's 3 and the adjusted arm joints'
    unchanged: np.ndarray  # the other columns
    arm_index: np.ndarray  # places of the adjusted arm joints in arm_positions
    limit: np.ndarray  # rate limits of the adjusted coordinates


@kernel
def _abar(a: np.ndarray, left: np.ndarray, adjoint: np.ndarray) -> np.ndarray:
    """Abar of (8) from A and ``left = A_q X`` (X the damped pseudo-inverse of (3)'s matrix): ``(A[:, :6] -
    left[:, :rows] Ad, left[:, rows:])``, ``rows`` the contacts' rows."""
    rows, n_free = adjoint.shape[0], left.shape[1] - adjoint.shape[0]
    out = np.empty((3, 6 + n_free))
    for i in range(3):
        for j in range(6):
            s = a[i, j]
            for r in range(rows):
                s -= left[i, r] * adjoint[r, j]
            out[i, j] = s
        for k in range(n_free):
            out[i, 6 + k] = left[i, rows + k]
    return out


@kernel
def _task(
    abar: np.ndarray,
    adjusted: np.ndarray,
    unchanged: np.ndarray,
    com_velocity_ref: np.ndarray,
    omega_ref: np.ndarray,
    joint_velocity_ref: np.ndarray,
    free: np.ndarray,
    l_ref: np.ndarray,
    rotation: np.ndarray,
    rotation_error: np.ndarray,
    waist_gain: float,
    joint_ref: np.ndarray,
    adjusted_arms: np.ndarray,
    arm_positions: np.ndarray,
    arm_index: np.ndarray,
    arm_gain: float,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """The terms of (9) and (10), written into ``out`` = ``(Abar_a, Abar_u xdot_u^ref, target, xdot_a^d)``: the
    adjusted columns of Abar, the CAM that the unchanged coordinates' references induce (``xdot^ref =
    (xdot_c^ref, omega_b^ref, qdot_free^ref)``), the CAM (9) leaves to the adjusted ones, ``l_c^ref - Abar_u
    xdot_u^ref``, and the desired adjusted rates (10): the waist's ``omega^ref + K_p R log(R^T R^ref)`` (the
    rotation error ``rotation_error`` in the waist frame, turned to the world), each adjusted arm joint's
    ``qdot^ref + K_p (q^ref - q^opt)``."""
    a_a, cam, target, desired = out
    for c in range(adjusted.shape[0]):
        for i in range(3):
            a_a[i, c] = abar[i, adjusted[c]]
    cam[:] = 0.0
    for c in unchanged:
        rate = com_velocity_ref[c] if c < 3 else omega_ref[c - 3] if c < 6 else joint_velocity_ref[free[c - 6]]
        for i in range(3):
            cam[i] += abar[i, c] * rate
    for i in range(3):
        target[i] = l_ref[i] - cam[i]  # (9)
        error = (
            rotation[i, 0] * rotation_error[0] + rotation[i, 1] * rotation_error[1] + rotation[i, 2] * rotation_error[2]
        )
        desired[i] = omega_ref[i] + waist_gain * error  # (10)
    for k in range(adjusted_arms.shape[0]):
        j = adjusted_arms[k]
        desired[3 + k] = joint_velocity_ref[j] + arm_gain * (joint_ref[j] - arm_positions[arm_index[k]])


@kernel
def _weighted_cost(
    a_a: np.ndarray, target: np.ndarray, desired: np.ndarray, weight: float
) -> tuple[np.ndarray, np.ndarray]:
    """H and g of (10) with (9) as the cost ``weight ||Abar_a xdot_a - target||^2``:
    ``H = I + w Abar_a^T Abar_a``, ``g = -xdot_a^d - w Abar_a^T target``."""
    k = a_a.shape[1]
    hess, grad = np.empty((k, k)), np.empty(k)
    for i in range(k):
        grad[i] = -desired[i] - weight * (a_a[0, i] * target[0] + a_a[1, i] * target[1] + a_a[2, i] * target[2])
        for j in range(k):
            hess[i, j] = weight * (a_a[0, i] * a_a[0, j] + a_a[1, i] * a_a[1, j] + a_a[2, i] * a_a[2, j])
        hess[i, i] += 1.0
    return hess, grad


@kernel
def _integrate(
    rotation: np.ndarray,
    arm_positions: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    arm_index: np.ndarray,
    x: np.ndarray,
    dt: float,
    a_a: np.ndarray,
    unchanged_cam: np.ndarray,
    l_ref: np.ndarray,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> float:
    """One step of x_a^opt with the optimizer's ``x = (omega_b, qdot_arms)``, written into ``out`` = ``(R_b,
    arm positions, their copy, arm rates, CAM)``: R_b turned by exp(omega_b dt) (Rodrigues; its series below
    1e-6 rad), the adjusted arm joints (``arm_index``) moved by their rates and kept in the joint limits, the
    rates those moves make, and the CAM ``Abar_a x + Abar_u xdot_u^ref`` that results; returns ``|CAM - l_ref|``
    (the residual of (9))."""
    new_rotation, arms, arms_kept, qdot, cam = out
    wx, wy, wz = x[0] * dt, x[1] * dt, x[2] * dt
    theta2 = wx * wx + wy * wy + wz * wz
    if theta2 < 1e-12:
        s, c = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0  # sin(t)/t, (1 - cos(t))/t^2
    else:
        theta = math.sqrt(theta2)
        s, c = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    turn = np.empty((3, 3))  # I + s [w]x + c [w]x^2
    turn[0, 0], turn[0, 1], turn[0, 2] = 1.0 - c * (wy * wy + wz * wz), -s * wz + c * wx * wy, s * wy + c * wx * wz
    turn[1, 0], turn[1, 1], turn[1, 2] = s * wz + c * wx * wy, 1.0 - c * (wx * wx + wz * wz), -s * wx + c * wy * wz
    turn[2, 0], turn[2, 1], turn[2, 2] = -s * wy + c * wx * wz, s * wx + c * wy * wz, 1.0 - c * (wx * wx + wy * wy)
    for i in range(3):
        for j in range(3):
            new_rotation[i, j] = turn[i, 0] * rotation[0, j] + turn[i, 1] * rotation[1, j] + turn[i, 2] * rotation[2, j]
    qdot[:] = 0.0
    for k in range(arm_index.shape[0]):
        qdot[arm_index[k]] = x[3 + k]
    for j in range(arms.shape[0]):
        moved = min(max(arm_positions[j] + dt * qdot[j], lower[j]), upper[j])  # x_a^opt stays in the limits
        qdot[j] = (moved - arm_positions[j]) / dt
        arms[j] = arms_kept[j] = moved
    cam[:] = unchanged_cam + matvec(a_a, x)
    return math.sqrt(((cam - l_ref) ** 2).sum())


@kernel
def _unconstrained(hess: np.ndarray, grad: np.ndarray, limit: np.ndarray) -> tuple[bool, np.ndarray]:
    """The minimizer of 1/2 x^T H x + g^T x by Cholesky, and whether it lies within ``|x| <= limit`` (False
    also when H is not positive definite)."""
    positive, low = cholesky(hess)
    if not positive:
        return False, grad
    x = -cholesky_solve(low, grad.reshape(-1, 1))[:, 0]
    return bool(np.all(np.abs(x) <= limit)), x


def box_qp(hess: np.ndarray, grad: np.ndarray, limit: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """argmin 1/2 x^T H x + g^T x subject to |x| <= limit, H positive definite: the unconstrained minimizer when
    it lies within the limits (most ticks; a Cholesky solve), else DAQP's; ``fallback`` clipped to the limits if
    DAQP fails."""
    inside, x = _unconstrained(hess, grad, limit)
    if inside:
        return x
    x, _, flag, _ = daqp.solve(hess, grad, np.zeros((0, len(grad))), limit, -limit)
    if flag != 1:
        return np.minimum(np.maximum(fallback, -limit), limit)
    return np.asarray(x, dtype=float)


class CamOptimizer:
    """The whole-body motion optimizer of the module docstring, with its state (x_a^opt)."""

    def __init__(
        self,
        base_rotation: np.ndarray,
        joint_positions: np.ndarray,
        arm_joints: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        config: CamConfig | None = None,
    ) -> None:
        self.config = config or CamConfig()
        self.rotation = np.array(base_rotation, dtype=float)
        self.arm_joints = np.asarray(arm_joints, dtype=int)
        self.arm_positions = np.array(joint_positions, dtype=float)[self.arm_joints]
        self._slot = {int(j): k for k, j in enumerate(self.arm_joints)}  # joint index -> place in arm_positions
        self._lower = np.asarray(lower, dtype=float)[self.arm_joints]
        self._upper = np.asarray(upper, dtype=float)[self.arm_joints]
        self._layouts: dict[tuple[bytes, bytes], _Layout] = {}

    def abar(self, terms: ModelTerms, contacts: list[str], free: np.ndarray) -> np.ndarray:
        """Abar of (8) on (xdot_c, omega_b, qdot_free): the CAM per unit task velocity, the joints of contact
        chains following the contacts by (3) (minimum-norm and damped near a singularity, as the WBC's commanded
        motion)."""
        names = tuple(contacts)
        adjoint = terms.contact_stack.adjoint[terms.contact_rows(names)]
        a = terms.cam_matrix
        # qdot = X [-Ad v_c; qdot_free] with X the damped pseudo-inverse of (3)'s matrix; only A_q X is needed
        left = motion_solver(terms, names, free).left_solve(a[:, 6:])
        return _abar(a, left, adjoint)

    def solve(
        self,
        terms: ModelTerms,
        contacts: list[str],
        free: np.ndarray,
        adjusted_arms: np.ndarray,
        l_ref: np.ndarray,
        com_velocity_ref: np.ndarray,
        rotation_ref: np.ndarray,
        omega_ref: np.ndarray,
        joint_ref: np.ndarray,
        joint_velocity_ref: np.ndarray,
        dt: float,
        *,
        rising: bool = False,
        acting: bool = True,
    ) -> CamSolution:
        """One step of the optimizer; ``adjusted_arms`` are joint indices (subset of ``free``) it may move;
        ``rising``: from the switch on, ``acting``: (20) acts (`CamConfig.weight_of`)."""
        c = self.config
        weight = c.weight_of(rising, acting)
        abar = self.abar(terms, contacts, free)
        layout = self._layout(free, adjusted_arms)
        adjusted, unchanged, arm_idx, limit = layout.adjusted, layout.unchanged, layout.arm_index, layout.limit
        k = len(adjusted)
        rot_err = pin.log3(self.rotation.T.dot(rotation_ref))  # x_a^ref - x_a^opt, in the waist frame
        task = a_a, unchanged_cam, target, desired = np.empty((3, k)), np.empty(3), np.empty(3), np.empty(k)
        _task(
            abar, adjusted, unchanged, com_velocity_ref, omega_ref, joint_velocity_ref, free, l_ref, self.rotation,
            rot_err, c.waist_gain, joint_ref, adjusted_arms, self.arm_positions, arm_idx, c.arm_gain, task,
        )  # fmt: skip
        relaxed = False
        if weight < 0.0:  # (9) an equality beside the rate limits
            sense = np.concatenate([np.zeros(k), np.full(3, 5)]).astype(np.int32)
            bounds = (np.concatenate([limit, target]), np.concatenate([-limit, target]))
            x, _, flag, _ = daqp.solve(np.eye(k), -desired, a_a, *bounds, sense)
            relaxed = flag != 1
        if weight >= 0.0 or relaxed:  # (9) a cost: as configured, or heavily where the equality conflicts
            w = RELAXED_CAM_WEIGHT if relaxed else weight
            x = box_qp(*_weighted_cost(a_a, target, desired, w), limit, desired)
        x = np.asarray(x, dtype=float)
        n_arms = len(self.arm_joints)
        out = rotation, arms, arms_kept, qdot, cam = (
            np.empty((3, 3)),
            np.empty(n_arms),
            np.empty(n_arms),
            np.empty(n_arms),
            np.empty(3),
        )
        residual = _integrate(
            self.rotation, self.arm_positions, self._lower, self._upper, arm_idx, x, dt, a_a, unchanged_cam, l_ref,
            out,
        )  # fmt: skip
        self.rotation, self.arm_positions = rotation, arms
        return record(
            CamSolution,
            base_rotation=rotation,  # replaced, never changed in place (`adopt_waist` replaces it too)
            base_angular_velocity=x[:3],
            arm_positions=arms_kept,  # a copy: `adopt_arms` changes the state in place
            arm_velocities=qdot,
            adjusted_arm_joints=np.asarray(adjusted_arms),
            cam=cam,
            cam_ref=l_ref.copy(),
            equality_residual=residual,
            relaxed=relaxed,
        )

    def _layout(self, free: np.ndarray, adjusted_arms: np.ndarray) -> _Layout:
        """The `_Layout` of these free joints and adjusted arm joints (cached)."""
        key = (free.tobytes(), np.asarray(adjusted_arms).tobytes())
        layout = self._layouts.get(key)
        if layout is None:
            free_list = list(free)
            arm_cols = [6 + free_list.index(j) for j in adjusted_arms]
            adjusted = [3, 4, 5, *arm_cols]
            c = self.config
            layout = self._layouts[key] = _Layout(
                adjusted=np.array(adjusted, dtype=int),
                unchanged=np.array([i for i in range(6 + len(free)) if i not in adjusted], dtype=int),
                arm_index=np.array([self._slot[int(j)] for j in adjusted_arms], dtype=int),
                limit=np.concatenate([np.full(3, c.waist_rate_limit), np.full(len(arm_cols), c.arm_rate_limit)]),
            )
        return layout

    def adopt_waist(self, base_rotation: np.ndarray) -> None:
        """Set the waist orientation of x_a^opt to ``base_rotation`` (world): while something else decides the
        waist (a free base in (3)), the optimizer resumes from where it is."""
        self.rotation = np.array(base_rotation, dtype=float)

    def adopt_arms(self, joint_positions: np.ndarray, joints: np.ndarray) -> None:
        """Start the given arm joints of x_a^opt from ``joint_positions`` (their value when they join)."""
        for j in joints:
            self.arm_positions[self._slot[int(j)]] = joint_positions[int(j)]

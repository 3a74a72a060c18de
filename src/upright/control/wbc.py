"""Passivity-based whole-body control for multi-contact balance (Sec. II-B; Henze et al., IJRR 2016).

Per tick, in the paper's coordinates ``xdot = (v_c, qdot)`` with ``v_c = (xdot_c, omega_b)`` (model.py):

1. Commanded motion (3). The task-space command is the CoM and base motion of the reference, zero velocity
   of every contact, and the reference rates of the free joints; ``(v_c, qdot)^cmd`` solves
   ``[J'; S_f] qdot = [-Ad v_c^cmd; qdot_f^cmd]`` in the least-squares sense (J' is not square with point
   contacts), damped near a singularity such as a straight knee (`damped_least_squares`), and likewise for
   the accelerations (the drift ``Jdot nu`` of the contacts is neglected: second order in the commanded
   velocity).
2. Feedforward (6), (7). One recursive Newton-Euler pass at the commanded motion, mapped to the paper's
   coordinates by ``T_c^{-T}``, gives both parts at once: its first six rows are ``w_c^ff - w_g`` (gravity acts
   only on the CoM coordinates there) and its last n rows ``tau_ff``. Pinocchio evaluates the Coriolis term at
   the commanded velocity, ``C(q, v^cmd) v^cmd``, where PD+ uses ``C(q, v) v^cmd``; they differ by a term
   bilinear in the velocity errors.
3. CoM impedance (5): ``w_c^imp = (K_c (x_c - x_c^cmd) + D_c (xdot_c - xdot_c^cmd),
   tau_r + B_b (omega_b - omega_b^cmd))`` with the quaternion spring `rotational_spring`. It enters the
   desired wrench as a restoring term, ``w_d = w_c^ff - w_g - w_c^imp``: with the impedance defined as in (5),
   this is the sign that makes the closed loop (4) passive (the printed eq. (6) shows ``+ w_c^imp``).
4. Wrench distribution (6) with torque limits (22): `WrenchDistribution`.
5. Torques (7): ``tau = tau_ff - J'^T w_ct - S_f^T tau_f^imp``, clipped to ``tau_bar`` (never exceeded even on a
   fallback). When (22) cannot hold, the relaxed QP (wrench_qp.py) exceeds the bounds as little as it can
   before the clip; when DAQP fails on that too, the last optimal distribution of the same contact set is used;
   when there is none, the declared fallback is a damping-only torque ``-D_f qdot``. The joint impedance
   ``tau_f^imp = K_f (q - q^cmd) + D_f (qdot - qdot^cmd)``, saturated at half of ``tau_bar`` so that no free
   joint's own impedance can make (22) infeasible, acts on the free joints: those in no contact chain
   (the torso, an arm whose hand is off; a leg whose foot is down and an arm whose hand pushes are contact
   chains). An arm whose hand is a point contact keeps 4 of its 7 degrees of freedom free; their impedance is
   applied through the null space projector of the hand's arm Jacobian, ``N^T tau_imp``, so it shapes the
   elbow's swivel without pushing on the contact.

Contacts are added with `add_contact` and released with `release` (a ramp of the maximum normal force,
contacts.py); a released contact is dropped and its chain joints join the free set. A release with
``lift=True`` leaves (3) at once, while the contact still carries its ramped force in the QP: the strategy asks
it for a seat surface, whose thigh is meant to lift off the seat, not to stay. Others (the hands) stay in (3)
until they are dropped: leaving the hands out too turns the wall run into a fall (measured), their arms being
free to swing once dropped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import pinocchio as pin

from upright.control.cmp import CmpLimit, CmpLimitConfig, limit_com_wrench, support_range, usable_corners
from upright.control.contacts import Contact, PointContact, SurfaceContact
from upright.control.motion import commanded_nu, motion_rhs, motion_solver
from upright.control.wrench_qp import QpStatus, WrenchDistribution, WrenchQpConfig, WrenchSolution
from upright.errors import UprightError
from upright.jit import kernel, matvec, tmatvec
from upright.model import ModelTerms, RobotModel, as_slice, from_centroidal_transpose
from upright.physics import GRAVITY
from upright.records import record


class WbcError(UprightError):
    """The WBC was given an unknown contact or an inconsistent reference."""


def rotational_spring(
    rotation: np.ndarray, rotation_cmd: np.ndarray, stiffness: Sequence[float] | np.ndarray
) -> np.ndarray:
    """tau_r of (5): the energy-consistent quaternion spring of Ott et al. (2011), world frame (N m).

    With ``(eta, eps)`` the unit quaternion of ``R_cmd^T R`` (eta >= 0) and ``Sigma = diag(stiffness)`` in the
    base frame, the potential ``V = 2 eps^T Sigma eps`` gives the base-frame torque ``2 E^T Sigma eps`` with
    ``E = eta I - [eps]x``. It is zero at the reference and, for a small error angle theta about an axis a,
    ``R Sigma theta a``: the spring wrench that -w_imp turns into a restoring moment.
    """
    r = np.ascontiguousarray(rotation, dtype=float)
    return _spring(r, np.ascontiguousarray(rotation_cmd, dtype=float), np.asarray(stiffness, dtype=float))


@kernel
def _spring(rotation: np.ndarray, rotation_cmd: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """`rotational_spring`, compiled; the quaternion of ``R_cmd^T R`` by Eigen's conversion (its trace formula
    for a positive trace, an error below 120 degrees, else from the largest diagonal entry)."""
    m = np.zeros((3, 3))  # R_cmd^T R
    for i in range(3):
        for j in range(3):
            for k in range(3):
                m[i, j] += rotation_cmd[k, i] * rotation[k, j]
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    e = np.empty(3)
    if trace > 0.0:
        root = math.sqrt(trace + 1.0)
        eta = 0.5 * root
        half = 0.5 / root
        e[0], e[1], e[2] = (m[2, 1] - m[1, 2]) * half, (m[0, 2] - m[2, 0]) * half, (m[1, 0] - m[0, 1]) * half
    else:
        i = 0
        if m[1, 1] > m[0, 0]:
            i = 1
        if m[2, 2] > m[i, i]:
            i = 2
        j, k = (i + 1) % 3, (i + 2) % 3
        root = math.sqrt(m[i, i] - m[j, j] - m[k, k] + 1.0)
        e[i] = 0.5 * root
        half = 0.5 / root
        eta = (m[k, j] - m[j, k]) * half
        e[j], e[k] = (m[j, i] + m[i, j]) * half, (m[k, i] + m[i, k]) * half
        if eta < 0.0:
            eta = -eta
            e[0], e[1], e[2] = -e[0], -e[1], -e[2]
    kx, ky, kz = stiffness[0] * e[0], stiffness[1] * e[1], stiffness[2] * e[2]
    ex, ey, ez = e[0], e[1], e[2]
    # 2 E^T (Sigma eps), E^T = eta I + [eps]x
    local = np.empty(3)
    local[0] = 2.0 * (eta * kx + (ey * kz - ez * ky))
    local[1] = 2.0 * (eta * ky + (ez * kx - ex * kz))
    local[2] = 2.0 * (eta * kz + (ex * ky - ey * kx))
    return matvec(rotation, local)


@kernel
def solve_sym3(a: np.ndarray, b: np.ndarray, damping: float) -> np.ndarray:
    """x with (a + damping I) x = b for a symmetric 3x3 ``a`` (its upper triangle is read), by the adjugate."""
    a00, a01, a02 = a[0, 0] + damping, a[0, 1], a[0, 2]
    a11, a12, a22 = a[1, 1] + damping, a[1, 2], a[2, 2] + damping
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    x = np.empty(3)
    x[0] = (c00 * b[0] + c01 * b[1] + c02 * b[2]) / det
    x[1] = (c01 * b[0] + c11 * b[1] + c12 * b[2]) / det
    x[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det
    return x


@kernel
def _feedforward_and_impedance(
    generalized: np.ndarray,
    rotation: np.ndarray,
    com_jacobian: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    com: np.ndarray,
    com_velocity: np.ndarray,
    com_ref: np.ndarray,
    com_velocity_ref: np.ndarray,
    rotation_cmd: np.ndarray,
    omega_cmd: np.ndarray,
    free_base: bool,
    joint_ref: np.ndarray,
    joint_velocity_ref: np.ndarray,
    gains: tuple[np.ndarray, ...],
    free_mask: np.ndarray,
    jacobian: np.ndarray,
    hand_rows: np.ndarray,
    hand_joints: np.ndarray,
    desired: np.ndarray,
    w_imp: np.ndarray,
    tau0: np.ndarray,
) -> None:
    """Steps 2 and 3 of the module docstring and the joint impedance of step 5, in one compiled pass, written
    into ``(desired, w_imp, tau0)`` (returning arrays from compiled code costs more than allocating them):
    ``(w_d, w_c^imp, tau_0)`` with ``w_d = w_c^ff - w_g - w_c^imp`` and ``tau_0 = tau_ff - S_f^T tau_f^imp``.

    ``generalized`` is the RNEA's generalized force on nu, mapped by T_c^{-T} (`ModelTerms.
    from_centroidal_transpose_apply`); ``gains`` are ``(K_c, D_c, Sigma_b, B_b, K_f, D_f, tau_bar / 2)``,
    ``free_mask`` is 1 on the free joints and 0 on the chains. Each point contact ``h`` (rows
    ``hand_rows[3h:3h+3]`` of the stacked Jacobian, arm joints ``hand_joints[h]``, -1 past its last) gets its arm's
    impedance through N^T = I - J^T (J J^T + 1e-8 I)^{-1} J: the point contacts' rows on their arms' joints are
    block diagonal (an arm's joints move its hand alone), one 3 x 3 system per hand."""
    k_c, d_c, sigma, b_b, kf, df, half_limit = gains
    mapped = from_centroidal_transpose(rotation, com_jacobian, generalized)  # (w_c^ff - w_g, tau_ff)
    omega = matvec(rotation, v[3:6])
    spring = np.zeros(3) if free_base else _spring(rotation, rotation_cmd, sigma)
    for a in range(3):
        w_imp[a] = k_c[a] * (com[a] - com_ref[a]) + d_c[a] * (com_velocity[a] - com_velocity_ref[a])
        w_imp[3 + a] = spring[a] + b_b[a] * (omega[a] - omega_cmd[a])
        desired[a] = mapped[a] - w_imp[a]
        desired[3 + a] = mapped[3 + a] - w_imp[3 + a]
    n = joint_ref.shape[0]
    tau_imp = np.empty(n)
    for i in range(n):
        t = kf[i] * (q[7 + i] - joint_ref[i]) + df[i] * (v[6 + i] - joint_velocity_ref[i])
        tau_imp[i] = min(max(t, -half_limit[i]), half_limit[i])  # so that the free joints' rows of (22) hold
    s_tau_imp = tau_imp * free_mask
    for h in range(hand_joints.shape[0]):
        m = 0
        while m < hand_joints.shape[1] and hand_joints[h, m] >= 0:
            m += 1
        jac, t_chain = np.empty((3, m)), np.empty(m)
        for c in range(m):
            t_chain[c] = tau_imp[hand_joints[h, c]]
            for a in range(3):
                jac[a, c] = jacobian[hand_rows[3 * h + a], 6 + hand_joints[h, c]]
        gram = np.zeros((3, 3))
        for a in range(3):
            for b in range(3):
                for c in range(m):
                    gram[a, b] += jac[a, c] * jac[b, c]
        correction = t_chain - tmatvec(jac, solve_sym3(gram, matvec(jac, t_chain), 1e-8))
        for c in range(m):
            s_tau_imp[hand_joints[h, c]] += correction[c]
    for i in range(n):
        tau0[i] = mapped[6 + i] - s_tau_imp[i]


@kernel
def _slow_down(nu: np.ndarray, chain: np.ndarray, speed_limit: np.ndarray) -> None:
    """Scales the velocity ``nu`` (Pinocchio's, base first) in place by the largest factor <= 1 that keeps
    each joint ``chain[k]`` within ``speed_limit[chain[k]]`` (rad/s) (`WbcConfig.feedforward_speed_limit`)."""
    ratio = 1.0
    for k in range(chain.shape[0]):
        j = chain[k]
        ratio = max(ratio, abs(nu[6 + j]) / speed_limit[j])
    if ratio > 1.0:
        for i in range(nu.shape[0]):
            nu[i] /= ratio


@kernel
def _torques(
    tau0: np.ndarray,
    joint_jacobian: np.ndarray,
    wrenches: np.ndarray,
    limit: np.ndarray,
    tau: np.ndarray,
    clipped: np.ndarray,
) -> None:
    """(7): ``tau = tau_0 - J'^T w``, and ``clipped`` the same clipped to ``limit``."""
    tau[:] = tau0 - tmatvec(joint_jacobian, wrenches)
    for j in range(tau.shape[0]):
        clipped[j] = min(max(tau[j], -limit[j]), limit[j])


# The CoM and base gains tuned on Talos (90.272 kg; mean principal moment of its composite inertia about the CoM
# at the standing pose 11.162 kg m^2): 1500 N/m and 300 N s/m on the CoM, 400 N m/rad and 40 N m s/rad on the
# base. `WbcConfig`'s defaults are these as frequencies and damping ratios, so that every robot gets them scaled.
TUNED_MASS, TUNED_INERTIA = 90.272192, 11.162418160462716
_COM_K, _COM_D, _BASE_K, _BASE_D = 1500.0, 300.0, 400.0, 40.0


@dataclass(frozen=True)
class WbcConfig:
    """Gains and limits of the whole-body controller, in quantities that do not depend on the robot's size (the
    scenario's ``[wbc]`` section, so that one scenario serves a 28 kg and a 90 kg humanoid alike).

    Attributes:
        com_frequency: natural frequency w (rad/s) of the CoM impedance of (5) on the robot's mass m:
            K_c = m w^2 (N/m), the same on each world axis.
        com_damping_ratio: its damping ratio zeta: D_c = 2 zeta m w (N s/m).
        base_frequency: the base orientation's, on I, the mean principal moment of the robot's composite inertia
            about its CoM at the standing pose (`RobotModel.standing_inertia`): Sigma_b = I w_b^2 (N m/rad).
        base_damping_ratio: B_b = 2 zeta_b I w_b (N m s/rad). The four defaults are Talos's tuned 1500 N/m,
            300 N s/m, 400 N m/rad and 40 N m s/rad so expressed (G1 then gets 554 N/m, 111 N s/m, 89 N m/rad).
        joint_stiffness_per_effort: K_f,i = this x effort limit_i (1/rad).
        joint_damping_per_effort: D_f,i = this x effort limit_i (s/rad).
        joint_max_frequency: the largest natural frequency (rad/s) of a joint's impedance on its own
            inertia I_i (`RobotModel.joint_inertia`): K_f,i is at most I_i w^2. With a measurement delay tau a
            joint loop of bandwidth w loses w tau of phase; 30 rad/s keeps that under 0.3 rad at 10 ms.
        joint_max_damping_ratio: the largest damping ratio of the same: D_f,i is at most
            2 zeta sqrt(K_f,i I_i). ``math.inf`` for either: no such bound. The two bounds scale the free
            joints' impedance to their inertia where the effort-scaled gains would make a light joint stiff and
            over-damped (Unitree G1's 25 N m wrist roll on 0.01 kg m^2: 98 rad/s and zeta 1.8, whose damper
            alone is unstable under 8 ms of delay, as D tau / I = 2.9 > pi/2). Talos's free joints (waist,
            arms: 8-20 rad/s, zeta 0.15-0.37) are below both, so its gains are as before.
        torque_limit_fraction: tau_bar as a fraction of the URDF effort limits; the paper uses 75 %.
        free_joint_torque_rows: True: the QP bounds the torque of every joint by (22), as the paper. False:
            only of the joints on an active contact's chain (legs on the ground, arms pushing); a free joint
            (waist, an arm that has let go, head) at its bound is clipped after (7) and lags its own
            reference, instead of the QP cutting the ground force to keep it in bound. In the centroidal
            coordinates of (2) every joint's torque depends on the contact wrenches (a waist joint's through
            the upper body's share of the CoM acceleration); on Talos, rising from the wall, ``torso_2``
            (holding the trunk and the outstretched arms) sits at its bound for 0.3 s and the QP cut up to
            300 N of vertical and 250 N of horizontal force to keep it there: the robot sank and fell.
        feedforward_speed_limit: the feedforward's commanded motion nu^cmd of (3) is scaled down, as a whole,
            until no joint on an active contact's chain moves faster than this fraction of its URDF velocity
            limit (``math.inf``, or 1e9 in a scenario: never, as printed). Beyond the paper: at a straight
            knee (3)'s damped solution still asks up to 1/threshold = 250 rad/s of the knee per m/s at the foot
            (`damped_least_squares`), and the RNEA's velocity terms at such a rate turn into kilonewtons of CoM
            force (Talos rising from (0.12 m, 1.00 m) on the wall, the knees straight and the soles rocking:
            up to 94 rad/s commanded at a 7 rad/s knee, up to 14 kN of vertical force asked, which the observer then
            integrates). The scaled motion is (3)'s own times a factor (its rows are linear), so it keeps
            what (3) keeps; only the feedforward sees it, the impedance of (5) keeps the reference's velocities.
        qp: weights and regularization of the wrench QP (the scenario's ``[wbc.qp]``).
    """

    com_frequency: float = math.sqrt(_COM_K / TUNED_MASS)
    com_damping_ratio: float = _COM_D / (2.0 * math.sqrt(_COM_K * TUNED_MASS))
    base_frequency: float = math.sqrt(_BASE_K / TUNED_INERTIA)
    base_damping_ratio: float = _BASE_D / (2.0 * math.sqrt(_BASE_K * TUNED_INERTIA))
    joint_stiffness_per_effort: float = 4.0
    joint_damping_per_effort: float = 0.15
    joint_max_frequency: float = 30.0
    joint_max_damping_ratio: float = 1.0
    torque_limit_fraction: float = 0.75
    free_joint_torque_rows: bool = True
    feedforward_speed_limit: float = 1.0
    qp: WrenchQpConfig = field(default_factory=WrenchQpConfig)

    def __post_init__(self) -> None:
        """Checks each field; the message names it as the scenario's key (``wbc.<field>``)."""
        for name in ("com_frequency", "com_damping_ratio", "base_frequency", "base_damping_ratio",
                     "joint_stiffness_per_effort", "joint_damping_per_effort"):  # fmt: skip
            if not getattr(self, name) >= 0.0:
                raise WbcError(f"wbc.{name} must be >= 0, got {getattr(self, name):g}")
        for name in ("joint_max_frequency", "joint_max_damping_ratio", "feedforward_speed_limit"):
            if not getattr(self, name) > 0.0:
                raise WbcError(f"wbc.{name} must be > 0 (inf: no bound), got {getattr(self, name):g}")
        if not (0.0 < self.torque_limit_fraction <= 1.0):
            raise WbcError(f"wbc.torque_limit_fraction must be in (0, 1], got {self.torque_limit_fraction:g}")

    def impedance(self, mass: float, inertia: float) -> tuple[float, float, float, float]:
        """(K_c N/m, D_c N s/m, Sigma_b N m/rad, B_b N m s/rad) of (5) for a robot of ``mass`` (kg) and mean
        composite inertia ``inertia`` (kg m^2)."""
        w, z, wb, zb = self.com_frequency, self.com_damping_ratio, self.base_frequency, self.base_damping_ratio
        return mass * w * w, 2.0 * z * mass * w, inertia * wb * wb, 2.0 * zb * inertia * wb


def joint_impedance(config: WbcConfig, effort: np.ndarray, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K_f and D_f (N m/rad, N m s/rad per joint) of the free joints' impedance: scaled by the effort limits,
    bounded on each joint's inertia ``inertia`` (kg m^2) by `WbcConfig.joint_max_frequency` and
    `WbcConfig.joint_max_damping_ratio`."""
    stiffness = np.minimum(config.joint_stiffness_per_effort * effort, inertia * config.joint_max_frequency**2)
    bound = 2.0 * config.joint_max_damping_ratio * np.sqrt(stiffness * inertia)
    return stiffness, np.minimum(config.joint_damping_per_effort * effort, bound)


@dataclass(frozen=True)
class WbcReference:
    """What the WBC tracks (superscript *cmd* in the paper), world frame, SI units.

    Attributes:
        com, com_velocity, com_acceleration: x_c^cmd and its derivatives.
        base_rotation: R_b^cmd; base_angular_velocity: omega_b^cmd; base_angular_acceleration: its derivative.
        joint_positions, joint_velocities, joint_accelerations: posture of the free joints (n each; entries of
            joints in a contact chain are ignored).
        free_base: the base orientation is not commanded: (3) solves for the base angular velocity and
            acceleration that the CoM command, the contacts and the free joints leave, and the rotational
            impedance of (5) is only a damper about that velocity (the three base_* fields are ignored). For a
            robot on a seat, whose thighs and feet lock the legs: the CoM then moves by the trunk's pitch.
    """

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    base_rotation: np.ndarray
    base_angular_velocity: np.ndarray
    base_angular_acceleration: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    joint_accelerations: np.ndarray
    free_base: bool = False

    @cached_property
    def moves(self) -> bool:
        """Any velocity or acceleration non-zero (computed once: a held reference is read every tick)."""
        nonzero = np.count_nonzero
        return bool(
            nonzero(self.com_velocity)
            or nonzero(self.com_acceleration)
            or nonzero(self.base_angular_velocity)
            or nonzero(self.base_angular_acceleration)
            or nonzero(self.joint_velocities)
            or nonzero(self.joint_accelerations)
        )

    @staticmethod
    def hold(com: np.ndarray, base_rotation: np.ndarray, joint_positions: np.ndarray) -> WbcReference:
        """A constant reference."""
        z3, zn = np.zeros(3), np.zeros(len(joint_positions))
        return WbcReference(
            np.asarray(com, float),
            z3,
            z3,
            np.asarray(base_rotation, float),
            z3,
            z3,
            np.asarray(joint_positions, float),
            zn,
            zn,
        )


@dataclass(frozen=True)
class JointSplit:
    """The joints for one set of active contacts: ``free`` (indices in no active contact's chain),
    ``on_chain`` (mask of the others) and ``chain_limit``, tau_bar on the chains and none (1e30) on the free
    joints: the bound of (22) per joint (N m) unless `WbcConfig.free_joint_torque_rows`."""

    free: np.ndarray
    on_chain: np.ndarray
    chain_limit: np.ndarray


@dataclass(frozen=True)
class _ContactSet:
    """What the WBC's tick needs of one set of active contacts, derived once per set (and per set of contacts
    that have left (3)): the contacts, their joint split, their rows in a `ContactStack`, those of the contacts
    that stay in (3), and per point contact its stack rows and arm chain (the null-space term of the joint
    impedance)."""

    names: tuple[str, ...]
    contacts: list[Contact]
    split: JointSplit
    staying: tuple[str, ...]
    chain_joints: np.ndarray  # indices of the joints on an active chain (for ``chain_clipped``)
    free_mask: np.ndarray  # 1 on the free joints, 0 on the chains
    hands: tuple[np.ndarray, np.ndarray]  # point contacts: their rows in the set's stacked Jacobian (3 each), and
    # per contact its arm joints (a row each, padded with -1)
    feet_only: bool  # every contact a sole
    stack_index: slice | np.ndarray  # the contacts' indices in a `ContactStack` (a slice: all, in its order)
    rows: slice | np.ndarray  # their rows in a `ContactStack`
    releasing: tuple[str, ...] = ()  # those being released (the set is then derived anew every tick)


@dataclass(frozen=True)
class WbcResult:
    """One tick of the WBC, with what logs and plots need.

    Attributes:
        tau: joint torques sent (N m).
        torque_ratio: |tau| / URDF effort limit per joint (computed on first use).
        desired_wrench: w_d = w_c^ff - w_g - w_c^imp (N, N m about the CoM, world); the QP was given
            ``qp.desired``, which differs from it where ``cmp_limit`` acted.
        cmp_limit: what the CMP limit (`PassivityWbc.set_cmp_limit`) did, None when it was not applied this tick.
        impedance_wrench: w_c^imp of (5).
        qp: the wrench QP's solution (status, contact wrenches, realized CoM wrench Ad^T w, timing).
        active_contacts: contacts in the QP this tick.
        releasing: contacts being released.
        free_joints: indices of the joints under joint impedance.
        unclipped: the torques of (7) before the final clip.
        chain_joints: indices of the joints on the active contacts' chains.
        tau_clipped: the largest change the final clip to tau_bar made to a torque (N m); 0 unless the wrench QP
            fell back (the relaxed QP's bounds are exceeded by its slack; the damping-only torques are not bounded)
            or, with ``free_joint_torque_rows`` off, a free joint went beyond its bound.
        chain_clipped: the same over the joints of the active contacts' chains only (N m): 0 whenever the QP's
            rows (22) held.
        timing: wall-clock seconds of the stages of this tick (commanded motion, feedforward and impedance;
            QP build; QP solve; torques and the rest).
    """

    tau: np.ndarray
    effort_limit: np.ndarray = field(repr=False)
    desired_wrench: np.ndarray
    impedance_wrench: np.ndarray
    qp: WrenchSolution
    active_contacts: tuple[str, ...]
    releasing: tuple[str, ...]
    free_joints: np.ndarray
    unclipped: np.ndarray = field(repr=False)
    chain_joints: np.ndarray = field(repr=False)
    timing: dict[str, float]
    cmp_limit: CmpLimit | None = None

    @property
    def tau_clipped(self) -> float:
        return float(np.abs(self.tau - self.unclipped).max()) if self.tau.size else 0.0

    @property
    def chain_clipped(self) -> float:
        return float(np.abs(self.tau - self.unclipped)[self.chain_joints].max(initial=0.0))

    @property
    def torque_ratio(self) -> np.ndarray:
        return np.abs(self.tau) / self.effort_limit


class PassivityWbc:
    """The whole-body controller of the module docstring."""

    def __init__(
        self, robot: RobotModel, config: WbcConfig | None = None, *, cmp_limit: CmpLimitConfig | None = None
    ) -> None:
        """``cmp_limit``: None, the desired CoM wrench goes to the QP as it is (the paper); else, while the feet
        are the only contacts, it is first limited to what they can do (`upright.control.cmp`: the CoP saturated
        at the soles' usable range, the moment kept unless the DCM needs the force), beyond the paper;
        `set_cmp_limit` changes it during a run."""
        self.robot = robot
        self.config = config or WbcConfig()
        c = self.config
        self.impedance = c.impedance(robot.mass, robot.standing_inertia)  # K_c, D_c, Sigma_b, B_b of (5)
        self.kf, self.df = joint_impedance(c, robot.effort_limit, robot.joint_inertia)
        self.tau_limit = c.torque_limit_fraction * robot.effort_limit  # also the caches that derive from it
        self.qp = WrenchDistribution(c.qp)
        self.contacts: dict[str, Contact] = {}
        self._last: WbcResult | None = None
        self._chains = {name: robot.limb_joints(name) for name in robot.contact_specs}
        self._rnea_data = robot.model.createData()
        self._rotations: tuple[tuple[str, ...], np.ndarray] = ((), np.zeros((0, 3, 3)))  # the last tick's contacts
        self._zero_nv = np.zeros(robot.nv)
        self._lifting: set[str] = set()  # contacts being released that have left (3)
        self._sole_names = {sole.name for sole in robot.spec.soles}
        self._cmp_limit = cmp_limit
        self._zero3 = np.zeros(3)
        self._speed_limit = c.feedforward_speed_limit * robot.velocity_limit  # rad/s; inf: not scaled

    @property
    def tau_limit(self) -> np.ndarray:
        """tau_bar (N m): the torque bound of (22) and of the final clip."""
        return self._tau_limit

    @tau_limit.setter
    def tau_limit(self, limit: np.ndarray) -> None:
        self._tau_limit = np.asarray(limit, dtype=float)
        self._neg_limit = -self._tau_limit
        axes = (np.full(3, gain) for gain in self.impedance)  # the same on each axis
        self._gains = (*axes, np.array(self.kf, dtype=float), np.array(self.df, dtype=float), 0.5 * self._tau_limit)
        # the contact sets' bounds derive from it
        self._split_cache: dict[tuple[str, ...], JointSplit] = {}
        self._sets: dict[tuple[tuple[str, ...], frozenset[str]], _ContactSet] = {}
        self._current: _ContactSet | None = None  # the contact set of the last tick, until the contacts change

    def set_cmp_limit(self, config: CmpLimitConfig | None) -> None:
        """Limit the desired CoM wrench to what the feet can do from now on (None: no longer)."""
        self._cmp_limit = config

    def chain(self, contact: str) -> np.ndarray:
        """Joint indices of a contact's chain: between the base and the contact, within its limb (a leg for a
        sole, an arm for a hand)."""
        return self._chains[contact]

    def active_contact_names(self, t: float) -> tuple[str, ...]:
        """The contacts that the next `command` at time ``t`` will use (those not yet fully released)."""
        return tuple(n for n, c in self.contacts.items() if not c.is_released(t))

    def free_joints(self, active: tuple[str, ...]) -> np.ndarray:
        """Indices of the joints in no active contact's chain."""
        return self._joint_split(active).free

    def _joint_split(self, active: tuple[str, ...]) -> JointSplit:
        """The `JointSplit` of this contact set (cached per contact set)."""
        split = self._split_cache.get(active)
        if split is None:
            on_chain = np.zeros(self.robot.n_joints, bool)
            for name in active:
                on_chain[self._chains[name]] = True
            chain_limit = np.where(on_chain, self.tau_limit, 1e30)  # DAQP reads bounds from 1e30 on as none
            split = self._split_cache[active] = JointSplit(np.flatnonzero(~on_chain), on_chain, chain_limit)
        return split

    def _qp_torque_limit(self, split: JointSplit) -> np.ndarray:
        """The bound of (22) per joint (N m): tau_bar, or none on the free joints unless
        ``free_joint_torque_rows``."""
        return self.tau_limit if self.config.free_joint_torque_rows else split.chain_limit

    # -- contact set -------------------------------------------------------------------------------------
    def add_contact(self, contact: Contact) -> None:
        if contact.name not in self.robot.contact_specs:
            raise WbcError(f"unknown contact {contact.name!r} (known: {', '.join(self.robot.contact_specs)})")
        if isinstance(contact, SurfaceContact) != (contact.size == 6):
            raise WbcError(f"contact {contact.name!r} has an inconsistent type")
        self.contacts[contact.name] = contact
        self._lifting.discard(contact.name)
        self._current = None

    def release(self, name: str, t: float, duration: float, *, lift: bool = False) -> None:
        """Start releasing contact ``name`` at time ``t`` over ``duration`` (s); with ``lift`` the contact
        leaves (3) at once (its body is to move away while its force ramps down)."""
        if name not in self.contacts:
            raise WbcError(f"contact {name!r} is not active")
        contact = self.contacts[name]
        normal = 0.0
        if self._last is not None and name in self._last.qp.wrenches:
            names, rotations = self._rotations
            normal = contact.normal_force(self._last.qp.wrenches[name], rotations[names.index(name)])
        contact.release(t, duration, normal)
        if lift:
            self._lifting.add(name)
        self._current = None

    # -- per tick ----------------------------------------------------------------------------------------
    def _stack_index(self, names: tuple[str, ...]) -> slice | np.ndarray:
        """The contacts' indices in a `ContactStack`: a slice when they are consecutive there (a view)."""
        return as_slice(np.array([self.robot.contact_stack_index(n) for n in names], dtype=int))

    def _contact_set(self, t: float) -> _ContactSet:
        """The active contacts at ``t`` (the released ones dropped), as a cached `_ContactSet`."""
        cs = self._current
        if cs is not None and not cs.releasing:
            return cs
        active = self.active_contact_names(t)
        for name in [n for n in self.contacts if n not in active]:
            del self.contacts[name]
            self._lifting.discard(name)
        names = tuple(self.contacts)
        key = (names, frozenset(self._lifting))
        cs = self._sets.get(key)
        if cs is None:
            split = self._joint_split(names)
            hand_rows, hand_chains = [], []
            row = 0
            for name, contact in self.contacts.items():
                if isinstance(contact, PointContact):
                    hand_rows.append(np.arange(row, row + 3))
                    hand_chains.append(self._chains[name])
                row += contact.size
            width = max((len(chain) for chain in hand_chains), default=0)
            hand_joints = np.full((len(hand_chains), width), -1, dtype=np.int64)
            for k, chain in enumerate(hand_chains):
                hand_joints[k, : len(chain)] = chain
            if len(set(hand_joints[hand_joints >= 0].tolist())) != int((hand_joints >= 0).sum()):
                raise WbcError("two point contacts share arm joints: their null-space terms are not separable")
            rows_ = np.concatenate(hand_rows) if hand_rows else np.zeros(0, dtype=np.int64)
            hands = (rows_.astype(np.int64), hand_joints)
            cs = self._sets[key] = _ContactSet(
                names=names,
                contacts=list(self.contacts.values()),
                split=split,
                staying=tuple(n for n in names if n not in self._lifting),
                chain_joints=np.flatnonzero(split.on_chain),
                free_mask=np.where(split.on_chain, 0.0, 1.0),
                hands=hands,
                feet_only=all(
                    isinstance(c, SurfaceContact) and n in self._sole_names for n, c in self.contacts.items()
                ),
                stack_index=self._stack_index(names),
                rows=self.robot.contact_rows(names),
            )
        if any(c.releasing for c in cs.contacts):
            cs = replace(cs, releasing=tuple(c.name for c in cs.contacts if c.releasing))
        self._current = cs
        return cs

    def command(self, terms: ModelTerms, reference: WbcReference, t: float) -> WbcResult:
        start = time.perf_counter()
        robot = self.robot
        cs = self._contact_set(t)
        contacts, free = cs.contacts, cs.split.free
        stack, rows = terms.contact_stack, cs.rows
        jacobian, adjoint, jprime = stack.jacobian[rows], stack.adjoint[rows], stack.joint_jacobian[rows]
        rotations = stack.rotations[cs.stack_index]  # contacts x 3 x 3 (a view when they are all the stack's)

        # (3): commanded motion in Pinocchio's coordinates.
        nu_cmd, nudot_cmd, omega_cmd = self._commanded_motion(terms, reference, cs)
        # (6), (7): feedforward from one RNEA pass, mapped by T_c^{-T}.
        if nu_cmd is self._zero_nv and nudot_cmd is self._zero_nv:  # a still command: RNEA's is gravity alone
            generalized = pin.computeGeneralizedGravity(robot.model, self._rnea_data, terms.q)
        else:
            generalized = pin.rnea(robot.model, self._rnea_data, terms.q, nu_cmd, nudot_cmd)
        # (5) and the joint impedance, on the free joints and through the null space for point-contact arms.
        n = robot.n_joints
        desired, w_imp, tau0 = np.empty(6), np.empty(6), np.empty(n)
        _feedforward_and_impedance(
            generalized,
            terms.base_rotation,
            terms.com_jacobian,
            terms.q,
            terms.v,
            terms.com,
            terms.com_velocity,
            reference.com,
            reference.com_velocity,
            reference.base_rotation,
            omega_cmd,
            reference.free_base,
            reference.joint_positions,
            reference.joint_velocities,
            self._gains,
            cs.free_mask,
            jacobian,
            *cs.hands,
            desired,
            w_imp,
            tau0,
        )
        limited = None
        if self._cmp_limit is not None and cs.feet_only and not cs.releasing:
            limited = self._limit_on_feet(desired, terms, reference, contacts, rotations)
        mid = time.perf_counter()
        solution = self.qp.solve(
            contacts,
            adjoint,
            rotations,
            jprime,
            desired if limited is None else limited.wrench,
            tau0,
            self._qp_torque_limit(cs.split),
            t,
            cs.names,
            bool(cs.releasing),
        )
        if solution.status is QpStatus.FALLBACK_ZERO:
            tau = -self.df * terms.v[6:]  # declared fallback without any feasible distribution: damping only
            clipped = np.minimum(np.maximum(tau, self._neg_limit), self.tau_limit)
        else:
            tau, clipped = np.empty(n), np.empty(n)
            _torques(tau0, jprime, solution.vector, self.tau_limit, tau, clipped)  # (7)
        self._rotations = (cs.names, rotations)
        end = time.perf_counter()
        timing = {
            "reference_and_feedforward": mid - start,
            "qp_build": solution.build_time,
            "qp_solve": solution.solve_time,
            "torques": end - mid - solution.build_time - solution.solve_time,
        }
        result = record(
            WbcResult,
            tau=clipped,
            effort_limit=robot.effort_limit,
            desired_wrench=desired,
            impedance_wrench=w_imp,
            qp=solution,
            active_contacts=cs.names,
            releasing=cs.releasing,
            free_joints=free,
            unclipped=tau,
            chain_joints=cs.chain_joints,
            timing=timing,
            cmp_limit=limited,
        )
        self._last = result
        return result

    def _limit_on_feet(
        self,
        desired: np.ndarray,
        terms: ModelTerms,
        reference: WbcReference,
        contacts: list[Contact],
        rotations: np.ndarray,
    ) -> CmpLimit | None:
        """``cmp_limit`` applied to ``desired`` when every active contact is a sole not being released; None
        otherwise (hands or a seat share the load, or the limit is off)."""
        config = self._cmp_limit
        if config is None or not contacts or any(c.name not in self._sole_names or c.releasing for c in contacts):
            return None
        corners = []
        stack = terms.contact_stack
        for contact, rotation in zip(contacts, rotations, strict=True):
            assert isinstance(contact, SurfaceContact)
            position = stack.positions[stack.names.index(contact.name)]
            corners.append(usable_corners(contact.sole, contact.cop_margin, position, rotation))
        x_range, y_range, ground = support_range(np.concatenate(corners))
        h = float(terms.com[2] - ground)
        dcm_ref = reference.com[:2] + reference.com_velocity[:2] * np.sqrt(max(h, 1e-3) / GRAVITY)
        return limit_com_wrench(
            desired,
            terms.com,
            terms.com_velocity,
            dcm_ref,
            (x_range, y_range),
            ground,
            config,
            terms.centroidal_momentum[3:],
        )

    def _commanded_motion(
        self, terms: ModelTerms, ref: WbcReference, cs: _ContactSet
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """nu^cmd, nudot^cmd and the commanded base angular velocity (world) from the task-space command by (3).
        With ``ref.free_base`` the base angular velocity and acceleration are unknowns of (3) beside qdot."""
        free = cs.split.free
        omega, alpha = ref.base_angular_velocity, ref.base_angular_acceleration
        if ref.free_base:
            omega = alpha = self._zero3
        nonzero = np.count_nonzero
        if not ref.moves or not (
            nonzero(ref.com_velocity)
            or nonzero(omega)
            or nonzero(ref.com_acceleration)
            or nonzero(alpha)
            or nonzero(ref.joint_velocities[free])
            or nonzero(ref.joint_accelerations[free])
        ):
            return self._zero_nv, self._zero_nv, omega  # a still reference commands no motion
        adjoint = terms.contact_stack.adjoint[terms.contact_rows(cs.staying)]
        rhs = motion_rhs(
            adjoint, ref.com_velocity, omega, ref.com_acceleration, alpha, ref.joint_velocities[free],
            ref.joint_accelerations[free],
        )  # fmt: skip
        solution = motion_solver(terms, cs.staying, free, ref.free_base).solve(rhs)
        nv = len(terms.v)
        out = nu, nudot, omega_b = np.empty(nv), np.empty(nv), np.empty(3)
        commanded_nu(
            terms.base_rotation, terms.com_jacobian, ref.com_velocity, omega, ref.com_acceleration, alpha, solution,
            ref.free_base, out,
        )  # fmt: skip
        _slow_down(nu, cs.chain_joints, self._speed_limit)
        return nu, nudot, omega_b

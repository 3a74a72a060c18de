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

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from upright.control.cmp import CmpLimit, CmpLimitConfig, limit_com_wrench, support_range, usable_corners
from upright.control.contacts import Contact, PointContact, SurfaceContact
from upright.control.damped_least_squares import damped_lstsq
from upright.control.dcm import GRAVITY
from upright.control.wrench_qp import QpStatus, WrenchDistribution, WrenchQpConfig, WrenchSolution
from upright.errors import UprightError
from upright.model import ModelTerms, RobotModel


class WbcError(UprightError):
    """The WBC was given an unknown contact or an inconsistent reference."""


def rotational_spring(rotation: np.ndarray, rotation_cmd: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """tau_r of (5): the energy-consistent quaternion spring of Ott et al. (2011), world frame (N m).

    With ``(eta, eps)`` the unit quaternion of ``R_cmd^T R`` (eta >= 0) and ``Sigma = diag(stiffness)`` in the
    base frame, the potential ``V = 2 eps^T Sigma eps`` gives the base-frame torque ``2 E^T Sigma eps`` with
    ``E = eta I - [eps]x``. It is zero at the reference and, for a small error angle theta about an axis a,
    ``R Sigma theta a``: the spring wrench that -w_imp turns into a restoring moment.
    """
    quat = pin.Quaternion(rotation_cmd.T @ rotation)
    if quat.w < 0.0:
        quat = pin.Quaternion(-quat.w, -quat.x, -quat.y, -quat.z)
    eta = quat.w
    eps = np.array([quat.x, quat.y, quat.z])
    e = eta * np.eye(3) - pin.skew(eps)
    return rotation @ (2.0 * e.T @ (stiffness * eps))


def _solve_sym3(a: np.ndarray, b: np.ndarray, damping: float) -> np.ndarray:
    """x with (a + damping I) x = b for a symmetric 3x3 ``a``, by the adjugate (numpy's solve costs ~10 us)."""
    a00, a01, a02, a11, a12, a22 = a[0, 0] + damping, a[0, 1], a[0, 2], a[1, 1] + damping, a[1, 2], a[2, 2] + damping
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    b0, b1, b2 = b
    return (
        np.array([c00 * b0 + c01 * b1 + c02 * b2, c01 * b0 + c11 * b1 + c12 * b2, c02 * b0 + c12 * b1 + c22 * b2]) / det
    )


@dataclass(frozen=True)
class WbcConfig:
    """Gains and limits of the whole-body controller.

    Attributes:
        com_stiffness: K_c, diagonal (N/m) per world axis.
        com_damping: D_c (N s/m).
        base_stiffness: Sigma_b, diagonal in the base frame (N m/rad).
        base_damping: B_b (N m s/rad), world axes.
        joint_stiffness_per_effort: K_f,i = this x effort limit_i (1/rad).
        joint_damping_per_effort: D_f,i = this x effort limit_i (s/rad).
        torque_limit_fraction: tau_bar as a fraction of the URDF effort limits; the paper uses 75 %.
        release_time: default duration (s) of a contact's release ramp.
        qp: weights of the wrench QP.
        cmp_limit: None: the desired CoM wrench goes to the QP as it is (the paper). Else, while the feet are the
            only contacts, it is first limited to what they can do (`upright.control.cmp`: the CoP saturated
            at the soles' usable range, the moment kept unless the DCM needs the force), beyond the paper.
            `PassivityWbc.set_cmp_limit` changes it during a run.
        free_joint_torque_rows: True: the QP bounds the torque of every joint by (22), as the paper. False:
            only of the joints on an active contact's chain (legs on the ground, arms pushing); a free joint
            (waist, an arm that has let go, head) at its bound is clipped after (7) and lags its own
            reference, instead of the QP cutting the ground force to keep it in bound. In the centroidal
            coordinates of (2) every joint's torque depends on the contact wrenches (a waist joint's through
            the upper body's share of the CoM acceleration); on Talos, rising from the wall, ``torso_2``
            (holding the trunk and the outstretched arms) sits at its bound for 0.3 s and the QP cut up to
            300 N of vertical and 250 N of horizontal force to keep it there: the robot sank and fell.
    """

    com_stiffness: tuple[float, float, float] = (1500.0, 1500.0, 1500.0)
    com_damping: tuple[float, float, float] = (300.0, 300.0, 300.0)
    base_stiffness: tuple[float, float, float] = (400.0, 400.0, 400.0)
    base_damping: tuple[float, float, float] = (40.0, 40.0, 40.0)
    joint_stiffness_per_effort: float = 4.0
    joint_damping_per_effort: float = 0.15
    torque_limit_fraction: float = 0.75
    release_time: float = 0.2
    qp: WrenchQpConfig = field(default_factory=WrenchQpConfig)
    cmp_limit: CmpLimitConfig | None = None
    free_joint_torque_rows: bool = True

    def __post_init__(self) -> None:
        gains = (*self.com_stiffness, *self.com_damping, *self.base_stiffness, *self.base_damping)
        if min(gains) < 0.0 or self.joint_stiffness_per_effort < 0.0 or self.joint_damping_per_effort < 0.0:
            raise WbcError("WBC gains must be >= 0")
        if not (0.0 < self.torque_limit_fraction <= 1.0):
            raise WbcError("torque_limit_fraction must be in (0, 1]")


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
class WbcResult:
    """One tick of the WBC, with what logs and plots need.

    Attributes:
        tau: joint torques sent (N m).
        torque_ratio: |tau| / URDF effort limit per joint.
        desired_wrench: w_d = w_c^ff - w_g - w_c^imp (N, N m about the CoM, world); the QP was given
            ``qp.desired``, which differs from it where ``cmp_limit`` acted.
        cmp_limit: what the limit of `WbcConfig.cmp_limit` did, None when it was not applied this tick.
        impedance_wrench: w_c^imp of (5).
        qp: the wrench QP's solution (status, contact wrenches, realized CoM wrench Ad^T w, timing).
        active_contacts: contacts in the QP this tick.
        releasing: contacts being released.
        free_joints: indices of the joints under joint impedance.
        tau_clipped: the largest change the final clip to tau_bar made to a torque (N m); 0 unless the wrench QP
            fell back (the relaxed QP's bounds are exceeded by its slack; the damping-only torques are not bounded)
            or, with ``free_joint_torque_rows`` off, a free joint went beyond its bound.
        chain_clipped: the same over the joints of the active contacts' chains only (N m): 0 whenever the QP's
            rows (22) held.
        timing: wall-clock seconds of the stages of this tick (commanded motion, feedforward and impedance;
            QP build; QP solve; torques and the rest).
    """

    tau: np.ndarray
    torque_ratio: np.ndarray
    desired_wrench: np.ndarray
    impedance_wrench: np.ndarray
    qp: WrenchSolution
    active_contacts: tuple[str, ...]
    releasing: tuple[str, ...]
    free_joints: np.ndarray
    tau_clipped: float
    chain_clipped: float
    timing: dict[str, float]
    cmp_limit: CmpLimit | None = None


class PassivityWbc:
    """The whole-body controller of the module docstring."""

    def __init__(self, robot: RobotModel, config: WbcConfig | None = None) -> None:
        self.robot = robot
        self.config = config or WbcConfig()
        c = self.config
        self.kf = c.joint_stiffness_per_effort * robot.effort_limit
        self.df = c.joint_damping_per_effort * robot.effort_limit
        self.tau_limit = c.torque_limit_fraction * robot.effort_limit
        self.qp = WrenchDistribution(c.qp)
        self.contacts: dict[str, Contact] = {}
        self._last: WbcResult | None = None
        self._chains = {name: self._chain_of(name) for name in robot.contact_specs}
        self._rnea_data = robot.model.createData()
        self._rotations: dict[str, np.ndarray] = {}
        self._zero_nv = np.zeros(robot.nv)
        self._split_cache: dict[tuple[str, ...], JointSplit] = {}
        self._lifting: set[str] = set()  # contacts being released that have left (3)
        self._sole_names = {sole.name for sole in robot.spec.soles}
        self._cmp_limit = self.config.cmp_limit

    def set_cmp_limit(self, config: CmpLimitConfig | None) -> None:
        """Limit the desired CoM wrench to what the feet can do from now on (None: no longer)."""
        self._cmp_limit = config

    def chain(self, contact: str) -> np.ndarray:
        """Joint indices of a contact's chain: between the base and the contact, within its limb (a leg for a
        sole, an arm for a hand)."""
        return self._chains[contact]

    def _chain_of(self, contact: str) -> np.ndarray:
        """Joint indices between the base and a contact, within the joint group of the joint that carries it
        (a leg for a sole or a thigh, an arm for a hand)."""
        model = self.robot.model
        fid = model.getFrameId(contact)
        parent = model.names[model.frames[fid].parentJoint]
        limb = next(set(g) for g in self.robot.spec.joint_groups.values() if parent in g)
        support = model.supports[model.frames[fid].parentJoint]
        return np.array([self.robot.joint_index(model.names[j]) for j in support if model.names[j] in limb], int)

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

    def release(self, name: str, t: float, duration: float | None = None, *, lift: bool = False) -> None:
        """Start releasing contact ``name`` at time ``t`` over ``duration`` (default: config.release_time);
        with ``lift`` the contact leaves (3) at once (its body is to move away while its force ramps down)."""
        if name not in self.contacts:
            raise WbcError(f"contact {name!r} is not active")
        contact = self.contacts[name]
        normal = 0.0
        if self._last is not None and name in self._last.qp.wrenches:
            normal = contact.normal_force(self._last.qp.wrenches[name], self._rotations[name])
        contact.release(t, self.config.release_time if duration is None else duration, normal)
        if lift:
            self._lifting.add(name)

    # -- per tick ----------------------------------------------------------------------------------------
    def command(self, terms: ModelTerms, reference: WbcReference, t: float) -> WbcResult:
        start = time.perf_counter()
        robot = self.robot
        active = self.active_contact_names(t)
        for name in [n for n in self.contacts if n not in active]:
            del self.contacts[name]
            self._lifting.discard(name)
        contacts = list(self.contacts.values())
        kin = [terms.contacts[c.name] for c in contacts]
        n = robot.n_joints
        names = tuple(c.name for c in contacts)
        split = self._joint_split(names)
        free = split.free

        # (3): commanded motion in Pinocchio's coordinates.
        staying = [k for c, k in zip(contacts, kin, strict=True) if c.name not in self._lifting]
        nu_cmd, nudot_cmd, omega_cmd = self._commanded_motion(terms, reference, staying, free)
        # (6), (7): feedforward from one RNEA pass, mapped by T_c^{-T}.
        generalized = pin.rnea(robot.model, self._rnea_data, terms.q, nu_cmd, nudot_cmd)
        mapped = terms.from_centroidal_transpose_apply(generalized)
        w_ff_minus_g, tau_ff = mapped[:6], mapped[6:]
        # (5): CoM impedance.
        cfg = self.config
        omega = terms.base_rotation @ terms.v[3:6]
        if reference.free_base:
            spring = np.zeros(3)
        else:
            spring = rotational_spring(terms.base_rotation, reference.base_rotation, np.asarray(cfg.base_stiffness))
        w_imp = np.concatenate(
            [
                np.asarray(cfg.com_stiffness) * (terms.com - reference.com)
                + np.asarray(cfg.com_damping) * (terms.com_velocity - reference.com_velocity),
                spring + np.asarray(cfg.base_damping) * (omega - omega_cmd),
            ]
        )
        desired = w_ff_minus_g - w_imp
        limited = self._limit_on_feet(desired, terms, reference, contacts, kin)
        # Joint impedance on the free joints, and through the null space for point-contact arms.
        tau_imp = self.kf * (terms.q[7:] - reference.joint_positions) + self.df * (
            terms.v[6:] - reference.joint_velocities
        )
        # Saturated at half the torque bound, so that the free joints' rows of (22) stay feasible.
        tau_imp = np.clip(tau_imp, -0.5 * self.tau_limit, 0.5 * self.tau_limit)
        s_tau_imp = np.zeros(n)
        s_tau_imp[free] = tau_imp[free]
        for contact, k in zip(contacts, kin, strict=True):
            if isinstance(contact, PointContact):
                # N^T tau with N = I - J^+ J, J^+ = J^T (J J^T + lambda I)^{-1} (3 x 7 arm Jacobian).
                chain = self._chains[contact.name]
                jac = k.jacobian[:, 6 + chain]
                t_chain = tau_imp[chain]
                s_tau_imp[chain] += t_chain - jac.T @ _solve_sym3(jac @ jac.T, jac @ t_chain, 1e-8)
        tau0 = tau_ff - s_tau_imp
        mid = time.perf_counter()
        jprime = np.vstack([k.joint_jacobian for k in kin]) if kin else np.zeros((0, n))
        solution = self.qp.solve(
            contacts,
            [k.adjoint for k in kin],
            [k.rotation for k in kin],
            jprime,
            desired if limited is None else limited.wrench,
            tau0,
            self._qp_torque_limit(split),
            t,
        )
        if solution.status is QpStatus.FALLBACK_ZERO:
            tau = -self.df * terms.v[6:]  # declared fallback without any feasible distribution: damping only
        else:
            tau = tau0 - jprime.T @ solution.vector  # (7)
        self._rotations = {k.name: k.rotation for k in kin}
        clipped = np.clip(tau, -self.tau_limit, self.tau_limit)
        change = np.abs(clipped - tau)
        end = time.perf_counter()
        timing = {
            "reference_and_feedforward": mid - start,
            "qp_build": solution.build_time,
            "qp_solve": solution.solve_time,
            "torques": end - mid - solution.build_time - solution.solve_time,
        }
        result = WbcResult(
            tau=clipped,
            torque_ratio=np.abs(clipped) / robot.effort_limit,
            desired_wrench=desired,
            impedance_wrench=w_imp,
            qp=solution,
            active_contacts=tuple(c.name for c in contacts),
            releasing=tuple(c.name for c in contacts if c.releasing),
            free_joints=free,
            tau_clipped=float(np.max(change)) if tau.size else 0.0,
            chain_clipped=float(np.max(change, initial=0.0, where=split.on_chain)) if tau.size else 0.0,
            timing=timing,
            cmp_limit=limited,
        )
        self._last = result
        return result

    def _limit_on_feet(
        self, desired: np.ndarray, terms: ModelTerms, reference: WbcReference, contacts: list[Contact], kin: list
    ) -> CmpLimit | None:
        """``cmp_limit`` applied to ``desired`` when every active contact is a sole not being released; None
        otherwise (hands or a seat share the load, or the limit is off)."""
        config = self._cmp_limit
        if config is None or not contacts or any(c.name not in self._sole_names or c.releasing for c in contacts):
            return None
        corners = []
        for contact, k in zip(contacts, kin, strict=True):
            assert isinstance(contact, SurfaceContact)
            corners += usable_corners(contact.sole, contact.cop_margin, k.position, k.rotation)
        x_range, y_range, ground = support_range(np.array(corners))
        h = float(terms.com[2] - ground)
        dcm_ref = reference.com[:2] + reference.com_velocity[:2] * np.sqrt(max(h, 1e-3) / GRAVITY)
        return limit_com_wrench(desired, terms.com, terms.com_velocity, dcm_ref, (x_range, y_range), ground, config)

    def _commanded_motion(
        self, terms: ModelTerms, ref: WbcReference, kin: list, free: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """nu^cmd, nudot^cmd and the commanded base angular velocity (world) from the task-space command by (3).
        With ``ref.free_base`` the base angular velocity and acceleration are unknowns of (3) beside qdot."""
        n = self.robot.n_joints
        omega, alpha = ref.base_angular_velocity, ref.base_angular_acceleration
        if ref.free_base:
            omega = alpha = np.zeros(3)
        vc = np.concatenate([ref.com_velocity, omega])
        ac = np.concatenate([ref.com_acceleration, alpha])
        still = not (vc.any() or ac.any() or ref.joint_velocities[free].any() or ref.joint_accelerations[free].any())
        if still:
            return self._zero_nv, self._zero_nv, omega  # a still reference commands no motion
        k0 = 3 if ref.free_base else 0  # unknowns: (omega_b, qdot) or qdot
        rows = [np.hstack([k.adjoint[:, 3:6], k.joint_jacobian]) if k0 else k.joint_jacobian for k in kin]
        rhs_v = [-(k.adjoint @ vc) for k in kin]
        rhs_a = [-(k.adjoint @ ac) for k in kin]
        select = np.zeros((len(free), k0 + n))
        select[np.arange(len(free)), k0 + free] = 1.0
        rows.append(select)
        rhs_v.append(ref.joint_velocities[free])
        rhs_a.append(ref.joint_accelerations[free])
        mat = np.vstack(rows)
        rhs = np.column_stack([np.concatenate(rhs_v), np.concatenate(rhs_a)])
        sol = damped_lstsq(mat, rhs)
        if k0:
            vc[3:], ac[3:] = sol[:3, 0], sol[:3, 1]
        nu = terms.from_centroidal_apply(np.concatenate([vc, sol[k0:, 0]]))
        nudot = terms.from_centroidal_apply(np.concatenate([ac, sol[k0:, 1]]))
        return nu, nudot, vc[3:].copy()

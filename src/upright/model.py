"""The control model: a thin Pinocchio wrapper that computes, once per tick, what the controller reads.

Coordinates. Pinocchio's generalized velocity is ``nu = (v_b, w_b, qdot)``: the base's linear and angular
velocity in the base frame, then the joint rates. The paper (Sec. II-A) uses ``(v_c, qdot)`` with
``v_c = (xdot_c, omega_b)``: the CoM velocity and the base angular velocity, both in the world frame.
`ModelTerms.to_centroidal` (``T_c``) maps ``nu`` to these, ``from_centroidal`` is its inverse.

Contacts (eq. 2). A foot is a 6D contact at its sole frame, a hand a 3D point contact. Its velocity
(world-aligned, at the contact point) is ``J_i nu = Ad_i v_c + J'_i qdot`` with, exactly,

    Ad_i = [[I, -[x_i - x_c]x], [0, I]]      (feet; hands keep the first three rows)

because with ``qdot = 0`` the robot moves as one rigid body.

Centroidal momentum (eq. 8). ``A_g(q) nu = (p, l_c)``: linear momentum and angular momentum about the CoM,
world-aligned. ``cam_matrix`` is its rotational part expressed on ``(v_c, qdot)``, the paper's ``A``; its
first three columns vanish since the momentum about the CoM does not depend on the CoM velocity.

All arrays are in SI units; Jacobians are world-aligned (Pinocchio's LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal, TypeVar

import numpy as np
import pinocchio as pin

from upright.errors import RobotSpecError, SimulationError
from upright.jit import kernel, matvec, tmatvec
from upright.records import record
from upright.robots.spec import HandSpec, RobotSpec, SoleSpec

FloatArray = np.ndarray
T = TypeVar("T")


def tilt_from_vertical(rotation: FloatArray) -> float:
    """The angle (deg) between a frame's z axis, the last column of its ``rotation`` in the world, and the
    vertical."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(rotation[2, 2])))))


def skew(p: FloatArray) -> FloatArray:
    """The matrix ``[p]x`` with ``[p]x y = p x y``."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


@dataclass(frozen=True)
class ContactKinematics:
    """One contact's kinematics at one tick.

    Attributes:
        name: contact name from the spec.
        kind: ``"surface"`` (6D: force and moment) or ``"point"`` (3D: force).
        position: contact frame origin in the world (m).
        rotation: contact frame orientation in the world (3x3).
        jacobian: rows x nv, world-aligned, on Pinocchio's ``nu``.
        adjoint: rows x 6, ``Ad_i`` of eq. (2), on ``v_c = (xdot_c, omega_b)``.
        joint_jacobian: rows x n, ``J'_i`` of eq. (2), on ``qdot``.
    """

    name: str
    kind: Literal["surface", "point"]
    position: FloatArray
    rotation: FloatArray
    jacobian: FloatArray
    adjoint: FloatArray
    joint_jacobian: FloatArray


@dataclass(frozen=True)
class ContactStack:
    """The kinematics of every contact of the model at one tick, stacked in the model's contact order: the
    per-contact arrays of `ContactKinematics` as rows of one array each (what the WBC's QP and (3) stack).

    Attributes:
        names: contact names, in order.
        rows: contact name -> its rows in ``jacobian``, ``adjoint`` and ``joint_jacobian``.
        positions: contact frame origins (k x 3, m).
        rotations: contact frame orientations (k x 3 x 3).
        jacobian: world-aligned Jacobians on ``nu`` (rows x nv).
        adjoint: ``Ad_i`` of eq. (2) (rows x 6).
        joint_jacobian: ``J'_i`` of eq. (2) (rows x n).
    """

    names: tuple[str, ...]
    rows: dict[str, slice]
    positions: FloatArray
    rotations: FloatArray
    jacobian: FloatArray
    adjoint: FloatArray
    joint_jacobian: FloatArray


@dataclass(frozen=True)
class ModelTerms:
    """What `RobotModel.update` computed for one (q, v).

    Attributes:
        q: configuration (Pinocchio convention, base quaternion x, y, z, w).
        v: generalized velocity ``nu`` (Pinocchio convention).
        com: CoM position x_c in the world (m).
        com_velocity: xdot_c (m/s).
        com_jacobian: J_com (3 x nv) on ``nu``.
        centroidal_map: A_g (6 x nv) on ``nu``: linear momentum, then angular momentum about the CoM.
        centroidal_momentum: A_g nu (kg m/s, kg m^2/s).
        base_rotation: R_b, base orientation in the world.
        contact_stack: every contact's kinematics, stacked (`ContactStack`); `contacts` gives them by name.

    Computed on first use (a holding tick reads none of them): `mass_matrix`, `nonlinear`, `cam_matrix`,
    `centroidal_block` and `contacts`. `from_centroidal_apply` / `from_centroidal_transpose_apply` apply T_c^{-1}
    and T_c^{-T} in closed form, without the matrices.
    """

    q: FloatArray
    v: FloatArray
    com: FloatArray
    com_velocity: FloatArray
    com_jacobian: FloatArray
    centroidal_map: FloatArray
    centroidal_momentum: FloatArray
    base_rotation: FloatArray
    contact_stack: ContactStack
    robot: RobotModel = field(repr=False, compare=False)

    @cached_property
    def mass_matrix(self) -> FloatArray:
        """M (nv x nv), symmetric, armature included."""
        return self.robot.mass_matrix(self.q)

    @cached_property
    def nonlinear(self) -> FloatArray:
        """C(q, v) v + g(q) (nv), the bias of eq. (1) with the sign of Pinocchio (M a + h = S^T tau + J^T f)."""
        return self.robot.nonlinear_effects(self.q, self.v)

    @cached_property
    def centroidal_block(self) -> FloatArray:
        """The first six rows of T_c^{-1} (6 x nv); its other rows are ``[0, I]``."""
        return RobotModel.centroidal_block(self.base_rotation, self.com_jacobian)

    @cached_property
    def cam_matrix(self) -> FloatArray:
        """A of eq. (8), 3 x nv on ``(xdot_c, omega_b, qdot)``: the angular rows of A_g times T_c^{-1}, in closed
        form (`centroidal_block`): with P, Q its base-linear and base-angular columns, ``(P R^T, (Q - P R^T J_w)
        R^T, A_q - P R^T J_q)``; the first block vanishes (the CAM about the CoM ignores the CoM velocity)."""
        return _cam_matrix(self.centroidal_map, self.base_rotation, self.com_jacobian)

    @cached_property
    def _memo(self) -> dict[object, object]:
        return {}

    def memo(self, key: object, make: Callable[[], T]) -> T:
        """``make()``, computed once for these terms and ``key``: what several controllers derive from the same
        tick's terms (the factored matrix of (3): `upright.control.motion`)."""
        memo = self._memo
        if key not in memo:
            memo[key] = make()
        return memo[key]  # type: ignore[return-value]

    def contact_rows(self, names: tuple[str, ...]) -> np.ndarray | slice:
        """The rows of these contacts, in this order, in `contact_stack`'s arrays (a slice when they are
        consecutive there, e.g. the feet, which come first)."""
        return self.robot.contact_rows(names)

    @cached_property
    def contacts(self) -> dict[str, ContactKinematics]:
        """Contact name -> its kinematics (views into `contact_stack`)."""
        s = self.contact_stack
        return {
            name: ContactKinematics(
                name=name,
                kind="surface" if s.rows[name].stop - s.rows[name].start == 6 else "point",
                position=s.positions[k],
                rotation=s.rotations[k],
                jacobian=s.jacobian[s.rows[name]],
                adjoint=s.adjoint[s.rows[name]],
                joint_jacobian=s.joint_jacobian[s.rows[name]],
            )
            for k, name in enumerate(s.names)
        }

    @property
    def to_centroidal(self) -> FloatArray:
        """T_c (nv x nv) with ``(xdot_c, omega_b, qdot) = T_c nu``."""
        t = np.eye(self.v.size)
        t[:3] = self.com_jacobian
        t[3:6, 3:6] = self.base_rotation
        return t

    @property
    def from_centroidal(self) -> FloatArray:
        """T_c^{-1} (nv x nv)."""
        t = np.eye(self.v.size)
        t[:6] = self.centroidal_block
        return t

    def from_centroidal_apply(self, x: FloatArray) -> FloatArray:
        """T_c^{-1} x, from paper coordinates to Pinocchio's nu: omega_local = R^T omega_b,
        v_local = R^T (xdot_c - J_w omega_local - J_q qdot) (`RobotModel.centroidal_block`)."""
        return from_centroidal(self.base_rotation, self.com_jacobian, np.asarray(x, dtype=float))

    def from_centroidal_transpose_apply(self, f: FloatArray) -> FloatArray:
        """T_c^{-T} f: a generalized force on nu, expressed on the paper's coordinates. With g = R f_lin (the
        linear part, world-aligned): ``(g, R (f_ang - J_w^T g), f_q - J_q^T g)``, the transpose of
        `from_centroidal_apply`."""
        return from_centroidal_transpose(self.base_rotation, self.com_jacobian, np.asarray(f, dtype=float))


@kernel
def _cam_matrix(ag: FloatArray, rotation: FloatArray, com_jacobian: FloatArray) -> FloatArray:
    """`ModelTerms.cam_matrix`: with P = A_g[3:, :3], ``(P R^T, (A_g[3:, 3:6] - P R^T J_w) R^T, A_q - P R^T J_q)``."""
    nv = ag.shape[1]
    p_rt = np.zeros((3, 3))  # P R^T
    for i in range(3):
        for j in range(3):
            for k in range(3):
                p_rt[i, j] += ag[3 + i, k] * rotation[j, k]
    out = np.empty((3, nv))
    for i in range(3):
        for c in range(nv):
            s = 0.0
            for k in range(3):
                s += p_rt[i, k] * com_jacobian[k, c]
            out[i, c] = ag[3 + i, c] - s if c >= 3 else p_rt[i, c]
    for i in range(3):  # the base-angular block, times R^T
        row = out[i, 3:6].copy()
        for j in range(3):
            out[i, 3 + j] = row[0] * rotation[j, 0] + row[1] * rotation[j, 1] + row[2] * rotation[j, 2]
    return out


@kernel
def from_centroidal(rotation: FloatArray, com_jacobian: FloatArray, x: FloatArray) -> FloatArray:
    """T_c^{-1} x (`ModelTerms.from_centroidal_apply`), from the base rotation R_b and J_com."""
    out = x.copy()
    for i in range(3):
        out[3 + i] = rotation[0, i] * x[3] + rotation[1, i] * x[4] + rotation[2, i] * x[5]  # R^T omega_b
        out[i] = 0.0
    shifted = x[:3] - matvec(com_jacobian, out)  # xdot_c - J_w omega_local - J_q qdot
    for i in range(3):
        out[i] = rotation[0, i] * shifted[0] + rotation[1, i] * shifted[1] + rotation[2, i] * shifted[2]
    return out


@kernel
def from_centroidal_transpose(rotation: FloatArray, com_jacobian: FloatArray, f: FloatArray) -> FloatArray:
    """T_c^{-T} f (`ModelTerms.from_centroidal_transpose_apply`): ``(g, R (f_ang - J_w^T g), f_q - J_q^T g)`` with
    g = R f_lin; its linear rows ``f_lin - R^T g`` vanish and are replaced by g."""
    g = matvec(rotation, f[:3])
    out = f - tmatvec(com_jacobian, g)
    out[3:6] = matvec(rotation, out[3:6].copy())
    out[:3] = g
    return out


@kernel
def _tick_kinematics(
    data_ag: FloatArray,
    data_com: FloatArray,
    joint_jacobians: FloatArray,
    parent_rotations: tuple[FloatArray, ...],
    parent_translations: tuple[FloatArray, ...],
    q: FloatArray,
    v: FloatArray,
    mass: float,
    frame_rotations: FloatArray,
    frame_translations: FloatArray,
    sizes: np.ndarray,
    support: np.ndarray,
    out: tuple[FloatArray, ...],
) -> bool:
    """What `RobotModel.update` derives from Pinocchio's terms, in one compiled pass, written into ``out`` =
    ``(A_g, x_c, h_g, J_com, xdot_c, R_b, positions, rotations, J, Ad, J')`` (arrays the caller allocates for
    this tick: Pinocchio's Data is overwritten by the next one); returns whether q and v are finite.

    ``h_g = A_g nu``, ``J_com = A_g[:3] / m``, ``xdot_c = h_g[:3] / m``; R_b from q's base quaternion (x, y, z,
    w) by Eigen's formula, the one Pinocchio's free-flyer joint uses. Per contact i (``sizes[i]`` rows): its
    placement, its parent joint's (``parent_rotations[i]``, ``parent_translations[i]``) times its own in that
    joint (``frame_rotations[i]``, ``frame_translations[i]``); its world-aligned Jacobian at its origin p
    (Pinocchio's LOCAL_WORLD_ALIGNED) from the joints' spatial Jacobians (world, at the origin): the velocity of
    p is v_O - p x omega, on the velocity coordinates that move it (``support[i]``); Ad_i of (2); and
    J'_i = J_q - (J[:, :3] R^T) J_q,com, where J[:, :3] R^T is the identity on the linear rows and zero on the
    angular ones (J[:, :3] = (R; 0) for every frame on the robot)."""
    ag, com, hg, com_jac, com_velocity, rot, positions, rotations, jac, adjoint, joint_jacobian = out
    nv = v.shape[0]
    ag[:] = data_ag
    com[:] = data_com
    for i in range(6):
        hg[i] = 0.0
        for c in range(nv):
            hg[i] += ag[i, c] * v[c]
    for i in range(3):
        com_velocity[i] = hg[i] / mass
        for c in range(nv):
            com_jac[i, c] = ag[i, c] / mass
    x, y, z, w = q[3], q[4], q[5], q[6]
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz, txx, txy, txz = tx * w, ty * w, tz * w, tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    rot[0, 0], rot[0, 1], rot[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    rot[1, 0], rot[1, 1], rot[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    rot[2, 0], rot[2, 1], rot[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    adjoint[:] = 0.0
    start = 0
    for i in range(len(parent_rotations)):
        r_p, t_p = parent_rotations[i], parent_translations[i]
        for a in range(3):
            positions[i, a] = t_p[a]
            for b in range(3):
                positions[i, a] += r_p[a, b] * frame_translations[i, b]
                rotations[i, a, b] = 0.0
                for c in range(3):
                    rotations[i, a, b] += r_p[a, c] * frame_rotations[i, c, b]
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        for c in range(nv):
            on = support[i, c]
            wx, wy, wz = joint_jacobians[3, c], joint_jacobians[4, c], joint_jacobians[5, c]
            jac[start, c] = on * (joint_jacobians[0, c] - (py * wz - pz * wy))
            jac[start + 1, c] = on * (joint_jacobians[1, c] - (pz * wx - px * wz))
            jac[start + 2, c] = on * (joint_jacobians[2, c] - (px * wy - py * wx))
            if sizes[i] == 6:
                jac[start + 3, c], jac[start + 4, c], jac[start + 5, c] = on * wx, on * wy, on * wz
        dx, dy, dz = px - com[0], py - com[1], pz - com[2]
        for a in range(sizes[i]):
            adjoint[start + a, a] = 1.0
        # -[x_i - x_c]x of (2)
        adjoint[start, 4], adjoint[start, 5] = dz, -dy
        adjoint[start + 1, 3], adjoint[start + 1, 5] = -dz, dx
        adjoint[start + 2, 3], adjoint[start + 2, 4] = dy, -dx
        for a in range(sizes[i]):
            for c in range(nv - 6):
                joint_jacobian[start + a, c] = jac[start + a, 6 + c] - (com_jac[a, 6 + c] if a < 3 else 0.0)
        start += sizes[i]
    return math.isfinite(q.sum() + v.sum())  # any NaN or Inf makes the sum one


def _mirror_inertias(model: pin.Model, spec: RobotSpec) -> None:
    """Apply the spec's `RobotSpec.mirrored_inertias` to ``model`` (in place): the rotational inertia I of the
    source body, turned into the world at the neutral configuration, reflected by S = diag(1, -1, 1) (an
    inertia tensor maps as S I S under a reflection) and turned into the target body's frame."""
    if not spec.mirrored_inertias:
        return
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    reflection = np.diag([1.0, -1.0, 1.0])
    for target, source in spec.mirrored_inertias.items():
        for joint in (target, source):
            if not model.existJointName(joint):
                raise RobotSpecError(f"robot {spec.name!r}: mirrored joint {joint!r} is not in {spec.urdf.name}")
        it, js = model.getJointId(target), model.getJointId(source)
        turn = data.oMi[it].rotation.T @ reflection @ data.oMi[js].rotation
        inertia = model.inertias[it]
        rotational = turn @ model.inertias[js].inertia @ turn.T
        model.inertias[it] = pin.Inertia(inertia.mass, inertia.lever.copy(), rotational)


def as_slice(index: np.ndarray) -> np.ndarray | slice:
    """``index`` as a slice when its entries are consecutive (e.g. the feet's rows, which come first in a
    `ContactStack`): indexing by it is then a view, not a copy."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


@dataclass(frozen=True)
class _StackLayout:
    """Where each contact's rows lie in a `ContactStack`, and where its frame is in the model."""

    names: tuple[str, ...]
    slices: tuple[slice, ...]
    rows: dict[str, slice]
    size: int
    sizes: np.ndarray  # per contact, its row count
    support: np.ndarray  # contacts x nv: 1 on the velocity coordinates that move the contact's frame, else 0
    frame_rotations: np.ndarray  # contacts x 3 x 3: each contact frame's orientation in its parent joint's
    frame_translations: np.ndarray  # contacts x 3: its origin there

    @staticmethod
    def of(model: pin.Model, frames: Mapping[str, int], sizes: Mapping[str, int]) -> _StackLayout:
        """The layout of the contacts ``sizes`` (name -> rows, in stack order) with frame ids ``frames``."""
        support = np.zeros((len(sizes), model.nv))
        for k, name in enumerate(sizes):
            for joint in model.supports[model.frames[frames[name]].parentJoint][1:]:  # the universe moves nothing
                start = model.joints[joint].idx_v
                support[k, start : start + model.joints[joint].nv] = 1.0
        slices, start = [], 0
        for rows in sizes.values():
            slices.append(slice(start, start + rows))
            start += rows
        names = tuple(sizes)
        return _StackLayout(
            names,
            tuple(slices),
            dict(zip(names, slices, strict=True)),
            start,
            np.array([sizes[name] for name in names], dtype=np.int64),
            support,
            np.array([model.frames[frames[name]].placement.rotation for name in names]).reshape(-1, 3, 3),
            np.array([model.frames[frames[name]].placement.translation for name in names]).reshape(-1, 3),
        )


@dataclass(frozen=True)
class _DataViews:
    """Arrays of a `pin.Data` that a tick reads after `ccrba` and the joint Jacobians: A_g, the CoM, the joints'
    spatial Jacobians and the contacts' parent joint placements. Pinocchio's bindings return them as views of
    the Data's own storage, which its algorithms overwrite in place: held once, they follow every tick without
    a call into the bindings (`RobotModel` checks that they do, and fetches them anew every tick if not)."""

    ag: np.ndarray
    com: np.ndarray
    jacobians: np.ndarray
    parent_rotations: tuple[np.ndarray, ...]
    parent_translations: tuple[np.ndarray, ...]

    @staticmethod
    def of(data: pin.Data, parents: tuple[int, ...]) -> _DataViews:
        placements = [data.oMi[j] for j in parents]
        return _DataViews(
            data.Ag,
            data.com[0],
            data.J,
            tuple(m.rotation for m in placements),
            tuple(m.translation for m in placements),
        )

    def values(self) -> list[np.ndarray]:
        """Copies of the arrays as they are now."""
        return [
            np.array(a) for a in (self.ag, self.com, self.jacobians, *self.parent_rotations, *self.parent_translations)
        ]


class RobotModel:
    """Pinocchio model of a `RobotSpec`'s robot with a free-flyer base and its locked joints removed.

    Contact frames are added to the model as operational frames named after the contacts
    (``left_foot``, ``right_hand``, ...). ``model`` is Pinocchio's; treat it as read-only.
    """

    def __init__(self, spec: RobotSpec, *, with_geometry: bool = False, with_seat: bool = False) -> None:
        """``with_geometry`` loads the URDF's visual and collision geometry (for the MuJoCo model);
        ``with_seat`` adds the spec's seat surfaces as contacts (sitting scenes only: every contact costs
        Jacobians each tick)."""
        spec.check_files()
        self.spec = spec
        full = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
        names = set(full.names)
        for joint in (*spec.locked_joints, *spec.actuated_joints):
            if joint not in names:
                raise RobotSpecError(f"robot {spec.name!r}: joint {joint!r} is not in {spec.urdf.name}")
        _mirror_inertias(full, spec)
        q_lock = pin.neutral(full)
        lock_ids = []
        for joint, angle in spec.locked_joints.items():
            jid = full.getJointId(joint)
            q_lock[full.joints[jid].idx_q] = angle
            lock_ids.append(jid)
        geometry: list[pin.GeometryModel] = []
        if with_geometry:
            dirs = [str(p) for p in spec.package_dirs]
            for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
                geometry.append(pin.buildGeomFromUrdf(full, str(spec.urdf), kind, package_dirs=dirs))
        if lock_ids:
            if geometry:
                model, geometry = pin.buildReducedModel(full, geometry, sorted(lock_ids), q_lock)
            else:
                model = pin.buildReducedModel(full, sorted(lock_ids), q_lock)
        else:
            model = full
        actuated = [model.names[j] for j in range(2, model.njoints)]
        if sorted(actuated) != sorted(spec.actuated_joints):
            extra = sorted(set(actuated) - set(spec.actuated_joints))
            raise RobotSpecError(f"robot {spec.name!r}: joints {extra} are neither locked nor in a joint group")
        for joint in actuated:
            if model.joints[model.getJointId(joint)].nv != 1:
                raise RobotSpecError(f"robot {spec.name!r}: joint {joint!r} is not a 1-DoF joint")
        model.armature[6:] = spec.armature
        self.contact_specs: dict[str, SoleSpec | HandSpec] = {}
        every: tuple[SoleSpec | HandSpec, ...] = (*spec.soles, *spec.hands, *(spec.seat if with_seat else ()))
        for contact in every:
            if not model.existFrame(contact.parent_link):
                raise RobotSpecError(f"robot {spec.name!r}: link {contact.parent_link!r} not found")
            parent = model.frames[model.getFrameId(contact.parent_link)]
            rotation = np.array(contact.rotation).reshape(3, 3) if isinstance(contact, SoleSpec) else np.eye(3)
            placement = parent.placement * pin.SE3(rotation, np.array(contact.offset))
            model.addFrame(pin.Frame(contact.name, parent.parentJoint, placement, pin.FrameType.OP_FRAME))
            self.contact_specs[contact.name] = contact
        self.model = model
        self.data = model.createData()
        self.geometry: tuple[pin.GeometryModel, ...] = tuple(geometry)
        self.nq, self.nv = model.nq, model.nv
        self.n_joints = model.nv - 6
        self.joint_names: tuple[str, ...] = tuple(actuated)
        self.mass = float(pin.computeTotalMass(model))
        self.effort_limit = np.array(model.effortLimit[6:], dtype=float)
        self.position_lower = np.array(model.lowerPositionLimit[7:], dtype=float)
        self.position_upper = np.array(model.upperPositionLimit[7:], dtype=float)
        self.velocity_limit = np.array(model.velocityLimit[6:], dtype=float)
        # the same with inf where the URDF gives none (0 or not finite): the bound a rate is held to (rad/s)
        limited = np.isfinite(self.velocity_limit) & (self.velocity_limit > 0.0)
        self.rate_limit = np.where(limited, self.velocity_limit, np.inf)
        self._frame_ids = {name: model.getFrameId(name) for name in self.contact_specs}
        self._contact_rows = {n: 6 if isinstance(c, SoleSpec) else 3 for n, c in self.contact_specs.items()}
        self._lazy_data = model.createData()  # for what ModelTerms computes on first use, at its own (q, v)
        self._layout = _StackLayout.of(model, self._frame_ids, self._contact_rows)
        self._fids = [self._frame_ids[name] for name in self._layout.names]
        self._parents = tuple(model.frames[fid].parentJoint for fid in self._fids)
        self._views = _DataViews.of(self.data, self._parents)
        self._views_follow = self._views_follow_the_data()
        self._row_cache: dict[tuple[str, ...], np.ndarray | slice] = {}

    def _views_follow_the_data(self) -> bool:
        """Whether `_DataViews` held since construction show what the Data holds after `ccrba` and the joint
        Jacobians at two configurations (views into its storage) rather than what it held then (copies)."""
        rng = np.random.default_rng(0)
        for _ in range(2):
            q = pin.randomConfiguration(self.model, -np.ones(self.nq), np.ones(self.nq))
            pin.ccrba(self.model, self.data, q, rng.normal(size=self.nv))
            pin.computeJointJacobians(self.model, self.data)
            held, fresh = self._views.values(), _DataViews.of(self.data, self._parents).values()
            if not all(np.array_equal(a, b) for a, b in zip(held, fresh, strict=True)):
                return False
        return True

    # -- indices -----------------------------------------------------------------------------------------
    def contact_rows(self, names: tuple[str, ...]) -> np.ndarray | slice:
        """See `ModelTerms.contact_rows` (cached per tuple of names)."""
        rows = self._row_cache.get(names)
        if rows is None:
            layout = self._layout
            index = [np.arange(layout.rows[n].start, layout.rows[n].stop) for n in names]
            rows = as_slice(np.concatenate(index) if index else np.zeros(0, dtype=int))
            self._row_cache[names] = rows
        return rows

    def contact_stack_index(self, name: str) -> int:
        """A contact's index in a `ContactStack` (its ``positions`` and ``rotations``)."""
        return self._layout.names.index(name)

    def contact_size(self, name: str) -> int:
        """Dimension of a contact's wrench: 6 for a surface (sole, seat), 3 for a point (hand)."""
        return self._contact_rows[name]

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in the joint vector (0 .. n_joints-1); q index is this + 7."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise RobotSpecError(f"robot {self.spec.name!r} has no actuated joint {name!r}") from None

    def limb_joints(self, contact: str) -> FloatArray:
        """Joint indices between the base and a contact, within the joint group of the joint that carries it
        (a leg for a sole or a thigh, an arm for a hand), from the base outward; none for a contact on the base
        (a pelvis on a seat)."""
        model = self.model
        parent = model.frames[model.getFrameId(contact)].parentJoint
        limb = next((set(g) for g in self.spec.joint_groups.values() if model.names[parent] in g), set())
        return np.array(
            [self.joint_index(model.names[j]) for j in model.supports[parent] if model.names[j] in limb], int
        )

    @cached_property
    def base_link(self) -> str:
        """The URDF's root link: the body of the floating base."""
        return next(f.name for f in self.model.frames if f.type == pin.FrameType.BODY and f.parentJoint == 1)

    @cached_property
    def standing_inertia(self) -> float:
        """The mean principal moment (kg m^2) of the robot's composite rigid-body inertia about its CoM at the
        standing pose: the inertia that the base orientation's impedance of (5) turns."""
        data = self.model.createData()  # not self.data: a tick's terms stay as they are
        pin.ccrba(self.model, data, self.standing_configuration(), np.zeros(self.nv))
        return float(np.trace(data.Ig.inertia)) / 3.0

    @cached_property
    def joint_inertia(self) -> FloatArray:
        """Each joint's own inertia (kg m^2, n): the diagonal of M at the standing pose, armature included, the
        inertia a joint moves with the rest of the robot held (what the free joints' impedance is bounded on)."""
        return np.diag(self.mass_matrix(self.standing_configuration()))[6:].copy()

    @cached_property
    def standing_com_height(self) -> float:
        """The CoM's height (m) above the soles at the standing pose: what the final height of (18), the fall
        criteria, the video's framing and the scaled wall leans of `upright check-robot` measure against."""
        data = self.model.createData()  # not self.data: a tick's terms stay as they are
        return float(pin.centerOfMass(self.model, data, self.standing_configuration())[2])

    # -- poses -------------------------------------------------------------------------------------------
    def joint_vector(self, angles: dict[str, float]) -> FloatArray:
        """A joint vector with the given angles and zeros elsewhere."""
        out = np.zeros(self.n_joints)
        for name, value in angles.items():
            out[self.joint_index(name)] = value
        return out

    def standing_configuration(self) -> FloatArray:
        """The spec's standing pose, grounded (see `grounded_configuration`)."""
        return self.grounded_configuration(self.spec.standing_pose)

    def sitting_configuration(self) -> FloatArray:
        """The spec's sitting pose (over the standing one), grounded: the start of the sitting inverse
        kinematics."""
        return self.grounded_configuration({**self.spec.standing_pose, **self.spec.sitting_pose})

    def grounded_configuration(self, pose: Mapping[str, float]) -> FloatArray:
        """Joint angles ``pose`` (name -> rad, others 0) with the base placed so that the soles' mean frame is
        the world origin.

        The base orientation is set so that the mean sole is level (roll and pitch of the feet removed), the
        base height so that the soles are at z = 0, and the horizontal position so that the point midway
        between the sole frames is at x = y = 0 (the paper's frame {I}).
        """
        q = pin.neutral(self.model)
        q[7:] = self.joint_vector(dict(pose))
        left, right = (self.spec.soles[0].name, self.spec.soles[1].name)
        pin.framesForwardKinematics(self.model, self.data, q)
        mean_rot = self.data.oMf[self._frame_ids[left]].rotation
        base = pin.SE3(mean_rot.T, np.zeros(3))  # level the left sole
        q[3:7] = pin.Quaternion(base.rotation).coeffs()
        pin.framesForwardKinematics(self.model, self.data, q)
        mid = 0.5 * (
            self.data.oMf[self._frame_ids[left]].translation + self.data.oMf[self._frame_ids[right]].translation
        )
        q[:3] -= mid
        return q

    def support_box(self, margin: float = 0.0) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x_min, x_max), (y_min, y_max)) of the soles at the standing configuration (world, m), each side
        moved ``margin`` inward: the support polygon of the feet side by side."""
        q = self.standing_configuration()
        xs, ys = [], []
        for sole in self.spec.soles:
            p = self.frame_placement(q, sole.name).translation
            xs += [p[0] + sole.x_range[0], p[0] + sole.x_range[1]]
            ys += [p[1] + sole.y_range[0], p[1] + sole.y_range[1]]
        return (min(xs) + margin, max(xs) - margin), (min(ys) + margin, max(ys) - margin)

    def com(self, q: FloatArray) -> FloatArray:
        """CoM position (m) at ``q``."""
        return np.array(pin.centerOfMass(self.model, self.data, q), dtype=float)

    def frame_placement(self, q: FloatArray, frame: str) -> pin.SE3:
        """World placement of a frame (a contact name or a URDF link) at ``q``."""
        if not self.model.existFrame(frame):
            raise RobotSpecError(f"robot {self.spec.name!r} has no frame {frame!r}")
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.model.getFrameId(frame)])

    # -- per tick ----------------------------------------------------------------------------------------
    def update(self, q: FloatArray, v: FloatArray) -> ModelTerms:
        """Compute the terms of eqs. (2) and (8) at (q, v) that a controller tick reads (and, on first use, the
        rest: `ModelTerms`).

        Pinocchio work: `ccrba` (the joint placements, CoM, A_g), the joint Jacobians and the contact frames. The
        CoM Jacobian is A_g's linear rows over the mass and the CoM velocity h_g's linear part over it.

        Raises `SimulationError` on a state of the wrong size or with NaN/Inf.
        """
        q = np.array(q, dtype=float)
        v = np.array(v, dtype=float)
        if q.shape != (self.nq,) or v.shape != (self.nv,):
            raise SimulationError(f"state sizes {q.shape}, {v.shape}; expected ({self.nq},), ({self.nv},)")
        model, data, layout = self.model, self.data, self._layout
        pin.ccrba(model, data, q, v)  # A_g; also the joint placements and the CoM
        pin.computeJointJacobians(model, data)  # from those placements
        views = self._views if self._views_follow else _DataViews.of(data, self._parents)
        nv, rows, k = self.nv, layout.size, len(layout.names)
        out = (ag, com, hg, com_jac, com_velocity, rot, positions, rotations, jac, adjoint, joint_jacobian) = (
            np.empty((6, nv)),
            np.empty(3),
            np.empty(6),
            np.empty((3, nv)),
            np.empty(3),
            np.empty((3, 3)),
            np.empty((k, 3)),
            np.empty((k, 3, 3)),
            np.empty((rows, nv)),
            np.empty((rows, 6)),
            np.empty((rows, nv - 6)),
        )
        finite = _tick_kinematics(
            views.ag,
            views.com,
            views.jacobians,
            views.parent_rotations,
            views.parent_translations,
            q,
            v,
            self.mass,
            layout.frame_rotations,
            layout.frame_translations,
            layout.sizes,
            layout.support,
            out,
        )
        if not finite:  # Pinocchio computed on it, harmlessly; no terms are returned
            raise SimulationError("state has NaN or Inf")
        stack = record(
            ContactStack,
            names=layout.names,
            rows=layout.rows,
            positions=positions,
            rotations=rotations,
            jacobian=jac,
            adjoint=adjoint,
            joint_jacobian=joint_jacobian,
        )
        return record(
            ModelTerms,
            q=q,
            v=v,
            com=com,
            com_velocity=com_velocity,
            com_jacobian=com_jac,
            centroidal_map=ag,
            centroidal_momentum=hg,
            base_rotation=rot,
            contact_stack=stack,
            robot=self,
        )

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q) (nv x nv), symmetric, armature included."""
        m = pin.crba(self.model, self._lazy_data, np.asarray(q, dtype=float)).copy()
        return np.triu(m) + np.triu(m, 1).T

    def nonlinear_effects(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """C(q, v) v + g(q) (nv)."""
        return pin.nonLinearEffects(self.model, self._lazy_data, np.asarray(q, float), np.asarray(v, float)).copy()

    @staticmethod
    def centroidal_block(rot: FloatArray, com_jac: FloatArray) -> FloatArray:
        """The first six rows of T_c^{-1}, in closed form (see the module docstring):
        omega_local = R^T omega_b; v_local = R^T (xdot_c - J_w omega_local - J_q qdot), as J_com's linear-base
        block is R."""
        rt = rot.T
        block = np.zeros((6, com_jac.shape[1]))
        block[:3, :3] = rt
        block[3:6, 3:6] = rt
        rotated = rt @ com_jac[:, 3:]  # R^T [J_w, J_q]
        block[:3, 3:6] = -(rotated[:, :3] @ rt)
        np.negative(rotated[:, 3:], out=block[:3, 6:])
        return block

"""RobotModel against numerical references: finite differences along pin.integrate, and sums over bodies."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state
from upright.errors import SimulationError
from upright.model import RobotModel, skew

EPS = 1e-6


def _fd_frame_twist(robot: RobotModel, q: np.ndarray, v: np.ndarray, frame: str) -> np.ndarray:
    """World-aligned twist (linear at the frame origin, angular) of a frame, by central differences."""
    model = robot.model
    plus = robot.frame_placement(pin.integrate(model, q, EPS * v), frame)
    minus = robot.frame_placement(pin.integrate(model, q, -EPS * v), frame)
    lin = (plus.translation - minus.translation) / (2 * EPS)
    ang = minus.rotation @ pin.log3(minus.rotation.T @ plus.rotation) / (2 * EPS)
    return np.concatenate([lin, ang])


def test_contact_jacobians_match_finite_differences(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        for name, contact in terms.contacts.items():
            twist = _fd_frame_twist(robot, q, v, name)
            rows = contact.jacobian.shape[0]
            np.testing.assert_allclose(contact.jacobian @ v, twist[:rows], atol=1e-6, err_msg=name)


def test_com_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        fd = robot.com(pin.integrate(robot.model, q, EPS * v)) - robot.com(pin.integrate(robot.model, q, -EPS * v))
        np.testing.assert_allclose(terms.com_jacobian @ v, fd / (2 * EPS), atol=1e-6)
        np.testing.assert_allclose(terms.com_velocity, fd / (2 * EPS), atol=1e-6)


def _body_coms_and_rotations(model: pin.Model, data: pin.Data, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each body's CoM position and orientation in the world at q."""
    pin.forwardKinematics(model, data, q)
    return [(data.oMi[j].act(model.inertias[j].lever), data.oMi[j].rotation.copy()) for j in range(1, model.njoints)]


def test_centroidal_momentum_matrix_matches_sum_over_bodies(robot: RobotModel) -> None:
    """A_g v against sum_i (m_i cdot_i, I_i omega_i + m_i (c_i - c) x cdot_i), velocities by finite differences."""
    model = robot.model
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        data = model.createData()
        plus = _body_coms_and_rotations(model, data, pin.integrate(model, q, EPS * v))
        minus = _body_coms_and_rotations(model, data, pin.integrate(model, q, -EPS * v))
        now = _body_coms_and_rotations(model, data, q)
        com = terms.com
        momentum = np.zeros(6)
        for j, ((cp, rp), (cm, rm), (c, r)) in enumerate(zip(plus, minus, now, strict=True), start=1):
            inertia = model.inertias[j]
            cdot = (cp - cm) / (2 * EPS)
            omega = rm @ pin.log3(rm.T @ rp) / (2 * EPS)
            momentum[:3] += inertia.mass * cdot
            momentum[3:] += r @ inertia.inertia @ r.T @ omega + inertia.mass * np.cross(c - com, cdot)
        np.testing.assert_allclose(terms.centroidal_map @ v, momentum, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(terms.centroidal_momentum, momentum, rtol=1e-6, atol=1e-5)


def test_eq2_adjoint_and_joint_jacobian_reproduce_contact_velocity(robot: RobotModel) -> None:
    """J_i nu = Ad_i v_c + J'_i qdot with Ad_i in closed form (eq. 2)."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        np.testing.assert_allclose(terms.to_centroidal @ terms.from_centroidal, np.eye(robot.nv), atol=1e-10)
        x_dot = terms.to_centroidal @ v
        np.testing.assert_allclose(x_dot[:3], terms.com_velocity, atol=1e-10)
        np.testing.assert_allclose(x_dot[3:6], terms.base_rotation @ v[3:6], atol=1e-10)
        for contact in terms.contacts.values():
            rows = contact.jacobian.shape[0]
            closed = np.eye(6)
            closed[:3, 3:] = -skew(contact.position - terms.com)
            np.testing.assert_allclose(contact.adjoint, closed[:rows], atol=1e-12)
            np.testing.assert_allclose(contact.jacobian @ terms.from_centroidal[:, :6], contact.adjoint, atol=1e-9)
            np.testing.assert_allclose(
                contact.adjoint @ x_dot[:6] + contact.joint_jacobian @ v[6:], contact.jacobian @ v, atol=1e-9
            )


def test_eq8_cam_matrix_gives_angular_momentum_and_ignores_com_velocity(robot: RobotModel) -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        x_dot = terms.to_centroidal @ v
        np.testing.assert_allclose(terms.cam_matrix @ x_dot, terms.centroidal_momentum[3:], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(terms.cam_matrix[:, :3], 0.0, atol=1e-9)


def test_mass_matrix_is_symmetric_with_armature(robot: RobotModel) -> None:
    q, v = random_state(robot, np.random.default_rng(6))
    terms = robot.update(q, v)
    np.testing.assert_array_equal(terms.mass_matrix, terms.mass_matrix.T)
    assert np.all(np.linalg.eigvalsh(terms.mass_matrix) > 0.0)
    no_armature = robot.model.copy()
    no_armature.armature[:] = 0.0
    bare = pin.crba(no_armature, no_armature.createData(), q)
    np.testing.assert_allclose(np.diag(terms.mass_matrix - bare)[6:], robot.spec.armature, rtol=1e-9)


def test_standing_configuration_puts_soles_flat_at_origin(robot: RobotModel) -> None:
    q = robot.standing_configuration()
    left, right = (robot.frame_placement(q, s.name) for s in robot.spec.soles)
    # the soles' mean at z = 0; each within 0.2 um of it (iCub's URDF legs differ by 0.16 um)
    np.testing.assert_allclose(left.translation[2] + right.translation[2], 0.0, atol=1e-12)
    np.testing.assert_allclose([left.translation[2], right.translation[2]], 0.0, atol=2e-7)
    np.testing.assert_allclose(0.5 * (left.translation[:2] + right.translation[:2]), 0.0, atol=1e-9)
    np.testing.assert_allclose(left.rotation, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(right.rotation, np.eye(3), atol=1e-3)
    assert left.translation[1] > right.translation[1]


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_update_rejects_non_finite_state(talos: RobotModel, bad: float) -> None:
    q = talos.standing_configuration()
    v = np.zeros(talos.nv)
    v[10] = bad
    with pytest.raises(SimulationError, match="NaN or Inf"):
        talos.update(q, v)
    with pytest.raises(SimulationError, match="sizes"):
        talos.update(q[:-1], np.zeros(talos.nv))


def test_block_products_equal_the_full_transform(robot: RobotModel) -> None:
    q, v = random_state(robot, np.random.default_rng(15))
    terms = robot.update(q, v)
    x = np.random.default_rng(16).normal(size=robot.nv)
    np.testing.assert_allclose(terms.from_centroidal_apply(x), terms.from_centroidal @ x, atol=1e-12)
    np.testing.assert_allclose(terms.from_centroidal_transpose_apply(x), terms.from_centroidal.T @ x, atol=1e-12)
    np.testing.assert_allclose(terms.cam_matrix, terms.centroidal_map[3:] @ terms.from_centroidal, atol=1e-12)


def test_update_computes_what_pinocchios_all_terms_give(robot: RobotModel) -> None:
    """The tick's lean update (joint Jacobians, ccrba, the contact frames alone) against Pinocchio's
    `computeAllTerms` and frame placements on a separate data: every term of ModelTerms equal to rounding,
    the lazily computed M, h and A included, and each contact's arrays those of the stack."""
    rng = np.random.default_rng(5)
    model = robot.model
    data = model.createData()
    for _ in range(4):
        q, v = random_state(robot, rng)
        terms = robot.update(q, v)
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        np.testing.assert_array_equal(terms.com, data.com[0])
        np.testing.assert_allclose(terms.com_velocity, data.vcom[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(terms.com_jacobian, data.Jcom, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(terms.centroidal_map, data.Ag)
        np.testing.assert_allclose(terms.centroidal_momentum, data.hg.vector, rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(terms.base_rotation, data.oMi[1].rotation)
        np.testing.assert_allclose(terms.mass_matrix, data.M, rtol=0, atol=1e-12)
        np.testing.assert_allclose(terms.nonlinear, data.nle, rtol=0, atol=1e-10)
        np.testing.assert_allclose(terms.cam_matrix, data.Ag[3:] @ terms.from_centroidal, rtol=0, atol=1e-12)
        for name, contact in terms.contacts.items():
            fid = model.getFrameId(name)
            rows = robot.contact_size(name)
            jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:rows]
            # to rounding: the placement and the Jacobian are composed in another order than Pinocchio's
            np.testing.assert_allclose(contact.jacobian, jac, rtol=0, atol=1e-14)
            np.testing.assert_allclose(contact.position, data.oMf[fid].translation, rtol=0, atol=1e-14)
            np.testing.assert_allclose(contact.rotation, data.oMf[fid].rotation, rtol=0, atol=1e-14)
            adjoint = np.eye(6)[:rows]
            adjoint[:3, 3:] = -skew(data.oMf[fid].translation - data.com[0])
            np.testing.assert_allclose(contact.adjoint, adjoint, rtol=0, atol=1e-15)
            np.testing.assert_allclose(contact.joint_jacobian, (jac @ terms.from_centroidal)[:, 6:], atol=1e-12)
            stack_rows = terms.contact_stack.rows[name]
            np.testing.assert_array_equal(terms.contact_stack.jacobian[stack_rows], contact.jacobian)


def test_the_data_views_follow_pinocchio_and_fetching_them_anew_gives_the_same_terms(robot: RobotModel) -> None:
    """The views of Pinocchio's Data that `update` holds (A_g, CoM, joint Jacobians, parent placements) follow
    its algorithms with the installed bindings; the path that fetches them every tick (for bindings that return
    copies) computes the same terms."""
    assert robot._views_follow
    rng = np.random.default_rng(6)
    q, v = random_state(robot, rng)
    held = robot.update(q, v)
    robot._views_follow = False
    try:
        fetched = robot.update(q, v)
    finally:
        robot._views_follow = True
    for name in ("com", "centroidal_map", "base_rotation"):
        np.testing.assert_array_equal(getattr(held, name), getattr(fetched, name))
    for name in ("positions", "rotations", "jacobian", "adjoint", "joint_jacobian"):
        np.testing.assert_array_equal(getattr(held.contact_stack, name), getattr(fetched.contact_stack, name))

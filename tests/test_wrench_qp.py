"""The wrench QP: solutions satisfy every row, feasible wrenches are reproduced, failures fall back."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from upright.control.balance import foot_contacts, hand_contacts
from upright.control.contacts import ContactConfig, SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcReference, rotational_spring, solve_sym3
from upright.control.wrench_qp import QpStatus, WrenchDistribution
from upright.model import RobotModel
from upright.posture import wall_lean_posture

FEET = SurfaceContactConfig()
HANDS = ContactConfig(min_normal_force=5.0, max_normal_force=1000.0)


def _lean_problem(robot: RobotModel):
    """The two-hand wall lean (CoM 0.18 m ahead): its contacts, their kinematics and the stacked J'."""
    q = wall_lean_posture(robot, wall_distance=0.7, hand_height=1.1, hand_spacing=0.6, com_x=0.18).q
    contacts = foot_contacts(robot, 0.8, FEET) + hand_contacts(robot, np.array([-1.0, 0, 0]), 0.6, HANDS)
    terms = robot.update(q, np.zeros(robot.nv))
    kin = [terms.contacts[c.name] for c in contacts]
    return contacts, kin, np.vstack([k.joint_jacobian for k in kin])


def _solve(robot: RobotModel, qp: WrenchDistribution, problem, desired: np.ndarray, limit: np.ndarray):
    contacts, kin, jprime = problem
    return qp.solve(
        contacts,
        np.vstack([k.adjoint for k in kin]),
        [k.rotation for k in kin],
        jprime,
        desired,
        np.zeros(robot.n_joints),
        limit,
        0.0,
    )


def _all_rows(contacts, kin, jprime, sol, tau0, tau_limit):
    rows = []
    for c, k in zip(contacts, kin, strict=True):
        a, b = c.rows(k.rotation, 0.0)
        rows.append(a @ sol.wrenches[c.name] - b)
    tau = tau0 - jprime.T @ sol.vector
    rows.append(np.abs(tau) - tau_limit)
    return np.concatenate(rows)


def test_feasible_wrench_is_reproduced_and_every_row_holds(talos: RobotModel) -> None:
    problem = _lean_problem(talos)
    contacts, kin, jprime = problem
    qp = WrenchDistribution()
    rng = np.random.default_rng(11)
    limit = talos.effort_limit  # generous torque bounds: the contact rows decide
    for _ in range(20):
        desired = np.array([0, 0, talos.mass * 9.81, 0, 0, 0]) + rng.normal(0, [20, 20, 40, 5, 5, 2])
        sol = _solve(talos, qp, problem, desired, 10 * limit)
        assert sol.status is QpStatus.OPTIMAL
        assert np.max(_all_rows(contacts, kin, jprime, sol, np.zeros(talos.n_joints), 10 * limit)) <= 1e-6
        assert sol.max_violation <= 1e-6
        np.testing.assert_allclose(sol.com_wrench, desired, atol=0.05)


def test_torque_rows_bind_at_75_percent(talos: RobotModel) -> None:
    problem = _lean_problem(talos)
    contacts, kin, jprime = problem
    limit = 0.75 * talos.effort_limit
    desired = np.array([-300.0, 0, talos.mass * 9.81, 0, 0, 0])  # a hard push off the wall
    sol = _solve(talos, WrenchDistribution(), problem, desired, limit)
    assert sol.status is QpStatus.OPTIMAL
    tau = -jprime.T @ sol.vector
    assert np.max(np.abs(tau) / limit) == pytest.approx(1.0, abs=1e-6)  # some joint is at its bound
    assert np.max(_all_rows(contacts, kin, jprime, sol, np.zeros(talos.n_joints), limit)) <= 1e-6
    assert abs(sol.com_wrench[0]) < 300.0  # and so the push is less than asked


def _standing_wbc(robot: RobotModel):
    """A WBC on both feet, the standing configuration at rest, and a reference that holds it."""
    q = robot.standing_configuration()
    wbc = PassivityWbc(robot)
    for c in foot_contacts(robot, 0.8, FEET):
        wbc.add_contact(c)
    terms = robot.update(q, np.zeros(robot.nv))
    return wbc, q, terms, WbcReference.hold(terms.com, np.eye(3), q[7:])


def _relaxed_cost(x, hess, grad, jprime, tau0, limit, weight):
    """The relaxed QP's objective at wrenches x, with the optimal slacks for them."""
    excess = np.maximum(np.abs(tau0 - jprime.T @ x) - limit, 0.0)
    return 0.5 * x @ hess @ x + grad @ x + weight * excess @ excess


def test_relaxed_qp_exceeds_the_torque_bounds_least(talos: RobotModel) -> None:
    """Bounds no distribution meets: the relaxed solution keeps every contact row, and SciPy's SLSQP on the
    same problem (wrenches only, the slacks eliminated; its rows tightened by 0.01 so that its answer, which
    SLSQP lets overshoot a row by about 1e-3, is feasible) finds no lower cost."""
    from scipy.linalg import block_diag
    from scipy.optimize import minimize

    problem = _lean_problem(talos)
    contacts, kin, jprime = problem
    limit = 0.75 * talos.effort_limit
    tau0 = np.zeros(talos.n_joints)
    tau0[-14:] = 1.2 * limit[-14:] * np.sign(np.sin(np.arange(14)))  # arm feedforward beyond its bounds
    qp = WrenchDistribution()
    desired = np.array([-200.0, 0, talos.mass * 9.81, 0, 0, 0])
    sol = qp.solve(
        contacts, np.vstack([k.adjoint for k in kin]), [k.rotation for k in kin], jprime, desired, tau0, limit, 0.0
    )
    assert sol.status is QpStatus.RELAXED
    contact_rows = _all_rows(contacts, kin, jprime, sol, tau0, limit)[: -talos.n_joints]
    assert np.max(contact_rows) <= 1e-6
    g = np.hstack([k.adjoint.T for k in kin])
    w = np.concatenate([qp.config.force_weight, qp.config.moment_weight])
    hess = 2.0 * g.T @ (w[:, None] * g) + 2.0 * qp.config.regularization * np.eye(g.shape[1])
    grad = -2.0 * g.T @ (w * desired)
    a = block_diag(*[c.rows(k.rotation, 0.0)[0] for c, k in zip(contacts, kin, strict=True)])
    b = np.concatenate([c.rows(k.rotation, 0.0)[1] for c, k in zip(contacts, kin, strict=True)])
    args = (hess, grad, jprime, tau0, limit, qp.config.slack_weight)
    start = np.zeros(g.shape[1])
    start[[2, 8]] = 0.5 * talos.mass * 9.81  # both feet's normal forces: inside every contact row
    other = minimize(
        _relaxed_cost,
        start,
        args=args,
        constraints={"type": "ineq", "fun": lambda x: b - 0.01 - a @ x},
        method="SLSQP",
        options={"maxiter": 500, "ftol": 1e-10},
    )
    ours = _relaxed_cost(sol.vector, *args)
    assert ours <= _relaxed_cost(other.x, *args) + 1e-6 * abs(ours)


def test_infeasible_limits_fall_back_without_nan(talos: RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the relaxed QP fails too (forced here), the last optimal wrenches, then damping only."""
    monkeypatch.setattr(WrenchDistribution, "_relaxed", lambda *args: None)
    wbc, q, terms, reference = _standing_wbc(talos)
    first = wbc.command(terms, reference, 0.0)
    assert first.qp.status is QpStatus.OPTIMAL
    # Torque bounds of 1 mN m cannot carry 90 kg: no distribution satisfies (22).
    wbc.tau_limit = np.full(talos.n_joints, 1e-3)
    v = np.zeros(talos.nv)
    v[6:] = 0.1
    second = wbc.command(talos.update(q, v), reference, 0.001)
    assert second.qp.status is QpStatus.FALLBACK_LAST
    assert np.all(np.isfinite(second.tau)) and np.all(np.abs(second.tau) <= 1e-3 + 1e-12)
    assert wbc.qp.fallbacks == 1
    fresh = _standing_wbc(talos)[0]
    fresh.tau_limit = np.full(talos.n_joints, 1e-3)
    third = fresh.command(talos.update(q, v), reference, 0.0)
    assert third.qp.status is QpStatus.FALLBACK_ZERO
    np.testing.assert_allclose(third.tau, np.clip(-fresh.df * v[6:], -1e-3, 1e-3))


def test_rotational_spring_is_zero_at_the_reference_and_restores() -> None:
    stiffness = np.array([300.0, 200.0, 100.0])
    ref = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    np.testing.assert_allclose(rotational_spring(ref, ref, stiffness), 0.0, atol=1e-12)
    rng = np.random.default_rng(12)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        small = ref @ pin.exp3(1e-4 * axis)
        tau = rotational_spring(small, ref, stiffness)
        expected = ref @ (stiffness * 1e-4 * axis)  # R Sigma theta a, up to O(theta^2)
        assert np.linalg.norm(tau - expected) <= 1e-3 * np.linalg.norm(expected)
        large = ref @ pin.exp3(1.2 * axis)
        # The spring wrench w_imp points along the error, so -w_imp turns the base back: power < 0.
        error_rate = ref @ axis
        assert -rotational_spring(large, ref, stiffness) @ error_rate < 0.0


def test_the_compiled_rotational_spring_equals_the_quaternion_formula() -> None:
    """The compiled spring against 2 R E^T Sigma eps built from Pinocchio's quaternion of R_cmd^T R, for errors
    on both sides of 120 degrees (the trace formula's branch and the largest diagonal entry's)."""
    stiffness = np.array([300.0, 200.0, 100.0])
    rng = np.random.default_rng(14)
    for angle in (0.01, 0.5, 1.5, 2.0, 2.2, 3.0):
        for _ in range(5):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            ref = pin.exp3(rng.normal(size=3))
            rotation = ref @ pin.exp3(angle * axis)
            quat = pin.Quaternion(ref.T @ rotation)
            sign = 1.0 if quat.w >= 0.0 else -1.0
            eta, eps = sign * quat.w, sign * np.array([quat.x, quat.y, quat.z])
            e = eta * np.eye(3) - pin.skew(eps)
            expected = rotation @ (2.0 * e.T @ (stiffness * eps))
            np.testing.assert_allclose(rotational_spring(rotation, ref, stiffness), expected, atol=1e-12)


def test_feedforward_rows_in_com_coordinates(talos: RobotModel) -> None:
    """T_c^{-T} RNEA(q, nu, nudot): its angular rows are the rate of change of the centroidal angular momentum,
    and gravity has no component on the joint rows (the two facts the WBC's feedforward relies on)."""
    rng = np.random.default_rng(13)
    model = talos.model
    for _ in range(5):
        q = pin.randomConfiguration(
            model, np.r_[-np.ones(7), talos.position_lower], np.r_[np.ones(7), talos.position_upper]
        )
        q[3:7] /= np.linalg.norm(q[3:7])
        nu, nudot = rng.normal(size=talos.nv), rng.normal(size=talos.nv)
        terms = talos.update(q, nu)
        mapped = terms.from_centroidal.T @ pin.rnea(model, model.createData(), q, nu, nudot)
        data = model.createData()
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, q, nu, nudot)
        np.testing.assert_allclose(mapped[3:6], dh.angular, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(mapped[:3], dh.linear + talos.mass * np.array([0, 0, 9.81]), atol=1e-8)
        gravity = pin.computeGeneralizedGravity(model, model.createData(), q)
        np.testing.assert_allclose((terms.from_centroidal.T @ gravity)[6:], 0.0, atol=1e-9)


def test_closed_form_3x3_solve_matches_numpy() -> None:
    rng = np.random.default_rng(14)
    for _ in range(50):
        jac = rng.normal(size=(3, 7))
        a, b = jac @ jac.T, rng.normal(size=3)
        x = solve_sym3(a, b, 1e-8)
        np.testing.assert_allclose(x, np.linalg.solve(a + 1e-8 * np.eye(3), b), rtol=1e-9)


def test_a_released_contact_leaves_the_qp_and_can_come_back(talos: RobotModel) -> None:
    wbc, q, terms, reference = _standing_wbc(talos)
    before = wbc.command(terms, reference, 0.0)
    load = before.qp.wrenches["left_foot"][2]
    wbc.release("left_foot", 0.0, duration=0.1)
    during = wbc.command(terms, reference, 0.05)
    assert during.releasing == ("left_foot",)
    assert during.qp.wrenches["left_foot"][2] <= 0.5 * load + 1e-6  # the ramp caps the normal force
    leg = wbc._chains["left_foot"]
    assert not set(leg) & set(during.free_joints)
    after = wbc.command(terms, reference, 0.1)
    assert after.active_contacts == ("right_foot",)
    assert set(leg) <= set(after.free_joints)  # the swing leg is under joint impedance
    wbc.add_contact(foot_contacts(talos, 0.8, FEET)[0])
    again = wbc.command(terms, reference, 0.2)
    assert set(again.active_contacts) == {"left_foot", "right_foot"} and again.qp.status is QpStatus.OPTIMAL

"""The CAM reference law (19)-(21) and the whole-body motion optimizer (8)-(10)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from upright.control.balance import foot_contacts
from upright.control.cam import CamConfig, CamOptimizer, CamReference, CamReferenceConfig
from upright.control.wbc import PassivityWbc
from upright.model import RobotModel

CFG = CamReferenceConfig(x_cor=0.1, x_off=0.025, x_th=0.0625)


def test_reference_visits_its_three_regimes_in_order_and_decays() -> None:
    ref = CamReference(CFG)
    dt, weight = 1e-3, 900.0
    cam_l, tau = ref.update(False, 0.2, weight, dt)
    assert ref.regime == "push" and not cam_l.any() and not tau.any()  # (19)
    regimes, taus, ls = [], [], []
    for k in range(3000):
        t = k * dt
        xi = 0.15 * np.exp(-3.0 * t)  # the DCM comes back inside the support polygon
        cam_l, tau = ref.update(True, xi, weight, dt)
        regimes.append(ref.regime)
        taus.append(tau[1])
        ls.append(cam_l[1])
        if ref.regime == "outside":
            assert tau[1] == pytest.approx((xi - 0.075) * weight)  # (20)
        if ref.regime == "margin":
            assert tau[1] == 0.0
    order = [r for i, r in enumerate(regimes) if i == 0 or regimes[i - 1] != r]
    assert order == ["outside", "margin", "inside"]
    assert max(ls) > 0.1  # CAM was built up while the DCM was outside
    assert abs(ls[-1]) < 1e-3 * max(ls) and abs(taus[-1]) < 1e-2  # and (21) cancelled it
    # On the other side (chair), (20) is continuous at the boundary and pushes the other way.
    back = CamReference(CFG)
    _, tau_edge = back.update(True, -0.0751, weight, dt)
    assert -0.2 < tau_edge[1] < 0.0


@pytest.fixture(scope="module")
def standing(talos: RobotModel):
    q = talos.standing_configuration()
    rng = np.random.default_rng(3)
    v = rng.normal(0.0, 0.2, talos.nv)
    terms = talos.update(q, v)
    wbc = PassivityWbc(talos)
    for c in foot_contacts(talos, 0.8):
        wbc.add_contact(c)
    active = ("left_foot", "right_foot")
    return q, terms, wbc.free_joints(active), list(active)


def _arms(talos: RobotModel) -> np.ndarray:
    return np.array([talos.joint_index(j) for j in talos.spec.joint_groups["arms"]])


def test_abar_maps_task_velocities_to_the_cam(talos: RobotModel, standing) -> None:
    """Abar of (8), applied to the task velocity of a motion that keeps the feet still, gives that motion's CAM."""
    q, terms, free, active = standing
    opt = CamOptimizer(np.eye(3), q[7:], _arms(talos), talos.position_lower, talos.position_upper)
    abar = opt.abar(terms, active, free)
    rng = np.random.default_rng(4)
    task = rng.normal(size=6 + len(free))
    # The joint motion that realizes it: contact chains by the contacts, free joints as given.
    kin = [terms.contacts[c] for c in active]
    legs = np.setdiff1d(np.arange(talos.n_joints), free)
    qdot = np.zeros(talos.n_joints)
    qdot[free] = task[6:]
    jl = np.vstack([k.joint_jacobian for k in kin])
    rhs = -np.concatenate([k.adjoint @ task[:6] for k in kin]) - jl[:, free] @ task[6:]
    qdot[legs] = np.linalg.solve(jl[:, legs], rhs)
    x_dot = np.concatenate([task[:6], qdot])
    for k in kin:
        np.testing.assert_allclose(k.adjoint @ x_dot[:6] + k.joint_jacobian @ qdot, 0.0, atol=1e-9)  # feet still
    np.testing.assert_allclose(abar @ task, terms.cam_matrix @ x_dot, atol=1e-9)


def test_optimizer_meets_eq9_and_keeps_the_posture_when_asked_nothing(talos: RobotModel, standing) -> None:
    q, terms, free, active = standing
    arms = _arms(talos)
    rot = pin.Quaternion(q[3:7]).matrix()
    n = talos.n_joints
    rng = np.random.default_rng(5)
    joint_vel = np.zeros(n)
    joint_vel[free] = rng.normal(0.0, 0.3, len(free))
    joint_vel[arms] = 0.0  # the adjusted arms have no planned motion
    com_vel = np.array([-0.3, 0.05, 0.1])
    # (9) with a CAM to induce: met to solver tolerance.
    opt = CamOptimizer(rot, q[7:], arms, talos.position_lower, talos.position_upper)
    l_ref = np.array([0.2, -1.0, 0.1])
    sol = opt.solve(terms, active, free, arms, l_ref, com_vel, rot, np.zeros(3), q[7:], joint_vel, 1e-3)
    assert not sol.relaxed and sol.equality_residual < 1e-9
    # l_ref equal to the CAM the unchanged DoFs induce: the adjusted DoFs stay still, the posture is unchanged.
    abar = opt.abar(terms, active, free)
    unchanged = [i for i in range(abar.shape[1]) if i not in [3, 4, 5, *(6 + list(free).index(j) for j in arms)]]
    task_ref = np.concatenate([com_vel, np.zeros(3), joint_vel[free]])
    l_u = abar[:, unchanged] @ task_ref[unchanged]
    still = CamOptimizer(rot, q[7:], arms, talos.position_lower, talos.position_upper)
    sol = still.solve(terms, active, free, arms, l_u, com_vel, rot, np.zeros(3), q[7:], joint_vel, 1e-3)
    np.testing.assert_allclose(sol.base_angular_velocity, 0.0, atol=1e-9)
    np.testing.assert_allclose(sol.arm_velocities, 0.0, atol=1e-9)
    np.testing.assert_allclose(sol.base_rotation, rot, atol=1e-12)
    np.testing.assert_allclose(sol.arm_positions, q[7:][arms], atol=1e-12)


def test_an_adopted_waist_is_where_the_next_solve_starts(talos: RobotModel, standing) -> None:
    """adopt_waist replaces the optimizer's waist state (x_a^opt): the next step integrates its rate from the
    adopted orientation, not from the one it had integrated itself (StandUp adopts the measured base while (3)
    leaves the base free on a seat)."""
    q, terms, free, active = standing
    arms = _arms(talos)
    rot = pin.Quaternion(q[3:7]).matrix()
    opt = CamOptimizer(rot, q[7:], arms, talos.position_lower, talos.position_upper)
    pitched = pin.exp3(np.array([0.0, 0.4, 0.0])) @ rot
    opt.adopt_waist(pitched)
    dt = 1e-3
    zeros = np.zeros(talos.n_joints)
    sol = opt.solve(terms, active, free, arms[:0], np.zeros(3), np.zeros(3), rot, np.zeros(3), q[7:], zeros, dt)
    np.testing.assert_allclose(sol.base_rotation, pin.exp3(sol.base_angular_velocity * dt) @ pitched, atol=1e-12)
    assert np.linalg.norm(pin.log3(sol.base_rotation.T @ pitched)) < 0.01  # one step from the adopted waist


def test_a_weighted_eq9_trades_the_cam_against_the_posture(talos: RobotModel, standing) -> None:
    """With ``weight`` w, (9) is a cost beside (10): the step solves (I + w Abar_a' Abar_a) x = x^d + w
    Abar_a' (l_ref - Abar_u xdot_u) (no rate limit active), gives the posture law alone at w = 0, and its CAM
    error shrinks toward the equality's as w grows."""
    q, terms, free, active = standing
    arms = _arms(talos)
    rot = pin.Quaternion(q[3:7]).matrix()
    rot_ref = pin.exp3(np.array([0.0, -0.05, 0.0])) @ rot  # the waist 3 degrees off its reference
    com_vel = np.array([-0.3, 0.0, 0.1])
    zeros = np.zeros(talos.n_joints)
    l_ref = np.array([0.0, 1.5, 0.0])
    joint_ref = q[7:].copy()
    joint_ref[arms] += 0.05  # the arms off their reference too

    def step(
        weight: float,
        rising_weight: float | None = None,
        rising: bool = False,
        inside_weight: float | None = None,
        acting: bool = True,
    ):
        config = CamConfig(weight=weight, rising_weight=rising_weight, inside_weight=inside_weight)
        opt = CamOptimizer(rot, q[7:], arms, talos.position_lower, talos.position_upper, config)
        return opt.solve(
            terms, active, free, arms, l_ref, com_vel, rot_ref, np.zeros(3), joint_ref, zeros, 1e-3, rising=rising,
            acting=acting,
        )  # fmt: skip

    cfg = CamConfig()
    desired = np.concatenate(
        [cfg.waist_gain * (rot @ pin.log3(rot.T @ rot_ref)), cfg.arm_gain * 0.05 * np.ones(len(arms))]
    )
    posture = step(0.0)
    np.testing.assert_allclose(
        np.concatenate([posture.base_angular_velocity, posture.arm_velocities]), desired, atol=1e-9
    )
    abar = CamOptimizer(rot, q[7:], arms, talos.position_lower, talos.position_upper).abar(terms, active, free)
    cols = [3, 4, 5, *(6 + list(free).index(j) for j in arms)]
    unchanged = [i for i in range(abar.shape[1]) if i not in cols]
    task_ref = np.concatenate([com_vel, np.zeros(3), zeros[free]])
    a_a, target = abar[:, cols], l_ref - abar[:, unchanged] @ task_ref[unchanged]
    w = 0.1
    closed = np.linalg.solve(np.eye(len(cols)) + w * a_a.T @ a_a, desired + w * a_a.T @ target)
    assert np.abs(closed).max() < 3.0  # no rate limit active: the closed form is the QP's solution
    mid = step(w)
    np.testing.assert_allclose(np.concatenate([mid.base_angular_velocity, mid.arm_velocities]), closed, atol=1e-7)
    residuals = [step(weight).equality_residual for weight in (0.0, 0.01, 0.1, 1.0, 100.0)]
    assert all(a > b for a, b in zip(residuals, residuals[1:], strict=False))
    assert residuals[-1] < 0.01 * residuals[0] and step(-1.0).equality_residual < 1e-9
    # rising_weight replaces a weighted (9)'s weight from the switch on, and only then; the equality stays
    rise = step(0.0, rising_weight=w, rising=True)
    np.testing.assert_allclose(np.concatenate([rise.base_angular_velocity, rise.arm_velocities]), closed, atol=1e-7)
    push = step(0.0, rising_weight=w)
    np.testing.assert_allclose(np.concatenate([push.base_angular_velocity, push.arm_velocities]), desired, atol=1e-9)
    assert step(-1.0, rising_weight=w, rising=True).equality_residual < 1e-9
    # inside_weight replaces it from the switch on where (20) does not act, and only there
    inside = step(w, rising=True, inside_weight=0.0, acting=False)
    np.testing.assert_allclose(
        np.concatenate([inside.base_angular_velocity, inside.arm_velocities]), desired, atol=1e-9
    )
    for acting, rising in ((True, True), (False, False)):
        kept = step(w, rising=rising, inside_weight=0.0, acting=acting)
        np.testing.assert_allclose(np.concatenate([kept.base_angular_velocity, kept.arm_velocities]), closed, atol=1e-7)
    assert step(-1.0, rising=True, inside_weight=0.0, acting=False).equality_residual < 1e-9


def test_box_qp_equals_daqp_inside_and_at_the_limits() -> None:
    """The box QP's shortcut (the unconstrained minimizer when it is within the limits) against DAQP on random
    problems whose minimizer lies inside, and beyond, the limits."""
    import daqp

    from upright.control.cam import box_qp

    rng = np.random.default_rng(21)
    inside = beyond = 0
    for _ in range(200):
        k = int(rng.integers(3, 8))
        m = rng.normal(size=(k, k))
        hess = np.eye(k) + 0.1 * m @ m.T
        grad = rng.normal(size=k)
        limit = np.full(k, rng.uniform(0.2, 2.0))
        x = box_qp(hess, grad, limit, np.zeros(k))
        reference, _, flag, _ = daqp.solve(hess, grad, np.zeros((0, k)), limit, -limit)
        assert flag == 1
        np.testing.assert_allclose(x, reference, atol=1e-9)
        free = np.linalg.solve(hess, -grad)
        inside += bool(np.all(np.abs(free) <= limit))
        beyond += bool(np.any(np.abs(free) > limit))
    assert inside > 20 and beyond > 20  # both paths taken

"""The whole body's sagittal dynamics linearized at standing (linear_body.py): the model against Pinocchio's
nonlinear dynamics with the soles held, and the linear program's recovery against every one of its rows."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from upright.capture import PEAK_SLACK, CaptureError, push_point
from upright.linear_body import BodyRecovery, LinearBody, least_base_tilt, linear_body, shove_rate, state_coordinates
from upright.model import RobotModel
from upright.physics import GRAVITY


@pytest.fixture(scope="module")
def body(talos: RobotModel) -> LinearBody:
    return linear_body(talos, 0.01)


def _held_soles_motion(talos: RobotModel, body: LinearBody, rate: np.ndarray, torque: np.ndarray, horizon: float):
    """phi after ``horizon`` s of Pinocchio's nonlinear dynamics (RK4, 0.5 ms) of Talos with every joint but
    the model's locked at its standing angle, both soles held (the KKT system of M a + h = S^T tau + J^T f, J a
    = -J' v), from standing with the velocity V ``rate`` under the torques tau_0 + ``torque`` on the model's
    joints; and the part of the displacement outside V."""
    model, q0 = talos.model, talos.standing_configuration()
    lock = [j for j in range(2, model.njoints) if model.names[j] not in body.joints]
    red = pin.buildReducedModel(model, lock, q0)
    data = red.createData()
    q = np.empty(red.nq)
    q[:7] = q0[:7]
    full = {model.names[j]: j for j in range(1, model.njoints)}
    cols = []
    for j in range(2, red.njoints):
        jf = full[red.names[j]]
        q[red.joints[j].idx_q] = q0[model.joints[jf].idx_q]
        cols.append(model.joints[jf].idx_v)
    v_red = np.vstack([body.velocity[:6], body.velocity[cols]])  # V in the reduced coordinates
    assert np.abs(body.velocity).sum() - np.abs(v_red).sum() < 1e-3  # V moves no locked joint
    order = [red.joints[red.getJointId(name)].idx_v - 6 for name in body.joints]
    tau = np.zeros(red.nv - 6)
    tau[order] = body.standing_torque + torque
    select = np.hstack([np.zeros((red.nv - 6, 6)), np.eye(red.nv - 6)])
    soles = [red.getFrameId(s.name) for s in talos.spec.soles]

    def acceleration(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(red, data, q)
        pin.forwardKinematics(red, data, q, v, np.zeros(red.nv))
        pin.updateFramePlacements(red, data)
        m = pin.crba(red, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        jac = np.vstack([pin.getFrameJacobian(red, data, f, pin.LOCAL_WORLD_ALIGNED) for f in soles])
        drift = np.concatenate(
            [pin.getFrameClassicalAcceleration(red, data, f, pin.LOCAL_WORLD_ALIGNED).vector for f in soles]
        )
        kkt = np.block([[m, jac.T], [jac, np.zeros((len(jac), len(jac)))]])
        rhs = np.r_[select.T @ tau - pin.rnea(red, data, q, v, np.zeros(red.nv)), -drift]
        return np.linalg.lstsq(kkt, rhs, rcond=None)[0][: red.nv]

    start, dt = q.copy(), 5e-4
    v = v_red @ rate
    for _ in range(int(round(horizon / dt))):
        k1q, k1v = v, acceleration(q, v)
        k2q, k2v = v + dt / 2 * k1v, acceleration(pin.integrate(red, q, dt / 2 * k1q), v + dt / 2 * k1v)
        k3q, k3v = v + dt / 2 * k2v, acceleration(pin.integrate(red, q, dt / 2 * k2q), v + dt / 2 * k2v)
        k4q, k4v = v + dt * k3v, acceleration(pin.integrate(red, q, dt * k3q), v + dt * k3v)
        q = pin.integrate(red, q, dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q))
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    displacement = pin.difference(red, start, q)
    phi = np.linalg.lstsq(v_red, displacement, rcond=None)[0]
    return phi, np.linalg.norm(v_red @ phi - displacement)


def test_the_linear_model_is_pinocchio_s_dynamics_to_first_order(talos: RobotModel, body: LinearBody) -> None:
    """M_r phi'' + K phi = B (tau - tau_0) integrated against the nonlinear dynamics with the soles held, for
    0.1 s from a small motion of every kind under small torques: the two agree to within 1.5 % of the largest
    displacement, and at four times the motion and torques to within 6 % (the error is of second order); the
    nonlinear motion stays in V (the model's joints' symmetric sagittal motions span it)."""
    assert body.motions == ("com_x", "com_z", "base", "waist", "arms")
    rate = np.array([0.02, 0.0, 0.05, 0.1, -0.1])
    torque = np.array([5.0, -8.0, 3.0, 5.0, -8.0, 3.0, 4.0, 1.0, 1.0])
    errors = []
    for scale in (0.25, 1.0):
        phi, outside = _held_soles_motion(talos, body, scale * rate, scale * torque, 0.1)

        drive = body.actuation @ (scale * torque)

        def rhs(t: float, y: np.ndarray, drive: np.ndarray = drive) -> np.ndarray:
            return np.r_[y[5:], np.linalg.solve(body.mass_matrix, drive - body.stiffness @ y[:5])]

        linear = solve_ivp(rhs, (0.0, 0.1), np.r_[np.zeros(5), scale * rate], rtol=1e-10, atol=1e-12).y[:5, -1]
        errors.append(np.abs(phi - linear).max() / np.abs(linear).max())
        assert outside < 0.02 * np.abs(linear).max()
    assert errors[0] < 0.015 and errors[1] < 0.06 and errors[1] > 2.5 * errors[0]


def test_the_standing_torques_hold_talos_and_the_shove_s_momentum_is_the_impulse_s(
    talos: RobotModel, body: LinearBody
) -> None:
    """tau_0 with some sole wrenches is Pinocchio's gravity at standing (the model's ``K phi`` is zero there);
    the shove's start carries the impulse's linear momentum along x (m c'_x = I) and its angular momentum
    about the CoM ((p_z - c_z) I) within the projection's error."""
    model, data = talos.model, talos.model.createData()
    q0 = talos.standing_configuration()
    impulse = 30.0
    rate = shove_rate(body, talos, impulse)
    assert body.mass * rate[body.index("com_x")] == pytest.approx(impulse, rel=0.03)
    lever = push_point(talos)[2] - talos.com(q0)[2]
    assert float(body.momentum @ rate) == pytest.approx(impulse * lever, rel=0.03)
    pin.computeJointJacobians(model, data, q0)
    soles = np.vstack(
        [pin.getFrameJacobian(model, data, model.getFrameId(s.name), pin.LOCAL_WORLD_ALIGNED) for s in talos.spec.soles]
    )
    assert np.abs(soles @ body.velocity).max() < 1e-9  # the motions hold the soles


def _assert_meets_every_row(body: LinearBody, rec: BodyRecovery, dt: float) -> None:
    """Its steps integrate its accelerations, its dynamics hold, every torque and joint angle lies within its
    bound, its CoP within the usable range and its force within the friction cone, the CoM's height is held,
    it ends at rest upright, and its peak base pitch (sampled at the steps and half-way) is the one reported."""
    assert rec.feasible and 0.0 < rec.peak_angle < math.radians(45.0)
    phi, rate, acc, tau = rec.phi, rec.rate, rec.acceleration, rec.torque
    np.testing.assert_allclose(phi[1:], phi[:-1] + dt * rate[:-1] + dt**2 / 2 * acc[:-1], atol=1e-9)
    np.testing.assert_allclose(rate[1:], rate[:-1] + dt * acc[:-1], atol=1e-9)
    dynamics = acc @ body.mass_matrix.T + phi @ body.stiffness.T - (tau - body.standing_torque) @ body.actuation.T
    assert np.abs(dynamics).max() < 1e-6
    assert np.all(np.abs(tau) <= body.torque_limit + 1e-6)
    angles = phi @ body.actuation
    assert np.all(angles >= body.angle_room[:, 0] - 1e-9) and np.all(angles <= body.angle_room[:, 1] + 1e-9)
    cx, cz = body.index("com_x"), body.index("com_z")
    weight = body.mass * GRAVITY
    cop = (weight * phi[:, cx] - body.height * body.mass * acc[:, cx] - acc @ body.momentum) / weight
    lo, hi = body.cop_range
    assert np.all((cop >= lo - 1e-9) & (cop <= hi + 1e-9))
    assert np.abs(body.mass * acc[:, cx]).max() <= body.friction * weight + 1e-6
    assert np.abs(phi[:, cz]).max() == 0.0 and np.abs(acc[:, cz]).max() == 0.0
    assert np.abs(rate[-1]).max() < 1e-9 and np.abs(phi[-1, 2:]).max() < 1e-9
    base = body.index("base")
    half = phi[:-1, base] + dt / 2 * rate[:-1, base] + dt**2 / 8 * acc[:-1, base]
    sampled = max(np.abs(phi[:, base]).max(), np.abs(half).max())
    assert rec.peak_angle - 1e-6 <= sampled <= rec.peak_angle + PEAK_SLACK + 1e-6  # HiGHS's tolerances


def test_the_recovery_meets_every_row_of_the_program(talos: RobotModel, body: LinearBody) -> None:
    """The recovery from a 25 N s shove forward on the torso, from standing."""
    dt = 0.01
    rec = least_base_tilt(body, shove_rate(body, talos, 25.0), dt=dt)
    _assert_meets_every_row(body, rec, dt)
    assert np.abs(rec.phi[0]).max() == 0.0


def test_a_recovery_from_a_state_starts_there_and_meets_every_row(talos: RobotModel, body: LinearBody) -> None:
    """From a state off standing (the CoM 1 cm ahead, the base pitched 2 deg forward, the waist 1 deg back)
    and a 20 N s shove's rates: the recovery starts at that state (the CoM's height held) and keeps every
    row; it needs more tilt than from standing, and from standing's zeros it is the shove's own."""
    dt = 0.01
    rate = shove_rate(body, talos, 20.0)
    start = np.zeros(len(body.motions))
    start[body.index("com_x")], start[body.index("base")], start[body.index("waist")] = 0.01, 0.035, -0.0175
    start[body.index("com_z")] = 0.02  # held at standing's whatever it reads
    rec = least_base_tilt(body, rate, start_phi=start, dt=dt)
    _assert_meets_every_row(body, rec, dt)
    cz = body.index("com_z")
    keep = np.arange(len(body.motions)) != cz
    np.testing.assert_allclose(rec.phi[0, keep], start[keep], atol=1e-9)
    np.testing.assert_allclose(rec.rate[0, keep], rate[keep], atol=1e-9)
    standing = least_base_tilt(body, rate, dt=dt)
    assert rec.peak_angle > standing.peak_angle + math.radians(1.0)
    same = least_base_tilt(body, rate, start_phi=np.zeros(len(body.motions)), dt=dt)
    assert same.peak_angle == pytest.approx(standing.peak_angle, abs=1e-9)


def test_with_velocity_limits_every_joint_s_rate_stays_within_its_limit(talos: RobotModel, body: LinearBody) -> None:
    """The 25 N s forward shove's recovery without velocity limits turns some joint past its URDF limit; with
    them (`linear_body(velocity_limits=True)`) every joint stays within its limit, every other row still holds,
    and it needs at least the tilt without."""
    dt = 0.01
    limited_body = linear_body(talos, 0.01, velocity_limits=True)
    urdf = np.asarray(talos.model.velocityLimit[6:], float)[[talos.joint_names.index(j) for j in body.joints]]
    np.testing.assert_allclose(limited_body.velocity_limit, urdf)
    assert np.all(np.isinf(body.velocity_limit))
    rate = shove_rate(body, talos, 25.0)
    free = least_base_tilt(body, rate, dt=dt)
    assert (np.abs(free.rate @ body.actuation) / urdf).max() > 1.0
    limited = least_base_tilt(limited_body, rate, dt=dt)
    _assert_meets_every_row(limited_body, limited, dt)
    assert np.all(np.abs(limited.rate @ limited_body.actuation) <= urdf + 1e-6)
    assert limited.peak_angle >= free.peak_angle - 1e-6


def test_a_state_s_coordinates_are_the_motions_own(talos: RobotModel, body: LinearBody) -> None:
    """A state made along the motions, q = q_0 + V phi (`pin.integrate`) and v = V phi', reads back phi (the CoM
    from the feet centre: standing's own offset added) to second order in phi, and phi' exactly up to that
    order; the angular momentum the model gives it is Pinocchio's of the state."""
    model, data = talos.model, talos.model.createData()
    q0 = talos.standing_configuration()
    offset = np.zeros(len(body.motions))
    offset[body.index("com_x")] = state_coordinates(body, talos, q0, np.zeros(model.nv))[0][body.index("com_x")]
    phi = np.array([0.01, 0.005, -0.05, 0.03, -0.04])
    rate = np.array([-0.3, 0.02, -1.3, 0.5, 0.4])
    errors = []
    for scale in (1.0, 0.5):
        q = pin.integrate(model, q0, body.velocity @ (scale * phi))
        read, read_rate = state_coordinates(body, talos, q, body.velocity @ rate)
        errors.append(np.abs(read - offset - scale * phi).max())
        np.testing.assert_allclose(read_rate, rate, atol=0.05 * scale)
    assert errors[0] < 2e-3 and errors[1] < 0.35 * errors[0]  # second order: a quarter at half the step
    pin.computeCentroidalMomentum(model, data, q0, body.velocity @ rate)
    assert float(body.momentum @ rate) == pytest.approx(float(data.hg.angular[1]), rel=1e-9)


def test_a_harder_shove_needs_more_tilt_and_a_bad_start_is_refused(talos: RobotModel, body: LinearBody) -> None:
    peaks = [least_base_tilt(body, shove_rate(body, talos, i)).peak_angle for i in (20.0, 25.0)]
    assert peaks[0] < peaks[1]
    with pytest.raises(CaptureError):
        least_base_tilt(body, np.zeros(3))

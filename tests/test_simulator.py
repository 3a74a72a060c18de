"""The simulator: state conventions, nothing but torques and declared pushes act, and a torque-controlled hold."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state
from upright.control.hold import HoldController
from upright.errors import SimulationError
from upright.model import RobotModel
from upright.run import simulate
from upright.sim.mjcf import PhysicsConfig
from upright.sim.scene import FloorScene, WallScene
from upright.sim.simulator import Push, SensorConfig, Simulator

G = 9.81


def test_state_round_trip_and_velocity_convention(robot: RobotModel) -> None:
    sim = Simulator(robot, FloorScene())
    rng = np.random.default_rng(8)
    for _ in range(5):
        q, v = random_state(robot, rng)
        q[2] += 3.0  # clear of the floor
        state = sim.reset(q, v)
        np.testing.assert_allclose(state.q, q, atol=1e-12)
        np.testing.assert_allclose(state.v, v, atol=1e-12)
        # The same motion seen by both engines: MuJoCo's CoM velocity equals Pinocchio's.
        terms = robot.update(q, v)
        mujoco.mj_subtreeVel(sim.model, sim.data)
        mj_com_vel = sim.data.subtree_linvel[0]
        np.testing.assert_allclose(mj_com_vel, terms.com_velocity, atol=1e-8)


def _momentum(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Total linear momentum (kg m/s) of the robot at (q, v)."""
    return robot.update(q, v).centroidal_momentum[:3]


@pytest.mark.parametrize(
    ("push_force", "timestep", "tolerance"),
    [(None, 1e-3, 1e-9), ((100.0, -40.0, 20.0), 1e-4, 0.05)],
)
def test_only_gravity_and_declared_pushes_change_the_momentum(
    talos: RobotModel, push_force: tuple[float, float, float] | None, timestep: float, tolerance: float
) -> None:
    """In free flight with zero torque, Delta p = (m g + F_push T_push) over T: no hidden force acts.

    Without a push the robot falls rigidly and the balance holds to rounding. A push sets the links moving,
    and MuJoCo's first-order integration of p(q, v) = A_g(q) v then drifts by O(dt): at 0.1 ms it stays under
    0.05 kg m/s, where a hidden force of 1 N would add 0.4 kg m/s.
    """
    pushes = () if push_force is None else (Push(force=push_force, start=0.05, duration=0.2, body="torso_2_link"),)
    sim = Simulator(talos, FloorScene(), physics=PhysicsConfig(timestep=timestep), pushes=pushes)
    q = talos.standing_configuration()
    q[2] += 5.0
    state = sim.reset(q)
    p0 = _momentum(talos, state.q, state.v)
    duration = 0.4
    for _ in range(int(round(duration / sim.control_dt))):
        state = sim.step(np.zeros(talos.n_joints))
    assert not sim.touching_bodies()
    expected = p0 + talos.mass * np.array([0.0, 0.0, -G]) * duration
    if push_force is not None:
        expected += np.array(push_force) * 0.2
    np.testing.assert_allclose(_momentum(talos, state.q, state.v), expected, atol=tolerance)


def test_zero_torque_collapses(talos: RobotModel) -> None:
    sim = Simulator(talos, FloorScene())
    q0 = talos.standing_configuration()
    sim.reset(q0)
    for _ in range(2000):
        state = sim.step(np.zeros(talos.n_joints))
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    assert talos.com(state.q)[2] < 0.5 * talos.com(q0)[2]
    assert sim.touching_bodies() - feet  # knees, torso or arms on the floor


@pytest.mark.slow
def test_hold_controller_keeps_talos_up_for_5_s(talos: RobotModel) -> None:
    sim = Simulator(talos, WallScene())
    q0 = talos.standing_configuration()
    sim.reset(q0)
    log = simulate(sim, talos, HoldController(talos, q0), 5.0)
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    assert log.touched == feet
    assert np.max(np.linalg.norm(log.com - log.com[0], axis=1)) < 0.01
    tilt = [np.degrees(np.arccos(pin.Quaternion(q[3:7]).matrix()[2, 2])) for q in log.q]
    assert max(tilt) < 2.0
    assert np.all(np.abs(log.tau) <= talos.effort_limit + 1e-9)
    # At rest the floor carries the weight, and nothing else does.
    total = sum(c.force for c in sim.contacts())
    np.testing.assert_allclose(total, [0.0, 0.0, talos.mass * G], atol=0.01 * talos.mass * G)


def test_measurements_are_delayed_and_noisy(talos: RobotModel) -> None:
    sensors = SensorConfig(joint_position_noise=0.01, joint_velocity_noise=0.1, delay_ticks=3)
    sim = Simulator(talos, FloorScene(), sensors=sensors, seed=4)
    q = talos.standing_configuration()
    q[2] += 2.0
    sim.reset(q)
    truth = [sim.state]
    for _ in range(40):
        sim.step(np.zeros(talos.n_joints))
        truth.append(sim.state)
    measured = sim.measure()
    assert measured.t == pytest.approx(truth[-4].t)
    err = measured.q[7:] - truth[-4].q[7:]
    assert 0.005 < np.std(err) < 0.02
    clean = Simulator(talos, FloorScene(), sensors=SensorConfig(delay_ticks=0))
    clean.reset(q)
    np.testing.assert_array_equal(clean.measure().q, clean.state.q)


def test_the_imu_reads_the_base_orientation_and_rate(talos: RobotModel) -> None:
    """The IMU on the base (read on demand): its quaternion is the base's, its gyro the base angular velocity in
    the base frame."""
    sim = Simulator(talos, FloorScene())
    q = talos.standing_configuration()
    v = np.zeros(talos.nv)
    v[3:6] = (0.1, -0.2, 0.3)
    sim.reset(q, v)
    imu = sim.imu()
    np.testing.assert_allclose(imu.quaternion, q[3:7], atol=1e-9)
    np.testing.assert_allclose(imu.gyro, v[3:6], atol=1e-9)


def test_bad_commands_raise(talos: RobotModel) -> None:
    sim = Simulator(talos, FloorScene())
    sim.reset(talos.standing_configuration())
    tau = np.zeros(talos.n_joints)
    tau[3] = np.nan
    with pytest.raises(SimulationError, match="NaN"):
        sim.step(tau)
    with pytest.raises(SimulationError, match="shape"):
        sim.step(np.zeros(3))
    with pytest.raises(SimulationError, match="push body"):
        Simulator(talos, FloorScene(), pushes=(Push((1.0, 0, 0), 0.0, 0.1, "no_such_link"),))
    with pytest.raises(SimulationError, match="multiple"):
        Simulator(talos, FloorScene(), control_dt=0.0015)


def test_the_deepest_penetration_is_how_far_the_soles_start_below_the_floor(robot: RobotModel) -> None:
    sim = Simulator(robot, FloorScene())
    q = robot.standing_configuration()
    sim.reset(q + 0.001 * np.eye(len(q))[2])
    assert sim.deepest_penetration() == (0.0, "")  # 1 mm above: nothing touches
    sim.reset(q - 0.012 * np.eye(len(q))[2])
    depth, body = sim.deepest_penetration()
    assert depth == pytest.approx(0.012, abs=5e-6)  # iCub's right toe 2 um lower than its left (URDF)
    assert body in {sim.body_of_contact(s.name) for s in robot.spec.soles}

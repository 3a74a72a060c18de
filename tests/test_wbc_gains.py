"""The scenario's [wbc] section: robot-independent frequencies and damping ratios that give each robot its gains."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from upright.control.wbc import PassivityWbc, WbcConfig, joint_impedance
from upright.model import RobotModel
from upright.scenarios import load_scenario
from upright.scenarios.config import ScenarioError
from upright.scenarios.run import run_scenario


def test_the_defaults_are_talos_s_tuned_gains(talos: RobotModel) -> None:
    k, d, kb, db = WbcConfig().impedance(talos.mass, talos.standing_inertia)
    np.testing.assert_allclose([k, d, kb, db], [1500.0, 300.0, 400.0, 40.0], rtol=1e-12)
    assert PassivityWbc(talos).impedance == (k, d, kb, db)


def test_a_lighter_robot_gets_the_same_frequencies(robot: RobotModel) -> None:
    """K_c = m w^2 and D_c = 2 zeta m w on each robot's mass (and the base's on its inertia): the CoM's
    closed-loop dynamics, a spring-damper on the mass, have the same frequency and damping on every robot."""
    config = WbcConfig()
    k, d, kb, db = PassivityWbc(robot, config).impedance
    assert math.sqrt(k / robot.mass) == pytest.approx(config.com_frequency, rel=1e-12)
    assert d / (2.0 * math.sqrt(k * robot.mass)) == pytest.approx(config.com_damping_ratio, rel=1e-12)
    assert math.sqrt(kb / robot.standing_inertia) == pytest.approx(config.base_frequency, rel=1e-12)
    assert db / (2.0 * math.sqrt(kb * robot.standing_inertia)) == pytest.approx(config.base_damping_ratio, rel=1e-12)


def test_the_standing_inertia_is_the_mean_composite_inertia(robot: RobotModel) -> None:
    """Against the sum over the links of each one's inertia about the whole robot's CoM (parallel axes)."""
    import pinocchio as pin

    q = robot.standing_configuration()
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    com = robot.com(q)
    total = np.zeros((3, 3))
    for j in range(1, robot.model.njoints):
        inertia, placement = robot.model.inertias[j], data.oMi[j]
        rot = placement.rotation
        c = placement.act(inertia.lever) - com
        total += rot @ inertia.inertia @ rot.T + inertia.mass * (c @ c * np.eye(3) - np.outer(c, c))
    assert robot.standing_inertia == pytest.approx(np.trace(total) / 3.0, rel=1e-9)


def test_a_changed_gain_changes_the_run(tmp_path: Path) -> None:
    short = ["run.duration=0.3"]
    base = run_scenario(load_scenario("wall", short), tmp_path / "a", video=False, plots=False).log
    softer = load_scenario("wall", [*short, "wbc.com_frequency=3.0"])
    changed = run_scenario(softer, tmp_path / "b", video=False, plots=False).log
    assert np.abs(changed["com_wrench_cmd"] - base["com_wrench_cmd"]).max() > 1.0  # N


def test_a_gain_out_of_range_names_its_key() -> None:
    with pytest.raises(ScenarioError, match=r"wbc.torque_limit_fraction must be in \(0, 1\], got 1.5"):
        load_scenario("wall", ["wbc.torque_limit_fraction=1.5"])


def test_a_joint_s_inertia_is_twice_the_kinetic_energy_of_its_unit_velocity(robot: RobotModel) -> None:
    """Against Pinocchio's kinetic energy of the bodies (forward kinematics and body velocities, not crba) of
    each joint moving alone at 1 rad/s, plus its rotor's, armature / 2 (added here: Pinocchio 3.x's kinetic
    energy leaves the armature of an unaligned revolute joint out, as iCub's are)."""
    import pinocchio as pin

    bodies = pin.Model(robot.model)
    bodies.armature[:] = 0.0
    q, data = robot.standing_configuration(), bodies.createData()
    for i in range(robot.n_joints):
        v = np.zeros(robot.nv)
        v[6 + i] = 1.0
        energy = pin.computeKineticEnergy(bodies, data, q, v) + 0.5 * robot.model.armature[6 + i]
        assert robot.joint_inertia[i] == pytest.approx(2.0 * energy, rel=1e-9)


def test_the_joint_impedance_is_bounded_on_each_joint_s_inertia(robot: RobotModel) -> None:
    """Every joint within the bounds (frequency, damping ratio) and, where a bound binds, at it."""
    config = WbcConfig()
    kf, df = joint_impedance(config, robot.effort_limit, robot.joint_inertia)
    inertia, effort = robot.joint_inertia, robot.effort_limit
    frequency, ratio = np.sqrt(kf / inertia), df / (2.0 * np.sqrt(kf * inertia))
    assert frequency.max() <= config.joint_max_frequency * (1 + 1e-12)
    assert ratio.max() <= config.joint_max_damping_ratio * (1 + 1e-12)
    stiff = config.joint_stiffness_per_effort * effort > inertia * config.joint_max_frequency**2
    np.testing.assert_allclose(frequency[stiff], config.joint_max_frequency, rtol=1e-12)
    np.testing.assert_allclose(kf[~stiff], config.joint_stiffness_per_effort * effort[~stiff], rtol=1e-12)


def test_talos_s_free_joints_keep_their_effort_scaled_gains(talos: RobotModel) -> None:
    """The waist and arms (the joints that are ever free on Talos) lie below both bounds; unbounded, every
    joint has its effort-scaled gains."""
    names = [talos.model.names[j] for j in range(2, talos.model.njoints)]
    upper = np.array([not name.startswith("leg_") for name in names])
    config = WbcConfig()
    kf, df = joint_impedance(config, talos.effort_limit, talos.joint_inertia)
    np.testing.assert_allclose(kf[upper], config.joint_stiffness_per_effort * talos.effort_limit[upper], rtol=1e-12)
    np.testing.assert_allclose(df[upper], config.joint_damping_per_effort * talos.effort_limit[upper], rtol=1e-12)
    unbounded = WbcConfig(joint_max_frequency=math.inf, joint_max_damping_ratio=math.inf)
    kf, df = joint_impedance(unbounded, talos.effort_limit, talos.joint_inertia)
    np.testing.assert_allclose(kf, config.joint_stiffness_per_effort * talos.effort_limit, rtol=1e-12)
    np.testing.assert_allclose(df, config.joint_damping_per_effort * talos.effort_limit, rtol=1e-12)


def test_g1_stands_up_under_8_ms_of_delay(tmp_path: Path) -> None:
    """With the effort-scaled gains alone (both bounds lifted: ``wbc.joint_max_frequency=1e9``,
    ``wbc.joint_max_damping_ratio=1e9``), G1's wrist roll's damper is
    unstable under this delay (D tau / I = 2.9 > pi/2): the arms shake and the robot falls at 2.9 s."""
    scenario = load_scenario("g1-wall", ["sensors.delay_ticks=8"])
    metrics = run_scenario(scenario, tmp_path, video=False, plots=False).metrics
    assert metrics.success and metrics.events.settled is not None and metrics.events.settled < 1.0


def test_g1_stands_up_under_10_ms_of_delay_with_its_scenario_s_base_damping(tmp_path: Path) -> None:
    """The wide profile's longest delay. With Talos's base damping ratio (0.30, ``wbc.base_damping_ratio``)
    G1's hips chatter at 24 Hz and a knee touches the wall at 2.9 s; the G1 scenarios' 0.2 holds."""
    scenario = load_scenario("g1-wall", ["sensors.delay_ticks=10"])
    assert scenario.wbc.base_damping_ratio == pytest.approx(0.2)
    metrics = run_scenario(scenario, tmp_path, video=False, plots=False).metrics
    assert metrics.success and metrics.events.settled is not None and metrics.events.settled < 1.0


def test_the_wrench_qp_s_weights_are_scenario_keys() -> None:
    """[wbc.qp] is the QP's `WrenchQpConfig` itself; a bad value names its key."""
    scenario = load_scenario("wall", ["wbc.qp.moment_weight=[5.0, 5.0, 5.0]", "wbc.qp.regularization=1e-3"])
    assert scenario.wbc.qp.moment_weight == (5.0, 5.0, 5.0) and scenario.wbc.qp.regularization == 1e-3
    with pytest.raises(ScenarioError, match=r"wbc.qp.regularization must be in \(0, 1000\], got 0"):
        load_scenario("wall", ["wbc.qp.regularization=0"])
    with pytest.raises(ScenarioError, match=r"wbc.com_damping_ratio must be >= 0, got -1"):
        load_scenario("wall", ["wbc.com_damping_ratio=-1"])

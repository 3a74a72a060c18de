"""Pinocchio (control) and MuJoCo (physics) describe the same robot.

At random configurations: total mass, CoM, mass matrix, gravity torques and contact-frame Jacobians agree to a
relative error of 1e-6. MuJoCo's free joint has its linear velocity in the world frame and Pinocchio's in the
base frame, so with ``nu = T qvel``, ``T = diag(R^T, I, I)``: ``M_mj = T^T M T``, ``J_mj = J T``,
``g_mj = T^T g``.
"""

from __future__ import annotations

import numpy as np
import pytest

from upright.check_robot import model_errors
from upright.model import RobotModel
from upright.sim.scene import FloorScene
from upright.sim.simulator import Simulator

N_CONFIGS = 20
RTOL = 1e-6


@pytest.fixture(scope="module")
def sims(robot: RobotModel) -> Simulator:
    return Simulator(robot, FloorScene())


def test_pinocchio_and_mujoco_agree(robot: RobotModel, sims: Simulator) -> None:
    worst = model_errors(robot, sims, N_CONFIGS)  # the same comparison `upright check-robot` prints
    print(f"{robot.spec.name}: worst relative errors over {N_CONFIGS} configurations: {worst}")
    assert worst.pop("site") <= 1e-9  # m
    assert max(worst.values()) <= RTOL, worst


def test_joint_limits_and_motors_come_from_the_urdf(robot: RobotModel, sims: Simulator) -> None:
    m = sims.model
    for i, name in enumerate(robot.joint_names):
        joint = m.joint(name)
        np.testing.assert_allclose(joint.range, [robot.position_lower[i], robot.position_upper[i]])
        assert m.jnt_limited[joint.id] == 1
        np.testing.assert_allclose(m.actuator(name).ctrlrange, [-robot.effort_limit[i], robot.effort_limit[i]])
        np.testing.assert_allclose(joint.armature, robot.spec.armature)

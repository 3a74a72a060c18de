"""Pinocchio (control) and MuJoCo (physics) describe the same robot.

At random configurations: total mass, CoM, mass matrix, gravity torques and contact-frame Jacobians agree to a
relative error of 1e-6. MuJoCo's free joint has its linear velocity in the world frame and Pinocchio's in the
base frame, so with ``nu = T qvel``, ``T = diag(R^T, I, I)``: ``M_mj = T^T M T``, ``J_mj = J T``,
``g_mj = T^T g``.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state
from upright.model import RobotModel
from upright.sim.scene import scene_config
from upright.sim.simulator import Simulator

N_CONFIGS = 20
RTOL = 1e-6


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


@pytest.fixture(scope="module")
def sims(robot: RobotModel) -> Simulator:
    return Simulator(robot, scene_config("floor"))


def test_pinocchio_and_mujoco_agree(robot: RobotModel, sims: Simulator) -> None:
    sim = sims
    m, d = sim.model, sim.data
    assert abs(float(np.sum(m.body_mass)) - robot.mass) <= RTOL * robot.mass
    rng = np.random.default_rng(7)
    worst = {"com": 0.0, "M": 0.0, "g": 0.0, "J": 0.0}
    for _ in range(N_CONFIGS):
        q, _ = random_state(robot, rng)
        d.qpos[:] = sim.qpos_from_pin(q)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        terms = robot.update(q, np.zeros(robot.nv))
        rot = terms.base_rotation
        t = np.eye(robot.nv)
        t[:3, :3] = rot.T

        worst["com"] = max(worst["com"], _rel_err(d.subtree_com[0], terms.com))
        mass_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, mass_mj)
        worst["M"] = max(worst["M"], _rel_err(mass_mj, t.T @ terms.mass_matrix @ t))
        gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
        worst["g"] = max(worst["g"], _rel_err(d.qfrc_bias, t.T @ gravity))
        for name, contact in terms.contacts.items():
            jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jacp, jacr, m.site(name).id)
            jac_mj = np.vstack([jacp, jacr])[: contact.jacobian.shape[0]]
            worst["J"] = max(worst["J"], _rel_err(jac_mj, contact.jacobian @ t))
            np.testing.assert_allclose(d.site(name).xpos, contact.position, atol=1e-9)
    print(f"{robot.spec.name}: worst relative errors over {N_CONFIGS} configurations: {worst}")
    assert max(worst.values()) <= RTOL, worst


def test_joint_limits_and_motors_come_from_the_urdf(robot: RobotModel, sims: Simulator) -> None:
    m = sims.model
    for i, name in enumerate(robot.joint_names):
        joint = m.joint(name)
        np.testing.assert_allclose(joint.range, [robot.position_lower[i], robot.position_upper[i]])
        assert m.jnt_limited[joint.id] == 1
        np.testing.assert_allclose(m.actuator(name).ctrlrange, [-robot.effort_limit[i], robot.effort_limit[i]])
        np.testing.assert_allclose(joint.armature, robot.spec.armature)

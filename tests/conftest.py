"""Shared fixtures: the robots' control models (built once per session) and random states."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from upright.model import RobotModel
from upright.robots import get_robot_spec

ROBOT_NAMES = ("talos", "g1")


@pytest.fixture(scope="session", params=ROBOT_NAMES)
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return RobotModel(get_robot_spec(request.param), with_geometry=True)


@pytest.fixture(scope="session")
def talos() -> RobotModel:
    return RobotModel(get_robot_spec("talos"), with_geometry=True)


@pytest.fixture(scope="session")
def talos_sitting() -> RobotModel:
    """Talos with the backs of its thighs as contacts."""
    return RobotModel(get_robot_spec("talos"), with_geometry=True, with_seat=True)


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A configuration with joints uniform within their limits, a random base pose, and a random velocity."""
    q = pin.neutral(robot.model)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(robot.position_lower, robot.position_upper)
    v = rng.normal(0.0, 1.0, robot.nv)
    return q, v

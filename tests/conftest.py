"""Shared fixtures: the robots' control models (built once per session) and random states."""

from __future__ import annotations

import pytest

from upright.check_robot import random_state
from upright.model import RobotModel
from upright.robots import ROBOTS, get_robot_spec

ROBOT_NAMES = tuple(ROBOTS)  # every registered robot
__all__ = ["ROBOT_NAMES", "random_state"]  # random_state: for the tests that import it from here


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

"""Shared fixtures: the robots' control models (built once per session), random states, and Python's own SIGINT
handler."""

from __future__ import annotations

import signal
from collections.abc import Iterator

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


@pytest.fixture
def python_sigint() -> Iterator[None]:
    """SIGINT handled by Python's ``default_int_handler`` for the test, whatever the test process inherited (a
    process started in the background by a shell has SIGINT ignored), and the inherited handler given back."""
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, inherited)

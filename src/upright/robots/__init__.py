"""Registry of the humanoids `upright` knows by name."""

from __future__ import annotations

from collections.abc import Callable

from upright.errors import RobotSpecError
from upright.robots.g1 import g1
from upright.robots.icub import icub
from upright.robots.spec import HandSpec, RobotSpec, SoleSpec
from upright.robots.talos import talos

ROBOTS: dict[str, Callable[[], RobotSpec]] = {"talos": talos, "g1": g1, "icub": icub}


def get_robot_spec(name: str) -> RobotSpec:
    """The spec registered as ``name``; `RobotSpecError` naming the known robots otherwise."""
    try:
        factory = ROBOTS[name]
    except KeyError:
        known = ", ".join(sorted(ROBOTS))
        raise RobotSpecError(f"unknown robot {name!r} (known: {known})") from None
    spec = factory()
    spec.check_files()
    return spec


__all__ = ["ROBOTS", "HandSpec", "RobotSpec", "SoleSpec", "get_robot_spec"]

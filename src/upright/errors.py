"""Typed exceptions of `upright`, all under one base class.

A user mistake (unknown robot, missing file, bad scenario key) raises a subclass of `UprightError`;
the command line prints its message on one line and exits non-zero instead of showing a traceback.
"""

from __future__ import annotations


class UprightError(Exception):
    """Base class of every error `upright` raises on purpose."""


class RobotSpecError(UprightError):
    """A robot name, URDF path or robot specification is wrong."""


class SceneError(UprightError):
    """A scene name or scene dimension is wrong."""


class SimulationError(UprightError):
    """The simulator was given a state or command it cannot use (wrong size, NaN)."""

"""Where the URDFs of the `example-robot-data` package live on this machine.

The PyPI wheel of `example-robot-data` ships its robots under ``cmeel.prefix/share/example-robot-data`` of the
site-packages folder and no Python module, so the folder is found through the installed distribution's
metadata. ``EXAMPLE_ROBOT_DATA_DIR`` (the folder that holds ``robots/``) overrides it, e.g. for a ROS install.
"""

from __future__ import annotations

import importlib.metadata
import os
from functools import cache
from pathlib import Path

from upright.errors import RobotSpecError

_ENV = "EXAMPLE_ROBOT_DATA_DIR"


@cache
def example_robot_data_dir() -> Path:
    """The folder ``.../share/example-robot-data`` (it holds ``robots/``)."""
    override = os.environ.get(_ENV)
    if override:
        path = Path(override)
        if not (path / "robots").is_dir():
            raise RobotSpecError(f"{_ENV}={override} has no robots/ folder")
        return path
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise RobotSpecError(
            f"the package example-robot-data is not installed (pip install example-robot-data), or set {_ENV}"
        ) from None
    path = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data")))
    if not (path / "robots").is_dir():
        raise RobotSpecError(f"example-robot-data is installed but {path}/robots is missing; set {_ENV}")
    return path


def robot_file(relative: str) -> Path:
    """A file below ``example-robot-data/robots`` (not checked for existence: `RobotSpec.check_files` does)."""
    return example_robot_data_dir() / "robots" / relative


def package_dirs() -> tuple[Path, ...]:
    """Folders against which the URDFs' ``package://example-robot-data/...`` paths resolve."""
    return (example_robot_data_dir().parent,)

"""A URDF's mesh files as MuJoCo reads them.

MuJoCo reads STL, OBJ and MSH files. Any other mesh a URDF names (Collada ``.dae``: iCub's) is written into
the MJCF inline, from the vertices and triangles Pinocchio's mesh loader (coal, through assimp) read from the
file, so that both models see the same surface.

That loader returns the file's raw coordinates: it skips assimp's root transform, where assimp puts the
Collada ``<up_axis>`` and ``<unit meter>`` of the file (checked in ``tests/test_meshes.py``). A robot URDF lives
in a z-up world in metres, so the file's axes are mapped as COLLADA 1.4 specifies: ``Z_UP`` as it is,
``Y_UP`` by the rotation that takes the file's y (its up) to z and its z to -y (a +90 deg turn about x), and
the unit scales the vertices. ``X_UP`` is refused with a clear error rather than guessed. This is what
Gazebo's Collada loader does; a viewer that ignores the tag (RViz, MeshCat) shows a Y_UP mesh turned 90 deg.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from upright.errors import RobotSpecError

MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")
_UP_AXIS_ROTATION = {
    "Z_UP": np.eye(3),
    "Y_UP": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


@dataclass(frozen=True)
class FileAxes:
    """How a mesh file's coordinates map into its link's mesh frame: p_link = ``unit`` * ``rotation`` @ p_file.

    Attributes:
        rotation: 3x3, the file's axes as columns in the z-up mesh frame.
        unit: metres per file unit.
    """

    rotation: np.ndarray
    unit: float


IDENTITY = FileAxes(np.eye(3), 1.0)


def readable_by_mujoco(path: str | Path) -> bool:
    return Path(path).suffix.lower() in MUJOCO_MESH_SUFFIXES


def file_axes(path: str | Path) -> FileAxes:
    """The axes and unit a mesh file declares (`IDENTITY` for every format but Collada, which may declare them)."""
    path = Path(path)
    if path.suffix.lower() != ".dae":
        return IDENTITY
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise RobotSpecError(f"mesh {path}: cannot read it as Collada ({err})") from None
    up, unit = "Y_UP", 1.0  # COLLADA 1.4's defaults
    for element in root.iter():
        tag = element.tag.rsplit("}", 1)[-1]
        if tag == "up_axis" and element.text:
            up = element.text.strip()
        elif tag == "unit" and "meter" in element.attrib:
            unit = float(element.attrib["meter"])
    if up not in _UP_AXIS_ROTATION:
        raise RobotSpecError(f"mesh {path}: up axis {up} is not supported (Y_UP and Z_UP are)")
    if not unit > 0.0:
        raise RobotSpecError(f"mesh {path}: unit meter={unit} must be positive")
    return FileAxes(_UP_AXIS_ROTATION[up], unit)


def triangles(shape: object) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) in file units, faces (m, 3) vertex indices) of a mesh Pinocchio loaded (a coal BVH)."""
    bvh: Any = shape
    vertices = np.asarray(bvh.vertices(), dtype=float)
    faces = np.array([tuple(bvh.tri_indices(i)[k] for k in range(3)) for i in range(bvh.num_tris)], dtype=np.int64)
    return vertices, faces.reshape(-1, 3)

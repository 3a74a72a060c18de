"""The environment the robot stands up in: the floor alone, or with a wall in +x, or with a chair in -x.

World frame {I} as in the paper: origin on the floor midway between the feet of the standing pose, z up, x
toward the wall and out of the chair. Dimensions in metres, friction coefficients dimensionless (Coulomb).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from upright.errors import SceneError

CHAIR_LEG = 0.04  # m, side of the chair's square legs and armrest posts, thickness of the armrest bars


def _positive(obj: object, names: tuple[str, ...], prefix: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and value > 0.0):
            raise SceneError(f"{prefix}.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class WallConfig:
    """A rigid wall whose face is the plane x = ``distance``.

    Attributes:
        distance: x of the wall face (m), > 0.
        height: wall height above the floor (m).
        width: extent along y (m), centred on y = 0.
        thickness: extent along x behind the face (m).
    """

    distance: float = 0.8
    height: float = 2.0
    width: float = 2.0
    thickness: float = 0.1

    def __post_init__(self) -> None:
        _positive(self, ("distance", "height", "width", "thickness"), "scene.wall")


@dataclass(frozen=True)
class ChairConfig:
    """A rigid chair behind the robot: a seat slab on four legs and optional armrests (bars on posts). The
    defaults are the `chair` scenario's chair (a 0.34 m seat, its front edge 0.15 m behind the feet centre, the
    armrests from one leg's width behind it).

    Attributes:
        seat_height: height of the seat's top face at its front edge (m).
        seat_thickness: thickness of the seat slab (m); below it the chair is open but for its legs.
        seat_front: x of the seat's front edge (m), < 0 (behind the feet).
        seat_tilt: forward tilt of the seat (rad, front edge lower, the top rising toward the back).
        seat_depth: extent of the seat from its front edge, backward along its top face (m).
        seat_width: extent along y (m), centred on y = 0.
        armrests: whether there are armrests.
        armrest_height: height of the armrests' top face above the floor (m).
        armrest_spacing: distance between the armrests' centre lines along y (m).
        armrest_width: armrest extent along y (m).
        armrest_front: x of the armrests' front end (m).
        armrest_length: armrest extent along -x from its front end (m).
    """

    seat_height: float = 0.34
    seat_thickness: float = 0.05
    seat_front: float = -0.15
    seat_tilt: float = 0.0
    seat_depth: float = 0.4
    seat_width: float = 0.7
    armrests: bool = True
    armrest_height: float = 0.6
    armrest_spacing: float = 0.72
    armrest_width: float = 0.06
    armrest_front: float = -0.15 + CHAIR_LEG
    armrest_length: float = 0.4

    @property
    def seat_back(self) -> float:
        """x of the seat's back edge (m)."""
        return self.seat_front - self.seat_depth * math.cos(self.seat_tilt)

    @property
    def armrest_back(self) -> float:
        """x of the armrests' back end (m)."""
        return self.armrest_front - self.armrest_length

    def seat_top(self, x: float) -> float:
        """Height of the seat's top face above the line x (m, world)."""
        return self.seat_height + (self.seat_front - x) * math.tan(self.seat_tilt)

    def __post_init__(self) -> None:
        _positive(
            self,
            (
                "seat_height",
                "seat_thickness",
                "seat_depth",
                "seat_width",
                "armrest_height",
                "armrest_width",
                "armrest_length",
            ),
            "scene.chair",
        )
        if self.seat_front >= 0.0:
            raise SceneError(f"scene.chair.seat_front must be < 0 (behind the feet), got {self.seat_front}")
        if not 0.0 <= self.seat_tilt < 0.8:
            raise SceneError(f"scene.chair.seat_tilt must be in [0, 0.8) rad, got {self.seat_tilt}")
        if self.seat_thickness >= self.seat_height:
            raise SceneError("scene.chair.seat_thickness must be below seat_height")
        if self.armrests and self.armrest_spacing <= self.armrest_width:
            raise SceneError("scene.chair.armrest_spacing must exceed armrest_width")


class _Frictions:
    """Checks that the friction coefficients a scene names in ``frictions`` are positive."""

    frictions: ClassVar[tuple[str, ...]]

    def __post_init__(self) -> None:
        _positive(self, self.frictions, "scene")


@dataclass(frozen=True)
class FloorScene(_Frictions):
    """The floor alone.

    Attributes:
        floor_friction: Coulomb friction of the feet on the floor.
    """

    floor_friction: float = 0.8
    name: ClassVar[str] = "floor"
    frictions = ("floor_friction",)


@dataclass(frozen=True)
class WallScene(_Frictions):
    """The floor and a wall in +x for the hands.

    Attributes:
        wall: the wall's geometry.
        floor_friction: Coulomb friction of the feet on the floor.
        hand_friction: Coulomb friction of the hands on the wall.
    """

    wall: WallConfig = WallConfig()
    floor_friction: float = 0.8
    hand_friction: float = 0.6
    name: ClassVar[str] = "wall"
    frictions = ("floor_friction", "hand_friction")


@dataclass(frozen=True)
class ChairScene(_Frictions):
    """The floor and a chair in -x, the robot sitting on it.

    Attributes:
        chair: the chair's geometry.
        floor_friction: Coulomb friction of the feet on the floor.
        hand_friction: Coulomb friction of the hands on the armrests.
        seat_friction: Coulomb friction of the pelvis and thighs on the seat (and of the chair's legs and posts).
    """

    chair: ChairConfig = ChairConfig()
    floor_friction: float = 0.8
    hand_friction: float = 0.6
    seat_friction: float = 0.6
    name: ClassVar[str] = "chair"
    frictions = ("floor_friction", "hand_friction", "seat_friction")


Scene = FloorScene | WallScene | ChairScene
"""The environment of a run: its type says what is in it (``isinstance(scene, ChairScene)``: a seat)."""

SCENES: dict[str, type[FloorScene] | type[WallScene] | type[ChairScene]] = {
    cls.name: cls for cls in (FloorScene, WallScene, ChairScene)
}
SCENE_KINDS = tuple(SCENES)


def default_scene(kind: str) -> Scene:
    """The scene named ``kind`` (one of `SCENE_KINDS`) with its defaults; `SceneError` for another name."""
    if kind not in SCENES:
        raise SceneError(f"unknown scene {kind!r} (known: {', '.join(SCENE_KINDS)})")
    return SCENES[kind]()

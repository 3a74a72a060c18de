"""The environment the robot stands up in: floor, an optional wall in +x, an optional chair in -x.

World frame {I} as in the paper: origin on the floor midway between the feet of the standing pose, z up, x
toward the wall and out of the chair. Dimensions in metres, friction coefficients dimensionless (Coulomb).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from upright.errors import SceneError

SCENE_KINDS = ("floor", "wall", "chair")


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
    """A rigid chair behind the robot: a seat slab on four legs and optional armrests (bars on posts).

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

    seat_height: float = 0.45
    seat_thickness: float = 0.05
    seat_front: float = -0.1
    seat_tilt: float = 0.0
    seat_depth: float = 0.4
    seat_width: float = 0.7
    armrests: bool = True
    armrest_height: float = 0.62
    armrest_spacing: float = 0.62
    armrest_width: float = 0.06
    armrest_front: float = -0.05
    armrest_length: float = 0.4

    @property
    def seat_back(self) -> float:
        """x of the seat's back edge (m)."""
        return self.seat_front - self.seat_depth * math.cos(self.seat_tilt)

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


@dataclass(frozen=True)
class SceneConfig:
    """Which environment to build, and its contact properties.

    Attributes:
        kind: ``"floor"``, ``"wall"`` or ``"chair"``.
        wall: the wall, used when ``kind == "wall"``.
        chair: the chair, used when ``kind == "chair"``.
        floor_friction: Coulomb friction of the feet on the floor.
        hand_friction: Coulomb friction of the hands on the wall or the chair.
        seat_friction: Coulomb friction of the pelvis and thighs on the seat.
    """

    kind: str = "floor"
    wall: WallConfig = WallConfig()
    chair: ChairConfig = ChairConfig()
    floor_friction: float = 0.8
    hand_friction: float = 0.6
    seat_friction: float = 0.6

    def __post_init__(self) -> None:
        if self.kind not in SCENE_KINDS:
            raise SceneError(f"unknown scene {self.kind!r} (known: {', '.join(SCENE_KINDS)})")
        _positive(self, ("floor_friction", "hand_friction", "seat_friction"), "scene")


def scene_config(kind: str, **overrides: Any) -> SceneConfig:
    """The default scene of a kind, with top-level fields overridden (unknown names raise `SceneError`)."""
    known = {f.name for f in fields(SceneConfig)}
    for key in overrides:
        if key not in known:
            raise SceneError(f"unknown scene key {key!r} (known: {', '.join(sorted(known))})")
    return replace(SceneConfig(kind=kind), **overrides)

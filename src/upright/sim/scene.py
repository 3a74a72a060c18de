"""The environment the robot stands up in: the floor alone, or with a wall in +x, or with a chair in -x.

A scene is one of three types, each holding only its own geometry and frictions: `FloorScene`, `WallScene`,
`ChairScene`. Its ``kind`` names the type (a scenario file's ``[scene] kind = "chair"``); every other field is
a scenario key (``scene.seat_height``), checked here against its physical range.

World frame {I} as in the paper: origin on the floor midway between the feet of the standing pose, z up, x
toward the wall and out of the chair. Dimensions in metres, friction coefficients dimensionless (Coulomb).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from upright.errors import SceneError
from upright.ranges import out_of_range

CHAIR_LEG = 0.04  # m, side of the chair's square legs and armrest posts, thickness of the armrest bars
FRICTION_CONES = ("elliptic", "pyramidal")  # MuJoCo's option/cone, see `FloorScene`


class _Checked:
    """Checks, after construction, each field named in ``ranges`` against its range (low, high, low open,
    high open) and the friction cone; a violation raises `SceneError` naming the key ``scene.<field>``."""

    ranges: ClassVar[dict[str, tuple[float, float, bool, bool]]]
    friction_cone: str

    def __post_init__(self) -> None:
        for name, (low, high, low_open, high_open) in self.ranges.items():
            error = out_of_range(f"scene.{name}", getattr(self, name), low, high, low_open, high_open)
            if error:
                raise SceneError(error)
        if self.friction_cone not in FRICTION_CONES:
            raise SceneError(
                f"scene.friction_cone must be one of {', '.join(FRICTION_CONES)}, got {self.friction_cone!r}"
            )


FRICTION = (0.0, 2.0, True, False)  # a Coulomb coefficient's range: (0, 2]


@dataclass(frozen=True)
class FloorScene(_Checked):
    """The floor alone.

    Attributes:
        floor_friction: Coulomb friction of the feet on the floor.
        friction_cone: how the simulator bounds every contact's friction, ``elliptic`` (Coulomb's round cone,
            which holds every tangential force the wrench QP's inscribed pyramid |f1|, |f2| <= mu f_n / sqrt(2)
            allows, whatever the orientation of MuJoCo's contact frame) or ``pyramidal`` (MuJoCo's default,
            the diamond |f1| + |f2| <= mu f_n in that frame, which a diagonal force the QP allows lies outside
            of: it slips; runs measured before 2026-12-17).
    """

    floor_friction: float = 0.8
    friction_cone: str = "elliptic"
    kind: str = field(default="floor", init=False)
    ranges: ClassVar = {"floor_friction": FRICTION}


@dataclass(frozen=True)
class WallScene(_Checked):
    """The floor and a rigid wall in +x for the hands, its face the plane x = ``wall_distance``.

    Attributes:
        wall_distance: x of the wall face (m).
        wall_height: wall height above the floor (m).
        wall_width: extent along y (m), centred on y = 0.
        wall_thickness: extent along x behind the face (m).
        floor_friction: Coulomb friction of the feet on the floor.
        hand_friction: Coulomb friction of the hands on the wall.
        friction_cone: as `FloorScene`'s.
    """

    wall_distance: float = 0.8
    wall_height: float = 2.0
    wall_width: float = 2.0
    wall_thickness: float = 0.1
    floor_friction: float = 0.8
    hand_friction: float = 0.6
    friction_cone: str = "elliptic"
    kind: str = field(default="wall", init=False)
    ranges: ClassVar = {
        "wall_distance": (0.2, 3.0, False, False),
        "wall_height": (0.5, 5.0, False, False),
        "wall_width": (0.1, 20.0, False, False),
        "wall_thickness": (0.01, 1.0, False, False),
        "floor_friction": FRICTION,
        "hand_friction": FRICTION,
    }


@dataclass(frozen=True)
class ChairScene(_Checked):
    """The floor and a rigid chair behind the robot, the robot sitting on it: a seat slab on four legs and
    optional armrests (bars on posts, from one leg's width behind the seat's front edge back). The defaults
    are the `chair` scenario's chair.

    Attributes:
        seat_height: height of the seat's top face at its front edge (m).
        seat_front: x of the seat's front edge (m), < 0 (behind the feet).
        seat_tilt: forward tilt of the seat (degrees, front edge lower, the top rising toward the back, like a
            sit-stand stool's).
        seat_thickness: thickness of the seat slab (m); below it the chair is open but for its legs.
        seat_depth: extent of the seat from its front edge, backward along its top face (m).
        seat_width: extent along y (m), centred on y = 0.
        armrests: whether there are armrests (the `chair` scenarios put the hands on them).
        armrest_height: height of the armrests' top face above the floor (m).
        armrest_spacing: distance between the armrests' centre lines along y (m): the hands' spacing.
        armrest_width: armrest extent along y (m).
        armrest_length: armrest extent along -x from its front end (m).
        floor_friction: Coulomb friction of the feet on the floor.
        hand_friction: Coulomb friction of the hands on the armrests.
        seat_friction: Coulomb friction of the pelvis and thighs on the seat (and of the chair's legs and posts).
        friction_cone: as `FloorScene`'s.
    """

    seat_height: float = 0.34
    seat_front: float = -0.15
    seat_tilt: float = 0.0
    seat_thickness: float = 0.05
    seat_depth: float = 0.4
    seat_width: float = 0.7
    armrests: bool = True
    armrest_height: float = 0.6
    armrest_spacing: float = 0.72
    armrest_width: float = 0.06
    armrest_length: float = 0.4
    floor_friction: float = 0.8
    hand_friction: float = 0.6
    seat_friction: float = 0.6
    friction_cone: str = "elliptic"
    kind: str = field(default="chair", init=False)
    ranges: ClassVar = {
        "seat_height": (0.1, 1.0, True, True),
        "seat_front": (-1.0, 0.0, True, True),  # behind the feet
        "seat_tilt": (0.0, 45.0, False, False),
        "seat_thickness": (0.0, 0.2, True, False),
        "seat_depth": (0.1, 2.0, False, False),
        "seat_width": (0.1, 3.0, False, False),
        "armrest_height": (0.1, 1.5, True, True),
        "armrest_spacing": (0.0, 1.5, True, False),
        "armrest_width": (0.0, 0.5, True, False),
        "armrest_length": (0.0, 2.0, True, False),
        "floor_friction": FRICTION,
        "hand_friction": FRICTION,
        "seat_friction": FRICTION,
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seat_thickness >= self.seat_height:
            raise SceneError(
                f"scene.seat_thickness ({self.seat_thickness:g} m) must be below scene.seat_height "
                f"({self.seat_height:g} m)"
            )
        if self.armrests and self.armrest_height <= self.seat_height:
            raise SceneError(
                f"scene.armrest_height ({self.armrest_height:g} m) must be above scene.seat_height "
                f"({self.seat_height:g} m)"
            )
        if self.armrests and self.armrest_spacing <= self.armrest_width:
            raise SceneError(
                f"scene.armrest_spacing ({self.armrest_spacing:g} m) must exceed scene.armrest_width "
                f"({self.armrest_width:g} m)"
            )

    @property
    def tilt(self) -> float:
        """The seat's forward tilt (rad)."""
        return math.radians(self.seat_tilt)

    @property
    def seat_back(self) -> float:
        """x of the seat's back edge (m)."""
        return self.seat_front - self.seat_depth * math.cos(self.tilt)

    @property
    def armrest_front(self) -> float:
        """x of the armrests' front end (m): one leg's width behind the seat's front edge."""
        return self.seat_front + CHAIR_LEG

    @property
    def armrest_back(self) -> float:
        """x of the armrests' back end (m)."""
        return self.armrest_front - self.armrest_length

    def seat_top(self, x: float) -> float:
        """Height of the seat's top face above the line x (m, world)."""
        return self.seat_height + (self.seat_front - x) * math.tan(self.tilt)


Scene = FloorScene | WallScene | ChairScene
"""The environment of a run: its type says what is in it (``isinstance(scene, ChairScene)``: a seat)."""

SCENES: dict[str, type[FloorScene] | type[WallScene] | type[ChairScene]] = {
    cls.kind: cls  # type: ignore[misc]  # a field's default, read on the class
    for cls in (FloorScene, WallScene, ChairScene)
}
SCENE_KINDS = tuple(SCENES)


def default_scene(kind: str) -> Scene:
    """The scene named ``kind`` (one of `SCENE_KINDS`) with its defaults; `SceneError` for another name."""
    if kind not in SCENES:
        raise SceneError(f"unknown scene {kind!r} (known: {', '.join(SCENE_KINDS)})")
    return SCENES[kind]()

"""Typed scenario configuration, loaded from TOML with every key checked.

A scenario file has the sections of `Scenario`; a key that is not a field, a value of the wrong type or out of
range raises `ScenarioError` naming the dotted key. ``--set a.b=value`` overrides any key, the value parsed as
TOML (``--set 'disturbance.push_force=[-100, 0, 0]'``).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from upright.control.arm_swing import ArmSwingConfig
from upright.control.cam import CamConfig
from upright.control.contacts import ContactConfig, ContactsConfig, SurfaceContactConfig
from upright.control.observer import ObserverConfig
from upright.control.standup import StandUpConfig
from upright.control.wbc import WbcConfig
from upright.errors import UprightError
from upright.metrics import MAX_TILT_FALL
from upright.ranges import out_of_range
from upright.sim.scene import SCENES, ChairScene, Scene, WallScene
from upright.sim.simulator import SensorConfig

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
PUSH_BODIES = ("torso", "base")  # DisturbanceSection.push_body
MAX_PUSH_FORCE = 10000.0  # N per axis: 11 g on Talos for as long as the push lasts; MuJoCo integrates it
MAX_PUSH_IMPULSE = 1000.0  # N s: 11 m/s on Talos
HAND_SEARCH_STEP = 0.03  # m between the hand placements tried along a chair's armrests
MIN_DURATION = 0.01  # s: ten control ticks, the fewest a run's metrics can be computed from


class ScenarioError(UprightError):
    """A scenario name, file, key or value is wrong."""


class InfeasibleStart(ScenarioError):
    """The scenario's initial posture was refused: no posture reaches its targets, or the torque, friction or
    hand-force limits cannot hold it at rest. A sweep records such a trial as ``refused``, not as a failure."""


@dataclass(frozen=True)
class RobotSection:
    """``name``: robot registry name; ``sim_mass_scale``: factor on the simulated masses only (the controller
    keeps the nominal model); ``sim_link_mass_spread``: each simulated link's mass and inertia further scaled by
    its own factor drawn from [1 - spread, 1 + spread]; ``sim_link_com_spread`` (m): each simulated link's CoM
    shifted by its own vector, each component drawn from [-spread, spread]. Both draws are seeded by
    ``run.seed``; the controller never sees them."""

    name: str = "talos"
    sim_mass_scale: float = 1.0
    sim_link_mass_spread: float = 0.0
    sim_link_com_spread: float = 0.0


@dataclass(frozen=True)
class InitialSection:
    """Initial posture targets (m, world): ``com_x`` is signed, relative to the feet centre. On a wall the
    hands are ``hand_spacing`` apart along y at ``hand_height``. On a chair they are on the armrests (the
    scene's ``armrest_spacing`` apart, at the armrests' height) at x = ``hand_x``, or with ``hand_x_from_com``
    at ``hand_x`` from ``com_x`` (kept on the armrests, 2 cm from their ends): the hands beside the hips
    wherever the CoM starts, one sitting posture for every start of a sweep of ``com_x``; when no posture
    reaches or holds the hands there, they are tried along the armrests up to ``hand_x_search`` (m) from it,
    in `HAND_SEARCH_STEP` steps, nearest first (0: only there); the run says where they went.
    ``forearms_vertical``: on the armrests, each forearm points straight down to its hand (Talos's: the push
    goes along it); false leaves the forearms' direction to the posture (with vertical forearms G1's arms
    reached no armrest 0.40-0.50 m high from a 0.28 m seat). ``perch``: on a chair where no posture with the
    thighs (the seat surfaces) flat on the seat reaches or holds the targets (a seat too high for the feet to
    reach the floor so), sit on its front edge with the thighs sloping down to the knees (beyond the paper,
    whose TORO sat flat); false refuses such a start. ``perch_hand_ratio``: perched, the hands go to x =
    ``perch_hand_ratio * com_x`` (both from the feet centre: 1 beside the CoM, 1.5 half as far again behind the
    feet as the CoM; searched along the armrests like ``hand_x``); None: where they go sitting flat. Perched, the
    pelvis is on the seat's front edge ahead of the CoM, the trunk reclined: the push's forward force at the
    feet, below the CoM, pitches the body backward, and the hands' weight behind the CoM pitches it forward again,
    the more the further the CoM is behind the feet (beyond the paper). ``max_base_tilt`` (deg): on a wall, where
    the posture found pitches the base further forward than that (the leans at the arms' reach), or none is found,
    the base's pitch is imposed at that value and the posture solved again (`upright.posture.wall_lean_posture`;
    beyond the paper, which gives no posture); None: the posture found. `SCENE_KEYS` says which keys each scene reads:
    a scenario that sets one its scene does not read is refused."""

    SCENE_KEYS: ClassVar[dict[str, type[WallScene] | type[ChairScene]]] = {
        "hand_height": WallScene,
        "hand_spacing": WallScene,
        "hand_x": ChairScene,
        "hand_x_from_com": ChairScene,
        "hand_x_search": ChairScene,
        "forearms_vertical": ChairScene,
        "perch": ChairScene,
        "perch_hand_ratio": ChairScene,
        "max_base_tilt": WallScene,
    }

    com_x: float = 0.2
    hand_height: float = 1.1
    hand_spacing: float = 0.6
    hand_x: float = -0.2
    hand_x_from_com: bool = False
    hand_x_search: float = 0.12
    forearms_vertical: bool = True
    perch: bool = True
    perch_hand_ratio: float | None = None
    max_base_tilt: float | None = None


@dataclass(frozen=True)
class DisturbanceSection:
    """An external push: force (N, world), start (s), duration (s), on the torso (``RobotSpec.torso_link``) or
    the base (``push_body = "base"``, the pelvis, near the CoM), at that body's CoM; none when the duration is 0.

    The force is ``push_force``, or, given as a horizontal shove, ``push_impulse`` (N s, > 0) spread over the
    duration in the direction ``push_angle`` (deg from the world's +x toward +y: 0 forward, 90 to the robot's
    left), so that a sweep can grid a shove's size and direction (`force`); not both."""

    push_time: float = 1.0
    push_force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_duration: float = 0.0
    push_body: str = "torso"
    push_impulse: float = 0.0
    push_angle: float = 0.0

    @property
    def force(self) -> tuple[float, float, float]:
        """The push's force (N, world): ``push_force``, or the impulse's over the duration along the angle."""
        if self.push_impulse == 0.0 or self.push_duration <= 0.0:
            return self.push_force
        return shove_force(self.push_impulse, self.push_duration, math.radians(self.push_angle))


def shove_force(impulse: float, duration: float, angle: float) -> tuple[float, float, float]:
    """The horizontal force (N, world) of ``impulse`` N s spread over ``duration`` s toward ``angle`` (rad from
    +x toward +y)."""
    size = impulse / duration
    return (size * math.cos(angle), size * math.sin(angle), 0.0)


@dataclass(frozen=True)
class FiguresSection:
    """Which of the paper's figures each plot reproduces: the label goes into the file name
    (``fig<label>_<plot>.png``, just ``<plot>.png`` when empty) and the title. The wall simulation's are
    Figs. 6-9; the chair's Fig. 11 (a: wrench, b: tracking); the hardware experiment's Figs. 13-15."""

    com_wrench: str = "6"
    tracking: str = "7"
    cam: str = "8"
    waist_arm: str = "9"


@dataclass(frozen=True)
class RunSection:
    """``duration`` of the run (s) and the noise ``seed``."""

    duration: float = 5.0
    seed: int = 0


@dataclass(frozen=True)
class Scenario:
    """One standing-up scenario."""

    name: str = "custom"
    description: str = ""
    robot: RobotSection = field(default_factory=RobotSection)
    scene: Scene = field(default_factory=WallScene)
    initial: InitialSection = field(default_factory=InitialSection)
    contact: ContactsConfig = field(default_factory=ContactsConfig)
    strategy: StandUpConfig = field(default_factory=StandUpConfig)
    wbc: WbcConfig = field(default_factory=WbcConfig)
    cam: CamConfig = field(default_factory=CamConfig)
    arm_swing: ArmSwingConfig = field(default_factory=ArmSwingConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    disturbance: DisturbanceSection = field(default_factory=DisturbanceSection)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    figures: FiguresSection = field(default_factory=FiguresSection)
    run: RunSection = field(default_factory=RunSection)

    def __post_init__(self) -> None:
        if not NAME.fullmatch(self.name) or ".." in self.name:
            raise ScenarioError(
                f"name {self.name!r} must be letters, digits, '_', '-' and '.' (it names the run's folder under runs/)"
            )
        r, i, c, st, d, se = self.robot, self.initial, self.contact, self.strategy, self.disturbance, self.sensors
        q = self.wbc.qp
        # (key, value, low, high, low open, high open): physical ranges, beyond which a run means nothing
        ranges: list[tuple[str, float | None, float, float, bool, bool]] = [  # None: derived from the robot
            ("robot.sim_mass_scale", r.sim_mass_scale, 0.5, 2.0, False, False),
            ("robot.sim_link_mass_spread", r.sim_link_mass_spread, 0.0, 0.5, False, False),
            ("robot.sim_link_com_spread", r.sim_link_com_spread, 0.0, 0.05, False, False),
            ("initial.com_x", i.com_x, -0.5, 0.5, False, False),
            ("initial.hand_height", i.hand_height, 0.0, 2.5, True, False),
            ("initial.hand_spacing", i.hand_spacing, 0.0, 1.5, True, False),
            ("initial.hand_x", i.hand_x, -1.0, 1.0, False, False),
            ("initial.hand_x_search", i.hand_x_search, 0.0, 0.5, False, False),
            ("initial.perch_hand_ratio", i.perch_hand_ratio, 0.0, 3.0, False, False),
            ("initial.max_base_tilt", i.max_base_tilt, 0.0, MAX_TILT_FALL, True, False),
            *(range_ for kind in ("feet", "hands", "seat") for range_ in _contact_ranges(kind, getattr(c, kind))),
            ("strategy.standing_cop_margin", st.standing_cop_margin, -1.0, 0.06, False, True),
            ("strategy.push_start", st.push_start, 0.0, 10.0, False, False),
            ("strategy.push_acceleration", st.push_acceleration, 0.0, 20.0, True, False),
            ("strategy.push_smoothing", st.push_smoothing, 0.0, 1.0, True, False),
            ("strategy.switch_horizon", st.switch_horizon, 0.0, 2.0, True, False),
            ("strategy.elbow_threshold_deg", st.elbow_threshold_deg, 0.0, 180.0, False, True),
            ("strategy.elbow_extension", st.elbow_extension, 0.0, 1.0, False, True),
            ("strategy.hand_release_time", st.hand_release_time, 0.0, 1.0, False, False),
            ("strategy.seat_release_time", st.seat_release_time, 0.0, 1.0, False, False),
            ("strategy.cmp_max_offset", st.cmp_max_offset, 0.0, 1.0, False, False),
            ("strategy.cmp_dcm_gain", st.cmp_dcm_gain, 0.0, 10.0, False, False),
            ("strategy.cmp_momentum_time", st.cmp_momentum_time, 0.0, 10.0, True, False),
            ("strategy.cmp_dcm_margin", st.cmp_dcm_margin, 0.0, 0.2, False, False),
            ("cam.waist_gain", self.cam.waist_gain, 0.0, 1000.0, False, False),
            ("cam.arm_gain", self.cam.arm_gain, 0.0, 1000.0, False, False),
            ("cam.waist_rate_limit", self.cam.waist_rate_limit, 0.0, 100.0, True, False),
            ("cam.arm_rate_limit", self.cam.arm_rate_limit, 0.0, 100.0, True, False),
            ("cam.weight", self.cam.weight, -1.0, 1e6, False, False),
            ("cam.rising_weight", self.cam.rising_weight, -1.0, 1e6, False, False),
            ("cam.inside_weight", self.cam.inside_weight, -1.0, 1e6, False, False),
            ("cam.reference_kd", self.cam.reference_kd, 0.0, 1000.0, False, False),
            ("cam.reference_kp", self.cam.reference_kp, 0.0, 10000.0, False, False),
            ("observer.velocity_gain", self.observer.velocity_gain, 0.0, 1000.0, True, False),
            ("observer.position_gain", self.observer.position_gain, 0.0, 1000.0, True, False),
            ("strategy.posture_time", st.posture_time, 0.0, 10.0, True, False),
            ("strategy.arm_return_time", st.arm_return_time, 0.0, 10.0, True, False),
            ("strategy.settle_speed", st.settle_speed, 0.0, 1.0, True, False),
            ("strategy.settle_time", st.settle_time, 0.0, 5.0, False, False),
            ("strategy.x_off_ratio", st.x_off_ratio, 0.0, 1.0, False, True),
            ("strategy.x_th_ratio", st.x_th_ratio, 0.0, 1.0, False, True),
            ("strategy.max_height_gain", st.max_height_gain, 0.0, 0.5, False, False),
            ("strategy.min_height_drop", st.min_height_drop, 0.0, 0.5, False, False),
            ("strategy.standing_height_time", st.standing_height_time, 0.0, 10.0, False, False),
            ("strategy.standing_com_x", st.standing_com_x, -0.2, 0.2, False, False),
            ("strategy.standing_com_time", st.standing_com_time, 0.0, 10.0, True, False),
            ("wbc.com_frequency", self.wbc.com_frequency, 0.0, 100.0, False, False),
            ("wbc.com_damping_ratio", self.wbc.com_damping_ratio, 0.0, 10.0, False, False),
            ("wbc.base_frequency", self.wbc.base_frequency, 0.0, 100.0, False, False),
            ("wbc.base_damping_ratio", self.wbc.base_damping_ratio, 0.0, 10.0, False, False),
            ("wbc.joint_stiffness_per_effort", self.wbc.joint_stiffness_per_effort, 0.0, 1000.0, False, False),
            ("wbc.joint_damping_per_effort", self.wbc.joint_damping_per_effort, 0.0, 100.0, False, False),
            ("wbc.joint_max_frequency", self.wbc.joint_max_frequency, 0.0, math.inf, True, False),
            ("wbc.joint_max_damping_ratio", self.wbc.joint_max_damping_ratio, 0.0, math.inf, True, False),
            ("wbc.feedforward_speed_limit", self.wbc.feedforward_speed_limit, 0.0, 1e9, True, False),
            ("wbc.torque_limit_fraction", self.wbc.torque_limit_fraction, 0.0, 1.0, True, False),
            *((f"wbc.qp.force_weight[{k}]", w, 0.0, 1e6, False, False) for k, w in enumerate(q.force_weight)),
            *((f"wbc.qp.moment_weight[{k}]", w, 0.0, 1e6, False, False) for k, w in enumerate(q.moment_weight)),
            ("wbc.qp.regularization", q.regularization, 0.0, 1e3, True, False),
            ("wbc.qp.slack_weight", q.slack_weight, 0.0, 1e12, True, False),
            ("wbc.qp.iteration_limit", q.iteration_limit, 1, 1_000_000, False, False),
            ("disturbance.push_duration", d.push_duration, 0.0, 10.0, False, False),
            ("disturbance.push_time", d.push_time, 0.0, 60.0, False, False),
            *((f"disturbance.push_force[{k}]", f, -MAX_PUSH_FORCE, MAX_PUSH_FORCE, False, False)
              for k, f in enumerate(d.push_force)),
            ("disturbance.push_impulse", d.push_impulse, 0.0, MAX_PUSH_IMPULSE, False, False),
            ("disturbance.push_angle", d.push_angle, -360.0, 360.0, False, False),
            ("sensors.joint_position_noise", se.joint_position_noise, 0.0, 0.1, False, False),
            ("sensors.joint_velocity_noise", se.joint_velocity_noise, 0.0, 1.0, False, False),
            ("sensors.base_noise", se.base_noise, 0.0, 0.1, False, False),
            ("sensors.base_velocity_noise", se.base_velocity_noise, 0.0, 1.0, False, False),
            ("sensors.delay_ticks", se.delay_ticks, 0, 100, False, False),
            ("run.duration", self.run.duration, MIN_DURATION, 60.0, False, False),
            ("run.seed", self.run.seed, 0, 2**32 - 1, False, False),
        ]  # fmt: skip
        for key, value, low, high, low_open, high_open in ranges:
            error = None if value is None else out_of_range(key, value, low, high, low_open, high_open)
            if error:
                raise ScenarioError(f"{self.name}: {error}")
        if d.push_impulse > 0.0 and any(d.push_force):
            raise ScenarioError(
                f"{self.name}: give the push as disturbance.push_force or as disturbance.push_impulse, not both"
            )
        if d.push_impulse > 0.0 and d.push_duration <= 0.0:
            raise ScenarioError(f"{self.name}: disturbance.push_impulse needs a disturbance.push_duration > 0")
        if d.push_impulse > MAX_PUSH_FORCE * d.push_duration:
            raise ScenarioError(
                f"{self.name}: disturbance.push_impulse {d.push_impulse:g} N s over {d.push_duration:g} s is more than "
                f"{MAX_PUSH_FORCE:g} N; lengthen disturbance.push_duration"
            )
        if d.push_body not in PUSH_BODIES:
            raise ScenarioError(
                f"{self.name}: disturbance.push_body must be one of {', '.join(PUSH_BODIES)}, got {d.push_body!r}"
            )
        for f in dataclasses.fields(self.figures):
            if re.fullmatch(r"[0-9a-z]{0,8}", getattr(self.figures, f.name)) is None:
                raise ScenarioError(
                    f"{self.name}: figures.{f.name} must be up to 8 lowercase letters and digits (a file name part)"
                )


def _contact_ranges(kind: str, c: ContactConfig) -> list[tuple[str, float, float, float, bool, bool]]:
    """The physical ranges of one kind of contact's limits (`Scenario`'s range rows)."""
    key = f"contact.{kind}"
    rows = [
        (f"{key}.max_normal_force", c.max_normal_force, 0.0, 10000.0, True, False),
        (f"{key}.min_normal_force", c.min_normal_force, 0.0, min(c.max_normal_force, 1000.0), False, False),
    ]
    if isinstance(c, SurfaceContactConfig):
        rows += [
            (f"{key}.torsion_coefficient", c.torsion_coefficient, 0.0, 0.2, False, False),
            (f"{key}.cop_margin", c.cop_margin, 0.0, 0.06, False, True),
        ]
    return rows


# Keys renamed on 2026-12-18 ([contact] became each contact kind's configuration): an old key in a file or a
# --set names its new one, and a recorded run's scenario (metrics.json) is read with them renamed (`renamed`).
RENAMED_KEYS = {
    "contact.foot_cop_margin": "contact.feet.cop_margin",
    "contact.foot_min_normal_force": "contact.feet.min_normal_force",
    "contact.hand_max_normal_force": "contact.hands.max_normal_force",
    "contact.hand_min_normal_force": "contact.hands.min_normal_force",
    "contact.seat_min_normal_force": "contact.seat.min_normal_force",
    "contact.standing_cop_margin": "strategy.standing_cop_margin",
}


def renamed(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of a scenario's parsed data with the keys of `RENAMED_KEYS` moved to their new names, and a
    scene recorded before 2026-12-22 (one flat table for every kind, its ``kind`` picking the keys read; a
    chair's armrests under ``initial.hand_spacing``) cut to its kind's keys."""
    out = copy.deepcopy(data)
    for old, new in RENAMED_KEYS.items():
        section, key = old.split(".")
        if key in out.get(section, {}):
            value = out[section].pop(key)
            *path, leaf = new.split(".")
            node = out
            for part in path:
                node = node.setdefault(part, {})
            node[leaf] = value
    scene = out.get("scene")
    kind = scene.get("kind", WallScene.kind) if isinstance(scene, dict) else None
    if isinstance(kind, str) and kind in SCENES:  # else the scene's own check names what is wrong
        assert isinstance(scene, dict)
        cls = SCENES[kind]
        if cls is ChairScene and "armrest_spacing" not in scene and "hand_spacing" in out.get("initial", {}):
            scene["armrest_spacing"] = out["initial"]["hand_spacing"]
        out["scene"] = {k: v for k, v in scene.items() if k in _section_types(cls)}
    return out


def _unknown(dotted: str, known: str = "") -> ScenarioError:
    if dotted in RENAMED_KEYS:
        return ScenarioError(f"key {dotted!r} is now {RENAMED_KEYS[dotted]!r}")
    return ScenarioError(f"unknown key {dotted!r}" + (f" (known: {known})" if known else ""))


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"{key} must be a table")
        return _build(tp, value, key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ScenarioError(f"{key} must be a list of {len(args)} numbers, got {value!r}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin in (types.UnionType, typing.Union):
        if tp == Scene:
            return _scene(value, key)
        given = _optional(tp)
        if given is None:
            raise ScenarioError(f"{key}: unsupported type")
        return None if value is None else _convert(value, given, key)  # None (a record's null): not given
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(f"{key} must be a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{key} must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{key} must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{key} must be a string, got {value!r}")
        return value
    raise ScenarioError(f"{key}: unsupported type {_type_name(tp)}")


def _build(cls: Any, data: dict[str, Any], prefix: str) -> Any:
    hints = _field_types(cls)
    kwargs = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in hints:
            raise _unknown(dotted, ", ".join(sorted(f"{prefix}.{n}" if prefix else n for n in hints)))
        kwargs[key] = _convert(value, hints[key], dotted)
    try:
        return cls(**kwargs)
    except ScenarioError:
        raise
    except UprightError as exc:  # a stage's configuration checks its own fields, its message naming the key
        raise ScenarioError(str(exc)) from None


def _field_types(cls: Any) -> dict[str, Any]:
    """The type of each field of a dataclass that its constructor takes (a scene's ``kind`` it does not)."""
    init = {f.name for f in dataclasses.fields(cls) if f.init}
    return {k: v for k, v in _section_types(cls).items() if k in init}


def _optional(tp: Any) -> Any:
    """``X`` for ``X | None`` (a key whose default is derived, e.g. from the robot's size), else None."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (types.UnionType, typing.Union) and len(args) == 2 and type(None) in args:
        return args[0] if args[1] is type(None) else args[1]
    return None


def _scene(value: Any, key: str) -> Scene:
    """A scene from its table: ``kind`` (default ``wall``) picks the type, whose fields are the other keys."""
    if not isinstance(value, dict):
        raise ScenarioError(f"{key} must be a table")
    kind = value.get("kind", WallScene.kind)
    if not isinstance(kind, str) or kind not in SCENES:
        raise ScenarioError(f"{key}.kind must be one of {', '.join(SCENES)}, got {kind!r}")
    cls = SCENES[kind]
    keys = _field_types(cls)
    for name in value:
        if name != "kind" and name not in keys:
            known = ", ".join(f"{key}.{n}" for n in sorted(keys))
            raise ScenarioError(f"{key}.{name} is not a key of a {kind} scene (its keys: {key}.kind, {known})")
    scene: Scene = _build(cls, {k: v for k, v in value.items() if k != "kind"}, key)
    return scene


def _section_types(node: Any) -> dict[str, Any]:
    """The keys of a section (a dataclass, or the `Scene` union: the keys of any of its types) and their
    types; empty for a leaf."""
    if node == Scene:
        out: dict[str, Any] = {}
        for cls in SCENES.values():
            out |= _section_types(cls)
        return out
    if dataclasses.is_dataclass(node):
        hints = typing.get_type_hints(node)
        return {f.name: hints[f.name] for f in dataclasses.fields(node)}
    return {}


def _is_section(node: Any) -> bool:
    return node == Scene or dataclasses.is_dataclass(node)


def json_sha256(data: Any) -> str:
    """The SHA-256 of ``data`` as canonical JSON (sorted keys): a scenario's or a file's fingerprint."""
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def scenario_with(data: dict[str, Any], overrides: list[str]) -> Scenario:
    """A `Scenario` from a scenario file's parsed TOML with ``KEY=VALUE`` overrides applied, every key checked;
    an ``initial`` key that its scene does not read (`InitialSection.SCENE_KEYS`) is refused."""
    merged = apply_overrides(data, overrides)
    scenario = scenario_from_dict(merged)
    for key in merged.get("initial", {}):
        reader = InitialSection.SCENE_KEYS.get(key)
        if reader is not None and not isinstance(scenario.scene, reader):
            hint = " (on a chair the hands go on the armrests: scene.armrest_spacing)" if key == "hand_spacing" else ""
            raise ScenarioError(
                f"{scenario.name}: initial.{key} is read on a {reader.kind} only, "  # type: ignore[attr-defined]
                f"and the scene is a {scenario.scene.kind}{hint}"
            )
    return scenario


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """A `Scenario` from parsed TOML, every key checked."""
    scenario: Scenario = _build(Scenario, data, "")
    return scenario


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b=value`` -> (["a", "b"], value parsed as TOML; a bare word is a string)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    path = key.strip().split(".")
    if not all(path):
        raise ScenarioError(f"--set {text!r}: empty key")
    raw = raw.strip()
    if "\n" in raw or "\r" in raw:
        raise ScenarioError(f"--set {key.strip()}: the value must be on one line")
    if not raw:
        raise ScenarioError(f"--set {text!r}: no value")
    try:
        parsed = tomllib.loads(f"v = {raw}")
    except tomllib.TOMLDecodeError:
        return path, raw  # a bare word is a string (e.g. --set scene.kind=chair)
    return path, parsed["v"]


def field_type(dotted: str) -> Any:
    """The type of a scenario key (``initial.com_x`` -> float); `ScenarioError` for a key that is no field
    (of any scene, for a ``scene.`` key)."""
    node: Any = Scenario
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        hints = _section_types(node)
        if part not in hints or (i < len(parts) - 1 and not _is_section(hints[part])):
            raise ScenarioError(f"unknown key {dotted!r}")
        node = hints[part]
    if _is_section(node):
        raise ScenarioError(f"{dotted!r} is a section, not a key")
    return _optional(node) or node


def key_value(scenario: Scenario, dotted: str) -> Any:
    """The value of a scenario key (``initial.com_x`` -> 0.23); `ScenarioError` for a key its scene has not."""
    node: Any = scenario
    for part in dotted.split("."):
        if not hasattr(node, part):
            raise ScenarioError(f"{scenario.name}: its {scenario.scene.kind} scene has no key {dotted!r}")
        node = getattr(node, part)
    return node


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of ``data`` with each ``KEY=VALUE`` applied (the key must exist in `Scenario`); ``data`` itself,
    nested tables too (``[contact.feet]``), is left as it was: a sweep applies every cell's overrides to one."""
    out = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node: Any = Scenario
        for part in path[:-1]:
            hints = _section_types(node)
            if part not in hints or not _is_section(hints[part]):
                raise _unknown(".".join(path))
            node = hints[part]
        hints = _section_types(node)
        if path[-1] not in hints or _is_section(hints[path[-1]]):
            known = ", ".join(sorted(f"{'.'.join(path[:-1])}.{n}" for n in hints))
            raise _unknown(".".join(path), known if path[:-1] else "")
        target = out
        for part in path[:-1]:
            target = target.setdefault(part, {})
        target[path[-1]] = value
    return out


def load_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(f"scenario file not found: {path}") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path} is a directory, not a scenario file") from None
    except PermissionError:
        raise ScenarioError(f"{path}: permission denied") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text (TOML) file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None

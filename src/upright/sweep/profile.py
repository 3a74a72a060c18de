"""Randomization profiles: what a sweep draws for each trial, as scenario overrides.

A profile is a TOML file (shipped ones in ``upright/sweep/profiles/``, listed by ``upright sweep --profiles``):

    description = "..."
    [fixed]                     # keys set to one value in every trial
    "robot.sim_link_mass_spread" = 0.05
    [uniform]                   # keys drawn uniformly from [low, high] (integer keys: whole numbers, both ends)
    "scene.floor_friction" = [0.6, 1.0]
    [offset]                    # added to the trial's value (scenario, --set or grid cell), uniform in [low, high]
    "initial.com_x" = [-0.01, 0.01]
    [shove]                     # a horizontal push on the torso in a random direction, in some trials
    probability = 0.5
    velocity = [0.033, 0.11]    # m/s: the impulse is the robot's mass times this (or impulse = [3.0, 10.0], N s)
    time = [0.2, 3.0]           # s, its start
    duration = 0.1              # s; the force is impulse / duration

A shove given as ``velocity`` changes the robot's CoM velocity by that much whatever its mass, and so its DCM by
about the same fraction of its feet's length on a 33 kg G1 as on a 90 kg Talos (b = sqrt(z/g) and the soles
scale together); a shove given as ``impulse`` is the same force on every robot.

Every draw is made from the trial's own generator, so a trial's overrides are a pure function of its seed. A
key that the scenario does not have (a seat's friction on a wall) is drawn all the same and left out of the
trial's overrides: every scenario gets the same draws of the keys it has.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from upright.scenarios.config import Scenario, ScenarioError, field_type, key_value, shove_force
from upright.sweep.grid import format_value

PROFILE_DIR = Path(__file__).parent / "profiles"
SHOVE_KEYS = ("disturbance.push_force", "disturbance.push_time", "disturbance.push_duration")
# a profile's shove sets push_force: a push given as an impulse too would be two pushes in one
SHOVE_CLASH_KEYS = (*SHOVE_KEYS, "disturbance.push_impulse", "disturbance.push_angle")


@dataclass(frozen=True)
class Shove:
    """A horizontal shove: with ``probability``, an impulse uniform in ``impulse`` (N s, or, with
    ``per_kilogram``, m/s times the robot's mass), starting at a time (s) uniform in ``time``, lasting
    ``duration`` (s), in a direction uniform over the circle."""

    probability: float
    impulse: tuple[float, float]
    time: tuple[float, float]
    duration: float
    per_kilogram: bool = False


@dataclass(frozen=True)
class Profile:
    """A randomization profile (see the module docstring)."""

    name: str
    description: str
    fixed: tuple[tuple[str, Any], ...] = ()
    uniform: tuple[tuple[str, float, float], ...] = ()
    offset: tuple[tuple[str, float, float], ...] = ()
    shove: Shove | None = None

    @property
    def drawn_keys(self) -> tuple[str, ...]:
        """The keys this profile sets outright (not the offsets, which add to the trial's value)."""
        keys = [k for k, _ in self.fixed] + [k for k, _, _ in self.uniform]
        return tuple(keys) + (SHOVE_CLASH_KEYS if self.shove is not None else ())

    def draw(self, rng: np.random.Generator, base: Scenario) -> list[str]:
        """One trial's overrides (``KEY=VALUE``), drawn from ``rng``; offsets are added to ``base``'s values."""
        out = [f"{key}={_toml(value)}" for key, value in self.fixed if has_key(base, key)]
        for key, low, high in self.uniform:
            if field_type(key) is int:
                value = str(int(rng.integers(int(low), int(high) + 1)))
            else:
                value = format_value(rng.uniform(low, high))
            if has_key(base, key):
                out.append(f"{key}={value}")
        for key, low, high in self.offset:
            offset = rng.uniform(low, high)
            if has_key(base, key):
                out.append(f"{key}={format_value(value_of(base, key) + offset)}")
        if self.shove is not None:
            s = self.shove
            hit = rng.uniform() < s.probability
            impulse, start, angle = rng.uniform(*s.impulse), rng.uniform(*s.time), rng.uniform(0.0, 2.0 * math.pi)
            if s.per_kilogram:
                impulse *= robot_mass(base.robot.name)
            if hit:
                fx, fy, _ = (format_value(f) for f in shove_force(impulse, s.duration, angle))
                out += [
                    f"disturbance.push_force=[{fx}, {fy}, 0.0]",
                    f"disturbance.push_time={format_value(start)}",
                    f"disturbance.push_duration={format_value(s.duration)}",
                ]
            else:
                out.append("disturbance.push_duration=0.0")
        return out

    def extremes(self, base: Scenario) -> tuple[list[str], list[str]]:
        """The overrides with every range at its low end, and at its high end (to check them before a sweep)."""
        low = [f"{k}={_toml(v)}" for k, v in self.fixed if has_key(base, k)]
        high = list(low)
        for key, lo, hi in self.uniform:
            if not has_key(base, key):
                continue
            cast = (lambda x: str(int(x))) if field_type(key) is int else format_value
            low.append(f"{key}={cast(lo)}")
            high.append(f"{key}={cast(hi)}")
        for key, lo, hi in self.offset:
            if not has_key(base, key):
                continue
            low.append(f"{key}={format_value(value_of(base, key) + lo)}")
            high.append(f"{key}={format_value(value_of(base, key) + hi)}")
        return low, high


def value_of(scenario: Scenario, key: str) -> float:
    """The number a key has in ``scenario``; a ``strategy.`` key left to the robot's size (None) is given the
    value the run derives for its robot (`StandUpConfig.sized`)."""
    value = key_value(scenario, key)
    if value is None and key.startswith("strategy."):
        value = scenario.strategy.sized(key.removeprefix("strategy."), standing_com_height(scenario.robot.name))
    return float(value)


def has_key(scenario: Scenario, key: str) -> bool:
    """Whether ``scenario`` has the key (a wall scenario has no ``scene.seat_friction``)."""
    try:
        key_value(scenario, key)
    except ScenarioError:
        return False
    return True


@cache
def _robot(name: str) -> Any:
    from upright.model import RobotModel
    from upright.robots import get_robot_spec

    return RobotModel(get_robot_spec(name))


def robot_mass(name: str) -> float:
    """The nominal mass (kg) of a registered robot (its control model's)."""
    return float(_robot(name).mass)


def standing_com_height(name: str) -> float:
    """The standing CoM height (m) of a registered robot (its control model's)."""
    return float(_robot(name).standing_com_height)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return format_value(value) if isinstance(value, float) else str(value)


def profile_names() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def _pair(value: Any, where: str) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2
    ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)
    if not ok:
        raise ScenarioError(f"{where} must be [low, high] (two numbers), got {value!r}")
    low, high = float(value[0]), float(value[1])
    if low > high:
        raise ScenarioError(f"{where}: low {low:g} > high {high:g}")
    return low, high


def _number_key(key: str, where: str) -> type:
    tp = field_type(key)
    if tp not in (float, int):
        raise ScenarioError(f"{where}: {key} is not a number key")
    return tp  # type: ignore[no-any-return]


def profile_from_dict(name: str, data: dict[str, Any]) -> Profile:
    """A `Profile` from parsed TOML, every section, key and range checked (`ScenarioError` names it)."""
    known = {"description", "fixed", "uniform", "offset", "shove"}
    for section in data:
        if section not in known:
            raise ScenarioError(f"profile {name}: unknown section {section!r} (known: {', '.join(sorted(known))})")
    fixed = []
    for key, value in data.get("fixed", {}).items():
        field_type(key)
        fixed.append((key, value))
    uniform = []
    for key, value in data.get("uniform", {}).items():
        where = f"profile {name}: uniform.{key}"
        tp = _number_key(key, where)
        low, high = _pair(value, where)
        if tp is int and (low != round(low) or high != round(high)):
            raise ScenarioError(f"{where}: {key} is an integer key, give whole numbers")
        uniform.append((key, low, high))
    offset = []
    for key, value in data.get("offset", {}).items():
        where = f"profile {name}: offset.{key}"
        if _number_key(key, where) is not float:
            raise ScenarioError(f"{where}: an offset needs a real-valued key")
        offset.append((key, *_pair(value, where)))
    keys = [k for k, _ in fixed] + [k for k, _, _ in uniform] + [k for k, _, _ in offset]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"profile {name}: a key appears in two sections")
    shove = None
    if "shove" in data:
        s = data["shove"]
        size = "velocity" if isinstance(s, dict) and "velocity" in s else "impulse"
        allowed = {"probability", size, "time", "duration"}
        if not isinstance(s, dict) or set(s) != allowed:
            raise ScenarioError(
                f"profile {name}: [shove] needs exactly probability, time, duration and one of impulse (N s) or "
                f"velocity (m/s)"
            )
        p, d = s["probability"], s["duration"]
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
            raise ScenarioError(f"profile {name}: shove.probability must be in [0, 1], got {p!r}")
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0.0 < d <= 1.0:
            raise ScenarioError(f"profile {name}: shove.duration must be in (0, 1] s, got {d!r}")
        impulse, time = (
            _pair(s[size], f"profile {name}: shove.{size}"),
            _pair(s["time"], f"profile {name}: shove.time"),
        )
        if impulse[0] < 0 or time[0] < 0:
            raise ScenarioError(f"profile {name}: shove.{size} and shove.time must be >= 0")
        shove = Shove(float(p), impulse, time, float(d), per_kilogram=size == "velocity")
    if any(k in SHOVE_CLASH_KEYS for k in keys) and shove is not None:
        raise ScenarioError(f"profile {name}: the [shove] section sets the disturbance keys itself")
    return Profile(name, str(data.get("description", "")), tuple(fixed), tuple(uniform), tuple(offset), shove)


def load_profile(name_or_path: str) -> Profile:
    """A shipped profile by name, or a profile file by path (an argument with ``/`` or ending in ``.toml``)."""
    if "/" in name_or_path or name_or_path.endswith(".toml"):
        path = Path(name_or_path)
    elif name_or_path in profile_names():
        path = PROFILE_DIR / f"{name_or_path}.toml"
    else:
        raise ScenarioError(f"unknown profile {name_or_path!r} (known: {', '.join(profile_names())}, or a .toml file)")
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"profile file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read profile {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    return profile_from_dict(path.stem, data)

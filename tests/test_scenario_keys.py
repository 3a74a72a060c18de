"""Every scenario key is read by what a run builds and runs: a key that nothing uses cannot exist."""

from __future__ import annotations

import dataclasses
import functools
import typing
from typing import Any

from upright.scenarios import load_scenario
from upright.scenarios.build import build
from upright.scenarios.config import Scenario
from upright.scenarios.run import record
from upright.sim.scene import ChairScene, WallScene


class _Reads:
    """A section that records which of its fields are read."""

    def __init__(self, section: Any, prefix: str, seen: set[str]) -> None:
        self._section, self._prefix, self._seen = section, prefix, seen

    @property  # type: ignore[misc]
    def __class__(self) -> type:  # isinstance(recorder, WallScene) as for the section (a scene's type picks code)
        return type(self._section)

    def __getattr__(self, name: str) -> Any:
        method = getattr(type(self._section), name, None)
        if callable(method):  # a section's method reads its fields through the recorder too
            return functools.partial(method, self)
        if isinstance(method, property):  # and so does a property
            return method.fget(self)  # type: ignore[misc]
        self._seen.add(f"{self._prefix}.{name}")
        return getattr(self._section, name)


def _leaf_keys(*scenes: type) -> set[str]:
    """Every key of the scenario's sections, the scene's of the types ``scenes`` (its ``kind`` aside)."""
    hints = typing.get_type_hints(Scenario)
    sections = [(section, tp) for section, tp in hints.items() if dataclasses.is_dataclass(tp)]
    sections += [("scene", tp) for tp in scenes]
    return {f"{section}.{f.name}" for section, tp in sections for f in dataclasses.fields(tp) if f.init}


def _keys_read(name: str, *sets: str) -> set[str]:
    """The keys read by building and running a scenario for 1.5 s: through its push, switch and the strategy's
    standing phase (wall from 1.18 s; a section is the configuration of its stage, whose fields are read when
    it acts)."""
    scenario = load_scenario(name, ["run.duration=1.5", *sets])
    seen: set[str] = set()
    for f in dataclasses.fields(Scenario):
        value = getattr(scenario, f.name)
        if dataclasses.is_dataclass(value):  # the scene too: a `WallScene` or a `ChairScene`
            object.__setattr__(scenario, f.name, _Reads(value, f.name, seen))
    built = build(scenario)
    record(built)
    return seen


def test_every_key_is_read_by_a_wall_or_a_chair_run() -> None:
    pushed = ("disturbance.push_duration=0.02", "disturbance.push_time=0.01")  # the push's force, read when it acts
    read = _keys_read("wall", *pushed) | _keys_read("chair", "scene.seat_height=0.42")  # perched: its hands' key
    # and with the paper's switch, the DCM outside the shrunk support then: (20) acts, and `cam.rising_weight`
    # (the weight there; `cam.inside_weight` elsewhere in the rise) is read
    read |= _keys_read("wall", "strategy.switch_vrp_on_feet=false")
    # and shoved backward once standing still (the standing phase from 1.25 s): the arm swing plays; standing
    # 5 mm further back, its keys are read
    shoved = ("disturbance.push_time=2.0", "disturbance.push_duration=0.1", "disturbance.push_impulse=30",
              "disturbance.push_angle=180", "strategy.standing_com_x=-0.005")  # fmt: skip
    read |= _keys_read("wall", *shoved, "run.duration=2.3")
    keys = _leaf_keys(WallScene, ChairScene)
    figures = {k for k in keys if k.startswith("figures.")}  # read by the plots (tests/test_standup.py)
    assert keys - figures - read == set()


def test_a_renamed_key_names_its_new_name_and_old_records_still_load() -> None:
    import pytest

    from upright.scenarios.config import ScenarioError, renamed, scenario_from_dict

    with pytest.raises(ScenarioError, match="'contact.hand_max_normal_force' is now 'contact.hands.max_normal_force'"):
        load_scenario("wall", ["contact.hand_max_normal_force=50"])
    old = {"contact": {"foot_cop_margin": 0.02, "hand_max_normal_force": 50.0, "standing_cop_margin": 0.01}}
    scenario = scenario_from_dict(renamed(old))  # a metrics.json written before the rename
    assert scenario.contact.feet.cop_margin == 0.02 and scenario.contact.hands.max_normal_force == 50.0
    assert scenario.strategy.standing_cop_margin == 0.01
    assert old["contact"]["foot_cop_margin"] == 0.02  # the record itself is left as it was


def test_overrides_leave_the_loaded_file_as_it_was() -> None:
    """A sweep applies each cell's overrides to one loaded file: a nested key set for one cell must not stay
    set for the next."""
    from upright.scenarios import read_scenario
    from upright.scenarios.config import scenario_with

    data = read_scenario("wall")
    first = scenario_with(data, ["contact.hands.max_normal_force=30", "wbc.qp.regularization=0.01"])
    second = scenario_with(data, [])
    assert first.contact.hands.max_normal_force == 30.0 and first.wbc.qp.regularization == 0.01
    assert second.contact.hands.max_normal_force == 1000.0 and second.wbc.qp.regularization == 1e-4


def test_the_scene_is_a_type_whose_keys_are_its_own() -> None:
    """``kind`` picks the scene's type; a key of another scene, or an ``initial`` key its scene does not read,
    is refused naming the key; a record written when ``[scene]`` was one flat table still loads."""
    import pytest

    from upright.scenarios.config import ScenarioError, renamed, scenario_from_dict

    assert isinstance(load_scenario("wall").scene, WallScene)
    chair = load_scenario("chair", ["scene.armrest_spacing=0.7"]).scene
    assert isinstance(chair, ChairScene) and chair.armrest_spacing == 0.7
    with pytest.raises(ScenarioError, match=r"scene.seat_height is not a key of a wall scene \(its keys: scene.kind"):
        load_scenario("wall", ["scene.seat_height=0.4"])
    with pytest.raises(ScenarioError, match="scene.wall_distance is not a key of a chair scene"):
        load_scenario("wall", ["scene.kind=chair"])  # the file's wall keys do not fit a chair
    with pytest.raises(ScenarioError, match="scene.kind must be one of floor, wall, chair, got 'stairs'"):
        load_scenario("wall", ["scene.kind=stairs"])
    with pytest.raises(ScenarioError, match=r"scene.kind must be one of floor, wall, chair, got \[1\]"):
        scenario_from_dict(renamed({"scene": {"kind": [1]}}))  # not a name (and unhashable)
    with pytest.raises(ScenarioError, match=r"initial.hand_spacing is read on a wall only.*scene.armrest_spacing"):
        load_scenario("chair", ["initial.hand_spacing=0.7"])
    with pytest.raises(ScenarioError, match="initial.hand_x is read on a chair only"):
        load_scenario("wall", ["initial.hand_x=-0.1"])
    with pytest.raises(ScenarioError, match="initial.perch_hand_ratio is read on a chair only"):
        load_scenario("wall", ["initial.perch_hand_ratio=1.5"])
    with pytest.raises(ScenarioError, match=r"initial.perch_hand_ratio must be in \[0, 3\]"):
        load_scenario("chair", ["initial.perch_hand_ratio=4"])
    flat = {"scene": {"kind": "chair", "wall_distance": 0.8, "seat_height": 0.4}, "initial": {"hand_spacing": 0.7}}
    old = scenario_from_dict(renamed(flat)).scene
    assert isinstance(old, ChairScene) and old.seat_height == 0.4 and old.armrest_spacing == 0.7

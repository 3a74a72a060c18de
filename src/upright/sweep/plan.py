"""A sweep's plan: from (scenario, grid, profile, trials, --set, seed) to the list of trials, every input
checked before the first trial runs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from upright.scenarios import read_scenario
from upright.scenarios.config import Scenario, ScenarioError, json_sha256, scenario_with
from upright.sweep.grid import GridAxis, grid_cells
from upright.sweep.profile import Profile, load_profile, value_of
from upright.sweep.trial import Trial, draw_generator, trial_seed

MAX_TRIALS = 100_000


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs. ``scenario``: a shipped name or a .toml path; ``grid``: the ``KEY=START:STOP:N``
    texts; ``profile``: a profile name or path (None: no randomization); ``trials`` per cell; ``sets``: the
    ``KEY=VALUE`` overrides of every trial; ``seed``: the sweep seed."""

    scenario: str
    grid: tuple[str, ...] = ()
    profile: str | None = None
    trials: int = 1
    sets: tuple[str, ...] = ()
    seed: int = 0

    def as_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "grid": list(self.grid),
            "profile": self.profile,
            "trials": self.trials,
            "sets": list(self.sets),
            "seed": self.seed,
        }


@dataclass(frozen=True)
class Plan:
    """The checked sweep: the scenario file's content as read once (``data``; every trial runs from it, so an
    edit of the file during the sweep changes nothing) and its SHA-256, the axes, the cells (grid values), the
    default start's value of each key, the scenario as it stands without the grid, and every trial."""

    spec: SweepSpec
    data: dict[str, Any]
    data_sha256: str
    axes: tuple[GridAxis, ...]
    cells: tuple[tuple[float, ...], ...]
    defaults: tuple[float, ...]
    base: Scenario
    profile: Profile | None
    trials: tuple[Trial, ...]


def make_plan(spec: SweepSpec) -> Plan:
    """Check every input and list the trials; `ScenarioError` (one line) for the first thing wrong."""
    if not 1 <= spec.trials <= MAX_TRIALS:
        raise ScenarioError(f"--trials must be from 1 to {MAX_TRIALS}, got {spec.trials}")
    if spec.seed < 0:
        raise ScenarioError(f"--seed must be >= 0, got {spec.seed}")
    data = read_scenario(spec.scenario)
    base = scenario_with(data, list(spec.sets))
    axes = tuple(GridAxis.parse(text) for text in spec.grid)
    cells = tuple(grid_cells(axes))
    if len(cells) * spec.trials > MAX_TRIALS:
        raise ScenarioError(f"the sweep has {len(cells) * spec.trials} trials, more than {MAX_TRIALS}")
    profile = load_profile(spec.profile) if spec.profile is not None else None
    set_keys = {text.split("=", 1)[0].strip() for text in spec.sets}
    grid_keys = {a.key for a in axes}
    if set_keys & grid_keys:
        raise ScenarioError(f"{', '.join(sorted(set_keys & grid_keys))}: both swept by --grid and set by --set")
    if profile is not None:
        clash = (set_keys | grid_keys) & set(profile.drawn_keys)
        if clash:
            raise ScenarioError(
                f"{', '.join(sorted(clash))}: drawn by profile {profile.name} and also given by --grid or --set"
            )
    trials = []
    for c, cell in enumerate(cells):
        cell_sets = [axis.override(x) for axis, x in zip(axes, cell, strict=True)]
        fixed = list(spec.sets) + cell_sets
        scenario = scenario_with(data, fixed)  # the cell's values in range
        if profile is not None:
            for extreme in profile.extremes(scenario):
                try:
                    scenario_with(data, fixed + extreme)
                except ScenarioError as exc:
                    raise ScenarioError(f"profile {profile.name}: {exc}") from None
        for j in range(spec.trials):
            index = c * spec.trials + j
            seed = trial_seed(spec.seed, index)
            draws = profile.draw(draw_generator(seed), scenario) if profile is not None else []
            trials.append(Trial(index, c, seed, tuple(fixed + draws + [f"run.seed={seed}"])))
    defaults = tuple(value_of(base, a.key) for a in axes)
    return Plan(spec, data, json_sha256(data), axes, cells, defaults, base, profile, tuple(trials))

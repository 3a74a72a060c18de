"""Scenario files shipped with `upright` (TOML, one per scenario) and the registry that finds them."""

from __future__ import annotations

from pathlib import Path

from upright.scenarios.config import Scenario, ScenarioError, apply_overrides, load_toml, scenario_from_dict

SCENARIO_DIR = Path(__file__).parent


def scenario_names() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    """A shipped scenario by name, or a scenario file by path, with ``KEY=VALUE`` overrides applied."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():  # a directory named like a scenario (runs/chair) is not a file
        data = load_toml(path)
    elif name_or_path in scenario_names():
        data = load_toml(SCENARIO_DIR / f"{name_or_path}.toml")
    else:
        raise ScenarioError(f"unknown scenario {name_or_path!r} (known: {', '.join(scenario_names())})")
    return scenario_from_dict(apply_overrides(data, overrides or []))


def describe(name: str) -> str:
    """The one-line description of a shipped scenario."""
    return str(load_toml(SCENARIO_DIR / f"{name}.toml").get("description", ""))


__all__ = ["Scenario", "ScenarioError", "describe", "load_scenario", "scenario_names"]

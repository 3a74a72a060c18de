"""Scenario files shipped with `upright` (TOML, one per scenario) and the registry that finds them."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from upright.scenarios.config import Scenario, ScenarioError, load_toml, scenario_with

SCENARIO_DIR = Path(__file__).parent


def scenario_names() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def is_path(name_or_path: str) -> bool:
    """A scenario argument names a file when it contains ``/`` or ends in ``.toml``; else a shipped scenario
    (so that a file named ``wall`` in the current directory never shadows the shipped ``wall``)."""
    return "/" in name_or_path or name_or_path.endswith(".toml")


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    """A shipped scenario by name, or a scenario file by path (`is_path`), with ``KEY=VALUE`` overrides
    applied. A file with none of the scenario's sections is refused: it would silently run the defaults."""
    return scenario_with(read_scenario(name_or_path), overrides or [])


def read_scenario(name_or_path: str) -> dict[str, Any]:
    """The parsed TOML of a shipped scenario or a scenario file, before overrides (see `load_scenario`)."""
    if is_path(name_or_path):
        path = Path(name_or_path)
        data = load_toml(path)
        sections = {f.name for f in dataclasses.fields(Scenario)} - {"name", "description"}
        if not sections & set(data):
            raise ScenarioError(
                f"{path}: no scenario section ([{'], ['.join(sorted(sections))}]); see the shipped wall.toml"
            )
    elif name_or_path in scenario_names():
        data = load_toml(SCENARIO_DIR / f"{name_or_path}.toml")
    else:
        raise ScenarioError(
            f"unknown scenario {name_or_path!r} (known: {', '.join(scenario_names())}; a file needs a / or .toml, "
            f"e.g. ./{name_or_path}.toml)"
        )
    return data


def describe(name: str) -> str:
    """The one-line description of a shipped scenario."""
    return str(load_toml(SCENARIO_DIR / f"{name}.toml").get("description", ""))


__all__ = ["Scenario", "ScenarioError", "describe", "load_scenario", "read_scenario", "scenario_names"]

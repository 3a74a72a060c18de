"""A sweep's grid: up to three scenario keys, each over evenly spaced values; the cells are their product."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from upright.scenarios.config import ScenarioError, field_type

MAX_AXES = 3


def format_value(x: float) -> str:
    """A grid value as a `--set` value: 12 significant digits, so that 0.2 stays 0.2 after ``linspace``."""
    return f"{float(x):.12g}"


@dataclass(frozen=True)
class GridAxis:
    """One swept key and its values (in the key's unit)."""

    key: str
    values: tuple[float, ...]

    @classmethod
    def parse(cls, text: str) -> GridAxis:
        """``KEY=START:STOP:N``: N evenly spaced values from START to STOP, both included (N = 1: START)."""
        if "=" not in text:
            raise ScenarioError(f"--grid {text!r}: expected KEY=START:STOP:N")
        key, spec = (part.strip() for part in text.split("=", 1))
        parts = spec.split(":")
        if len(parts) != 3:
            raise ScenarioError(f"--grid {text!r}: expected KEY=START:STOP:N")
        try:
            start, stop = float(parts[0]), float(parts[1])
            n = int(parts[2])
        except ValueError:
            raise ScenarioError(f"--grid {text!r}: START and STOP must be numbers and N a whole number") from None
        if not (np.isfinite(start) and np.isfinite(stop)):
            raise ScenarioError(f"--grid {text!r}: START and STOP must be finite")
        if n < 1:
            raise ScenarioError(f"--grid {text!r}: N must be at least 1, got {n}")
        tp = field_type(key)
        if tp not in (float, int):
            name = getattr(tp, "__name__", str(tp))
            raise ScenarioError(f"--grid {key}: the key is a {name}, not a number; set it with --set")
        values = tuple(float(format_value(x)) for x in np.linspace(start, stop, n))
        if tp is int and any(v != round(v) for v in values):
            raise ScenarioError(f"--grid {text!r}: {key} is an integer key and the grid gives fractions")
        return cls(key, values)

    def override(self, value: float) -> str:
        tp = field_type(self.key)
        return f"{self.key}={int(round(value)) if tp is int else format_value(value)}"


def grid_cells(axes: tuple[GridAxis, ...]) -> list[tuple[float, ...]]:
    """The cells of the grid, the last axis varying fastest; one empty cell when there is no axis."""
    if len(axes) > MAX_AXES:
        raise ScenarioError(f"--grid: at most {MAX_AXES} keys, got {len(axes)}")
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"--grid: a key is given twice ({', '.join(keys)})")
    return list(itertools.product(*(a.values for a in axes)))

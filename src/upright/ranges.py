"""Physical ranges of configuration values: the one check and message every section uses."""

from __future__ import annotations

import math


def out_of_range(key: str, value: float, low: float, high: float, low_open: bool, high_open: bool) -> str | None:
    """``"<key> must be in [low, high), got <value>"`` when ``value`` lies outside the interval (each end open
    or closed as asked) or is not a number, else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        return f"{key} must be a number, got {value!r}"
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if not (below or above):
        return None
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    return f"{key} must be in {interval}, got {value:g}"

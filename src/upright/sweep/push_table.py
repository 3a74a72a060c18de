"""The push-recovery table of a sweep over a shove's direction and size: the largest impulse recovered in each
direction (the figure IHMC-style push-recovery studies report).

A sweep whose grid has both ``disturbance.push_angle`` (deg) and ``disturbance.push_impulse`` (N s) gets it,
e.g. ``upright sweep wall --grid disturbance.push_angle=0:315:8 --grid disturbance.push_impulse=20:40:5 --set
disturbance.push_time=3.5 --set disturbance.push_duration=0.1 --set run.duration=6``.

A trial is **recovered** when its run succeeds (`upright.metrics`: never fallen, only the feet touching, and
standing still again within 2 s of the shove's end) and its soles stay within `FLAT_FEET` degrees of level from
the shove's start on: a foot that rocks onto its toe or heel to survive is a failure, as a recovery "with the
feet flat" asks. A cell (direction, impulse) is recovered when every one of its trials ran and was. A
direction's figure is the largest impulse of the grid up to which every impulse tried was recovered (None when
the smallest was not): a larger impulse recovered above one that was not does not count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

ANGLE_KEY = "disturbance.push_angle"
IMPULSE_KEY = "disturbance.push_impulse"
FLAT_FEET = 1.0  # deg: the soles' largest tilt from the shove on for a recovery with the feet flat


def recovered(row: dict[str, Any]) -> bool:
    """Whether a sweep row (`upright.sweep.trial.run_trial`) is a recovery by the module docstring."""
    tilt = row.get("max_foot_tilt_after_push_deg")
    return row["status"] == "success" and tilt is not None and float(tilt) <= FLAT_FEET


@dataclass(frozen=True)
class PushTable:
    """Per direction ``angles[i]`` (deg) and impulse ``impulses[j]`` (N s): ``ran[i][j]`` trials run (not
    refused), ``recovered[i][j]`` of them recovered, ``trials[i][j]`` in all; ``largest[i]`` the direction's
    figure (N s, None: not even the smallest)."""

    angles: tuple[float, ...]
    impulses: tuple[float, ...]
    trials: tuple[tuple[int, ...], ...]
    ran: tuple[tuple[int, ...], ...]
    recovered: tuple[tuple[int, ...], ...]
    largest: tuple[float | None, ...]

    def as_json(self) -> dict[str, Any]:
        return {
            "flat_feet_deg": FLAT_FEET,
            "angles_deg": list(self.angles),
            "impulses_ns": list(self.impulses),
            "trials": [list(r) for r in self.trials],
            "ran": [list(r) for r in self.ran],
            "recovered": [list(r) for r in self.recovered],
            "largest_recovered_ns": list(self.largest),
        }


def push_table(rows: Sequence[dict[str, Any]], angles: Sequence[float], impulses: Sequence[float]) -> PushTable:
    """The table of ``rows`` (each with ``ANGLE_KEY`` and ``IMPULSE_KEY`` among its columns) over the grid's
    ``angles`` and ``impulses``; a cell with no rows (a sweep cut short) counts as not recovered."""
    ang, imp = tuple(float(a) for a in angles), tuple(sorted(float(i) for i in impulses))
    trials = [[0] * len(imp) for _ in ang]
    ran = [[0] * len(imp) for _ in ang]
    good = [[0] * len(imp) for _ in ang]
    for row in rows:
        i, j = ang.index(float(row[ANGLE_KEY])), imp.index(float(row[IMPULSE_KEY]))
        trials[i][j] += 1
        if row["status"] != "refused":
            ran[i][j] += 1
            good[i][j] += recovered(row)
    largest: list[float | None] = []
    for i in range(len(ang)):
        best = None
        for j, impulse in enumerate(imp):
            if trials[i][j] == 0 or good[i][j] < trials[i][j]:
                break
            best = impulse
        largest.append(best)
    freeze = lambda m: tuple(tuple(r) for r in m)  # noqa: E731
    return PushTable(ang, imp, freeze(trials), freeze(ran), freeze(good), tuple(largest))


def format_table(table: dict[str, Any]) -> list[str]:
    """The lines ``upright sweep`` prints of a table (`PushTable.as_json`, as ``summary.json`` holds it): each
    direction's figure, then each cell's recovered trials."""
    angles, impulses = table["angles_deg"], table["impulses_ns"]
    trials, good = table["trials"], table["recovered"]
    head = "".join(f"{a:>7g}°" for a in angles)
    lines = [
        f"  largest impulse recovered (N s; standing still again within 2 s on the feet alone, the soles within "
        f"{table['flat_feet_deg']:g} deg from the shove on):",
        f"    direction {head}",
        "    largest   " + "".join(f"{'-' if x is None else f'{x:g}':>8s}" for x in table["largest_recovered_ns"]),
    ]
    for j, impulse in enumerate(impulses):
        cells = "".join(
            f"{f'{good[i][j]}/{trials[i][j]}':>8s}" if trials[i][j] else f"{'.':>8s}" for i in range(len(angles))
        )
        lines.append(f"    {impulse:>6g} N s {cells}")
    return lines

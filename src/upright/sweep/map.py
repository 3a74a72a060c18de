"""The feasibility map of a sweep, drawn from its summary alone.

Two grid keys: one cell per grid point, coloured by success rate (red 0 to green 1), ``successes/run`` written
in it; a cell whose every trial was refused (the start cannot be held, or no posture reaches it) is grey and
hatched, and a cell with some refused trials says how many. The scenario's default start is marked with a
star (when it lies in the grid). A sweep over a shove's direction and impulse is coloured by the trials
recovered with the feet flat instead (`upright.sweep.push_table`). One key: success rate against the key with
its Wilson 95 % interval as error bars, refused points as grey crosses, the default as a dashed line. Three
keys: one panel of the first two per value of the third.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from upright.sweep.push_table import ANGLE_KEY, IMPULSE_KEY  # noqa: E402


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        half = 0.5 * (abs(v[0]) * 0.1 or 1.0)
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _panel(
    ax: Any,
    keys: Sequence[str],
    values: Sequence[Sequence[float]],
    cells: dict[tuple[float, ...], Any],
    default: Sequence[float | None],
    fixed: tuple[float, ...] = (),
) -> Any:
    xs, ys = values[0], values[1]
    rate = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            c = cells[(x, y, *fixed)]
            if c["run"]:
                rate[i, j] = c["success_rate"]
    image = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(rate), cmap="RdYlGn", vmin=0, vmax=1)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            c = cells[(x, y, *fixed)]
            if not c["run"]:
                w = np.diff(_edges(xs))[j]
                h = np.diff(_edges(ys))[i]
                ax.add_patch(
                    plt.Rectangle((x - w / 2, y - h / 2), w, h, facecolor="0.85", hatch="//", edgecolor="0.6", lw=0)
                )
                ax.text(x, y, "refused", ha="center", va="center", fontsize=7, color="0.3")
                continue
            text = f"{c['successes']}/{c['run']}"
            if c["refused"]:
                text += f"\n+{c['refused']} ref."
            ax.text(x, y, text, ha="center", va="center", fontsize=8)
    inside = [d is not None and e[0] <= d <= e[-1] for d, e in zip(default[:2], (_edges(xs), _edges(ys)), strict=True)]
    if all(inside):  # a default outside the grid would only stretch the axes
        ax.plot(default[0], default[1], marker="*", ms=16, mfc="none", mec="black", mew=1.5)
    ax.set_xlabel(keys[0])
    ax.set_ylabel(keys[1])
    return image


def _line(
    ax: Any, key: str, values: Sequence[float], cells: dict[tuple[float, ...], Any], default: float | None
) -> None:
    xs, rates, lo, hi, refused = [], [], [], [], []
    for x in values:
        c = cells[(x,)]
        if not c["run"]:
            refused.append(x)
            continue
        xs.append(x)
        rates.append(c["success_rate"])
        lo.append(c["success_rate"] - c["wilson95"][0])
        hi.append(c["wilson95"][1] - c["success_rate"])
        ax.annotate(
            f"{c['successes']}/{c['run']}",
            (x, c["success_rate"]),
            textcoords="offset points",
            xytext=(0, 8),
            ha="center",
            fontsize=7,
        )
    ax.errorbar(xs, rates, yerr=[lo, hi], fmt="o-", capsize=3, label="success (Wilson 95 %)")
    if refused:
        ax.plot(refused, np.zeros(len(refused)), "x", color="0.5", label="refused start")
    if default is not None:
        ax.axvline(default, color="black", ls="--", lw=0.8, label="default")
    ax.set_ylim(-0.05, 1.12)
    ax.set_xlabel(key)
    ax.set_ylabel("success rate")
    ax.legend(fontsize=7)


def _push_cells(keys: Sequence[str], pushes: dict[str, Any]) -> dict[tuple[float, ...], Any]:
    """The map's cells of a push sweep (`upright.sweep.push_table`): coloured by the trials recovered with the
    feet flat, not by the runs' success (a shove survived by rocking a foot succeeds but is not recovered)."""
    cells = {}
    for i, angle in enumerate(pushes["angles_deg"]):
        for j, impulse in enumerate(pushes["impulses_ns"]):
            ran, good, trials = pushes["ran"][i][j], pushes["recovered"][i][j], pushes["trials"][i][j]
            at = {ANGLE_KEY: float(angle), IMPULSE_KEY: float(impulse)}
            cells[tuple(at[k] for k in keys)] = {
                "run": ran,
                "successes": good,
                "success_rate": good / ran if ran else None,
                "refused": trials - ran,
            }
    return cells


def _push_title(pushes: dict[str, Any]) -> str:
    largest = " ".join("-" if x is None else f"{x:g}" for x in pushes["largest_recovered_ns"])
    return f"shoves recovered with the feet flat; the largest per direction (N s): {largest}"


def write_map(summary: dict[str, Any], out: Path) -> Path | None:
    """Draw ``map.png`` for a sweep with one to three grid keys; None when there is no grid."""
    grid = summary["grid"]
    if not grid:
        return None
    keys = [g["key"] for g in grid]
    values = [[float(v) for v in g["values"]] for g in grid]
    default = [g.get("default") for g in grid]
    cells = {tuple(float(v) for v in c["values"]): c for c in summary["cells"]}
    title = f"{summary['scenario']}: {summary['overall']['successes']}/{summary['overall']['run']} stand up"
    if len(keys) > 1:
        title += " (star: the scenario's default; hatched: start refused)"
    pushes = summary.get("push_recovery")
    label = "success rate"
    if pushes is not None and len(keys) == 2:
        cells, title = _push_cells(keys, pushes), f"{summary['scenario']}: {_push_title(pushes)}"
        label = "recovered with the feet flat"
    if summary.get("profile"):
        title += f" (profile {summary['profile']}, {summary['trials_per_cell']} per cell)"
    if len(keys) == 1:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        _line(ax, keys[0], values[0], cells, default[0])
    else:
        panels: list[float | None] = list(values[2]) if len(keys) == 3 else [None]
        fig, grid = plt.subplots(1, len(panels), figsize=(5.6 * len(panels) + 1.0, 4.6), squeeze=False)
        axes = list(grid[0])
        image: Any = None
        for ax, third in zip(axes, panels, strict=True):
            fixed = () if third is None else (third,)
            mark = default if third is None or third == default[2] else [None, None]
            image = _panel(ax, keys, values, cells, mark, fixed)
            if third is not None:
                ax.set_title(f"{keys[2]} = {third:g}", fontsize=9)
        for ax in axes:  # a tick per grid value when there are few
            if len(values[0]) <= 12:
                ax.set_xticks(values[0])
            if len(values[1]) <= 12:
                ax.set_yticks(values[1])
        fig.colorbar(image, ax=axes, label=label, fraction=0.05)
    fig.suptitle(title, fontsize=10)
    path = out / "map.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path

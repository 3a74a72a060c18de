"""Run a sweep: plan it, run the trials not yet in its directory, keep every finished row, summarize, map.

Columns of ``trials.parquet``: ``trial`` (index), ``cell`` (grid cell index), ``seed`` (its ``run.seed``),
every override the trial ran with under its dotted key (the sweep's ``--set``, the cell's grid values, the
profile's draws), ``status`` (success, failure, refused), ``success``, ``category`` (`upright.metrics.CATEGORIES`),
``failure_reason`` (for a refused trial: the refusal), ``touched``, the events (s), ``detach_cause``,
``peak_com_wrench_x`` (N), ``max_com_vel_x`` (m/s), ``max_torque_ratio``, ``max_foot_tilt_deg``,
``max_foot_tilt_after_push_deg`` (from the push's start on; None without one), ``max_base_tilt_deg``,
``qp_failures``, ``host_success`` (HoST's rule, `upright.metrics.host_rule`), ``final_com_x/y/z`` (m),
``sim_time``, ``wall_time`` (s), and ``command``: the
``upright run`` that re-runs the trial alone.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from upright import __version__
from upright.sweep import store
from upright.sweep.executors import connect_ray, run_on_pool, run_on_ray
from upright.sweep.map import write_map
from upright.sweep.plan import Plan, SweepSpec, make_plan
from upright.sweep.push_table import ANGLE_KEY, IMPULSE_KEY, push_table
from upright.sweep.stats import summarize


@dataclass(frozen=True)
class SweepResult:
    plan: Plan
    rows: tuple[dict[str, Any], ...]
    summary: dict[str, Any]
    written: tuple[Path, ...]
    complete: bool


class Progress:
    """A progress line with the running success rate and an ETA: redrawn in place on a terminal, one line per
    tenth of the sweep otherwise (logs, CI)."""

    def __init__(self, total: int, done: int, stream: Any = None) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.run = self.wins = 0
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self._last_tenth = -1

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        if row["status"] != "refused":
            self.run += 1
            self.wins += bool(row["success"])
        elapsed = time.perf_counter() - self.start
        rate = elapsed / max(1, self.done - self.start_done)
        eta = rate * (self.total - self.done)
        ok = f"{100 * self.wins / self.run:.0f}% ({self.wins}/{self.run})" if self.run else "-"
        text = f"{self.done}/{self.total} trials  success {ok}  {rate:.1f} s/trial  ETA {eta / 60:.1f} min"
        if self.stream.isatty():
            width = 24
            bar = "#" * int(width * self.done / self.total)
            self.stream.write(f"\r  [{bar:<{width}}] {text}   ")
            if self.done == self.total:
                self.stream.write("\n")
        else:
            tenth = int(10 * self.done / self.total)
            if tenth != self._last_tenth:
                self._last_tenth = tenth
                self.stream.write(f"  {text}\n")
        self.stream.flush()


def build_summary(plan: Plan, rows: list[dict[str, Any]], complete: bool) -> dict[str, Any]:
    """``summary.json``: the sweep, its grid with the default start's values, then `summarize` overall and per
    cell (``values`` the cell's grid values), and ``push_recovery`` (`upright.sweep.push_table`; None unless
    the grid sweeps both a shove's direction and its impulse)."""
    by_cell: dict[int, list[dict[str, Any]]] = {c: [] for c in range(len(plan.cells))}
    for row in rows:
        by_cell[int(row["cell"])].append(row)
    return {
        "upright_version": __version__,
        "complete": complete,
        "scenario": plan.base.name,
        "profile": plan.profile.name if plan.profile else None,
        "trials_per_cell": plan.spec.trials,
        "spec": plan.spec.as_json(),
        "scenario_sha256": plan.data_sha256,
        "grid": [
            {"key": a.key, "values": list(a.values), "default": d}
            for a, d in zip(plan.axes, plan.defaults, strict=True)
        ],
        "overall": summarize(rows),
        "cells": [{"values": list(cell), **summarize(by_cell[c])} for c, cell in enumerate(plan.cells)],
        "push_recovery": _push_recovery(plan, rows),
    }


def _push_recovery(plan: Plan, rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """`upright.sweep.push_table`'s table when the grid sweeps a shove's direction and impulse, else None."""
    axes = {a.key: a.values for a in plan.axes}
    if ANGLE_KEY not in axes or IMPULSE_KEY not in axes:
        return None
    return push_table(rows, axes[ANGLE_KEY], axes[IMPULSE_KEY]).as_json()


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[Plan, int], None] | None = None,
) -> SweepResult:
    """Run the sweep ``spec`` into ``out``. Every input is checked before a trial runs (`ScenarioError`);
    ``resume`` runs only the trials not yet in ``out/trials.parquet``. On Ctrl-C the rows that finished are
    kept and the summary is written with ``complete: false`` before `KeyboardInterrupt` propagates."""
    plan = make_plan(spec)
    if ray_address is not None:
        connect_ray(ray_address)  # before the directory is touched: a wrong address leaves nothing behind
    with store.locked(out):
        recorded = {**spec.as_json(), "scenario_sha256": plan.data_sha256}
        existing = store.prepare(out, recorded, resume=resume, overwrite=overwrite)
        done = {int(r["trial"]) for r in existing}
        rows = [r for r in existing if int(r["trial"]) < len(plan.trials)]
        todo = [t for t in plan.trials if t.index not in done]
        if on_start is not None:
            on_start(plan, len(todo))
        source: Iterator[dict[str, Any]]
        if ray_address is not None:
            source = run_on_ray(spec.scenario, plan.data, todo)
        else:
            source = run_on_pool(spec.scenario, plan.data, todo, workers)
        complete = False
        try:
            if todo:
                for row in source:
                    rows.append(row)
                    store.write_rows(out, rows)
                    if on_row is not None:
                        on_row(row)
            complete = True
        finally:
            source.close()  # type: ignore[attr-defined]
            written = _finish(plan, out, rows, complete)
    return SweepResult(plan, tuple(sorted(rows, key=lambda r: r["trial"])), written[0], written[1], complete)


def _finish(
    plan: Plan, out: Path, rows: list[dict[str, Any]], complete: bool
) -> tuple[dict[str, Any], tuple[Path, ...]]:
    summary = build_summary(plan, rows, complete)
    written = []
    if rows:
        written.append(store.write_rows(out, rows))
    written.append(store.write_json(out / "summary.json", summary))
    if rows and plan.axes:
        path = write_map(summary, out)
        if path is not None:
            written.append(path)
    return summary, tuple(written)

"""One trial of a sweep: exactly what ``upright run`` does with its overrides, without video, plots or files.

A trial is a pure function of (scenario content, overrides): its seed is one of the overrides (``run.seed``,
which seeds the sensor noise and the simulated links' perturbation), so the pool, Ray and a re-run of one trial
with ``upright run`` give the same row (but for ``wall_time``). The scenario's content is read once by the plan
and sent with each trial, so that editing the file during a sweep does not change it.
"""

from __future__ import annotations

import shlex
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np

from upright.errors import SimulationError
from upright.scenarios.build import build
from upright.scenarios.config import ScenarioError, parse_override, scenario_with
from upright.scenarios.run import record

STATUSES = ("success", "failure", "refused")
EVENT_FIELDS = ("push_start", "hand_detach_left", "hand_detach_right", "seat_off", "switch", "settled")


def trial_seed(sweep_seed: int, index: int) -> int:
    """The seed of trial ``index`` of a sweep: independent streams for every (sweep seed, index) pair."""
    return int(np.random.SeedSequence([sweep_seed, index]).generate_state(1)[0] & 0x7FFFFFFF)


def draw_generator(seed: int) -> np.random.Generator:
    """The generator of a trial's profile draws (a stream apart from the noise and perturbation streams)."""
    return np.random.default_rng([seed, 2])


@dataclass(frozen=True)
class Trial:
    """One trial: its index in the sweep, its grid cell, its seed, and every override it runs with (the
    ``--set`` of the sweep, the cell's values, the profile's draws, ``run.seed``), in that order."""

    index: int
    cell: int
    seed: int
    overrides: tuple[str, ...]

    def command(self, scenario: str) -> str:
        """The ``upright run`` command that re-runs this trial alone."""
        sets = " ".join(f"--set {shlex.quote(o)}" for o in self.overrides)
        return f"upright run {shlex.quote(scenario)} {sets} --out runs/trial-{self.index}"

    def params(self) -> dict[str, Any]:
        """The trial's overrides as ``{key: value}`` (a later override of a key wins, as in the run)."""
        return {".".join(path): value for path, value in map(parse_override, self.overrides)}


def run_trial(scenario: str, data: dict[str, Any], trial: Trial) -> dict[str, Any]:
    """Run one trial of the scenario named ``scenario`` whose file content is ``data``; return its row (see
    `upright.sweep.engine` for the columns). Never raises for what the trial itself does: a refused start, a
    diverging simulation and a controller exception are rows too."""
    row: dict[str, Any] = {
        "trial": trial.index,
        "cell": trial.cell,
        "seed": trial.seed,
        "status": "failure",
        "success": False,
        "category": None,
        "failure_reason": None,
        "touched": "",
        "command": trial.command(scenario),
    }
    row.update(trial.params())
    try:
        built = build(scenario_with(data, list(trial.overrides)))
    except ScenarioError as exc:
        row.update(status="refused", failure_reason=str(exc))
        return row
    row["notes"] = "; ".join(built.notes)
    try:
        _, metrics = record(built)
    except SimulationError as exc:
        row.update(category="diverged", failure_reason=str(exc))
        return row
    except Exception as exc:  # a sweep must outlive one controller crash: the row says what it was
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f"{last.filename.rsplit('/', 1)[-1]}:{last.lineno}"
        row.update(category="controller_error", failure_reason=f"{type(exc).__name__} at {where}: {exc}")
        return row
    ev = metrics.events
    row.update(
        status="success" if metrics.success else "failure",
        success=metrics.success,
        category=metrics.category,
        failure_reason=metrics.failure_reason,
        touched=",".join(metrics.touched),
        detach_cause=",".join(f"{k}:{v}" for k, v in sorted(ev.detach_cause.items())),
        peak_com_wrench_x=metrics.peak_com_wrench_x,
        max_com_vel_x=metrics.max_com_vel_x,
        max_torque_ratio=metrics.max_torque_ratio,
        max_foot_tilt_deg=metrics.max_foot_tilt_deg,
        max_foot_tilt_after_push_deg=metrics.max_foot_tilt_after_push_deg,
        max_base_tilt_deg=metrics.max_base_tilt_deg,
        qp_failures=metrics.qp_failures,
        host_success=metrics.host_success,
        final_com_x=metrics.final_com[0],
        final_com_y=metrics.final_com[1],
        final_com_z=metrics.final_com[2],
        sim_time=metrics.sim_time,
        wall_time=metrics.wall_time,
    )
    row.update({e: getattr(ev, e) for e in EVENT_FIELDS})
    return row

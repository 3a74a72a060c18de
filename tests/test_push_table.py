"""The push-recovery table of a sweep (`upright.sweep.push_table`), from synthetic rows, and the shove given as
an impulse and a direction that it sweeps (`DisturbanceSection.force`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from upright.scenarios.config import DisturbanceSection, ScenarioError
from upright.sweep.push_table import ANGLE_KEY, FLAT_FEET, IMPULSE_KEY, format_table, push_table, recovered


def _row(angle: float, impulse: float, status: str = "success", tilt: float | None = 0.2) -> dict[str, Any]:
    return {ANGLE_KEY: angle, IMPULSE_KEY: impulse, "status": status, "max_foot_tilt_after_push_deg": tilt}


def test_a_recovery_succeeds_with_the_feet_flat_from_the_shove_on() -> None:
    assert recovered(_row(0, 20))
    assert recovered(_row(0, 20, tilt=FLAT_FEET))
    assert not recovered(_row(0, 20, tilt=FLAT_FEET + 0.01))  # survived by rocking a foot
    assert not recovered(_row(0, 20, status="failure"))
    assert not recovered(_row(0, 20, status="refused", tilt=None))
    assert not recovered(_row(0, 20, tilt=None))  # no push in the run: nothing was recovered


def test_a_direction_s_figure_stops_at_the_first_impulse_not_recovered() -> None:
    rows = [
        *(_row(0, i) for i in (20, 25)),
        _row(0, 30, status="failure"),
        _row(0, 35),  # recovered above a failure: does not count
        _row(90, 20, status="failure"),
        *(_row(90, i) for i in (25, 30, 35)),
        *(_row(180, i) for i in (20, 25, 30)),  # 35 never ran (a sweep cut short)
        *(_row(270, i) for i in (20, 25, 30, 35)),
        _row(270, 35, tilt=3.0),  # two trials of a cell: both must be recovered
    ]
    table = push_table(rows, [0, 90, 180, 270], [35, 30, 25, 20])
    assert table.impulses == (20.0, 25.0, 30.0, 35.0)
    assert table.largest == (25.0, None, 30.0, 30.0)
    assert table.trials[2][3] == 0 and table.trials[3][3] == 2 and table.recovered[3][3] == 1
    lines = format_table(table.as_json())
    assert "      25       -      30      30" in lines[2]
    assert lines[-1].split()[-4:] == ["1/1", "1/1", ".", "1/2"]


def test_a_refused_cell_is_not_recovered() -> None:
    table = push_table([_row(0, 20, status="refused", tilt=None), _row(0, 25)], [0], [20, 25])
    assert table.largest == (None,) and table.ran == ((0, 1),) and table.trials == ((1, 1),)


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0, 200.0, -30.0])
def test_an_impulse_and_a_direction_give_the_force_over_the_duration(angle: float) -> None:
    d = DisturbanceSection(push_duration=0.1, push_impulse=30.0, push_angle=angle)
    fx, fy, fz = d.force
    assert math.hypot(fx, fy) * d.push_duration == pytest.approx(30.0)
    assert math.degrees(math.atan2(fy, fx)) % 360 == pytest.approx(angle % 360)
    assert fz == 0.0
    given = DisturbanceSection(push_duration=0.1, push_force=(1.0, 2.0, 3.0))
    assert given.force == (1.0, 2.0, 3.0)  # no impulse: the force as given


def test_a_scenario_shoved_by_impulse_pushes_as_by_force() -> None:
    from upright.scenarios import load_scenario

    sets = ["disturbance.push_time=2", "disturbance.push_duration=0.1"]
    by_impulse = load_scenario("wall", [*sets, "disturbance.push_impulse=20", "disturbance.push_angle=90"])
    by_force = load_scenario("wall", [*sets, "disturbance.push_force=[0, 200, 0]"])
    assert np.allclose(by_impulse.disturbance.force, by_force.disturbance.force, atol=1e-12)
    for bad, message in [
        (["disturbance.push_impulse=20"], "needs a disturbance.push_duration > 0"),
        ([*sets, "disturbance.push_impulse=20", "disturbance.push_force=[1, 0, 0]"], "not both"),
        (["disturbance.push_duration=0.001", "disturbance.push_impulse=20"], "more than 10000 N"),
        ([*sets, "disturbance.push_impulse=-1"], "disturbance.push_impulse must be in [0, 1000]"),
        ([*sets, "disturbance.push_impulse=1", "disturbance.push_angle=400"], "push_angle must be in [-360, 360]"),
    ]:
        with pytest.raises(ScenarioError, match=None) as err:
            load_scenario("wall", bad)
        assert message in str(err.value) and "\n" not in str(err.value)


def test_a_profile_that_shoves_and_a_swept_impulse_are_refused_before_a_trial_runs() -> None:
    from upright.sweep.plan import SweepSpec, make_plan

    spec = SweepSpec("wall", grid=("disturbance.push_impulse=20:30:2",), profile="lab")
    with pytest.raises(ScenarioError, match="disturbance.push_impulse: drawn by profile lab"):
        make_plan(spec)


def test_the_map_of_a_push_sweep_is_coloured_by_the_recoveries(tmp_path: Path) -> None:
    """Every run succeeds, but the feet rock in the 30 N s column: the map is red there, not green."""
    import matplotlib.image as mpimg

    from upright.sweep.map import write_map

    rows = [_row(a, i, tilt=5.0 if i == 30 else 0.1) for a in (0.0, 180.0) for i in (20.0, 30.0)]
    table = push_table(rows, [0, 180], [20, 30])
    cells = [{"values": [a, i], "run": 1, "refused": 0, "successes": 1, "success_rate": 1.0, "wilson95": [0.2, 1]}
             for a in (0.0, 180.0) for i in (20.0, 30.0)]  # fmt: skip
    summary = {
        "scenario": "wall",
        "profile": None,
        "trials_per_cell": 1,
        "grid": [
            {"key": ANGLE_KEY, "values": [0.0, 180.0], "default": 0.0},
            {"key": IMPULSE_KEY, "values": [20.0, 30.0], "default": 0.0},
        ],  # fmt: skip
        "overall": {"successes": 4, "run": 4},
        "cells": cells,
        "push_recovery": table.as_json(),
    }
    image = mpimg.imread(write_map(summary, tmp_path))[..., :3]
    red = (image[..., 0] > 0.6) & (image[..., 1] < 0.2) & (image[..., 2] < 0.25)
    green = (image[..., 1] > 0.35) & (image[..., 0] < 0.2)
    assert red.mean() > 0.1 and green.mean() > 0.1  # half the cells each

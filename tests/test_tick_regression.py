"""Talos's motion is unchanged by refactorings and speed-ups: 1 s of each of Talos's shipped scenarios against
logs recorded earlier (every 20th tick) with the library versions they name. ``golden_logs.npz``: MuJoCo's
pyramidal friction cone (`scene.friction_cone`), recorded by commit 0080001 (first recorded under MuJoCo 4.0.1
by d5f9b09, before session 10's speed-ups, and matched them; under MuJoCo 4.1.0 the chair's run differs from
4.0.1's by 5 mm in 1 s, so they were recorded again). ``golden_logs_elliptic.npz``: the elliptic cone the
scenarios now ship with, recorded by the commit that made it the default; the code of both is the same.
Both recorded again under MuJoCo 4.2.0 by the commit that typed the scene (with its parent's code, which its own
matches to the bit; against the 4.1.0 logs 4.2.0 moves q by 6.1e-10 rad, v by 1.3e-8, tau by 8.2e-6 N m)."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest

from upright.scenarios import load_scenario
from upright.scenarios.build import build
from upright.scenarios.run import record

DATA = Path(__file__).parent / "data"
# The scenarios as they were when the logs were recorded: since, the chair weights (9) on the waist only, the
# wall limits the CoM wrench, the wall and the chair have the standing CoP margin from the switch on, and the
# limit of all three takes the angular momentum into account, the wall weights the QP's vertical force 5x, the
# wall weights (9) less from the switch on (and not at all while (20) does not act, with the plan's
# acceleration under the optimized trajectory), the wall and the chair stand up to (18)'s upper clip once
# settled (the chair weighting (9) 0.001 while (20) does not act), and every scenario slows the feedforward's
# motion to the contact chains' joint speed limits.
RECORDED_WITH = {
    "wall": [
        "wbc.qp.force_weight=[1.0, 1.0, 1.0]",
        "strategy.cmp_limit=standing",
        "strategy.standing_cop_margin_from=standing",
        "strategy.cmp_momentum=false",
        "cam.rising_weight=0.1",
        "cam.inside_weight=0.1",
        "cam.planned_acceleration=off",
        "strategy.standing_height_time=0",
        "wbc.feedforward_speed_limit=1e9",
    ],
    "chair": [
        "cam.weight=-1",
        "cam.arms=true",
        "strategy.cmp_momentum=false",
        "strategy.standing_cop_margin_from=standing",
        "cam.inside_weight=0.1",
        "strategy.standing_height_time=0",
        "wbc.feedforward_speed_limit=1e9",
    ],
    "wall-50n": ["strategy.cmp_momentum=false", "wbc.feedforward_speed_limit=1e9"],
}
GOLDEN = {"pyramidal": DATA / "golden_logs.npz", "elliptic": DATA / "golden_logs_elliptic.npz"}


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
@pytest.mark.parametrize("name", ["wall", "chair", "wall-50n"])
def test_short_runs_match_the_logs_recorded_before_the_speedups(name: str, cone: str) -> None:
    """q to 1e-9 and v to 1e-7; the torques to 1e-4 N m: the wrench QP's split of the load between the contacts
    is fixed only by its 1e-4 regularization, and a rounding-level change of its inputs (J_com from A_g instead
    of Pinocchio's jacobianCenterOfMass: 1e-16) moves DAQP's solution along that flat direction by up to
    1.1e-5 N m (wall-50n) while the motion stays within 1.3e-11 rad."""
    data = np.load(GOLDEN[cone])
    recorded = dict(str(item).split("=") for item in data["versions"])
    installed = {package: importlib.metadata.version(package) for package in recorded}
    if installed != recorded:
        pytest.skip(f"recorded with {recorded}, installed {installed}: other versions' rounding differs")
    overrides = ["run.duration=1.0", f"scene.friction_cone={cone}", *RECORDED_WITH[name]]
    log, _ = record(build(load_scenario(name, overrides)))
    assert np.abs(log["q"][::20] - data[f"{name}/q"]).max() <= 1e-9
    assert np.abs(log["v"][::20] - data[f"{name}/v"]).max() <= 1e-7
    assert np.abs(log["tau"][::20] - data[f"{name}/tau"]).max() <= 1e-4

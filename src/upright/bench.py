"""``upright bench``: where one controller tick's time goes, on the two-hand wall lean in closed loop.

Stages: ``model_update`` (Pinocchio, `RobotModel.update`), ``reference_and_feedforward`` (commanded motion (3),
RNEA feedforward, impedance), ``qp_build`` (filling the wrench QP), ``qp_solve`` (DAQP), ``torques`` (eq. 7,
clipping, diagnostics). ``tick`` is model update plus WBC; ``realtime_factor`` is simulated time over the wall
time of the whole closed loop (controller and MuJoCo). Wall-clock figures depend on the machine and its load:
they are reported, never asserted in tests.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from upright.control.wbc import WbcReference
from upright.scenarios import load_scenario
from upright.scenarios.build import build

STAGES = ("model_update", "reference_and_feedforward", "qp_build", "qp_solve", "torques")


@dataclass(frozen=True)
class BenchResult:
    """Timing statistics (microseconds) of a benchmark run."""

    ticks: int
    tick_median_us: float
    tick_p99_us: float
    stages: dict[str, dict[str, float]]
    realtime_factor: float
    sim_step_median_us: float
    machine: str

    def as_json(self) -> dict[str, object]:
        return {
            "tick_median_us": self.tick_median_us,
            "tick_p99_us": self.tick_p99_us,
            "stages": self.stages,
            "realtime_factor": self.realtime_factor,
            "ticks": self.ticks,
            "sim_step_median_us": self.sim_step_median_us,
            "machine": self.machine,
        }


def run_bench(ticks: int = 5000, robot_name: str = "talos") -> BenchResult:
    """Hold Talos leaning on a wall with both hands (the `wall` scenario's initial posture) for ``ticks``
    ticks, with the WBC alone (no standing-up command)."""
    built = build(load_scenario("wall", [f"robot.name={robot_name}"]))
    robot, q0, sim, wbc = built.robot, built.q0, built.sim, built.controller.wbc
    state = sim.state
    reference = WbcReference.hold(robot.com(q0), pin.Quaternion(q0[3:7]).matrix(), q0[7:])
    samples = {name: np.empty(ticks) for name in STAGES}
    tick = np.empty(ticks)
    step = np.empty(ticks)
    loop_start = time.perf_counter()
    for k in range(ticks):
        t0 = time.perf_counter()
        terms = robot.update(state.q, state.v)
        t1 = time.perf_counter()
        result = wbc.command(terms, reference, sim.t)
        t2 = time.perf_counter()
        state = sim.step(result.tau)
        t3 = time.perf_counter()
        samples["model_update"][k] = t1 - t0
        for name, seconds in result.timing.items():
            samples[name][k] = seconds
        tick[k] = t2 - t0
        step[k] = t3 - t2
    wall = time.perf_counter() - loop_start
    us = 1e6
    stages = {
        name: {"median_us": float(np.median(v) * us), "p99_us": float(np.percentile(v, 99) * us)}
        for name, v in samples.items()
    }
    return BenchResult(
        ticks=ticks,
        tick_median_us=float(np.median(tick) * us),
        tick_p99_us=float(np.percentile(tick, 99) * us),
        stages=stages,
        realtime_factor=float(ticks * sim.control_dt / wall),
        sim_step_median_us=float(np.median(step) * us),
        machine=f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
    )


def format_bench(result: BenchResult) -> str:
    lines = [
        f"controller tick on the two-hand wall lean, {result.ticks} ticks ({result.machine})",
        f"{'stage':28s} {'median µs':>10s} {'p99 µs':>10s}",
    ]
    for name, values in result.stages.items():
        lines.append(f"{name:28s} {values['median_us']:10.1f} {values['p99_us']:10.1f}")
    lines.append(f"{'tick (update + WBC)':28s} {result.tick_median_us:10.1f} {result.tick_p99_us:10.1f}")
    lines.append(
        f"MuJoCo step median {result.sim_step_median_us:.1f} µs; closed loop {result.realtime_factor:.2f}x real time"
    )
    return "\n".join(lines)

"""``upright bench``: where one controller tick's time goes, in closed loop, against a floor measured alongside.

Two loops, each after ``warmup`` untimed ticks, with MuJoCo stepping the robot between ticks:

- **hold**: Talos leaning on the wall with both hands (the `wall` scenario's initial posture) held by the WBC
  alone (no standing-up command), ``ticks`` ticks. Stages: ``model_update`` (Pinocchio, `RobotModel.update`),
  ``reference_and_feedforward`` (commanded motion (3), RNEA feedforward, impedance), ``qp_build`` (filling the
  wrench QP), ``qp_solve`` (DAQP), ``torques`` (eq. 7, clipping, diagnostics). ``tick`` is model update plus WBC.
- **standing up**: the `wall` scenario itself for ``standup_duration`` seconds, every tick of the strategy
  (observer, switch, references, CAM optimizer, WBC): the whole tick, and the rising phase's ticks alone (the
  only ones that run the CAM optimizer and solve (3) for a moving reference).

The **floor** of a stage is the compiled work it cannot avoid, timed alone in the same process on the last
tick's data (medians of repeated calls, hot in cache): ``model_update`` the Pinocchio algorithms it calls
(`ccrba`, the joint Jacobians, the contact frames' placements), ``reference_and_feedforward`` the
RNEA, ``qp_build`` the Hessian product ``G^T W G``, ``qp_solve`` DAQP's update and solve of the same QP,
``torques`` the product ``J'^T w``. The tick's floor is their sum and ``tick / floor`` says how much the
Python around them costs, a ratio that depends far less on the machine than the microseconds do.

The garbage collector is left on, as in a run; the count of its collections during the timed ticks is
reported. Wall-clock figures depend on the machine and its load: they are reported, never asserted in tests.
"""

from __future__ import annotations

import cProfile
import gc
import io
import platform
import pstats
import time
from collections.abc import Callable
from dataclasses import dataclass

import daqp
import numpy as np
import pinocchio as pin

from upright.control.standup import Phase
from upright.control.wbc import WbcReference
from upright.scenarios import load_scenario
from upright.scenarios.build import build

STAGES = ("model_update", "reference_and_feedforward", "qp_build", "qp_solve", "torques")
US = 1e6


@dataclass(frozen=True)
class Timing:
    """Median and 99th percentile (µs) of a set of ticks."""

    median_us: float
    p99_us: float

    @staticmethod
    def of(seconds: np.ndarray) -> Timing:
        return Timing(float(np.median(seconds) * US), float(np.percentile(seconds, 99) * US))


@dataclass(frozen=True)
class StandUpBench:
    """The `wall` scenario's standing-up ticks: all of them and the rising phase's, and its closed loop."""

    duration: float
    tick: Timing
    rising: Timing
    rising_ticks: int
    realtime_factor: float


@dataclass(frozen=True)
class BenchResult:
    """Timing statistics (µs) of a benchmark run; ``floors`` per stage (µs) as in the module docstring."""

    ticks: int
    warmup: int
    tick: Timing
    stages: dict[str, Timing]
    floors: dict[str, float]
    realtime_factor: float
    sim_step_median_us: float
    gc_collections: int
    standup: StandUpBench | None
    machine: str

    @property
    def floor_us(self) -> float:
        return sum(self.floors.values())

    @property
    def floor_ratio(self) -> float:
        return self.tick.median_us / self.floor_us

    def as_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "tick_median_us": self.tick.median_us,
            "tick_p99_us": self.tick.p99_us,
            "tick_floor_us": self.floor_us,
            "tick_floor_ratio": self.floor_ratio,
            "stages": {
                name: {"median_us": t.median_us, "p99_us": t.p99_us, "floor_us": self.floors[name]}
                for name, t in self.stages.items()
            },
            "realtime_factor": self.realtime_factor,
            "ticks": self.ticks,
            "warmup_ticks": self.warmup,
            "gc_collections": self.gc_collections,
            "sim_step_median_us": self.sim_step_median_us,
            "machine": self.machine,
        }
        if self.standup is not None:
            s = self.standup
            out["standup"] = {
                "duration_s": s.duration,
                "tick_median_us": s.tick.median_us,
                "tick_p99_us": s.tick.p99_us,
                "rising_tick_median_us": s.rising.median_us,
                "rising_tick_p99_us": s.rising.p99_us,
                "rising_ticks": s.rising_ticks,
                "realtime_factor": s.realtime_factor,
            }
        return out


class _GcCounter:
    """Counts the garbage collector's runs while installed (``gc.callbacks``)."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self.count += 1

    def __enter__(self) -> _GcCounter:
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self)


def run_bench(
    ticks: int = 5000, robot_name: str = "talos", *, warmup: int = 500, standup_duration: float = 1.5
) -> BenchResult:
    """Time the hold loop (``ticks`` ticks after ``warmup``) and, unless ``standup_duration`` is 0, the
    standing-up loop; measure the floors."""
    built = build(load_scenario("wall", [f"robot.name={robot_name}"]))
    robot, q0, sim, wbc = built.robot, built.q0, built.sim, built.controller.wbc
    reference = WbcReference.hold(robot.com(q0), pin.Quaternion(q0[3:7]).matrix(), q0[7:])
    state = sim.state
    for _ in range(warmup):
        state = sim.step(wbc.command(robot.update(state.q, state.v), reference, sim.t).tau)
    samples = {name: np.empty(ticks) for name in STAGES}
    tick = np.empty(ticks)
    step = np.empty(ticks)
    with _GcCounter() as collections:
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
    floors = _floors(robot, wbc, terms, result)
    standup = _standup_bench(robot_name, standup_duration, warmup) if standup_duration > 0.0 else None
    return BenchResult(
        ticks=ticks,
        warmup=warmup,
        tick=Timing.of(tick),
        stages={name: Timing.of(v) for name, v in samples.items()},
        floors=floors,
        realtime_factor=float(ticks * sim.control_dt / wall),
        sim_step_median_us=float(np.median(step) * US),
        gc_collections=collections.count,
        standup=standup,
        machine=f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
    )


def _median_us(call: Callable[[], object], repeats: int = 2000) -> float:
    for _ in range(repeats // 10):
        call()
    seconds = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        call()
        seconds[k] = time.perf_counter() - start
    return float(np.median(seconds) * US)


def _floors(robot, wbc, terms, result) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """The floor of each stage (module docstring), on the data of the last hold tick."""
    model, data = robot.model, robot.model.createData()
    q, v = terms.q, terms.v
    frames = [model.getFrameId(name) for name in terms.contact_stack.names]

    def pinocchio_update() -> None:
        pin.ccrba(model, data, q, v)
        pin.computeJointJacobians(model, data)
        for fid in frames:
            pin.updateFramePlacement(model, data, fid)

    zero = np.zeros(robot.nv)
    hess, grad, a, upper, lower = wbc.qp.last_problem()
    solver = daqp.Model()
    solver.setup(hess, grad, a, upper, lower, np.zeros(len(upper), dtype=np.int32))
    solver.solve()
    rows = terms.contact_rows(result.active_contacts)
    g, jprime = terms.contact_stack.adjoint[rows].T, terms.contact_stack.joint_jacobian[rows]
    weights = np.ones((6, 1))
    x = result.qp.vector

    def daqp_solve() -> None:
        solver.update(H=hess, f=grad, A=a, bupper=upper, blower=lower)
        solver.solve()

    return {
        "model_update": _median_us(pinocchio_update),
        "reference_and_feedforward": _median_us(lambda: pin.rnea(model, data, q, zero, zero)),
        "qp_build": _median_us(lambda: g.T @ (weights * g)),
        "qp_solve": _median_us(daqp_solve),
        "torques": _median_us(lambda: jprime.T @ x),
    }


def _standup_bench(robot_name: str, duration: float, warmup: int) -> StandUpBench:
    """The `wall` scenario's strategy ticks over ``duration`` s (the first run of the same scenario, ``warmup``
    ticks long, is not timed)."""
    scenario = load_scenario("wall", [f"robot.name={robot_name}"])
    first = build(scenario)
    for _ in range(warmup):
        measured = first.sim.measure()
        first.sim.step(first.controller.command(first.robot.update(measured.q, measured.v), measured.t).tau)
    built = build(scenario)
    robot, sim, controller = built.robot, built.sim, built.controller
    n = int(round(duration / sim.control_dt))
    tick = np.empty(n)
    start = time.perf_counter()
    for k in range(n):
        measured = sim.measure()
        t0 = time.perf_counter()
        command = controller.command(robot.update(measured.q, measured.v), measured.t)
        tick[k] = time.perf_counter() - t0
        sim.step(command.tau)
    wall = time.perf_counter() - start
    rising = np.array([tk.phase is Phase.RISING for tk in controller.ticks])
    return StandUpBench(
        duration=duration,
        tick=Timing.of(tick),
        rising=Timing.of(tick[rising]) if rising.any() else Timing(float("nan"), float("nan")),
        rising_ticks=int(rising.sum()),
        realtime_factor=float(duration / wall),
    )


def profile_bench(ticks: int = 2000, top: int = 20, robot_name: str = "talos") -> str:
    """The ``top`` functions by own time over ``ticks`` ticks of the hold loop and 1 s of standing up
    (cProfile; its overhead inflates every figure, so read the ranking, not the microseconds)."""
    profiler = cProfile.Profile()
    built = build(load_scenario("wall", [f"robot.name={robot_name}"]))
    robot, q0, sim, wbc = built.robot, built.q0, built.sim, built.controller.wbc
    reference = WbcReference.hold(robot.com(q0), pin.Quaternion(q0[3:7]).matrix(), q0[7:])
    state = sim.state
    for k in range(ticks + 200):
        if k == 200:
            profiler.enable()
        terms = robot.update(state.q, state.v)
        tau = wbc.command(terms, reference, sim.t).tau
        profiler.disable()
        state = sim.step(tau)
        if k >= 200:
            profiler.enable()
    profiler.disable()
    built = build(load_scenario("wall", [f"robot.name={robot_name}"]))
    robot, sim, controller = built.robot, built.sim, built.controller
    for _ in range(int(round(1.0 / sim.control_dt))):
        measured = sim.measure()
        profiler.enable()
        tau = controller.command(robot.update(measured.q, measured.v), measured.t).tau
        profiler.disable()
        sim.step(tau)
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out)
    stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()


def format_bench(result: BenchResult) -> str:
    lines = [
        f"controller tick on the two-hand wall lean, {result.ticks} ticks after {result.warmup} untimed "
        f"({result.machine})",
        f"{'stage':28s} {'median µs':>10s} {'p99 µs':>10s} {'floor µs':>10s}",
    ]
    for name, values in result.stages.items():
        lines.append(f"{name:28s} {values.median_us:10.1f} {values.p99_us:10.1f} {result.floors[name]:10.1f}")
    lines.append(
        f"{'tick (update + WBC)':28s} {result.tick.median_us:10.1f} {result.tick.p99_us:10.1f} "
        f"{result.floor_us:10.1f}   tick / floor {result.floor_ratio:.1f}"
    )
    lines.append(
        f"MuJoCo step median {result.sim_step_median_us:.1f} µs; closed loop {result.realtime_factor:.2f}x real time; "
        f"garbage collector ran {result.gc_collections} times in the timed ticks"
    )
    if result.standup is not None:
        s = result.standup
        lines.append(
            f"standing up (`wall`, {s.duration:.1f} s, the strategy's whole tick): median {s.tick.median_us:.1f} µs, "
            f"p99 {s.tick.p99_us:.1f} µs; rising phase ({s.rising_ticks} ticks, CAM optimizer on): median "
            f"{s.rising.median_us:.1f} µs, p99 {s.rising.p99_us:.1f} µs; closed loop {s.realtime_factor:.2f}x real time"
        )
    return "\n".join(lines)

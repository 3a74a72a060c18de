"""Run a scenario: build it, simulate, and write metrics.json, log.npz, the plots and the video."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from upright import __version__
from upright.control.standup import PHASE_CODES, StandUp
from upright.control.wrench_qp import QpStatus
from upright.metrics import Events, Metrics, SupportPolygon, evaluate
from upright.model import ModelTerms, RobotModel, tilt_from_vertical
from upright.run import RunLog, simulate
from upright.scenarios.build import Built, build
from upright.scenarios.config import Scenario, ScenarioError, json_sha256
from upright.sim.scene import ChairScene

STRIP_TIMES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.5)  # s, the moments shown in frames.png


@dataclass(frozen=True)
class ScenarioResult:
    """A run's metrics, the arrays of its log.npz, the files written and the set-up's notes (`Built.notes`)."""

    metrics: Metrics
    log: dict[str, np.ndarray]
    written: list[Path]
    notes: tuple[str, ...] = ()


def _largest_sole_tilt(robot: RobotModel, terms: ModelTerms) -> float:
    """The larger tilt (deg) of the two sole frames from level."""
    return max(tilt_from_vertical(terms.contacts[s.name].rotation) for s in robot.spec.soles)


def _derived(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of (q, v): the CoM velocity (m/s), the CAM (N m s) and the larger sole tilt (deg)."""
    com_vel = np.empty((len(q), 3))
    cam = np.empty((len(q), 3))
    foot_tilt = np.empty(len(q))
    for k, (qk, vk) in enumerate(zip(q, v, strict=True)):
        terms = robot.update(qk, vk)
        com_vel[k], cam[k] = terms.com_velocity, terms.centroidal_momentum[3:]
        foot_tilt[k] = _largest_sole_tilt(robot, terms)
    return com_vel, cam, foot_tilt


def _log_arrays(built: Built, controller: StandUp, run: RunLog) -> dict[str, np.ndarray]:
    """The arrays of log.npz. ``q``, ``v``, ``com``, ``com_velocity``, ``dcm``, ``cam`` and ``foot_tilt_deg``
    are the simulator's truth; ``*_measured`` the same quantities from what the controller was fed (sensor
    noise and delay); the controller's own estimates and references are named after them (``dcm_estimate``)."""
    ticks = controller.ticks
    robot = built.robot
    com_vel, cam, foot_tilt = _derived(robot, run.q, run.v)
    b = controller.b
    limits = [tk.wbc.cmp_limit for tk in ticks]  # the CoM wrench limit of each tick, None where it was off
    if np.array_equal(run.q, run.q_measured) and np.array_equal(run.v, run.v_measured):
        com_meas, com_vel_meas = run.com, com_vel
    else:
        com_meas = np.array([robot.com(qk) for qk in run.q_measured])
        com_vel_meas = _derived(robot, run.q_measured, run.v_measured)[0]
    log = {
        "t": run.t,
        "phase": np.array([PHASE_CODES[tk.phase] for tk in ticks]),
        "q": run.q,
        "v": run.v,
        "q_measured": run.q_measured,
        "v_measured": run.v_measured,
        "tau": run.tau,
        "com": run.com,
        "com_velocity": com_vel,
        "com_measured": com_meas,
        "com_velocity_measured": com_vel_meas,
        "com_ref": np.array([tk.reference.com for tk in ticks]),
        "dcm": run.com + b * com_vel,
        "dcm_measured": com_meas + b * com_vel_meas,
        "dcm_estimate": np.array([tk.dcm for tk in ticks]),
        "dcm_ref": np.array([tk.dcm_reference for tk in ticks]),
        "vrp": np.array([tk.vrp for tk in ticks]),
        "vrp_ref": np.array([tk.vrp_reference for tk in ticks]),
        "dcm_cutoff_x": np.array([tk.dcm_cutoff_x for tk in ticks]),
        "com_wrench_cmd": np.array([tk.wbc.desired_wrench for tk in ticks]),
        "com_wrench_limited": np.array([tk.wbc.qp.desired for tk in ticks]),
        "com_wrench": np.array([tk.wbc.qp.com_wrench for tk in ticks]),
        "cop_needed": np.array([c.cop_needed if c else (np.nan, np.nan) for c in limits]),
        "cop_limited": np.array([c.cop if c else (np.nan, np.nan) for c in limits]),
        "cmp_offset": np.array([c.cmp_offset if c else (0.0, 0.0) for c in limits]),
        "dcm_momentum": np.array([c.momentum_dcm if c else (np.nan, np.nan) for c in limits]),
        "cam": cam,
        "cam_ref": np.array([tk.cam_ref for tk in ticks]),
        "cam_optimized": np.array([tk.cam.cam if tk.cam is not None else np.zeros(3) for tk in ticks]),
        "tau_y_ref": np.array([tk.tau_ref[1] for tk in ticks]),
        "arm_swing": np.array([tk.arm_swing.amplitude for tk in ticks]),
        "base_rotation_cmd": np.array([tk.reference.base_rotation for tk in ticks]),
        "joint_cmd": np.array([tk.reference.joint_positions for tk in ticks]),
        "torque_ratio": np.array([tk.wbc.torque_ratio for tk in ticks]),
        "qp_status": np.array([tk.wbc.qp.status.value for tk in ticks]),
        "tau_clipped": np.array([tk.wbc.tau_clipped for tk in ticks]),
        "chain_clipped": np.array([tk.wbc.chain_clipped for tk in ticks]),
        "foot_tilt_deg": foot_tilt,
    }
    for name in robot.contact_specs:
        size = robot.contact_size(name)
        log[f"contact_wrench_{name}"] = np.array([tk.wbc.qp.wrenches.get(name, np.zeros(size)) for tk in ticks])
    return log


def _evaluate(built: Built, run: RunLog, log: dict[str, np.ndarray], wall_time: float) -> Metrics:
    """The run's metrics, judged on the simulator's true state (`upright.metrics`)."""
    robot, sim, controller = built.robot, built.sim, built.controller
    feet = {sim.body_of_contact(s.name) for s in robot.spec.soles}
    ev = controller.events
    supports = {sim.body_of_contact(h.name): controller.release_time(h.name) for h in robot.spec.hands}
    if isinstance(sim.scene, ChairScene):  # the thighs, and the pelvis above them, sit until seat-off
        for c in robot.spec.seat:
            supports[sim.body_of_contact(c.name)] = supports[sim.base_body] = controller.release_time(c.name)
    events = Events(
        ev["push_start"],
        ev["hand_detach_left"],
        ev["hand_detach_right"],
        ev["seat_off"],
        dict(controller.detach_cause),
        ev["switch"],
        ev["settled"],
    )
    d = built.scenario.disturbance
    push = (d.push_time, d.push_time + d.push_duration) if d.push_duration > 0.0 and any(d.force) else None
    return evaluate(
        t=run.t,
        q=run.q,
        com=run.com,
        com_velocity=log["com_velocity"],
        dcm_xy=log["dcm"][:, :2],
        contact_bodies=run.contact_bodies,
        feet=feet,
        supports=supports,
        support=SupportPolygon(*robot.support_box(controller.x_off)),
        standing_com_height=robot.standing_com_height,
        events=events,
        com_wrench_x=log["com_wrench"][:, 0],
        mass=robot.mass,
        torque_ratio=np.abs(run.tau) / robot.effort_limit,
        foot_tilt_deg=log["foot_tilt_deg"],
        qp_failures=sum(tk.wbc.qp.status is not QpStatus.OPTIMAL for tk in controller.ticks),
        wall_time=wall_time,
        diverged=run.error,
        push=push,
        standing_base_height=float(robot.standing_configuration()[2]),
    )


def record(built: Built, *, on_tick: Callable[[], None] | None = None) -> tuple[dict[str, np.ndarray], Metrics]:
    """Simulate a built scenario for its duration; return the arrays of log.npz and the metrics. This is the
    whole of a run but its files: `run_scenario` and a sweep's trial both call it."""
    start = time.perf_counter()
    run = simulate(built.sim, built.robot, built.controller, built.scenario.run.duration, on_tick=on_tick)
    wall_time = time.perf_counter() - start
    log = _log_arrays(built, built.controller, run)
    return log, _evaluate(built, run, log, wall_time)


def run_scenario(
    scenario: Scenario,
    out: Path,
    *,
    video: bool = True,
    plots: bool = True,
    view: bool = False,
    progress: Callable[[float, float], None] | None = None,
) -> ScenarioResult:
    """Run ``scenario``, write its outputs to ``out``, return its metrics. ``view`` opens MuJoCo's viewer
    during the run (it needs a display)."""
    if view and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ScenarioError(
            "--view needs a display (DISPLAY is not set): run without --view and watch the run's video.mp4, or "
            "`upright replay` its folder in a browser"
        )
    built = build(scenario)
    out.mkdir(parents=True, exist_ok=True)
    recorder = None
    if video:
        from upright.video import CameraConfig, VideoConfig, VideoRecorder

        camera = CameraConfig.framing(built.robot.standing_com_height)
        recorder = VideoRecorder(built.sim, out / "video.mp4", VideoConfig(camera=camera))
    duration = scenario.run.duration
    frames: list[np.ndarray] = []
    strip_times = [x for x in STRIP_TIMES if x < duration]

    tick = 0
    viewer = None
    if view:
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(built.sim.model, built.sim.data)

    def on_tick() -> None:
        nonlocal tick
        if viewer is not None and tick % 16 == 0:
            viewer.sync()
        if recorder is not None:
            before = recorder.frames
            recorder.capture()
            if (
                recorder.frames != before
                and recorder.last_frame is not None
                and strip_times
                and built.sim.t >= strip_times[0] - 1e-9
            ):
                strip_times.pop(0)
                frames.append(recorder.last_frame)
        if progress is not None and tick % 100 == 0:
            progress(built.sim.t, duration)
        tick += 1

    log, metrics = record(built, on_tick=on_tick)
    if viewer is not None:
        viewer.close()
    written = [out / "metrics.json", out / "log.npz"]
    np.savez_compressed(out / "log.npz", **log)  # type: ignore[arg-type]
    if recorder is not None:
        recorder.close()
        written.append(out / "video.mp4")
        if frames:
            from upright.video import save_png

            width = frames[0].shape[1]
            strip = np.concatenate([f[:, width // 4 : 3 * width // 4] for f in frames], axis=1)
            save_png(strip, out / "frames.png")
            written.append(out / "frames.png")
    if plots:
        from upright.plots import write_plots

        written += write_plots(log, metrics, built.robot, out, dataclasses.asdict(scenario.figures))
    record_ = metrics_record(metrics, scenario, built.notes)
    (out / "metrics.json").write_text(json.dumps(record_, indent=2) + "\n")  # last
    return ScenarioResult(metrics, log, written, built.notes)


def metrics_record(metrics: Metrics, scenario: Scenario, notes: tuple[str, ...] = ()) -> dict[str, object]:
    """What metrics.json holds: the metrics, the set-up's ``notes``, then ``complete`` (written once every other
    output is), the `upright` version, the scenario as resolved (every key, overrides applied) and its
    SHA-256."""
    resolved = dataclasses.asdict(scenario)
    return {
        **metrics.as_json(),
        "notes": list(notes),
        "complete": True,
        "upright_version": __version__,
        "scenario": resolved,
        "scenario_sha256": json_sha256(resolved),
    }


def print_progress(t: float, duration: float) -> None:
    """A progress bar on a terminal; nothing when stderr is not one (logs, CI)."""
    if not sys.stderr.isatty():
        return
    width = 30
    done = int(width * min(t / duration, 1.0))
    sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] {t:4.1f} / {duration:.1f} s")
    if t >= duration - 0.1 - 1e-9:
        sys.stderr.write("\n")
    sys.stderr.flush()

"""``upright replay RUN_DIR``: a finished run in the browser, in 3D, scrubbed with a time slider (viser).

It reads the run's ``log.npz`` and its resolved scenario (``metrics.json``) and nothing else: no simulation.
The robot is drawn with its URDF's visual meshes, posed at each logged configuration by MuJoCo's kinematics on
the scenario's own MJCF (the scene that ran), with

- the CoM, DCM and VRP as spheres, each with its commanded value (a smaller sphere of the same colour),
- each contact's force as a line from the contact point, 1 mm per newton,
- the phase at the slider's time and the events (push, detachments, seat-off, switch, settled) as marks on the
  slider and in the panel, with buttons that jump to them.

The slider reaches every logged tick (``frame_step``, default: the log's 1 ms); play runs them at real time.

``--html FILE`` (`Replay.html`) records the same 3D scene every 20 ms into a self-contained page (viser's client
with the recording inside): it plays and scrubs without a server, but viser records the scene, not the panel,
so the page has no phase or event labels.
"""

from __future__ import annotations

import contextlib
import io
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from upright.errors import UprightError

PHASES = ("balance", "push", "rising", "standing")
MARKERS = {  # log key -> colour; the commanded value is "<key>_ref"
    "com": (230, 60, 60),
    "dcm": (40, 120, 230),
    "vrp": (40, 170, 80),
}
FORCE_SCALE = 0.001  # m per N
EVENT_LABELS = {
    "push_start": "push",
    "hand_detach_left": "left hand off",
    "hand_detach_right": "right hand off",
    "seat_off": "seat-off",
    "switch": "switch",
    "settled": "settled",
}


class ReplayError(UprightError):
    """The run folder cannot be replayed."""


@dataclass(frozen=True)
class RunRecord:
    """What a replay reads of a finished run: ``log`` (the arrays of log.npz), the resolved scenario (the
    ``scenario`` of metrics.json) and the events (s, None where they did not happen)."""

    path: Path
    log: dict[str, np.ndarray]
    scenario: dict[str, object]
    events: dict[str, float | None]


def load_run(run_dir: Path) -> RunRecord:
    """The `RunRecord` of a run folder written by ``upright run``."""
    log_path, metrics_path = run_dir / "log.npz", run_dir / "metrics.json"
    for path in (log_path, metrics_path):
        if not path.is_file():
            raise ReplayError(f"{run_dir}: no {path.name} (a folder written by `upright run`)")
    try:
        metrics = json.loads(metrics_path.read_text())
        with np.load(log_path) as data:
            log = {key: data[key] for key in data.files}
    except (OSError, ValueError) as exc:
        raise ReplayError(f"{run_dir}: cannot read the run ({exc})") from None
    if not metrics.get("complete") or "scenario" not in metrics:
        raise ReplayError(f"{run_dir}: the run did not finish (metrics.json is not complete)")
    missing = [k for k in ("t", "q", "phase", "com", "dcm", "vrp", "com_ref", "dcm_ref", "vrp_ref") if k not in log]
    if missing:
        raise ReplayError(f"{run_dir}: log.npz lacks {', '.join(missing)}")
    events = {key: metrics.get("events", {}).get(key) for key in EVENT_LABELS}
    return RunRecord(run_dir, log, metrics["scenario"], events)


class Replay:
    """The replay of one run on a viser server (``port``); `show` moves every element to a time."""

    def __init__(self, run: RunRecord, port: int = 8080, frame_step: float = 0.001) -> None:
        import viser

        from upright.model import RobotModel
        from upright.robots import get_robot_spec
        from upright.scenarios.build import scene_of
        from upright.scenarios.config import renamed, scenario_from_dict
        from upright.sim.scene import ChairScene
        from upright.sim.simulator import Simulator

        self.run = run
        scenario = scenario_from_dict(renamed(run.scenario))  # a run recorded before a key's rename too
        environment = scene_of(scenario)
        chair = isinstance(environment, ChairScene)
        robot = RobotModel(get_robot_spec(scenario.robot.name), with_geometry=True, with_seat=chair)
        sim = Simulator(robot, environment)  # its MJCF and kinematics only: nothing is stepped
        log = run.log
        t = log["t"]
        stride = max(1, int(round(frame_step / max(float(np.median(np.diff(t))), 1e-6)))) if len(t) > 1 else 1
        self.frames = np.arange(0, len(t), stride)
        self.times = t[self.frames]
        model, data = sim.model, mujoco.MjData(sim.model)
        robot_bodies = set(range(model.body(sim.base_body).id, model.nbody))
        visual = [
            g
            for g in range(model.ngeom)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and model.geom_bodyid[g] in robot_bodies
        ]
        self._poses = np.empty((len(self.frames), len(visual), 7))
        contacts = list(robot.contact_specs)
        self._contact_points = np.empty((len(self.frames), len(contacts), 3))
        for k, row in enumerate(self.frames):
            data.qpos[:] = sim.qpos_from_pin(log["q"][row])
            mujoco.mj_kinematics(model, data)
            for j, g in enumerate(visual):
                quat = np.empty(4)
                mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
                self._poses[k, j, :3], self._poses[k, j, 3:] = data.geom_xpos[g], quat
            for j, name in enumerate(contacts):
                self._contact_points[k, j] = robot.frame_placement(log["q"][row], name).translation
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner; the CLI says where to look
            self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        # from the robot's left, a little ahead and above: the lean, the wall or the chair, the feet
        self.server.initial_camera.position = (1.2, -3.2, 1.6)
        self.server.initial_camera.look_at = (0.15, 0.0, 0.75)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        scene = self.server.scene
        self._scene_geoms(scene, model, robot_bodies)
        self._meshes: list[Any] = []
        for j, g in enumerate(visual):
            mesh = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            rgba = model.geom_rgba[g]
            self._meshes.append(
                scene.add_mesh_simple(
                    f"/robot/geom{j}",
                    model.mesh_vert[v0 : v0 + nv].astype(np.float32),
                    model.mesh_face[f0 : f0 + nf].astype(np.uint32),
                    color=(int(255 * rgba[0]), int(255 * rgba[1]), int(255 * rgba[2])),
                )
            )
        self._markers: dict[str, Any] = {}
        for key, colour in MARKERS.items():
            self._markers[key] = scene.add_icosphere(f"/markers/{key}", radius=0.03, color=colour)
            self._markers[f"{key}_ref"] = scene.add_icosphere(
                f"/markers/{key}_ref",
                radius=0.018,
                color=(int(0.6 * colour[0]), int(0.6 * colour[1]), int(0.6 * colour[2])),
                opacity=0.7,
            )
        self._forces: list[tuple[str, Any]] = []
        for name in contacts:
            self._forces.append(
                (name, scene.add_line_segments(f"/forces/{name}", np.zeros((1, 2, 3)), (250, 200, 30), thickness=0.02))
            )
        self._gui(scenario.name)
        self.show(float(self.times[0]))

    def _scene_geoms(self, scene, model: mujoco.MjModel, robot_bodies: set[int]) -> None:  # type: ignore[no-untyped-def]
        scene.add_grid("/floor", width=6.0, height=6.0, cell_size=0.25, section_size=1.0)
        for g in range(model.ngeom):
            if model.geom_bodyid[g] in robot_bodies or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                continue
            rgba = model.geom_rgba[g] if model.geom_matid[g] < 0 else model.mat_rgba[model.geom_matid[g]]
            scene.add_box(
                f"/scene/{model.geom(g).name or g}",
                color=tuple(int(255 * c) for c in rgba[:3]),
                dimensions=tuple(2.0 * model.geom_size[g]),
                position=tuple(model.geom_pos[g]),
                wxyz=tuple(model.geom_quat[g]),
                opacity=0.45,
            )

    def _gui(self, name: str) -> None:
        gui = self.server.gui
        gui.add_markdown(
            f"**{name}** — {self.run.path}\n\nCoM red, DCM blue, VRP green (small: commanded); contact forces "
            f"yellow, {FORCE_SCALE * 1000:g} mm per N"
        )
        events = {k: v for k, v in self.run.events.items() if v is not None}
        marks = tuple(sorted({round(float(v), 3) for v in events.values()}))  # ticks; their names are the buttons
        t0, t1 = float(self.times[0]), float(self.times[-1])
        self.slider = gui.add_slider(
            "time (s)",
            t0,
            t1,
            float(np.min(np.diff(self.times))) if len(self.times) > 1 else 0.01,
            t0,
            marks=marks or None,
        )
        self.status = gui.add_markdown("")
        self.playing = gui.add_checkbox("play", False)
        for key, value in sorted(events.items(), key=lambda e: e[1]):
            button = gui.add_button(f"{EVENT_LABELS[key]} at {value:.3f} s")
            button.on_click(self._jump_to(float(value)))
        self.slider.on_update(lambda _event: self.show(float(self.slider.value)))
        threading.Thread(target=self._play, daemon=True).start()

    def _play(self) -> None:
        last = time.perf_counter()
        while True:
            time.sleep(0.03)
            now = time.perf_counter()
            if self.playing.value:
                t = float(self.slider.value) + (now - last)
                setattr(self.slider, "value", t if t <= float(self.times[-1]) else float(self.times[0]))  # noqa: B010 (a read-only property in viser's stubs, settable at run time)
            last = now

    def _jump_to(self, t: float) -> Callable[[object], None]:
        """An event button's action: the slider to ``t`` (s)."""

        def jump(_event: object) -> None:
            setattr(self.slider, "value", t)  # noqa: B010 (a read-only property in viser's stubs)

        return jump

    def stop(self) -> None:
        """Stop serving (quietly)."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    def html(self, frame_step: float = 0.02) -> str:
        """A self-contained page (viser's client with the recording inside) that plays the run: the robot, the
        markers and the forces every ``frame_step`` s, with the viewer's own play/scrub bar (viser records the
        3D scene, not the panel: the phase and events are in the page's title line only)."""
        serializer = self.server.get_scene_serializer()
        every = (
            max(1, int(round(frame_step / max(float(np.min(np.diff(self.times))), 1e-6)))) if len(self.times) > 1 else 1
        )
        shown = self.times[::every]
        for k, t in enumerate(shown):
            self.show(float(t))
            if k + 1 < len(shown):
                serializer.insert_sleep(float(shown[k + 1] - t))
        return serializer.as_html()

    def frame_at(self, t: float) -> int:
        """The index of the frame at time ``t`` (the last one not after it)."""
        return int(np.clip(np.searchsorted(self.times, t + 1e-9) - 1, 0, len(self.times) - 1))

    def show(self, t: float) -> None:
        """Move the robot, the markers and the forces to the frame at ``t``."""
        k = self.frame_at(t)
        row = int(self.frames[k])
        log = self.run.log
        with self.server.atomic():
            for handle, pose in zip(self._meshes, self._poses[k], strict=True):
                handle.position, handle.wxyz = pose[:3], pose[3:]
            for key, handle in self._markers.items():
                handle.position = log[key][row]
            for j, (name, handle) in enumerate(self._forces):
                wrench = log.get(f"contact_wrench_{name}")
                force = np.zeros(3) if wrench is None else np.nan_to_num(wrench[row][:3])
                start = self._contact_points[k, j]
                handle.points = np.array([[start, start + FORCE_SCALE * force]])
                handle.visible = bool(np.linalg.norm(force) > 1.0)
        phase = PHASES[int(log["phase"][row])] if int(log["phase"][row]) < len(PHASES) else "?"
        self.status.content = f"t = {float(log['t'][row]):.3f} s, phase **{phase}**"

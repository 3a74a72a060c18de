"""`upright export-mjcf SCENARIO`: the exported file is the scene and robot that ran, at their starting posture."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from cli_helpers import one_line_error, upright
from upright.metrics import RELEASE_GRACE
from upright.scenarios import load_scenario
from upright.scenarios.build import build, scene_of
from upright.scenarios.run import record
from upright.sim.scene import ChairScene, WallScene


def _export(tmp_path: Path, name: str, *overrides: str) -> mujoco.MjModel:
    out = tmp_path / f"{name}.xml"
    sets = [a for o in overrides for a in ("--set", o)]
    result = upright("export-mjcf", name, *sets, "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert str(out) in result.stdout and "keyframe 'initial'" in result.stdout
    return mujoco.MjModel.from_xml_path(str(out))


def _corner(model: mujoco.MjModel, g, signs: tuple[float, float, float]) -> np.ndarray:  # type: ignore[no-untyped-def]
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, g.quat)
    return g.pos + mat.reshape(3, 3) @ (np.array(signs) * g.size)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [("wall", ()), ("wall", ("scene.wall_distance=0.9", "initial.com_x=0.2")), ("chair", ()), ("wall-50n", ())],
)
def test_the_export_is_the_scenarios_scene_at_its_starting_posture(
    tmp_path: Path, name: str, overrides: tuple[str, ...]
) -> None:
    """The wall's face at ``scene.wall_distance``, the seat's front edge at ``seat_front`` and
    ``scene.seat_height``, the armrests' tops at their height; the keyframe 'initial' is the run's first state."""
    model = _export(tmp_path, name, *overrides)
    scenario = load_scenario(name, list(overrides))
    scene = scene_of(scenario)
    built = build(scenario)
    if isinstance(scene, WallScene):
        assert _corner(model, model.geom("wall"), (-1, 0, 0))[0] == pytest.approx(scenario.scene.wall_distance)
    else:
        chair = scene
        corner = _corner(model, model.geom("seat"), (1, 0, 1))
        assert corner[0] == pytest.approx(chair.seat_front) and corner[2] == pytest.approx(scenario.scene.seat_height)
        assert _corner(model, model.geom("armrest_left"), (0, 0, 1))[2] == pytest.approx(chair.armrest_height)
    assert model.nkey == 1 and model.key(0).name == "initial"
    np.testing.assert_allclose(model.key(0).qpos, built.sim.qpos_from_pin(built.q0), atol=1e-12)
    log, _ = record(build(load_scenario(name, [*overrides, "run.duration=0.01"])))
    np.testing.assert_allclose(model.key(0).qpos, built.sim.qpos_from_pin(log["q"][0]), atol=1e-12)


@pytest.mark.parametrize("name", ["wall", "chair", "wall-50n"])
def test_replaying_a_nominal_run_in_the_export_touches_only_what_it_should(tmp_path: Path, name: str) -> None:
    """The logged q of 1.5 s of the run, set in the exported model: the only robot-environment contacts are the
    feet, the hands until they let go, and on the chair the thighs and pelvis until seat-off (each with the
    metrics' grace while it lifts away)."""
    model = _export(tmp_path, name)
    data = mujoco.MjData(model)
    built = build(load_scenario(name, ["run.duration=1.5"]))
    log, _ = record(built)
    sim, controller, robot = built.sim, built.controller, built.robot
    feet = {sim.body_of_contact(s.name) for s in robot.spec.soles}
    supports = {sim.body_of_contact(h.name): controller.release_time(h.name) for h in robot.spec.hands}
    for seat in robot.spec.seat if isinstance(built.scenario.scene, ChairScene) else ():
        supports[sim.body_of_contact(seat.name)] = supports[sim.base_body] = controller.release_time(seat.name)
    robot_bodies = set(range(model.body(sim.base_body).id, model.nbody))
    touched_hands = set()
    for t, q in zip(log["t"][::5], log["q"][::5], strict=True):
        data.qpos[:] = sim.qpos_from_pin(q)
        mujoco.mj_forward(model, data)
        for contact in data.contact[: data.ncon]:
            b1, b2 = int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])
            body = b1 if b1 in robot_bodies and b2 not in robot_bodies else b2
            if (b1 in robot_bodies) == (b2 in robot_bodies) or contact.dist > 0.0:
                continue  # robot-robot, or a pair within the margin but apart
            name_ = model.body(body).name
            released = supports.get(name_, -1.0)
            allowed = name_ in feet or (name_ in supports and (released is None or t < released + RELEASE_GRACE))
            assert allowed, f"{name}: {name_} touches the environment at t = {t:.3f} s"
            touched_hands |= {name_} & set(supports)
    assert touched_hands, "the hands (and seat) should touch at the start"


def test_export_refuses_what_does_not_apply(tmp_path: Path) -> None:
    one_line_error(upright("export-mjcf", "wall", "-o", str(tmp_path / "a.xml"), "--robot", "g1"), "--robot applies to")
    one_line_error(
        upright("export-mjcf", "wall", "--scene-only", "--set", "initial.com_x=0.2", "-o", str(tmp_path / "a.xml")),
        "--set applies to a scenario",
    )
    one_line_error(upright("export-mjcf", "stairs", "--scene-only", "-o", str(tmp_path / "a.xml")), "stairs")
    result = upright("export-mjcf", "chair", "--scene-only", "-o", str(tmp_path / "c.xml"))
    assert result.returncode == 0 and "bare chair scene" in result.stdout
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "c.xml")).nkey == 0

"""Mesh files MuJoCo cannot read (Collada) reach the MJCF turned and scaled as the file declares, and a robot
built from them (iCub) has its collision shapes where its kinematics put its limbs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import coal
import numpy as np
import pytest

from upright.errors import RobotSpecError
from upright.model import RobotModel
from upright.robots import get_robot_spec
from upright.sim.meshes import IDENTITY, file_axes, triangles
from upright.sim.scene import FloorScene
from upright.sim.simulator import Simulator

_TRIANGLE = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0)


def _collada(path: Path, up: str | None, unit: str = "") -> Path:
    """A Collada file with one triangle (0,0,0), (1,0,0), (0,2,0) in file coordinates."""
    asset = unit + (f"<up_axis>{up}</up_axis>" if up else "")
    numbers = " ".join(f"{x:g}" for x in _TRIANGLE)
    path.write_text(
        '<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">'
        f"<asset>{asset}</asset><library_geometries><geometry id='g'><mesh>"
        f"<source id='p'><float_array id='a' count='9'>{numbers}</float_array><technique_common>"
        "<accessor source='#a' count='3' stride='3'><param name='X' type='float'/><param name='Y' type='float'/>"
        "<param name='Z' type='float'/></accessor></technique_common></source>"
        "<vertices id='v'><input semantic='POSITION' source='#p'/></vertices>"
        "<triangles count='1'><input semantic='VERTEX' source='#v' offset='0'/><p>0 1 2</p></triangles>"
        "</mesh></geometry></library_geometries><library_visual_scenes><visual_scene id='s'><node id='n'>"
        "<instance_geometry url='#g'/></node></visual_scene></library_visual_scenes>"
        "<scene><instance_visual_scene url='#s'/></scene></COLLADA>"
    )
    return path


@pytest.mark.parametrize("up", ["Y_UP", "Z_UP"])
def test_pinocchio_loads_collada_in_raw_file_coordinates(tmp_path: Path, up: str) -> None:
    """The premise of `file_axes`: Pinocchio's loader ignores the up axis and the unit (else they would be
    applied twice)."""
    path = _collada(tmp_path / "t.dae", up, '<unit meter="0.01"/>')
    vertices, faces = triangles(coal.MeshLoader().load(str(path), np.ones(3)))
    np.testing.assert_allclose(vertices, np.reshape(_TRIANGLE, (3, 3)))
    np.testing.assert_array_equal(faces, [[0, 1, 2]])


def test_file_axes_follow_the_collada_declaration(tmp_path: Path) -> None:
    y_up = file_axes(_collada(tmp_path / "y.dae", "Y_UP"))
    np.testing.assert_array_equal(y_up.rotation @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])  # the file's up is z
    np.testing.assert_array_equal(y_up.rotation @ [0.0, 0.0, 1.0], [0.0, -1.0, 0.0])
    assert np.linalg.det(y_up.rotation) == pytest.approx(1.0)
    assert file_axes(_collada(tmp_path / "none.dae", None)).rotation @ [0, 1, 0] == pytest.approx([0, 0, 1])
    z_up = file_axes(_collada(tmp_path / "z.dae", "Z_UP", '<unit name="cm" meter="0.01"/>'))
    assert z_up.unit == 0.01 and np.array_equal(z_up.rotation, np.eye(3))
    assert file_axes(tmp_path / "any.stl") is IDENTITY
    with pytest.raises(RobotSpecError, match="up axis X_UP is not supported"):
        file_axes(_collada(tmp_path / "x.dae", "X_UP"))
    (tmp_path / "bad.dae").write_text("<COLLADA")
    with pytest.raises(RobotSpecError, match="cannot read it as Collada"):
        file_axes(tmp_path / "bad.dae")


@pytest.fixture(scope="module")
def icub() -> RobotModel:
    return RobotModel(get_robot_spec("icub"), with_geometry=True)


def test_icub_collision_boxes_lie_along_its_limbs(icub: RobotModel) -> None:
    """iCub's meshes are Collada files declaring Y_UP. Turned z-up, each thigh's and shank's fitted box is
    centred between its two joints and the feet's boxes point forward, one beside the other; read raw (what
    Pinocchio loads) the left shank would reach 0.15 m across to the right."""
    sim = Simulator(icub, FloorScene())
    sim.reset(icub.standing_configuration())
    m, d = sim.model, sim.data
    joints = {name: d.xanchor[m.joint(name).id] for name in ("l_hip_yaw", "l_knee", "l_ankle_pitch")}
    limbs = {"l_upper_leg": ("l_hip_yaw", "l_knee"), "l_lower_leg": ("l_knee", "l_ankle_pitch")}
    for link, (top, bottom) in limbs.items():
        centre = d.geom_xpos[m.geom(f"col_{link}_0").id]
        np.testing.assert_allclose(centre, 0.5 * (joints[top] + joints[bottom]), atol=0.03)
    for side, y in (("l", 1.0), ("r", -1.0)):
        body = m.body(f"{side}_ankle_2").id
        boxes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body and m.geom(g).name.startswith("col_")]
        assert boxes == [], "the sole's box replaces the foot's mesh"
        sole = m.geom(f"{'left' if side == 'l' else 'right'}_foot").id
        assert y * d.geom_xpos[sole][1] > 0.05  # each sole on its own side


def test_mirrored_inertia_reproduces_the_urdf_twin() -> None:
    """Where the URDF gives both sides (the ankle roll links), mirroring the left one gives the right one."""
    spec = get_robot_spec("icub")
    plain = RobotModel(dataclasses.replace(spec, mirrored_inertias={}))
    mirrored = RobotModel(dataclasses.replace(spec, mirrored_inertias={"r_ankle_roll": "l_ankle_roll"}))
    joint = plain.model.getJointId("r_ankle_roll")
    given, made = plain.model.inertias[joint].inertia, mirrored.model.inertias[joint].inertia
    np.testing.assert_allclose(made, given, atol=1e-3 * np.abs(given).max())
    assert mirrored.model.inertias[joint].mass == plain.model.inertias[joint].mass
    with pytest.raises(RobotSpecError, match="mirrored joint 'r_toe'"):
        RobotModel(dataclasses.replace(spec, mirrored_inertias={"r_toe": "l_ankle_roll"}))


def test_icub_right_leg_has_the_left_legs_inertia(icub: RobotModel) -> None:
    for joint in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch"):
        left = icub.model.inertias[icub.model.getJointId(f"l_{joint}")].inertia
        right = icub.model.inertias[icub.model.getJointId(f"r_{joint}")].inertia
        np.testing.assert_allclose(np.linalg.eigvalsh(right), np.linalg.eigvalsh(left), rtol=1e-9)
        assert np.linalg.eigvalsh(right).min() > 1e-5

"""Contact rows against the physical conditions they encode."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from upright.control.contacts import ContactConfig, ContactError, PointContact, SurfaceContact, SurfaceContactConfig
from upright.robots.spec import SoleSpec

SOLE = SoleSpec("foot", "link", (0.0, 0.0, 0.0), x_range=(-0.1, 0.12), y_range=(-0.06, 0.07))
MU = 0.8
CFG = SurfaceContactConfig(min_normal_force=10.0, max_normal_force=2000.0, torsion_coefficient=0.02)


def _wrench_of_force(force: np.ndarray, point: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """World-aligned wrench about the sole origin of a force at a point given in the sole frame."""
    f = rotation @ force
    return np.concatenate([f, np.cross(rotation @ point, f)])


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_surface_rows_accept_exactly_the_admissible_wrenches(yaw: float) -> None:
    contact = SurfaceContact("foot", SOLE, MU, CFG)
    rot = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    a, b = contact.rows(rot, 0.0)
    mu = 0.8 / np.sqrt(2)
    inside = _wrench_of_force(np.array([0.5 * mu * 400, -0.3 * mu * 400, 400.0]), np.array([0.11, -0.05, 0]), rot)
    assert np.all(a @ inside <= b + 1e-9)
    assert contact.normal_force(inside, rot) == pytest.approx(400.0)
    cases = {
        "cop x beyond the toe": _wrench_of_force(np.array([0, 0, 400.0]), np.array([0.13, 0, 0]), rot),
        "cop y beyond the side": _wrench_of_force(np.array([0, 0, 400.0]), np.array([0, -0.065, 0]), rot),
        "friction": _wrench_of_force(np.array([1.05 * mu * 400, 0, 400.0]), np.zeros(3), rot),
        "pulling": _wrench_of_force(np.array([0, 0, 5.0]), np.zeros(3), rot),
    }
    for name, wrench in cases.items():
        assert np.any(a @ wrench > b + 1e-9), name
    torsion = np.concatenate([rot @ [0, 0, 400.0], rot @ [0, 0, 1.01 * 0.02 * 400]])
    assert np.any(a @ torsion > b + 1e-9)


def test_point_rows_and_release_ramp() -> None:
    normal = np.array([-1.0, 0.0, 0.0])
    contact = PointContact("hand", normal, 0.6, ContactConfig(min_normal_force=5.0, max_normal_force=50.0))
    a, b = contact.rows(np.eye(3), 0.0)
    mu = 0.6 / np.sqrt(2)
    assert np.all(a @ np.array([-40.0, 0.9 * mu * 40, -0.9 * mu * 40]) <= b + 1e-9)
    assert np.any(a @ np.array([-60.0, 0, 0]) > b)  # over the maximum normal force
    assert np.any(a @ np.array([-40.0, 0, -1.05 * mu * 40]) > b)  # sliding down the wall
    assert np.any(a @ np.array([1.0, 0, 0]) > b)  # pulling on the wall
    contact.release(1.0, 0.2, current_normal_force=40.0)
    assert contact.normal_force_bounds(1.0) == (0.0, 40.0)
    assert contact.normal_force_bounds(1.1) == pytest.approx((0.0, 20.0))
    assert not contact.is_released(1.15) and contact.is_released(1.2)
    assert contact.normal_force_bounds(1.3) == (0.0, 0.0)


def test_bad_limits_are_refused() -> None:
    with pytest.raises(ContactError, match="min"):
        ContactConfig(min_normal_force=60.0, max_normal_force=50.0)
    with pytest.raises(ContactError, match="friction"):
        PointContact("hand", np.array([0.0, 0.0, 1.0]), 0.0)
    with pytest.raises(ContactError, match="normal"):
        PointContact("hand", np.zeros(3), MU, CFG)


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_a_force_inside_the_qp_s_friction_pyramid_holds_in_the_simulator(talos, cone: str) -> None:  # type: ignore[no-untyped-def]
    """A hand's force that satisfies every friction row of its `PointContact`, diagonal in the tangent plane
    (the square's corner, at 95 %), applied to a 4 cm cube of 5 kg on the floor (a sphere would roll) with the
    contact model the scenarios are simulated with (the elliptic cone): the cube stays put (creep under 5 mm in
    1 s). With MuJoCo's pyramidal cone, the diamond |f1| + |f2| <= mu f_n, the same force slides it (0.72 m)."""
    import xml.etree.ElementTree as ET

    import mujoco

    from upright.physics import GRAVITY
    from upright.sim.mjcf import build_mjcf
    from upright.sim.scene import FloorScene

    mu, mass = 0.6, 5.0
    contact = PointContact("hand", np.array([0.0, 0.0, 1.0]), mu)
    t1, t2 = contact.constraint_matrix(np.eye(3))[[2, 4]] + (mu / np.sqrt(2.0)) * contact.normal
    weight = mass * GRAVITY
    tangential = 0.95 * (mu / np.sqrt(2.0)) * weight * (t1 + t2)  # what the floor must push back with
    wrench = tangential + weight * contact.normal
    a, b = contact.rows(np.eye(3), 0.0)
    assert np.all(a[2:] @ wrench <= b[2:])  # inside every friction row
    project = ET.fromstring(build_mjcf(talos, FloorScene(friction_cone=cone)))
    option, default = ET.tostring(project.find("option")).decode(), ET.tostring(project.find("default")).decode()
    xml = f"""<mujoco>{option}{default}<worldbody>
      <geom type="plane" size="1 1 0.1" friction="{mu} 0.005 0.0001" priority="1"/>
      <body pos="0 0 0.02"><freejoint/><geom type="box" size="0.02 0.02 0.02" mass="{mass}"
      friction="0.1 0.005 0.0001"/>
      </body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for _ in range(int(round(1.0 / model.opt.timestep))):
        data.xfrc_applied[1, :3] = -tangential  # the load the floor's friction must hold
        mujoco.mj_step(model, data)
    slid = float(np.hypot(*data.qpos[:2]))
    assert slid < 0.005 if cone == "elliptic" else slid > 0.1

"""From a `Scenario` to the objects of one run: robot, initial posture (checked), simulator, controller."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upright.control.balance import foot_contacts, hand_contacts
from upright.control.contacts import ContactConfig
from upright.control.standup import StandUp, StandUpConfig
from upright.control.wbc import PassivityWbc, WbcReference
from upright.control.wrench_qp import QpStatus
from upright.model import RobotModel
from upright.posture import PostureError, wall_lean_posture
from upright.robots import get_robot_spec
from upright.scenarios.config import Scenario, ScenarioError
from upright.sim.mjcf import PhysicsConfig
from upright.sim.scene import SceneConfig, WallConfig
from upright.sim.simulator import Push, SensorConfig, Simulator

WALL_NORMAL = np.array([-1.0, 0.0, 0.0])


@dataclass
class Built:
    """The pieces of one run."""

    scenario: Scenario
    robot: RobotModel
    q0: np.ndarray
    sim: Simulator
    controller: StandUp


def contact_configs(s: Scenario) -> tuple[ContactConfig, ContactConfig]:
    feet = ContactConfig(
        friction=s.scene.floor_friction,
        min_normal_force=s.contact.foot_min_normal_force,
        cop_margin=s.contact.foot_cop_margin,
    )
    hands = ContactConfig(
        friction=s.scene.hand_friction,
        min_normal_force=s.contact.hand_min_normal_force,
        max_normal_force=s.contact.hand_max_normal_force,
    )
    return feet, hands


def _wbc(robot: RobotModel, s: Scenario) -> PassivityWbc:
    """A WBC with the scenario's initial contacts: both feet, both hands on the wall."""
    feet, hands = contact_configs(s)
    wbc = PassivityWbc(robot)
    for contact in foot_contacts(robot, feet) + hand_contacts(robot, WALL_NORMAL, hands):
        wbc.add_contact(contact)
    return wbc


def _controller(robot: RobotModel, q0: np.ndarray, s: Scenario) -> StandUp:
    wbc = _wbc(robot, s)
    st = s.strategy
    config = StandUpConfig(
        push_start=st.push_start,
        push_acceleration=st.push_acceleration,
        push_smoothing=st.push_smoothing,
        switch_horizon=st.switch_horizon,
        elbow_threshold=math.radians(st.elbow_threshold_deg),
        hand_release_time=st.hand_release_time,
        use_cam=st.use_cam,
    )
    return StandUp(robot, wbc, q0, config)


def check_static_feasibility(robot: RobotModel, q0: np.ndarray, s: Scenario) -> None:
    """Refuse an initial posture that the contacts and torque limits cannot hold at rest, naming the limit."""
    wbc = _wbc(robot, s)
    terms = robot.update(q0, np.zeros(robot.nv))
    result = wbc.command(terms, WbcReference.hold(terms.com, terms.base_rotation, q0[7:]), 0.0)
    error = result.qp.com_wrench - result.desired_wrench
    weight = robot.mass * 9.81
    if (
        result.qp.status is QpStatus.OPTIMAL
        and np.linalg.norm(error[:3]) < 0.02 * weight
        and np.linalg.norm(error[3:]) < 2.0
    ):
        return
    at_limit = [robot.joint_names[i] for i in np.flatnonzero(np.abs(result.tau) >= wbc.tau_limit * (1 - 1e-6))]
    normals = {h: -float(result.qp.wrenches[h][0]) for h in ("left_hand", "right_hand") if h in result.qp.wrenches}
    if at_limit:
        cause = f"the torque limit (75 % of the URDF effort) of {', '.join(at_limit)}"
    elif normals and max(normals.values()) >= s.contact.hand_max_normal_force - 1e-6:
        cause = f"the hand normal-force limit of {s.contact.hand_max_normal_force:g} N"
    else:
        cause = "the friction and centre-of-pressure limits of the contacts"
    raise ScenarioError(
        f"{s.name}: the initial posture (CoM x = {s.initial.com_x:g} m) cannot be held at rest: it exceeds {cause} "
        f"(CoM wrench short by {np.linalg.norm(error[:3]):.0f} N, {np.linalg.norm(error[3:]):.1f} N m)"
    )


def build(s: Scenario) -> Built:
    if s.scene.kind != "wall":
        raise ScenarioError(
            f"{s.name}: scene.kind {s.scene.kind!r} is not supported by the standing-up runs yet (only 'wall')"
        )
    robot = RobotModel(get_robot_spec(s.robot.name), with_geometry=True)
    try:
        posture = wall_lean_posture(
            robot,
            wall_distance=s.scene.wall_distance,
            hand_height=s.initial.hand_height,
            hand_spacing=s.initial.hand_spacing,
            com_x=s.initial.com_x,
        )
    except PostureError as exc:
        raise ScenarioError(f"{s.name}: {exc}") from None
    check_static_feasibility(robot, posture.q, s)
    scene = SceneConfig(
        kind="wall",
        wall=WallConfig(distance=s.scene.wall_distance, height=s.scene.wall_height),
        floor_friction=s.scene.floor_friction,
        hand_friction=s.scene.hand_friction,
    )
    d = s.disturbance
    pushes = (
        (Push(force=d.push_force, start=d.push_time, duration=d.push_duration, body=robot.spec.torso_link),)
        if d.push_duration > 0
        else ()
    )
    n = s.sensors
    sensors = SensorConfig(
        joint_position_noise=n.joint_position_noise,
        joint_velocity_noise=n.joint_velocity_noise,
        base_noise=n.base_noise,
        base_velocity_noise=n.base_velocity_noise,
        delay_ticks=n.delay_ticks,
        seed=s.run.seed,
    )
    sim = Simulator(
        robot, scene, physics=PhysicsConfig(mass_scale=s.robot.sim_mass_scale), sensors=sensors, pushes=pushes
    )
    sim.reset(posture.q)
    return Built(s, robot, posture.q, sim, _controller(robot, posture.q, s))

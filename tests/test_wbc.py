"""The passivity-based WBC holding Talos in MuJoCo, torque control only (closed loop)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from upright.control.balance import BalanceController, foot_contacts, hand_contacts, quintic, seat_contacts
from upright.control.contacts import ContactConfig, SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcConfig, WbcReference
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.posture import chair_sit_posture, wall_lean_posture
from upright.run import RunLog, simulate
from upright.sim.scene import FloorScene, WallScene
from upright.sim.simulator import Push, Simulator

pytestmark = pytest.mark.slow

FEET = SurfaceContactConfig(min_normal_force=10.0)
HANDS = ContactConfig(min_normal_force=5.0, max_normal_force=1000.0)
WALL_NORMAL = np.array([-1.0, 0.0, 0.0])


def _tilt_deg(q: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(pin.Quaternion(q[3:7]).matrix()[2, 2], -1.0, 1.0))))


def _check_every_tick(controller: BalanceController, robot: RobotModel, log: RunLog) -> None:
    """On every tick the QP is optimal, every row holds to 1e-6, and its torques (7) already respect the 75 %
    bound: the final clip never changes them (the bound holds by the QP's rows (22), not by the clip)."""
    statuses = [h.status for h in controller.history]
    assert statuses.count("optimal") == len(statuses)
    assert max(h.max_violation for h in controller.history) <= 1e-6
    assert max(h.tau_clipped for h in controller.history) < 1e-6


def _standing(talos: RobotModel, reference, pushes=()):
    sim = Simulator(talos, FloorScene(), pushes=pushes)
    q0 = talos.standing_configuration()
    sim.reset(q0)
    wbc = PassivityWbc(talos)
    for c in foot_contacts(talos, 0.8, FEET):
        wbc.add_contact(c)
    return sim, BalanceController(wbc, reference(talos.com(q0), q0))


def test_double_support_for_10_s(talos: RobotModel) -> None:
    sim, controller = _standing(talos, lambda com, q0: lambda t: WbcReference.hold(com, np.eye(3), q0[7:]))
    log = simulate(sim, talos, controller, 10.0)
    com_ref = controller.reference(0.0).com
    assert np.max(np.linalg.norm(log.com - com_ref, axis=1)) < 0.01
    assert max(_tilt_deg(q) for q in log.q) < 2.0
    _check_every_tick(controller, talos, log)


def test_tracks_a_lateral_sinusoid(talos: RobotModel) -> None:
    amplitude, omega = 0.03, 2 * np.pi * 0.5

    def reference(com0, q0):
        def at(t: float) -> WbcReference:
            r = WbcReference.hold(com0, np.eye(3), q0[7:])
            s, c = np.sin(omega * t), np.cos(omega * t)
            return WbcReference(
                com0 + [0, amplitude * s, 0],
                np.array([0, amplitude * omega * c, 0]),
                np.array([0, -amplitude * omega**2 * s, 0]),
                r.base_rotation,
                r.base_angular_velocity,
                r.base_angular_acceleration,
                r.joint_positions,
                r.joint_velocities,
                r.joint_accelerations,
            )

        return at

    sim, controller = _standing(talos, reference)
    log = simulate(sim, talos, controller, 4.0)
    refs = np.array([controller.reference(t).com for t in log.t])
    after = log.t >= 1.0
    error = np.linalg.norm(log.com[after] - refs[after], axis=1)
    assert error.max() < 0.01
    assert np.ptp(log.com[after, 1]) > 1.8 * amplitude  # it really moves
    _check_every_tick(controller, talos, log)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
def test_recovers_from_a_20_Ns_push(talos: RobotModel, direction: tuple[float, float, float]) -> None:
    push = Push(force=tuple(100.0 * np.array(direction)), start=0.5, duration=0.2, body="torso_2_link")
    sim, controller = _standing(
        talos, lambda com, q0: lambda t: WbcReference.hold(com, np.eye(3), q0[7:]), pushes=(push,)
    )
    log = simulate(sim, talos, controller, 2.8)
    com_ref = controller.reference(0.0).com
    deviation = np.linalg.norm(log.com - com_ref, axis=1)
    assert deviation[(log.t > 0.5) & (log.t < 0.9)].max() > 0.003  # the push did move it
    assert deviation[log.t >= 2.7].max() < 0.02
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    assert log.touched == feet  # no fall, no stumble


def _lean(talos: RobotModel, com_x: float, wall: float = 0.7, height: float = 1.1):
    posture = wall_lean_posture(talos, wall_distance=wall, hand_height=height, hand_spacing=0.6, com_x=com_x)
    q0 = posture.q
    sim = Simulator(talos, WallScene(wall_distance=wall))
    sim.reset(q0)
    wbc = PassivityWbc(talos)
    for c in foot_contacts(talos, 0.8, FEET) + hand_contacts(talos, WALL_NORMAL, 0.6, HANDS):
        wbc.add_contact(c)
    reference = WbcReference.hold(talos.com(q0), pin.Quaternion(q0[3:7]).matrix(), q0[7:])
    return sim, wbc, reference, q0


def test_holds_a_wall_lean_with_the_com_ahead_of_the_feet(talos: RobotModel) -> None:
    sim, wbc, reference, q0 = _lean(talos, com_x=0.18)
    assert talos.com(q0)[0] >= 0.15 > talos.spec.soles[0].x_range[1]  # outside the support polygon
    controller = BalanceController(wbc, lambda t: reference)
    log = simulate(sim, talos, controller, 5.0)
    for name in talos.contact_specs:
        start = talos.frame_placement(q0, name).translation
        end = talos.frame_placement(log.q[-1], name).translation
        assert np.linalg.norm(end - start) < 0.01, name
    allowed = {sim.body_of_contact(n) for n in talos.contact_specs}
    assert log.touched <= allowed
    hands_load = [np.linalg.norm(h.com_wrench[:3]) for h in controller.history]
    assert min(hands_load) > 0.9 * talos.mass * 9.81  # the contacts carry the robot throughout
    assert np.max(np.abs(log.com[-1] - log.com[0])) < 0.01
    _check_every_tick(controller, talos, log)


def test_releases_one_hand_then_the_other(talos: RobotModel) -> None:
    """A lean the feet can carry (CoM 3 cm ahead, over the soles); after each release the arm's joint reference
    moves to the standing pose in 1 s (held forward, Talos' arms would need more than 75 % of the shoulder's
    torque, see shared/notes/talos-static-feasibility.md)."""
    sim, wbc, hold, q0 = _lean(talos, com_x=0.03, wall=0.5, height=1.1)
    standing = talos.standing_configuration()[7:]
    releases = {"left_hand": 0.5, "right_hand": 1.5}
    arms = {"left_hand": [], "right_hand": []}
    for name in talos.spec.joint_groups["arms"]:
        arms["left_hand" if "left" in name else "right_hand"].append(talos.joint_index(name))

    def reference(t: float) -> WbcReference:
        pos, vel, acc = hold.joint_positions.copy(), np.zeros(talos.n_joints), np.zeros(talos.n_joints)
        for hand, when in releases.items():
            s, ds, dds = quintic(t, when, 1.0)
            idx = arms[hand]
            delta = standing[idx] - q0[7:][idx]
            pos[idx] += s * delta
            vel[idx], acc[idx] = ds * delta, dds * delta
        return WbcReference(
            hold.com,
            hold.com_velocity,
            hold.com_acceleration,
            hold.base_rotation,
            hold.base_angular_velocity,
            hold.base_angular_acceleration,
            pos,
            vel,
            acc,
        )

    controller = BalanceController(wbc, reference, releases=releases)
    log = simulate(sim, talos, controller, 3.5)
    by_time = {round(h.t, 3): h.active_contacts for h in controller.history}
    assert set(by_time[0.4]) == {"left_foot", "right_foot", "left_hand", "right_hand"}
    assert "left_hand" not in by_time[1.0] and "right_hand" in by_time[1.0]
    assert set(by_time[3.4]) == {"left_foot", "right_foot"}
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    assert set(log.contact_bodies[-1].split(",")) == feet  # the hands are off the wall
    assert _tilt_deg(log.q[-1]) < 10.0 and talos.com(log.q[-1])[2] > 0.8
    _check_every_tick(controller, talos, log)


def test_a_free_base_gives_the_trunk_pitch_that_moves_a_seated_com(talos_sitting: RobotModel) -> None:
    """On a seat, feet and thighs lock the legs: the only motions left with the torso and arms still are the
    pelvis's pitch about the hip axis. Commanding the CoM velocity of such a motion with a free base, (3) finds
    it exactly: every contact still, the CoM velocity reproduced, the base angular velocity recovered. With the
    base orientation commanded still instead, the same CoM command is inconsistent."""
    robot = talos_sitting
    q = chair_sit_posture(robot, seat_height=0.34, com_x=-0.18).q
    wbc = PassivityWbc(robot)
    for contact in foot_contacts(robot, 0.8) + seat_contacts(robot, 0.6):
        wbc.add_contact(contact)
    terms = robot.update(q, np.zeros(robot.nv))
    kin = [terms.contacts[name] for name in wbc.contacts]
    free = wbc.free_joints(tuple(wbc.contacts))
    # A motion that keeps every contact and free joint still: the null space of the stacked constraints.
    select = np.zeros((len(free), robot.nv))
    select[np.arange(len(free)), 6 + free] = 1.0
    constraints = np.vstack([k.jacobian for k in kin] + [select])
    _, sv, vt = np.linalg.svd(constraints)
    assert sv[-2] > 1e-3 and np.sum(sv > 1e-8) == robot.nv - 1  # exactly one such motion
    nu_true = 0.3 * vt[-1] / np.linalg.norm(vt[-1][3:6])
    data = robot.model.createData()
    jcom = pin.jacobianCenterOfMass(robot.model, data, q)
    com_velocity = jcom @ nu_true
    omega_true = terms.base_rotation @ nu_true[3:6]
    reference = WbcReference.hold(terms.com, terms.base_rotation, q[7:])
    reference = replace(reference, com_velocity=com_velocity, free_base=True)
    nu, _, omega = wbc._commanded_motion(terms, reference, wbc._contact_set(0.0))
    for k in kin:
        np.testing.assert_allclose(k.jacobian @ nu, 0.0, atol=1e-8)
    np.testing.assert_allclose(jcom @ nu, com_velocity, atol=1e-8)
    np.testing.assert_allclose(omega, omega_true, atol=1e-8)
    assert abs(omega_true[1]) > 0.29  # a pitch
    held, _, _ = wbc._commanded_motion(terms, replace(reference, free_base=False), wbc._contact_set(0.0))
    residual = max(np.abs(k.jacobian @ held).max() for k in kin) + np.abs(jcom @ held - com_velocity).max()
    assert residual > 1e-3


def _knees_bent(talos: RobotModel, knee: float) -> np.ndarray:
    """Talos standing on the ground with both knees bent by ``knee`` (rad), hips and ankles taking half each."""
    pose = {}
    for side in ("left", "right"):
        pose.update({f"leg_{side}_3_joint": -knee / 2, f"leg_{side}_4_joint": knee, f"leg_{side}_5_joint": -knee / 2})
    return talos.grounded_configuration(pose)


@pytest.mark.parametrize("knee", [0.3, 0.002])
def test_a_straight_knee_gives_a_bounded_commanded_motion(talos: RobotModel, knee: float) -> None:
    """(3) for a vertical CoM acceleration of 1 m/s^2 on both feet. With bent knees the damped solve is the exact
    least-squares one (the feet stay still); at 0.002 rad from straight the exact one asks the knees for more
    than 1000 rad/s^2 and the damped one for less than 100."""
    q = _knees_bent(talos, knee)
    wbc = PassivityWbc(talos)
    for contact in foot_contacts(talos, 0.8, FEET):
        wbc.add_contact(contact)
    terms = talos.update(q, np.zeros(talos.nv))
    kin = [terms.contacts[name] for name in wbc.contacts]
    free = wbc.free_joints(tuple(wbc.contacts))
    reference = replace(
        WbcReference.hold(terms.com, terms.base_rotation, q[7:]), com_acceleration=np.array([0.0, 0.0, 1.0])
    )
    _, nudot, _ = wbc._commanded_motion(terms, reference, wbc._contact_set(0.0))
    knee_index = 6 + talos.joint_index("leg_left_4_joint")
    # The exact least squares of the same rows, as (3) states it in the paper's coordinates.
    select = np.zeros((len(free), talos.n_joints))
    select[np.arange(len(free)), free] = 1.0
    mat = np.vstack([k.joint_jacobian for k in kin] + [select])
    rhs = np.concatenate(
        [-(k.adjoint @ np.r_[reference.com_acceleration, 0.0, 0.0, 0.0]) for k in kin] + [np.zeros(len(free))]
    )
    exact = np.linalg.lstsq(mat, rhs, rcond=None)[0]
    if knee > 0.1:
        np.testing.assert_allclose(nudot[6:], exact, atol=1e-9)
        for k in kin:
            np.testing.assert_allclose(k.jacobian @ nudot, 0.0, atol=1e-9)
    else:
        assert abs(exact[knee_index - 6]) > 1000.0
        assert abs(nudot[knee_index]) < 100.0


def test_a_commanded_motion_past_the_knees_speed_limit_is_slowed_in_the_feedforward(talos: RobotModel) -> None:
    """Knees 0.02 rad from straight, the CoM commanded up at 0.3 m/s and the base pitching back at 1 rad/s:
    (3) asks the knees for about 40 rad/s (Talos's limit: 7), and the RNEA's velocity terms at that rate ask
    about 5.6 m g of vertical force. Slowed to the knees' limit, the feedforward's motion is (3)'s scaled as a
    whole, and its force is within 0.3 m g of the weight."""
    knee = 0.02
    q = _knees_bent(talos, knee)
    terms = talos.update(q, np.zeros(talos.nv))
    reference = replace(
        WbcReference.hold(terms.com, terms.base_rotation, q[7:]),
        com_velocity=np.array([0.0, 0.0, 0.3]),
        base_angular_velocity=np.array([0.0, -1.0, 0.0]),
    )
    knees = [6 + talos.joint_index(f"leg_{side}_4_joint") for side in ("left", "right")]
    limit = talos.velocity_limit[knees[0] - 6]
    weight = talos.mass * GRAVITY
    motion, force = {}, {}
    for speed_limit in (1.0, math.inf):
        wbc = PassivityWbc(talos, WbcConfig(feedforward_speed_limit=speed_limit))
        for contact in foot_contacts(talos, 0.8, FEET):
            wbc.add_contact(contact)
        motion[speed_limit], _, _ = wbc._commanded_motion(terms, reference, wbc._contact_set(0.0))
        force[speed_limit] = wbc.command(terms, reference, 0.0).desired_wrench[:3]
    fast, slowed = motion[math.inf], motion[1.0]
    assert np.abs(fast[knees]).min() > 4.0 * limit
    assert force[math.inf][2] > 3.0 * weight
    np.testing.assert_allclose(slowed, fast * limit / np.abs(fast[knees]).max(), rtol=1e-12, atol=1e-12)
    assert abs(force[1.0][2] - weight) < 0.3 * weight
    assert np.abs(force[1.0][:2]).max() < 0.05 * weight


def test_a_free_joint_at_its_bound_is_clipped_instead_of_cutting_the_ground_force(talos: RobotModel) -> None:
    """Standing, the waist joint torso_2 commanded to accelerate at 30 rad/s^2 needs 65.5 N m, beyond its
    58.5 N m bound. With (22) on every joint (the paper) the QP keeps it in bound by bending the CoM wrench
    (170 N along x); with the rows on the contact chains only, it delivers the desired wrench and torso_2 is
    clipped by 7 N m."""
    q0 = talos.standing_configuration()
    terms = talos.update(q0, np.zeros(talos.nv))
    torso = talos.joint_index("torso_2_joint")
    accelerations = np.zeros(talos.n_joints)
    accelerations[torso] = 30.0
    reference = replace(WbcReference.hold(terms.com, np.eye(3), q0[7:]), joint_accelerations=accelerations)
    results = {}
    for rows in (True, False):
        wbc = PassivityWbc(talos, WbcConfig(free_joint_torque_rows=rows))
        for c in foot_contacts(talos, 0.8, FEET):
            wbc.add_contact(c)
        results[rows] = wbc.command(terms, reference, 0.0)
    bound = 0.75 * talos.effort_limit[torso]
    paper, chains = results[True], results[False]
    assert paper.qp.status == "optimal" and chains.qp.status == "optimal"
    assert np.linalg.norm(paper.qp.com_wrench[:3] - paper.desired_wrench[:3]) > 100.0
    assert paper.tau_clipped < 1e-6 and abs(paper.tau[torso]) == pytest.approx(bound, abs=1e-6)
    np.testing.assert_allclose(chains.qp.com_wrench, chains.desired_wrench, atol=0.5)
    assert chains.tau_clipped > 3.0 and abs(chains.tau[torso]) == pytest.approx(bound)


def test_the_arm_impedance_of_a_pushing_hand_acts_in_its_jacobians_null_space() -> None:
    """The compiled feedforward-and-impedance step against the projector written out: with no feedforward,
    tau_0 on a pushing arm is -N^T tau_imp, N^T = I - J^T (J J^T + 1e-8 I)^{-1} J, so it moves no hand force
    (J tau_0 = 0 to the damping); on a free joint it is -tau_imp; on a leg, 0."""
    from upright.control.wbc import _feedforward_and_impedance

    rng = np.random.default_rng(8)
    n, nv = 14, 20  # joints 0-3 a leg (a chain), 4-6 free, 7-10 and 11-13 two arms with a hand each
    jacobian = rng.normal(size=(12, nv))  # 6 foot rows, then the two hands' 3 rows
    hand_rows = np.arange(6, 12)
    hand_joints = np.array([[7, 8, 9, 10], [11, 12, 13, -1]])
    free_mask = np.array([0.0] * 4 + [1.0] * 3 + [0.0] * 7)
    q, v = rng.normal(size=7 + n), rng.normal(size=nv)
    q[3:7] = [0.0, 0.0, 0.0, 1.0]
    joint_ref, joint_velocity_ref = rng.normal(size=n), rng.normal(size=n)
    kf, df = rng.uniform(10.0, 50.0, size=n), rng.uniform(0.5, 2.0, size=n)
    gains = (*(np.zeros(3) for _ in range(4)), kf, df, np.full(n, 1e9))
    tau0 = np.empty(n)
    _feedforward_and_impedance(
        np.zeros(nv),
        np.eye(3),
        np.zeros((3, nv)),
        q,
        v,
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        np.eye(3),
        np.zeros(3),
        False,
        joint_ref,
        joint_velocity_ref,
        gains,
        free_mask,
        jacobian,
        hand_rows,
        hand_joints,
        np.empty(6),
        np.empty(6),
        tau0,
    )
    tau_imp = kf * (q[7:] - joint_ref) + df * (v[6:] - joint_velocity_ref)
    np.testing.assert_allclose(tau0[:4], 0.0, atol=0.0)
    np.testing.assert_allclose(tau0[4:7], -tau_imp[4:7], rtol=1e-12)
    for rows, joints in ((slice(6, 9), [7, 8, 9, 10]), (slice(9, 12), [11, 12, 13])):
        jac = jacobian[rows][:, 6 + np.array(joints)]
        projector = np.eye(len(joints)) - jac.T @ np.linalg.solve(jac @ jac.T + 1e-8 * np.eye(3), jac)
        np.testing.assert_allclose(tau0[joints], -projector @ tau_imp[joints], rtol=1e-9, atol=1e-9)
        assert np.abs(jac @ tau0[joints]).max() <= 1e-6 * np.abs(tau_imp[joints]).max()

"""The shove a LIPM with flywheels can recover without a step (capture.py): the linear program's recovery
against the model's ODE integrated, the pendulum without a flywheel against its closed form, the sagittal
motions of Talos against MuJoCo's angular and linear momentum."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from upright.capture import (
    PEAK_SLACK,
    CaptureError,
    Flywheel,
    JointWheel,
    RateLimits,
    Start,
    _joint_of,
    arm_pitch_joints,
    hip_pitch_joints,
    least_trunk_excursion,
    robot_flywheel,
    sagittal_motions,
    waist_pitch_joint,
)
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.sim.scene import FloorScene
from upright.sim.simulator import Simulator

MODEL = Flywheel(mass=90.0, height=0.88, inertia=5.0, cop_range=(-0.10, 0.09), max_moment=240.0)
WAIST = JointWheel("waist", 2.4, 58.5, (-0.27, 0.78))
ARMS = JointWheel("arms", 0.49, 26.8, (-1.83, 0.52))
WAISTED = dataclasses.replace(MODEL, com_momentum=11.0, joints=(WAIST,))
ARMED = dataclasses.replace(WAISTED, joints=(WAIST, ARMS))


def test_without_a_flywheel_a_dcm_is_recovered_exactly_up_to_the_cop_edge() -> None:
    """The capture point's closed form: with no moment the DCM of a CoM over the feet centre, moving, can be
    held iff it lies in the CoP range."""
    still = dataclasses.replace(MODEL, max_moment=0.0)
    omega = still.omega
    assert least_trunk_excursion(still, Start(0.0, 0.089 * omega, 0.0)).feasible
    assert not least_trunk_excursion(still, Start(0.0, 0.091 * omega, 0.0)).feasible
    assert not least_trunk_excursion(still, Start(0.0, -0.101 * omega, 0.0)).feasible


@pytest.mark.parametrize("model", [MODEL, WAISTED, ARMED], ids=["one flywheel", "K and a waist", "and arms"])
def test_the_recovery_satisfies_the_model_s_ode(model: Flywheel) -> None:
    """The program's CoM, angular momentum and base angle at each step against ``c'' = omega^2 (c - p - tau /
    (m g))``, ``L' = tau`` integrated with its piecewise-constant inputs, the base's angle against its
    momentum ``l`` integrated (``theta' = l / J``) and the joints', whose momenta sum to ``L - K c' - l``;
    each flywheel driven within its motor's moment, each joint within its range and taking part; it ends at
    rest, upright, the DCM inside, and the peak it reports is the trajectory's."""
    dt = 0.01
    rec = least_trunk_excursion(model, Start(0.0, 0.30, 9.0), dt=dt)
    assert rec.feasible and rec.peak_angle > 0.0
    omega, mg = model.omega, model.mass * GRAVITY
    com = rec.dcm - rec.com_velocity / omega
    state = np.array([com[0], rec.com_velocity[0], rec.angular_momentum[0]])
    for k in range(len(rec.cop)):
        cmp = rec.cop[k] + rec.moment[k] / mg
        rhs = lambda t, s: [s[1], omega**2 * (s[0] - cmp), rec.moment[k]]  # noqa: B023, E731
        state = solve_ivp(rhs, (0.0, dt), state, rtol=1e-11, atol=1e-12).y[:, -1]
        np.testing.assert_allclose(state, [com[k + 1], rec.com_velocity[k + 1], rec.angular_momentum[k + 1]], atol=1e-7)
    trapezoid = lambda m, j: np.concatenate([[0.0], np.cumsum((m[1:] + m[:-1]) * dt / (2.0 * j))])  # noqa: E731
    np.testing.assert_allclose(rec.angle, trapezoid(rec.base_momentum, model.inertia), atol=1e-9)
    assert np.abs(np.diff(rec.base_momentum)).max() / dt <= model.max_moment + 1e-6
    joints = rec.angular_momentum - model.com_momentum * rec.com_velocity - rec.base_momentum
    assert sorted(rec.joint_angles) == sorted(j.name for j in model.joints)
    assert sorted(rec.joint_momenta) == sorted(rec.joint_angles)
    np.testing.assert_allclose(sum(rec.joint_momenta.values(), np.zeros_like(joints)), joints, atol=1e-8)
    for j in model.joints:
        angle, momentum = rec.joint_angles[j.name], rec.joint_momenta[j.name]
        np.testing.assert_allclose(angle, trapezoid(momentum, j.inertia), atol=1e-9)
        assert np.abs(np.diff(momentum)).max() / dt <= j.max_moment + 1e-6
        lo, hi = j.angle_range
        assert lo - 1e-9 <= angle.min() and angle.max() <= hi + 1e-9
        assert np.abs(angle).max() > 0.05  # the joint does take part
        assert abs(angle[-1]) < 1e-9 and momentum[0] == pytest.approx(0.0, abs=1e-9)
    lo, hi = model.cop_range
    assert lo <= rec.dcm[-1] <= hi and abs(rec.com_velocity[-1]) < 1e-9
    assert rec.angular_momentum[-1] == pytest.approx(0.0, abs=1e-9) and rec.angle[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all((lo - 1e-9 <= rec.cop) & (rec.cop <= hi + 1e-9))
    assert rec.peak_angle - 1e-9 <= np.abs(rec.angle).max() <= rec.peak_angle + PEAK_SLACK + 1e-9


def test_a_shove_above_the_com_needs_more_trunk_than_one_through_it_and_harder_ones_more() -> None:
    """The angular momentum a shove above the CoM gives must be given back, which costs the DCM; and the
    least excursion grows with the impulse (a 30 N s shove through Talos's CoM needs a few degrees of base
    tilt, 0.4 m above it tens)."""
    peaks = {}
    for impulse in (20.0, 30.0):
        for lever in (0.0, 0.4):
            rec = least_trunk_excursion(MODEL, MODEL.shove(impulse, lever))
            assert rec.feasible
            peaks[impulse, lever] = math.degrees(rec.peak_angle)
    assert peaks[30.0, 0.4] > peaks[30.0, 0.0] + 20.0
    assert peaks[30.0, 0.4] > peaks[20.0, 0.4]
    assert peaks[30.0, 0.0] < 15.0


def test_the_joints_and_the_com_s_own_momentum_lessen_the_base_tilt() -> None:
    """Another flywheel can only help, and the angular momentum the moving CoM carries (``K c'``, of the same
    sign as the shove's above the CoM) leaves less for the base: each, the waist and then the arms, strictly
    lowers the least base tilt of a 30 N s shove backward 0.4 m above the CoM."""
    shove = MODEL.shove(-30.0, 0.4)
    alone = least_trunk_excursion(MODEL, shove).peak_angle
    with_k = least_trunk_excursion(dataclasses.replace(MODEL, com_momentum=11.0), shove).peak_angle
    waist = least_trunk_excursion(WAISTED, shove).peak_angle
    arms = least_trunk_excursion(ARMED, shove).peak_angle
    assert arms < waist - math.radians(3.0) and waist < with_k - math.radians(3.0)
    assert with_k < alone - math.radians(3.0)


def test_the_recovery_is_a_moment_a_motor_could_follow() -> None:
    """The least peak alone leaves the moments free wherever the peak does not bind, and the program's vertex
    chatters between the motors' bounds at every step; the second stage (the least sum of |u| within
    `PEAK_SLACK` of the peak) leaves a few bang-bang switches: for a 30 N s shove backward 0.4 m above the
    CoM, the base's moment changes sign at most 4 times over the 2.5 s."""
    rec = least_trunk_excursion(WAISTED, WAISTED.shove(-30.0, 0.4))
    u = np.diff(rec.base_momentum) / 0.01
    signs = np.sign(u[np.abs(u) > 1.0])
    assert np.count_nonzero(np.diff(signs)) <= 4
    assert np.abs(u).max() == pytest.approx(WAISTED.max_moment, rel=1e-6)  # it does use the hips' whole moment


def test_a_dcm_margin_costs_time_as_the_capture_point_s_closed_form_says() -> None:
    """Without a flywheel a DCM at ``xi_0`` inside the front edge ``x_1`` is brought back by the CoP at that
    edge, ``xi(t) = x_1 - (x_1 - xi_0) e^{omega t}``; ``m`` inside the edge it is first at ``t = ln(m / (x_1 -
    xi_0)) / omega`` (0.415 s from 0.085 m with a 2 cm margin on MODEL's 0.09 m edge), so the margin from
    0.38 s on cannot be met and from 0.45 s on it can; with a flywheel a margin only raises the least tilt."""
    still = dataclasses.replace(MODEL, max_moment=0.0)
    start = Start(0.0, 0.085 * still.omega, 0.0)
    assert math.log(0.02 / 0.005) / still.omega == pytest.approx(0.415, abs=1e-3)
    assert not least_trunk_excursion(still, start, dcm_margin=0.02, margin_after=0.38).feasible
    assert least_trunk_excursion(still, start, dcm_margin=0.02, margin_after=0.45).feasible
    shove = WAISTED.shove(-30.0, 0.4)
    peaks = [least_trunk_excursion(WAISTED, shove, dcm_margin=m).peak_angle for m in (0.0, 0.01, 0.02)]
    assert peaks[0] < peaks[1] < peaks[2]
    with pytest.raises(CaptureError):
        least_trunk_excursion(MODEL, shove, dcm_margin=0.1)


def test_joint_rate_limits_hold_and_cost_tilt_where_they_bind() -> None:
    """`RateLimits` rows on the model's velocities: the base's rate alone, limited to half the unlimited
    recovery's peak rate, holds at every step and raises the least tilt of a 30 N s shove backward 0.4 m above
    the CoM, a limit above that peak rate changes it by no more than `PEAK_SLACK`; a row mixing the base and
    the waist limits their sum; a row on the CoM's velocity below the shove's own (30 N s / 90 kg) leaves no
    recovery."""
    shove = WAISTED.shove(-30.0, 0.4)
    free = least_trunk_excursion(WAISTED, shove)
    peak_rate = np.abs(free.base_momentum).max() / WAISTED.inertia

    def limited(row: list[float], limit: float) -> Flywheel:
        return dataclasses.replace(WAISTED, rate_limits=RateLimits(("x",), np.array([row]), np.array([limit])))

    loose = least_trunk_excursion(limited([1.0, 0.0, 0.0], 1.01 * peak_rate), shove)
    assert free.peak_angle - 1e-9 <= loose.peak_angle <= free.peak_angle + PEAK_SLACK + 1e-9
    tight = least_trunk_excursion(limited([1.0, 0.0, 0.0], 0.5 * peak_rate), shove)
    assert tight.feasible and tight.peak_angle > free.peak_angle + math.radians(1.0)
    assert np.abs(tight.base_momentum).max() / WAISTED.inertia <= 0.5 * peak_rate + 1e-6
    mixed = least_trunk_excursion(limited([1.0, 0.0, 1.0], 2.0), shove)
    both = mixed.base_momentum / WAISTED.inertia + mixed.joint_momenta["waist"] / WAIST.inertia
    assert mixed.feasible and np.abs(both).max() <= 2.0 + 1e-6 and np.abs(both).max() > 1.99
    assert not least_trunk_excursion(limited([0.0, 1.0, 0.0], 0.3), shove).feasible
    assert least_trunk_excursion(limited([0.0, 1.0, 0.0], 0.34), shove).feasible


def test_bad_models_are_refused() -> None:
    with pytest.raises(CaptureError):
        Flywheel(90.0, 0.88, 7.5, (0.09, -0.10), 240.0)
    with pytest.raises(CaptureError):
        JointWheel("waist", 2.4, 58.5, (0.1, 0.5))
    with pytest.raises(CaptureError, match="names of their own"):
        dataclasses.replace(MODEL, joints=(WAIST, WAIST))
    with pytest.raises(CaptureError, match="a column for"):
        dataclasses.replace(MODEL, rate_limits=RateLimits(("x",), np.ones((1, 3)), np.ones(1)))
    with pytest.raises(CaptureError, match="> 0"):
        RateLimits(("x",), np.ones((1, 2)), np.zeros(1))
    with pytest.raises(CaptureError):
        least_trunk_excursion(MODEL, Start(0.0, 0.1, 0.0), horizon=0.05)


def _mujoco_momentum(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's angular momentum about the CoM and CoM velocity of the whole robot (``subtree_angmom``,
    ``subtree_linvel`` of the root body) and the base's world angular velocity, at ``(q, v)``."""
    sim = Simulator(robot, FloorScene())
    sim.reset(q, v)
    mujoco.mj_subtreeVel(sim.model, sim.data)
    root = sim.model.body(sim.base_body).id
    velocity = np.zeros(6)
    mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_BODY, root, velocity, 0)
    return sim.data.subtree_angmom[root].copy(), sim.data.subtree_linvel[root].copy(), velocity[:3]


def test_talos_s_sagittal_motions_are_what_mujoco_measures(talos: RobotModel) -> None:
    """J, K and each J_j of `robot_flywheel` (Pinocchio's centroidal momentum of `sagittal_motions`) against
    MuJoCo's angular momentum of the whole robot about its CoM for the same motions, and each motion what it
    says: the soles still (Pinocchio), the CoM's velocity and the base's angular velocity as MuJoCo measures
    them, and a sagittal momentum (the elbows' axes tilt by 17.8 deg, mirrored, so their roll and yaw cancel)."""
    flywheel = robot_flywheel(talos, 0.01)
    q = talos.standing_configuration()
    name = lambda idx: talos.model.names[_joint_of(talos.model, idx)]  # noqa: E731
    assert [name(i) for i, _ in hip_pitch_joints(talos, q)] == ["leg_left_3_joint", "leg_right_3_joint"]
    waist = waist_pitch_joint(talos, q)
    assert waist is not None and name(waist[0]) == "torso_2_joint"
    assert [name(i) for i, _ in arm_pitch_joints(talos, q)] == ["arm_left_4_joint", "arm_right_4_joint"]
    motions = sagittal_motions(talos, q)
    assert [m.name for m in motions.joints] == [j.name for j in flywheel.joints] == ["waist", "arms"]
    y, x, zero = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)
    for v, momentum, com_velocity, turn in [
        (motions.base, flywheel.inertia, zero, y),
        (motions.com, flywheel.com_momentum, x, zero),
    ] + [(m.velocity, j.inertia, zero, zero) for m, j in zip(motions.joints, flywheel.joints, strict=True)]:
        angular, linear, base_rate = _mujoco_momentum(talos, q, v)
        assert angular[1] == pytest.approx(momentum, rel=2e-3)
        assert abs(angular[0]) < 0.01 * abs(momentum) and abs(angular[2]) < 0.01 * abs(momentum)
        np.testing.assert_allclose(linear, com_velocity, atol=1e-9)
        np.testing.assert_allclose(base_rate, turn, atol=1e-9)
        data = talos.model.createData()
        pin.forwardKinematics(talos.model, data, q, v)
        for sole in talos.spec.soles:
            frame = talos.model.getFrameId(sole.name)
            assert np.linalg.norm(pin.getFrameVelocity(talos.model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector) < 1e-9
    assert flywheel.inertia == pytest.approx(4.94, abs=0.01) and flywheel.com_momentum == pytest.approx(11.0, abs=0.05)
    assert flywheel.cop_range == pytest.approx((-0.103, 0.090), abs=1e-3)
    assert flywheel.max_moment == pytest.approx(0.75 * 2 * 160.0)
    trunk, arms = flywheel.joints
    assert trunk.inertia == pytest.approx(2.42, abs=0.01) and arms.inertia == pytest.approx(0.49, abs=0.01)
    assert trunk.max_moment == pytest.approx(0.75 * 78.0) and arms.max_moment == pytest.approx(0.75 * 2 * 17.86)
    standing = q[talos.model.joints[_joint_of(talos.model, waist[0])].idx_q]
    assert trunk.angle_range == pytest.approx((-0.2618 - standing, 0.7854 - standing), abs=1e-3)
    elbow = q[talos.model.joints[talos.model.getJointId("arm_left_4_joint")].idx_q]
    assert arms.angle_range == pytest.approx((-2.3562 - elbow, -elbow), abs=1e-3)  # the elbows' shared range
    assert robot_flywheel(talos, 0.01, arms=False).joints == (trunk,)
    limits = robot_flywheel(talos, 0.01, velocity_limits=True).rate_limits
    assert limits is not None and flywheel.rate_limits is None
    legs = [f"leg_{side}_{i}_joint" for side in ("left", "right") for i in (3, 4, 5)]  # hip, knee, ankle pitch
    assert limits.names == (*legs, "torso_2_joint", "arm_left_4_joint", "arm_right_4_joint")
    assert limits.limits == pytest.approx([5.8, 7.0, 5.8] * 2 + [5.4, 4.58, 4.58])
    hip = limits.rates[0]  # the hip's pitch rate per unit of each: the base's turn, the CoM's, the waist, the arms
    assert hip == pytest.approx([motions.base[6 + 2], motions.com[6 + 2]] + [m.velocity[6 + 2] for m in motions.joints])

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
    Start,
    Waist,
    _joint_of,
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
WAISTED = dataclasses.replace(MODEL, com_momentum=11.0, waist=Waist(2.4, 58.5, (-0.27, 0.78)))


def test_without_a_flywheel_a_dcm_is_recovered_exactly_up_to_the_cop_edge() -> None:
    """The capture point's closed form: with no moment the DCM of a CoM over the feet centre, moving, can be
    held iff it lies in the CoP range."""
    still = dataclasses.replace(MODEL, max_moment=0.0)
    omega = still.omega
    assert least_trunk_excursion(still, Start(0.0, 0.089 * omega, 0.0)).feasible
    assert not least_trunk_excursion(still, Start(0.0, 0.091 * omega, 0.0)).feasible
    assert not least_trunk_excursion(still, Start(0.0, -0.101 * omega, 0.0)).feasible


@pytest.mark.parametrize("model", [MODEL, WAISTED], ids=["one flywheel", "with K and a waist"])
def test_the_recovery_satisfies_the_model_s_ode(model: Flywheel) -> None:
    """The program's CoM, angular momentum and base angle at each step against ``c'' = omega^2 (c - p - tau /
    (m g))``, ``L' = tau`` integrated with its piecewise-constant inputs, the base's angle against its
    momentum ``l`` integrated (``theta' = l / J``) and the waist's against ``L - K c' - l``; each flywheel
    driven within its motor's moment, the waist within its range; it ends at rest, upright, the DCM inside,
    and the peak it reports is the trajectory's."""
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
    waist = rec.angular_momentum - model.com_momentum * rec.com_velocity - rec.base_momentum
    if model.waist is None:
        assert np.abs(waist).max() < 1e-8 and rec.waist_angle.size == 0
    else:
        np.testing.assert_allclose(rec.waist_angle, trapezoid(waist, model.waist.inertia), atol=1e-9)
        assert np.abs(np.diff(waist)).max() / dt <= model.waist.max_moment + 1e-6
        lo, hi = model.waist.angle_range
        assert lo - 1e-9 <= rec.waist_angle.min() and rec.waist_angle.max() <= hi + 1e-9
        assert np.abs(rec.waist_angle).max() > 0.05  # the waist does take part
        assert abs(rec.waist_angle[-1]) < 1e-9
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


def test_the_waist_and_the_com_s_own_momentum_lessen_the_base_tilt() -> None:
    """A second flywheel can only help, and the angular momentum the moving CoM carries (``K c'``, of the same
    sign as the shove's above the CoM) leaves less for the base: each strictly lowers the least base tilt of
    a 30 N s shove backward 0.4 m above the CoM."""
    shove = MODEL.shove(-30.0, 0.4)
    alone = least_trunk_excursion(MODEL, shove).peak_angle
    with_k = least_trunk_excursion(dataclasses.replace(MODEL, com_momentum=11.0), shove).peak_angle
    both = least_trunk_excursion(WAISTED, shove).peak_angle
    assert both < with_k - math.radians(3.0) and with_k < alone - math.radians(3.0)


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


def test_bad_models_are_refused() -> None:
    with pytest.raises(CaptureError):
        Flywheel(90.0, 0.88, 7.5, (0.09, -0.10), 240.0)
    with pytest.raises(CaptureError):
        Waist(2.4, 58.5, (0.1, 0.5))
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
    """J, K and J_w of `robot_flywheel` (Pinocchio's centroidal momentum of `sagittal_motions`) against MuJoCo's
    angular momentum of the whole robot about its CoM for the same motions, and each motion what it says: the
    soles still (Pinocchio), the CoM's velocity and the base's angular velocity as MuJoCo measures them."""
    flywheel = robot_flywheel(talos, 0.01)
    q = talos.standing_configuration()
    hips = [talos.model.names[_joint_of(talos.model, i)] for i, _ in hip_pitch_joints(talos, q)]
    assert hips == ["leg_left_3_joint", "leg_right_3_joint"]
    waist = waist_pitch_joint(talos, q)
    assert waist is not None and talos.model.names[_joint_of(talos.model, waist[0])] == "torso_2_joint"
    motions = sagittal_motions(talos, q)
    assert flywheel.waist is not None and motions.waist is not None
    y, x, zero = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)
    for v, momentum, com_velocity, turn in (
        (motions.base, flywheel.inertia, zero, y),
        (motions.com, flywheel.com_momentum, x, zero),
        (motions.waist, flywheel.waist.inertia, zero, zero),
    ):
        angular, linear, base_rate = _mujoco_momentum(talos, q, v)
        assert angular[1] == pytest.approx(momentum, rel=2e-3)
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
    assert flywheel.waist.max_moment == pytest.approx(0.75 * 78.0)
    standing = q[talos.model.joints[_joint_of(talos.model, waist[0])].idx_q]
    assert flywheel.waist.angle_range == pytest.approx((-0.2618 - standing, 0.7854 - standing), abs=1e-3)

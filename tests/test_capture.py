"""The shove a LIPM with a flywheel can recover without a step (capture.py): the linear program's recovery
against the model's ODE integrated, the pendulum without a flywheel against its closed form, the flywheel of
Talos against MuJoCo's angular momentum."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from upright.capture import (
    CaptureError,
    Flywheel,
    _joint_of,
    hip_pitch_joints,
    least_trunk_excursion,
    robot_flywheel,
    trunk_turn,
)
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.sim.scene import FloorScene
from upright.sim.simulator import Simulator

MODEL = Flywheel(mass=90.0, height=0.88, inertia=7.5, cop_range=(-0.10, 0.09), max_moment=240.0)


def test_without_a_flywheel_a_dcm_is_recovered_exactly_up_to_the_cop_edge() -> None:
    """The capture point's closed form: with no moment the DCM can be held iff it lies in the CoP range."""
    still = Flywheel(90.0, 0.88, 7.5, (-0.10, 0.09), max_moment=0.0)
    assert least_trunk_excursion(still, 0.089, 0.0).feasible
    assert not least_trunk_excursion(still, 0.091, 0.0).feasible
    assert not least_trunk_excursion(still, -0.101, 0.0).feasible


def test_the_recovery_satisfies_the_model_s_ode() -> None:
    """The program's DCM, angular momentum and trunk angle at each step against ``xi' = omega (xi - p -
    tau / (m g))``, ``L' = tau``, ``theta' = L / J`` integrated with its piecewise-constant inputs; it ends at
    rest, upright, the DCM inside, and the peak it reports is the trajectory's."""
    rec = least_trunk_excursion(MODEL, 0.11, 3.0, dt=0.01)
    assert rec.feasible and rec.peak_angle > 0.0
    omega, dt = MODEL.omega, 0.01
    state = np.array([rec.dcm[0], rec.angular_momentum[0], rec.angle[0]])
    for k in range(len(rec.cop)):
        p, tau = rec.cop[k], rec.moment[k]
        rhs = lambda t, s: [omega * (s[0] - p - tau / (MODEL.mass * GRAVITY)), tau, s[1] / MODEL.inertia]  # noqa: B023, E731
        state = solve_ivp(rhs, (0.0, dt), state, rtol=1e-11, atol=1e-12).y[:, -1]
        np.testing.assert_allclose(state, [rec.dcm[k + 1], rec.angular_momentum[k + 1], rec.angle[k + 1]], atol=1e-7)
    lo, hi = MODEL.cop_range
    assert lo <= rec.dcm[-1] <= hi
    assert rec.angular_momentum[-1] == pytest.approx(0.0, abs=1e-9) and rec.angle[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all((lo - 1e-9 <= rec.cop) & (rec.cop <= hi + 1e-9))
    assert np.abs(rec.moment).max() <= MODEL.max_moment + 1e-6
    assert np.abs(rec.angle).max() == pytest.approx(rec.peak_angle, abs=1e-9)


def test_a_shove_above_the_com_needs_more_trunk_than_one_through_it_and_harder_ones_more() -> None:
    """The angular momentum a shove above the CoM gives must be given back, which costs the DCM; and the
    least excursion grows with the impulse (a 30 N s shove through Talos's CoM needs a few degrees of trunk,
    0.4 m above it tens)."""
    peaks = {}
    for impulse in (20.0, 30.0):
        for lever in (0.0, 0.4):
            rec = least_trunk_excursion(MODEL, *MODEL.shove(impulse, lever))
            assert rec.feasible
            peaks[impulse, lever] = math.degrees(rec.peak_angle)
    assert peaks[30.0, 0.4] > peaks[30.0, 0.0] + 20.0
    assert peaks[30.0, 0.4] > peaks[20.0, 0.4]
    assert peaks[30.0, 0.0] < 10.0


def test_bad_models_are_refused() -> None:
    with pytest.raises(CaptureError):
        Flywheel(90.0, 0.88, 7.5, (0.09, -0.10), 240.0)
    with pytest.raises(CaptureError):
        least_trunk_excursion(MODEL, 0.1, 0.0, horizon=0.05)


def test_talos_s_flywheel_is_the_angular_momentum_mujoco_measures(talos: RobotModel) -> None:
    """J of `robot_flywheel` (Pinocchio's centroidal momentum of `trunk_turn`) against MuJoCo's angular
    momentum of the whole robot about its CoM (``subtree_angmom`` of the root body) for the same motion; in
    it the trunk turns about Talos's hip pitch joints and the feet do not move."""
    flywheel = robot_flywheel(talos, 0.01)
    q = talos.standing_configuration()
    hips = [talos.model.names[_joint_of(talos.model, i)] for i, _ in hip_pitch_joints(talos, q)]
    assert hips == ["leg_left_3_joint", "leg_right_3_joint"]
    v = trunk_turn(talos, q)
    sim = Simulator(talos, FloorScene())
    sim.reset(q, v)
    mujoco.mj_subtreeVel(sim.model, sim.data)
    root = sim.model.body(sim.base_body).id
    assert sim.data.subtree_angmom[root][1] == pytest.approx(flywheel.inertia, rel=2e-3)
    data = talos.model.createData()
    pin.forwardKinematics(talos.model, data, q, v)
    for sole in talos.spec.soles:
        frame = talos.model.getFrameId(sole.name)
        assert np.linalg.norm(pin.getFrameVelocity(talos.model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector) < 1e-9
    assert flywheel.cop_range == pytest.approx((-0.103, 0.090), abs=1e-3)
    assert flywheel.max_moment == pytest.approx(0.75 * 2 * 160.0)

"""A whole-body recovery played through the nonlinear dynamics (recovery_check.py): the poses are the motions'
coordinates, the ground wrench balances the inverse dynamics, a gentle recovery is the linear model's and a hard
one's poses are out of the legs' reach."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from upright.linear_body import LinearBody, least_base_tilt, linear_body, shove_rate, state_coordinates
from upright.model import RobotModel
from upright.physics import GRAVITY
from upright.recovery_check import _Poses, _wrench_and_torque, check_recovery, pose_at


@pytest.fixture(scope="module")
def body(talos: RobotModel) -> LinearBody:
    return linear_body(talos, 0.01)


def test_a_pose_reads_back_as_its_coordinates_with_the_soles_where_they_stand(
    talos: RobotModel, body: LinearBody
) -> None:
    phi = np.zeros(len(body.motions))
    for name, value in (("com_x", 0.03), ("com_z", -0.02), ("base", -0.25), ("waist", 0.2), ("arms", -0.4)):
        phi[body.index(name)] = value
    q = pose_at(body, talos, phi)
    assert q is not None
    read, _ = state_coordinates(body, talos, q, np.zeros(talos.model.nv))
    np.testing.assert_allclose(read, phi, atol=1e-7)
    q0 = talos.standing_configuration()
    for sole in talos.spec.soles:
        standing, posed = talos.frame_placement(q0, sole.name), talos.frame_placement(q, sole.name)
        assert np.linalg.norm(pin.log6(standing.inverse() * posed).vector) < 1e-8
    legs = {int(j) for sole in talos.spec.soles for j in talos.limb_joints(sole.name)}
    untouched = [i for i, name in enumerate(talos.joint_names) if i not in legs and name not in body.joints]
    assert len(untouched) == 13  # the waist's yaw, each arm's three shoulder joints and three wrist joints
    np.testing.assert_array_equal(q[7:][untouched], q0[7:][untouched])
    phi[body.index("base")] = -1.2  # the trunk 69 deg back over the CoM: past what the legs reach
    assert pose_at(body, talos, phi) is None


def test_the_ground_wrench_balances_the_base_s_inverse_dynamics(talos: RobotModel, body: LinearBody) -> None:
    """The wrench the soles get is the momentum's rate plus the weight, so the free flyer's six rows of the
    inverse dynamics less it vanish for any motion (here with the soles not even still)."""
    poses = _Poses(body, talos)
    rng = np.random.default_rng(3)
    q = pose_at(body, talos, np.r_[0.02, 0.0, 0.1, -0.1, 0.2])
    assert q is not None
    v, a = rng.normal(size=talos.model.nv), 5.0 * rng.normal(size=talos.model.nv)
    cop, normal, tau = _wrench_and_torque(poses, q, v, a)
    assert np.abs(tau[:6]).max() < 1e-6 * np.abs(tau).max()
    still, rest, _ = _wrench_and_torque(poses, q, np.zeros_like(v), np.zeros_like(a))
    assert rest == pytest.approx(talos.mass * GRAVITY)  # at rest: the weight, under the CoM 2 cm ahead
    assert still == pytest.approx(0.02, abs=1e-9)
    assert normal != pytest.approx(rest, rel=1e-3)  # the random motion's own


def test_a_gentle_recovery_is_the_linear_model_s_and_holds(talos: RobotModel, body: LinearBody) -> None:
    rec = least_base_tilt(body, shove_rate(body, talos, -10.0))
    check = check_recovery(body, talos, rec)
    assert check.holds and check.lost_at is None and len(check.t) == 3 * (len(rec.t) - 1)
    step = np.minimum((check.t / (rec.t[1] - rec.t[0])).astype(int), len(rec.t) - 1)
    mg, m = body.mass * GRAVITY, body.mass
    ix = body.index("com_x")
    phi = np.array([rec.phi[k] + rec.rate[k] * (t - rec.t[k]) for t, k in zip(check.t, step, strict=True)])
    acc = rec.acceleration[step]
    linear = (mg * phi[:, ix] - body.height * m * acc[:, ix] - acc @ body.momentum) / mg
    assert np.abs(check.cop - linear).max() < 0.004  # the error of second order in the shove's rates
    assert np.abs(check.cop - linear).max() > 1e-5  # but an error: the nonlinear terms are there
    assert np.abs(check.normal_force - mg).max() < 1.0  # the CoM's height held
    assert check.torque_ratio.max() < 1.0


def test_the_30_n_s_backward_shove_s_recovery_leaves_the_legs_reach(talos: RobotModel, body: LinearBody) -> None:
    """The least-tilt recovery of 30 N s backward on the torso (37.9 deg by the linear model) turns the base
    back at several rad/s; in the nonlinear body its CoP leaves the heels within 0.1 s and a hip passes its
    extension limit before its peak tilt."""
    rec = least_base_tilt(body, shove_rate(body, talos, -30.0))
    assert rec.feasible and math.degrees(rec.peak_angle) < 45.0
    check = check_recovery(body, talos, rec)
    assert not check.holds
    assert check.lost_at is not None and check.lost_at < 0.2 and "leg_" in check.lost_because
    assert check.cop_excursion > 0.1  # metres behind the heel


def test_the_30_n_s_forward_shove_s_recovery_passes_the_legs_singularity(talos: RobotModel, body: LinearBody) -> None:
    """Forward (58.4 deg by the linear model) the legs' solution jumps, the knees straightening, within 0.2 s:
    the check stops there instead of differencing across the jump."""
    rec = least_base_tilt(body, shove_rate(body, talos, 30.0))
    check = check_recovery(body, talos, rec)
    assert check.lost_at is not None and check.lost_at < 0.2 and "singularity" in check.lost_because
    assert len(check.t) and check.t[-1] < check.lost_at

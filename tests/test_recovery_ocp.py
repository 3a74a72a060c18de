"""The whole-body optimal recovery (`upright.recovery_ocp`): Crocoddyl's plan against Pinocchio's dynamics and
against MuJoCo's. The tests that solve need crocoddyl (`make test-ocp` runs them in .venv-ocp); the one that
checks the error without it runs everywhere."""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest

from upright import recovery_ocp
from upright.model import RobotModel


def test_without_crocoddyl_the_recovery_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "crocoddyl", None)  # import raises ImportError
    with pytest.raises(recovery_ocp.OcpUnavailable, match="make ocp-venv"):
        recovery_ocp.require_crocoddyl()


@pytest.fixture(scope="module")
def gentle(talos: RobotModel) -> tuple[recovery_ocp.Shove, recovery_ocp.OptimalRecovery]:
    pytest.importorskip("crocoddyl")
    shove = recovery_ocp.Shove(-15.0)
    x0 = recovery_ocp.shoved_state(talos, shove)
    config = recovery_ocp.OcpConfig(horizon=0.6, iterations=50)
    return shove, recovery_ocp.solve(talos, x0, config, t0=shove.end)


def test_the_plans_sole_wrenches_are_pinocchios_momentum_rate_plus_the_weight(
    talos: RobotModel, gentle: tuple[recovery_ocp.Shove, recovery_ocp.OptimalRecovery]
) -> None:
    """The soles' wrenches the plan reports (which its CoP and normal-force figures read) against Pinocchio's
    centroidal momentum of the plan's own states, differenced between knots: the summed force is the linear
    momentum's rate plus the weight, the summed moment about the CoM (each sole's at its rectangle's centre)
    the angular momentum's rate. A moment taken about the ankle instead of the sole's centre is off by
    5-10 N m here."""
    _, plan = gentle
    model, data = talos.model, talos.model.createData()
    nq, dt = model.nq, plan.config.dt
    for k in (10, 20, 40):
        rates = []
        for x in (plan.xs[k - 1], plan.xs[k + 1]):
            pin.computeCentroidalMomentum(model, data, x[:nq], x[nq:])
            rates.append(np.r_[data.hg.linear, data.hg.angular])
        rate = (rates[1] - rates[0]) / (2.0 * dt)
        q = plan.xs[k][:nq]
        com = talos.com(q)
        force, moment = np.zeros(3), np.zeros(3)
        for wrench, sole in zip(plan.sole_wrenches[k], talos.spec.soles, strict=True):
            centre = talos.frame_placement(q, sole.name) * pin.SE3(np.eye(3), np.array([*sole.centre, 0.0]))
            force += wrench[:3]
            moment += wrench[3:] + np.cross(centre.translation - com, wrench[:3])
        assert np.abs(force - rate[:3] - [0.0, 0.0, talos.mass * 9.81]).max() < 8.0
        assert np.abs(moment - rate[3:]).max() < 1.5
    assert plan.cop_excess < 1e-3 and plan.limit_excess < 1e-2 and plan.rate_excess < 0.1


def test_the_plan_played_in_mujoco_follows_it_and_recovers(
    talos: RobotModel, gentle: tuple[recovery_ocp.Shove, recovery_ocp.OptimalRecovery]
) -> None:
    """MuJoCo, torques only, follows the plan (its armature in the plan, its joint friction compensated) within
    millimetres and the robot stands still again with its feet flat."""
    shove, plan = gentle
    played = recovery_ocp.play(talos, plan, shove, tail=1.5)
    assert played.tracking < 0.003
    assert played.recovered()
    assert played.max_sole_tilt < 0.2
    assert abs(plan.max_pitch) > 0.2  # the shove did turn the base


def test_a_plans_arm_swing_is_its_arm_joints_offsets_from_standing(
    talos: RobotModel, gentle: tuple[recovery_ocp.Shove, recovery_ocp.OptimalRecovery]
) -> None:
    """`upright recover --swing-out`: every other knot (0.02 s) of the plan's 14 arm joints, less the standing
    pose, answering the sign of the backward shove's CAM about y."""
    _, plan = gentle
    swing = recovery_ocp.arm_swing(talos, plan, "a test")
    nq = talos.model.nq
    index = [talos.joint_names.index(j) for j in swing.joints]
    assert len(index) == 14 and all(talos.joint_names[i].startswith("arm_") for i in index)
    standing = talos.standing_configuration()[7:]
    assert swing.dt == pytest.approx(0.02) and swing.cam_sign == -1.0
    assert np.allclose(swing.offsets[3], plan.xs[6, 7:nq][index] - standing[index])

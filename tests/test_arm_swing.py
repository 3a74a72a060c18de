"""The standing robot's arm swing (`upright.control.arm_swing`): the motion's interpolation and return against
finite differences, its file, its trigger on synthetic CAM histories, and what it changes in a reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from upright.control.arm_swing import ArmSwing, ArmSwingConfig, ArmSwingError, ArmSwingMotion
from upright.control.wbc import WbcReference
from upright.model import RobotModel

SHIPPED = "talos-arm-swing-backward"


def _motion() -> ArmSwingMotion:
    rng = np.random.default_rng(3)
    return ArmSwingMotion(("a", "b"), 0.02, rng.uniform(-1.0, 1.0, (11, 2)), -1.0)


def test_the_motion_interpolates_its_rows_and_its_rates_are_the_derivative_of_its_offsets() -> None:
    motion = _motion()
    for k in range(10):
        assert np.allclose(motion.at(k * 0.02)[0], motion.offsets[k])
    h = 1e-6
    for time in np.linspace(0.001, 0.199, 37):  # within the rows and along the return, away from the kinks
        if min(abs(time / 0.02 - round(time / 0.02)) * 0.02, abs(time - 0.2)) < 10 * h:
            continue
        offset, rate = motion.at(time, 0.5)
        numeric = (motion.at(time + h, 0.5)[0] - motion.at(time - h, 0.5)[0]) / (2 * h)
        assert np.allclose(rate, numeric, atol=1e-5)
    for time in np.linspace(0.21, 0.69, 17):
        numeric = (motion.at(time + h, 0.5)[0] - motion.at(time - h, 0.5)[0]) / (2 * h)
        assert np.allclose(motion.at(time, 0.5)[1], numeric, atol=1e-5)


def test_after_its_last_row_the_motion_returns_to_zero_continuously() -> None:
    motion = _motion()
    end = motion.duration
    assert np.allclose(motion.at(end - 1e-9, 0.5)[0], motion.offsets[-1], atol=1e-6)
    assert np.allclose(motion.at(end, 0.5)[0], motion.offsets[-1])
    assert np.allclose(motion.at(end + 0.5 - 1e-9, 0.5)[0], 0.0, atol=1e-6)
    assert np.allclose(motion.at(end + 0.5 - 1e-9, 0.5)[1], 0.0, atol=1e-4)
    assert np.all(motion.at(end + 0.6, 0.5)[0] == 0.0) and np.all(motion.at(-0.01, 0.5)[0] == 0.0)


def test_a_motion_written_reads_back_and_a_plan_gives_the_offsets_of_its_arm_joints(tmp_path: Path) -> None:
    names = ["leg_1", "arm_1", "arm_2"]
    standing = np.array([0.1, 0.2, 0.3])
    positions = standing + np.outer(np.linspace(0.0, 1.0, 21), [5.0, 1.0, -1.0])  # rows 0.01 s apart
    motion = ArmSwingMotion.from_plan(names, ("arm_1", "arm_2"), standing, positions, 0.01, cam=-9.7, source='a "test"')
    assert motion.joints == ("arm_1", "arm_2") and motion.dt == pytest.approx(0.02) and motion.cam_sign == -1.0
    assert np.allclose(motion.offsets, np.outer(np.linspace(0.0, 1.0, 11), [1.0, -1.0]))
    path = tmp_path / "swing.toml"
    path.write_text(motion.to_toml())
    back = ArmSwingMotion.load(str(path))
    assert back.joints == motion.joints and back.source == 'a "test"' and np.allclose(back.offsets, motion.offsets)


def test_the_shipped_swing_fits_talos_and_starts_from_its_standing_arms(talos: RobotModel) -> None:
    motion = ArmSwingMotion.load(SHIPPED)
    assert motion.cam_sign == -1.0 and motion.duration == pytest.approx(1.5)
    swing = ArmSwing(motion, talos.joint_names, ArmSwingConfig(motion=SHIPPED))
    assert all(talos.joint_names[i].startswith("arm_") for i in swing.index) and len(swing.index) == 14
    assert np.abs(motion.offsets[0]).max() < 0.05  # offsets from standing, not positions
    lower, upper = talos.position_lower[swing.index], talos.position_upper[swing.index]
    standing = talos.standing_configuration()[7:][swing.index]
    reached = standing + ArmSwingConfig().scale * motion.offsets
    assert np.all(reached >= lower - 1e-3) and np.all(reached <= upper + 1e-3)


def test_bad_swings_are_refused_in_one_line(tmp_path: Path, talos: RobotModel) -> None:
    with pytest.raises(ArmSwingError, match=f"no arm swing 'nope': shipped are {SHIPPED}"):
        ArmSwingMotion.load("nope")
    with pytest.raises(ArmSwingError, match="cannot read the arm swing"):
        ArmSwingMotion.load(str(tmp_path / "missing.toml"))
    (tmp_path / "bad.toml").write_text("dt = 0.02\n")
    with pytest.raises(ArmSwingError, match="is not a motion file"):
        ArmSwingMotion.load(str(tmp_path / "bad.toml"))
    with pytest.raises(ArmSwingError, match="joints this robot does not have: a, b"):
        ArmSwing(_motion(), talos.joint_names, ArmSwingConfig())
    with pytest.raises(ArmSwingError, match="trigger"):
        ArmSwingConfig(trigger=0.0)


def _amplitudes(cam: np.ndarray, standing: bool = True, dt: float = 0.001) -> np.ndarray:
    swing = ArmSwing(_motion(), ["a", "b"], ArmSwingConfig(trigger=2.0, nominal=10.0, scale=0.8))
    return np.array([swing.update(k * dt, float(c), standing).amplitude for k, c in enumerate(cam)])


def test_a_backward_shove_from_rest_starts_the_swing_graded_by_its_momentum() -> None:
    ramp = np.r_[np.zeros(500), np.linspace(0.0, -12.0, 100), np.full(400, -12.0)]
    amplitude = _amplitudes(ramp)
    start = int(np.argmax(amplitude > 0.0))
    assert ramp[start] < -2.0 and ramp[start - 1] >= -2.0  # at the trigger
    assert amplitude[start] == pytest.approx(0.8 * -ramp[start] / 10.0)
    assert amplitude[start + 300] == pytest.approx(0.8)  # the CAM passed `nominal`: the full scale
    half = np.r_[np.zeros(500), np.linspace(0.0, -5.0, 100), np.full(400, -5.0)]
    assert _amplitudes(half).max() == pytest.approx(0.4)


def test_the_swing_answers_no_forward_shove_nor_the_momentum_the_balance_moves_after_it() -> None:
    forward_then_back = np.r_[np.zeros(500), np.full(300, 6.0), np.linspace(6.0, -4.0, 200), np.full(200, -4.0)]
    assert not _amplitudes(forward_then_back).any()
    assert not _amplitudes(np.r_[np.zeros(500), np.full(300, -6.0)], standing=False).any()
    assert not _amplitudes(np.r_[np.zeros(200), np.full(300, -6.0)]).any()  # not yet still for quiet_time


def test_the_swing_moves_the_arm_joints_reference_and_leaves_the_rest() -> None:
    motion = _motion()
    swing = ArmSwing(motion, ["x", "a", "b"], ArmSwingConfig())
    reference = WbcReference.hold(np.zeros(3), np.eye(3), np.array([1.0, 2.0, 3.0]))
    for k in range(400):
        state = swing.update(k * 0.001, 0.0, True)
    state = swing.update(0.4, -20.0, True)
    state = swing.update(0.45, -20.0, True)
    moved = swing.apply(reference, state)
    offset, rate = motion.at(0.05, swing.config.return_time)
    assert moved.joint_positions[0] == 1.0 and moved.joint_velocities[0] == 0.0
    assert np.allclose(moved.joint_positions[1:], [2.0, 3.0] + 0.8 * offset)
    assert np.allclose(moved.joint_velocities[1:], 0.8 * rate)
    assert np.all(moved.joint_accelerations == 0.0) and moved.com is reference.com

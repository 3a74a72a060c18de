"""Inverse kinematics of initial postures."""

from __future__ import annotations

import numpy as np
import pytest

from upright.model import RobotModel
from upright.posture import PostureError, wall_lean_posture


def test_wall_lean_meets_every_target_within_limits(talos: RobotModel) -> None:
    solution = wall_lean_posture(talos, wall_distance=0.7, hand_height=1.1, hand_spacing=0.6, com_x=0.2)
    assert solution.converged and solution.max_residual < 1e-6
    q = solution.q
    assert np.all(q[7:] >= talos.position_lower) and np.all(q[7:] <= talos.position_upper)
    assert talos.com(q)[0] == pytest.approx(0.2, abs=1e-6)
    for hand, y in zip(talos.spec.hands, (0.3, -0.3), strict=True):
        np.testing.assert_allclose(
            talos.frame_placement(q, hand.name).translation, [0.7 - hand.radius, y, 1.1], atol=1e-6
        )
    q0 = talos.standing_configuration()
    for sole in talos.spec.soles:
        np.testing.assert_allclose(
            talos.frame_placement(q, sole.name).homogeneous, talos.frame_placement(q0, sole.name).homogeneous, atol=1e-6
        )


def test_unreachable_wall_is_refused_with_the_task_that_fails(talos: RobotModel) -> None:
    with pytest.raises(PostureError, match=r"no posture puts the hands on the wall at x = 2.5 m.*misses its target by"):
        wall_lean_posture(talos, wall_distance=2.5, hand_height=1.1, hand_spacing=0.6, com_x=0.1)

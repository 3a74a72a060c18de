"""Inverse kinematics of initial postures."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from upright.model import RobotModel
from upright.posture import (
    PostureError,
    PostureSolution,
    PostureTargets,
    SeatEdge,
    SeatPlane,
    _hard_tasks,
    base_pitch,
    base_pitched,
    chair_sit_posture,
    wall_lean_posture,
)


def _check_lean(
    talos: RobotModel, wall: float, height: float, com_x: float, max_base_tilt: float | None = None
) -> PostureSolution:
    """The wall lean at these targets converges within the joint limits, with the CoM, both hands (0.6 m apart)
    and both soles (where they stand) on their targets."""
    solution = wall_lean_posture(
        talos, wall_distance=wall, hand_height=height, hand_spacing=0.6, com_x=com_x, max_base_tilt=max_base_tilt
    )
    assert solution.converged and solution.max_residual < 1e-6
    q = solution.q
    assert np.all(q[7:] >= talos.position_lower) and np.all(q[7:] <= talos.position_upper)
    assert talos.com(q)[0] == pytest.approx(com_x, abs=1e-6)
    for hand, y in zip(talos.spec.hands, (0.3, -0.3), strict=True):
        np.testing.assert_allclose(
            talos.frame_placement(q, hand.name).translation, [wall - hand.radius, y, height], atol=1e-6
        )
    q0 = talos.standing_configuration()
    for sole in talos.spec.soles:
        np.testing.assert_allclose(
            talos.frame_placement(q, sole.name).homogeneous, talos.frame_placement(q0, sole.name).homogeneous, atol=1e-6
        )
    return solution


def test_wall_lean_meets_every_target_within_limits(talos: RobotModel) -> None:
    _check_lean(talos, wall=0.7, height=1.1, com_x=0.2)


def test_a_lean_near_the_straight_arm_is_found(talos: RobotModel) -> None:
    """Far from the wall with the trunk joint at its limit, the exact steps of the main loop grow near the arms'
    straight singularity and cycle 3.4 mm short of the hands' targets; the Levenberg-Marquardt refinement
    reaches them."""
    _check_lean(talos, wall=0.935, height=1.25, com_x=0.17)


def test_a_lean_at_the_arms_reach_is_solved_again_with_the_base_pitched_as_asked(talos: RobotModel) -> None:
    """From the wall at 1.05 m with the CoM 0.12 m ahead the posture found pitches the base 43.8 degrees forward,
    1.2 from the fall criterion; with ``max_base_tilt`` 35 degrees the same targets are met with the base tilted
    exactly that from the vertical, forward (its yaw about the vertical is left to the posture), and a lean whose
    posture pitches less (the wall scenario's default, 10.9 degrees) keeps the posture found, to the bit."""
    cap = math.radians(35.0)
    found = _check_lean(talos, wall=1.05, height=1.25, com_x=0.12)
    assert math.degrees(base_pitch(talos, found.q)) == pytest.approx(43.8, abs=0.05)
    pitched = _check_lean(talos, wall=1.05, height=1.25, com_x=0.12, max_base_tilt=cap)
    rotation = talos.frame_placement(pitched.q, talos.base_link).rotation
    np.testing.assert_allclose(rotation.T @ [0.0, 0.0, 1.0], base_pitched(cap), atol=1e-6)
    assert rotation[2, 2] == pytest.approx(math.cos(cap), abs=1e-6)
    assert base_pitch(talos, pitched.q) == pytest.approx(cap, abs=1e-3)  # forward, a yaw of 0.3 degrees aside
    default = _check_lean(talos, wall=0.975, height=1.25, com_x=0.23)
    assert math.degrees(base_pitch(talos, default.q)) == pytest.approx(10.9, abs=0.05)
    unchanged = _check_lean(talos, wall=0.975, height=1.25, com_x=0.23, max_base_tilt=cap)
    np.testing.assert_array_equal(unchanged.q, default.q)


def test_unreachable_wall_is_refused_with_the_task_that_fails(talos: RobotModel) -> None:
    with pytest.raises(PostureError, match=r"no posture puts the hands on the wall at x = 2.5 m.*misses its target by"):
        wall_lean_posture(talos, wall_distance=2.5, hand_height=1.1, hand_spacing=0.6, com_x=0.1)


def _sitting_q(robot: RobotModel, solution: PostureSolution, com_x: float) -> np.ndarray:
    """The configuration of a sitting posture that converged within the joint limits, with the CoM at
    ``com_x`` and the soles where they stand."""
    assert solution.converged
    q = solution.q
    assert np.all(q[7:] >= robot.position_lower) and np.all(q[7:] <= robot.position_upper)
    assert robot.com(q)[0] == pytest.approx(com_x, abs=1e-6)
    q0 = robot.standing_configuration()
    for sole in robot.spec.soles:
        np.testing.assert_allclose(
            robot.frame_placement(q, sole.name).homogeneous, robot.frame_placement(q0, sole.name).homogeneous, atol=1e-6
        )
    return q


def test_chair_sit_puts_the_thighs_flat_on_the_seat_and_the_forearms_vertical(talos_sitting: RobotModel) -> None:
    hands = (np.array([-0.2, 0.36, 0.62]), np.array([-0.2, -0.36, 0.62]))
    solution = chair_sit_posture(talos_sitting, seat_height=0.34, com_x=-0.18, hand_positions=hands)
    q = _sitting_q(talos_sitting, solution, -0.18)
    for seat in talos_sitting.spec.seat:
        placement = talos_sitting.frame_placement(q, seat.name)
        assert placement.translation[2] == pytest.approx(0.34, abs=1e-6)
        np.testing.assert_allclose(placement.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-6)  # normal up
        assert placement.rotation[0, 0] > 0.9  # along the thigh, toward the knee: forward
    for hand, target in zip(talos_sitting.spec.hands, hands, strict=True):
        placement = talos_sitting.frame_placement(q, hand.name)
        np.testing.assert_allclose(placement.translation, target, atol=1e-6)
        wrist = talos_sitting.frame_placement(q, hand.parent_link).translation
        np.testing.assert_allclose(wrist[:2], target[:2], atol=1e-6)  # the forearm vertical: its wrist above it
        assert wrist[2] > target[2]


def test_a_seat_too_high_for_flat_thighs_is_refused(talos_sitting: RobotModel) -> None:
    # With the shins vertical the thighs lie flat at about 0.38 m; higher, the feet would leave the floor.
    with pytest.raises(PostureError, match=r"no sitting posture on a seat 0.6 m high.*misses its target by"):
        chair_sit_posture(talos_sitting, seat_height=0.6, com_x=-0.18)


def test_a_tilted_seat_holds_the_thighs_on_its_plane(talos_sitting: RobotModel) -> None:
    """A seat tilted 20 degrees forward, 0.38 m high at its front edge x = -0.15 m: each thigh's frame lies on
    the seat's plane with its normal along the plane's."""
    tilt, height, front = np.radians(20.0), 0.38, -0.15
    plane = SeatPlane.tilted(height, tilt, front)
    np.testing.assert_allclose(plane.normal, [np.sin(tilt), 0.0, np.cos(tilt)])
    np.testing.assert_allclose(plane.tangents() @ plane.normal, 0.0, atol=1e-12)
    assert plane.normal @ np.array([front, 0.3, height]) == pytest.approx(plane.offset)  # the front edge
    solution = chair_sit_posture(talos_sitting, seat_height=height, seat_tilt=tilt, seat_front=front, com_x=-0.18)
    assert solution.converged
    for seat in talos_sitting.spec.seat:
        placement = talos_sitting.frame_placement(solution.q, seat.name)
        assert plane.normal @ placement.translation == pytest.approx(plane.offset, abs=1e-6)
        np.testing.assert_allclose(placement.rotation[:, 2], plane.normal, atol=1e-6)


def _error_derivative_and_rows(
    robot: RobotModel, q: np.ndarray, targets: PostureTargets, dv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(d error / d step along ``dv`` by central differences along pin.integrate, -J dv) of every hard task."""
    frame_ids = {name: robot.model.getFrameId(name) for name in targets.perched}
    data, h = robot.model.createData(), 1e-6
    errors = [
        np.concatenate(_hard_tasks(robot.model, data, pin.integrate(robot.model, q, s * h * dv), targets, frame_ids)[1])
        for s in (1.0, -1.0)
    ]
    return (errors[0] - errors[1]) / (2 * h), -np.vstack(_hard_tasks(robot.model, data, q, targets, frame_ids)[0]) @ dv


def test_the_perched_thigh_s_rows_are_the_derivatives_of_its_errors(talos_sitting: RobotModel) -> None:
    """The rows of a thigh perched on a seat edge against central finite differences of their errors (target
    - value, so d error = -J dv): its point on the edge line (2D) at any posture; its y axis along the edge (2D)
    where it is along it (away from it the rows are the Gauss-Newton surrogate of every alignment task)."""
    robot, rng = talos_sitting, np.random.default_rng(3)
    edge = SeatEdge(x=-0.15, height=0.42, at=-0.075)
    targets = PostureTargets(soles={}, perched={"left_thigh": edge})
    q = pin.integrate(robot.model, robot.sitting_configuration(), 0.3 * rng.standard_normal(robot.nv))
    hands = (np.array([-0.2, 0.36, 0.62]), np.array([-0.2, -0.36, 0.62]))
    solved = chair_sit_posture(
        robot, seat_height=0.42, seat_front=-0.15, com_x=-0.2, hand_positions=hands, perch_at=edge.at
    )
    for _ in range(5):
        dv = rng.standard_normal(robot.nv)
        numeric, rows = _error_derivative_and_rows(robot, q, targets, dv)
        assert np.abs(rows[:2]).max() > 0.1
        np.testing.assert_allclose(numeric[:2], rows[:2], atol=1e-6)
        numeric, rows = _error_derivative_and_rows(robot, solved.q, targets, dv)
        np.testing.assert_allclose(numeric, rows, atol=1e-6)


def test_a_seat_too_high_for_flat_thighs_is_sat_on_at_its_front_edge(talos_sitting: RobotModel) -> None:
    """On a 0.42 m seat (flat thighs leave the feet 30 mm above the floor) each thigh's surface touches the
    seat's front edge line at the point asked, its y axis along the edge, sloping down toward the knee, the
    feet where they stand and the CoM where asked."""
    robot, height, front, at = talos_sitting, 0.42, -0.15, -0.075
    hands = (np.array([-0.2, 0.36, 0.62]), np.array([-0.2, -0.36, 0.62]))
    with pytest.raises(PostureError, match=r"no sitting posture on a seat 0.42 m high with .*left_foot misses"):
        chair_sit_posture(robot, seat_height=height, seat_front=front, com_x=-0.2, hand_positions=hands)
    solution = chair_sit_posture(
        robot, seat_height=height, seat_front=front, com_x=-0.2, hand_positions=hands, perch_at=at
    )
    q = _sitting_q(robot, solution, -0.2)
    for seat in robot.spec.seat:
        placement = robot.frame_placement(q, seat.name)
        point = placement * np.array([at, 0.0, 0.0])
        np.testing.assert_allclose(point[[0, 2]], [front, height], atol=1e-6)
        np.testing.assert_allclose(placement.rotation[:, 1], [0.0, 1.0, 0.0], atol=1e-6)
        assert 10.0 < np.degrees(np.arcsin(-placement.rotation[2, 0])) < 45.0  # down toward the knee


def test_a_start_with_a_body_in_the_wall_is_refused_naming_it() -> None:
    """G1 leaning far with the wall near: the posture that reaches the targets has its pelvis in the wall. (With
    boxes on its shanks the lean from 0.22 m on the 0.50 m wall was refused with the knees in it: the boxes'
    corners, not the shanks' meshes.)"""
    from upright.scenarios import load_scenario
    from upright.scenarios.build import build
    from upright.scenarios.config import InfeasibleStart

    with pytest.raises(InfeasibleStart, match=r"in the posture that reaches these targets pelvis touch the wall"):
        build(load_scenario("g1-wall", ["initial.com_x=0.22", "scene.wall_distance=0.40"]))


def test_a_start_tilted_beyond_the_fall_criterion_is_refused() -> None:
    from upright.scenarios import load_scenario
    from upright.scenarios.build import build
    from upright.scenarios.config import InfeasibleStart

    with pytest.raises(InfeasibleStart, match=r"base tilted 4[6-9] degrees \(a run counts more than 45 as a fall\)"):
        build(load_scenario("g1-wall", ["initial.com_x=0.06", "scene.wall_distance=0.70"]))

"""The chair scenarios' set-up: Talos sits on its thighs (G1 on its pelvis) with its hands on the armrests, and
seat-off happens at the switch. (The full stand-up from the chair is in tests/test_standup.py.)"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from upright.scenarios import ScenarioError, load_scenario
from upright.scenarios.build import ARMREST_END, EDGE_CONTACT_LENGTH, MIN_SEAT_OVERLAP, build
from upright.scenarios.config import InfeasibleStart
from upright.scenarios.run import run_scenario

ENV_GEOMS = {"floor", "seat", "armrest_left", "armrest_right"}


@pytest.fixture(scope="module")
def chair():
    return build(load_scenario("chair"))


def test_at_rest_only_the_feet_thighs_and_hands_touch_the_chair_and_floor(chair) -> None:
    """In MuJoCo, at the solved posture, every robot-environment contact is a sole on the floor, a thigh's seat
    surface on the seat or a hand on its armrest, nothing penetrates more than 1 mm, and the soles and seat
    surfaces touch."""
    sim = chair.sim
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    allowed = {
        ("floor", "left_foot"),
        ("floor", "right_foot"),
        ("seat", "left_thigh"),
        ("seat", "right_thigh"),
        ("armrest_left", "left_hand"),
        ("armrest_right", "right_hand"),
    }
    pairs = set()
    for i in range(d.ncon):
        c = d.contact[i]
        names = tuple(sorted((m.geom(c.geom1).name, m.geom(c.geom2).name), key=lambda n: n not in ENV_GEOMS))
        pairs.add(names)
        assert c.dist > -1e-3, names
    assert pairs <= allowed
    # Each sole and seat surface touches its support, within 0.1 mm (MuJoCo lists a contact only once the
    # distance is not positive, which an exact touch leaves to rounding).
    for env, body in (("seat", "left_thigh"), ("seat", "right_thigh"), ("floor", "left_foot"), ("floor", "right_foot")):
        g1, g2 = m.geom(env).id, m.geom(body).id
        distance = mujoco.mj_geomDistance(m, d, g1, g2, 0.01, None)
        assert -1e-3 < distance < 1e-4, (env, body, distance)


def test_the_seat_carries_weight_at_rest_and_is_released_at_the_switch(tmp_path) -> None:
    result = run_scenario(load_scenario("chair", ["run.duration=0.8"]), tmp_path, video=False, plots=False)
    ev = result.metrics.events
    assert ev.switch is not None and ev.seat_off == ev.switch
    log = result.log
    seat_n = log["contact_wrench_left_thigh"][:, 2] + log["contact_wrench_right_thigh"][:, 2]
    assert seat_n[0] > 200.0  # the planned seat force at rest: the thighs carry a share of the weight
    t = log["t"]
    after = t > ev.switch + 0.1 + 1e-3  # the 0.1 s release ramp is over
    assert after.any() and np.all(seat_n[after] == 0.0)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "initial.hand_x_from_com=false initial.hand_x=0.0",
            r"initial.hand_x = 0 m is not over the armrests \(x from -0.51 to -0.11 m\)",
        ),
        ("scene.seat_front=-0.28", r"the thigh 'left_thigh' reaches x from .* less than half of it on the seat"),
        # CoM 0.30 m behind the feet on a 0.36 m seat: flat thighs leave a foot above the floor, and perched on
        # the seat's front edge no posture with the hands from 1.55 times the CoM's x on reaches the targets within
        # the joint limits; the refusal gives the first reason of each way of sitting and where the perched hands
        # were tried.
        (
            "initial.com_x=-0.30 scene.seat_height=0.36",
            r"no sitting posture on a seat 0.36 m high .* misses its target by .*; with the thighs perched on the "
            r"seat's front edge: no sitting posture .* misses its target by .* \(the hands perched at "
            r"x = -0.4\d, [^)]*\)\)$",
        ),
        # the paper's flat sitting only: a seat too high for it is refused, nothing perched
        (
            "scene.seat_height=0.42 initial.perch=false",
            r"no sitting posture on a seat 0.42 m high with .* misses its target by [\d.]+ mm \(the hands were also "
            r"tried at [^;]* along the armrests\)$",
        ),
    ],
)
def test_hands_or_thighs_off_the_chair_or_out_of_reach_are_refused(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        build(load_scenario("chair", override.split()))


def test_a_start_3_cm_nearer_the_feet_is_found_with_the_hands_where_asked() -> None:
    """CoM 3 cm nearer the feet than the default, the hands at initial.hand_x and no search along the armrests:
    the forearms vertical put the shoulders and wrists near their limits, where the inverse kinematics' exact
    steps cycle short of the targets; its Levenberg-Marquardt refinement finds the posture, and it is held."""
    overrides = ["initial.com_x=-0.17", "initial.hand_x_from_com=false", "initial.hand_x=-0.2"]
    overrides.append("initial.hand_x_search=0")
    built = build(load_scenario("chair", overrides))
    assert built.notes == ()
    hands = [built.robot.frame_placement(built.q0, h.name).translation for h in built.robot.spec.hands]
    np.testing.assert_allclose([p[0] for p in hands], -0.2, atol=1e-4)
    np.testing.assert_allclose(built.robot.com(built.q0)[0], -0.17, atol=1e-4)


def test_a_hand_placement_that_cannot_hold_moves_along_the_armrests(monkeypatch) -> None:
    """When no posture holds the hands at initial.hand_x, the nearest placement along the armrests that does is
    taken and the run says so; without the search the start is refused with the first refusal."""
    import upright.scenarios.build as build_module

    original = build_module._posture

    def refuse_at_default(robot, s, scene, hand_x, perch_at=None):
        if abs(hand_x - (s.initial.com_x + s.initial.hand_x)) < 1e-9:  # beside the hips, the scenario's
            raise InfeasibleStart("chair: refused here on purpose")
        return original(robot, s, scene, hand_x, perch_at)

    monkeypatch.setattr(build_module, "_posture", refuse_at_default)
    built = build(load_scenario("chair", ["run.duration=0.05"]))
    assert len(built.notes) == 1 and built.notes[0].startswith("hands at x = -0.23 m on the armrests")
    assert "refused here on purpose" in built.notes[0]
    hands = [built.robot.frame_placement(built.q0, h.name).translation for h in built.robot.spec.hands]
    np.testing.assert_allclose([p[0] for p in hands], -0.23, atol=1e-4)
    with pytest.raises(InfeasibleStart, match="refused here on purpose"):
        build(load_scenario("chair", ["initial.hand_x_search=0", "initial.perch=false"]))  # (perched, elsewhere)
    monkeypatch.undo()
    assert build(load_scenario("chair", ["run.duration=0.05"])).notes == ()  # the default needs no search


def test_with_hand_x_from_com_the_hands_go_beside_the_hips_wherever_the_com_starts() -> None:
    """The chair's hands at ``initial.hand_x`` from the CoM: 6 cm nearer the feet than the default, both hands
    6 cm nearer too; at -0.10 m, beyond the armrests' front end (-0.11 m), they stop 2 cm short of it and the
    run says so. (With the hands left at -0.20 m Talos falls backward from -0.14 m; with them beside the hips
    it stands up: README, Sweeps.)"""
    for com_x, hand_x, note in ((-0.14, -0.14, False), (-0.10, -0.13, True)):
        built = build(load_scenario("chair", [f"initial.com_x={com_x}", "initial.hand_x_search=0"]))
        hands = [built.robot.frame_placement(built.q0, h.name).translation for h in built.robot.spec.hands]
        np.testing.assert_allclose([p[0] for p in hands], hand_x, atol=1e-4)
        np.testing.assert_allclose(built.robot.com(built.q0)[0], com_x, atol=1e-4)
        assert (len(built.notes) == 1 and "at the armrests' end" in built.notes[0]) == note, built.notes


def test_a_thigh_beyond_the_seat_s_front_edge_rests_on_the_seat_behind_it() -> None:
    """Seat front 5 cm nearer the feet than the thighs reach: each thigh's contact rectangle (the WBC's CoP
    range for it) is cut where it crosses the edge, so the part it keeps lies on the seat, up to the edge; the
    spec's rectangle is left as it is."""
    built = build(load_scenario("chair", ["scene.seat_front=-0.2", "initial.hand_x_search=0"]))
    robot, front = built.robot, built.sim.scene.seat_front
    for spec in robot.spec.seat:
        cut = built.controller.wbc.contacts[spec.name].sole
        assert cut.x_range != spec.x_range and cut.y_range == spec.y_range
        placement = robot.frame_placement(built.q0, spec.name)
        kept = [(placement * np.array([x, y, 0.0]))[0] for x, y in cut.corners]
        whole = [(placement * np.array([x, y, 0.0]))[0] for x, y in spec.corners]
        assert max(kept) == pytest.approx(front, abs=1e-9) and front < max(whole)
        assert (cut.x_range[1] - cut.x_range[0]) / (spec.x_range[1] - spec.x_range[0]) > MIN_SEAT_OVERLAP


@pytest.mark.parametrize("hand_x", [0.0, -0.04])
def test_g1_sits_on_its_pelvis_symmetric_and_clear(hand_x: float) -> None:
    """G1's chair start: the pelvis's seat surface flat on the seat and the posture mirror-symmetric (from the
    standing arms, without the spec's sitting pose, the sitting inverse kinematics finds a twisted one with the
    hands 4 cm behind the CoM, waist yaw -0.30 rad and the base 7 mm off the mid-plane, and the more loaded
    hand reaches the elbow singularity and slides off its armrest), and at rest nothing but the soles, the
    pelvis and the hands touches the chair or the floor, none deeper than 1 mm."""
    built = build(load_scenario("g1-chair", ["run.duration=0.05", f"initial.hand_x={hand_x}"]))
    robot, q = built.robot, built.q0
    seat = robot.frame_placement(q, "pelvis_seat")
    assert seat.translation[2] == pytest.approx(built.sim.scene.seat_height, abs=1e-5)
    assert seat.rotation[2, 2] > np.cos(1e-3)
    assert abs(q[robot.joint_index("waist_yaw_joint") + 7]) < 1e-3
    assert abs(q[robot.joint_index("waist_roll_joint") + 7]) < 1e-3
    assert abs(q[1]) < 1e-3  # the base on the mid-plane
    hands = [robot.frame_placement(q, h.name).translation for h in robot.spec.hands]
    np.testing.assert_allclose(hands[0] * [1, -1, 1], hands[1], atol=1e-3)
    sim = built.sim
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    allowed = {"left_foot", "right_foot", "pelvis_seat", "col_pelvis_contour_link_0", "left_hand", "right_hand"}
    for i in range(d.ncon):
        c = d.contact[i]
        names = {m.geom(c.geom1).name, m.geom(c.geom2).name}
        assert names & ENV_GEOMS and names - ENV_GEOMS <= allowed, names
        assert c.dist > -1e-3, names


@pytest.fixture(scope="module")
def perched():
    """Talos on a 0.42 m seat, 8 cm above the highest its feet reach the floor from with the thighs flat."""
    return build(load_scenario("chair", ["scene.seat_height=0.42"]))


def test_on_a_seat_too_high_for_flat_thighs_they_rest_on_its_front_edge(perched) -> None:
    """The run says why the thighs perch; each thigh's contact rectangle (the WBC's CoP range) is the line across
    it on the seat's front edge; and in MuJoCo, held by the WBC's torques for 0.09 s (before the push), each
    thigh touches the seat at that edge only, pushed along its contact frame's normal (not the seat's), with the
    force the wrench QP planned for it (within 10 %, in the sagittal plane)."""
    built = perched
    robot, sim, controller, chair = built.robot, built.sim, built.controller, built.sim.scene
    assert built.notes and built.notes[0].startswith("left_thigh and right_thigh perched on the seat's front edge")
    for spec in robot.spec.seat:
        cut = controller.wbc.contacts[spec.name].sole
        assert cut.x_range[1] - cut.x_range[0] == pytest.approx(EDGE_CONTACT_LENGTH) and cut.y_range == spec.y_range
        placement = robot.frame_placement(built.q0, spec.name)
        centre = placement * np.array([0.5 * (cut.x_range[0] + cut.x_range[1]), 0.0, 0.0])
        np.testing.assert_allclose(centre[[0, 2]], [chair.seat_front, chair.seat_height], atol=1e-4)
    for _ in range(int(round(0.09 / sim.control_dt))):
        measured = sim.measure()
        result = controller.command(robot.update(measured.q, measured.v), measured.t)
        sim.step(result.tau)
    m, d = sim.model, sim.data
    q = sim.state.q
    touching = {}
    for i in range(d.ncon):
        c = d.contact[i]
        one, two = m.geom(c.geom1).name, m.geom(c.geom2).name
        if "thigh" in one + two:
            assert {one, two} & {"seat"}, (one, two)  # a thigh touches nothing but the seat
            # MuJoCo's normal points from geom1 to geom2: into the thigh when the seat is geom1
            touching.setdefault(two if one == "seat" else one, []).append(
                (c.pos, c.frame[:3] * (1 if one == "seat" else -1))
            )
    assert set(touching) == {spec.name for spec in robot.spec.seat}
    for spec in robot.spec.seat:
        normal = robot.frame_placement(q, spec.name).rotation[:, 2]
        assert np.degrees(np.arccos(normal[2])) > 10.0  # the thigh slopes: its normal is not the seat's
        for pos, push in touching[spec.name]:
            np.testing.assert_allclose(pos[[0, 2]], [chair.seat_front, chair.seat_height], atol=2e-3)
            assert push @ normal > np.cos(np.radians(1.0))
        body = sim.body_of_contact(spec.name)
        delivered = next(c.force for c in sim.contacts() if c.body == body)
        planned = result.qp.wrenches[spec.name][:3]
        # in the sagittal plane; across it the feet and thighs share an internal squeeze that no wrench fixes
        sagittal = [0, 2]
        assert np.linalg.norm((delivered - planned)[sagittal]) < 0.1 * np.linalg.norm(planned), (delivered, planned)


def test_perched_the_hands_go_behind_the_com(perched) -> None:
    """Perched, the hands go to ``initial.perch_hand_ratio`` times the CoM's x (the chair's 1.55: 11 cm behind
    the CoM at -0.20 m, on the armrests), sitting flat ``initial.hand_x`` from the CoM (the default start: beside
    the hips); with the ratio 1 the perched hands go beside the CoM too, and ahead of the armrests' front end
    they stop 2 cm short of it and the run names the key."""

    def hands_x(built) -> list[float]:
        return [built.robot.frame_placement(built.q0, h.name).translation[0] for h in built.robot.spec.hands]

    i = perched.scenario.initial
    assert i.perch_hand_ratio == 1.55 and i.hand_x == 0.0
    np.testing.assert_allclose(hands_x(perched), 1.55 * i.com_x, atol=1e-4)
    assert len(perched.notes) == 1  # the perch; the hands went where asked
    flat = build(load_scenario("chair", ["run.duration=0.05"]))
    assert flat.notes == () and flat.scenario.initial.com_x == i.com_x
    np.testing.assert_allclose(hands_x(flat), i.com_x, atol=1e-4)
    beside = build(load_scenario("chair", ["scene.seat_height=0.42", "initial.perch_hand_ratio=1"]))
    assert len(beside.notes) == 1 and beside.notes[0].startswith("left_thigh and right_thigh perched")
    np.testing.assert_allclose(hands_x(beside), i.com_x, atol=1e-4)
    ahead = build(load_scenario("chair", ["scene.seat_height=0.42", "initial.perch_hand_ratio=0.25"]))
    assert "initial.perch_hand_ratio * initial.com_x = -0.05 m is beyond it" in ahead.notes[1]
    np.testing.assert_allclose(hands_x(ahead), ahead.sim.scene.armrest_front - ARMREST_END, atol=1e-4)


def test_from_the_seat_s_front_edge_talos_stands_up(tmp_path) -> None:
    """The perched start of the 0.42 m seat pushes, leaves the seat and the armrests at the switch and stands
    up with the feet flat (the thighs' line contact carries it until seat-off, as the flat thighs do). 2.5 s:
    settled at 1.0 s, it then stands up from (18)'s lowest final height to its upper clip in 1 s."""
    scenario = load_scenario("chair", ["scene.seat_height=0.42", "run.duration=2.5"])
    result = run_scenario(scenario, tmp_path, video=False, plots=False)
    m = result.metrics
    assert m.success and not m.fall, m.failure_reason
    assert m.events.switch is not None and m.events.seat_off == m.events.switch
    assert m.max_foot_tilt_deg < 3.0
    np.testing.assert_allclose(m.final_com[:2], 0.0, atol=0.02)

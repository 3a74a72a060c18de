"""Closed loop: Talos stands up from a wall lean in MuJoCo, and the detectors tell success from failure."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from upright.metrics import tilt_degrees
from upright.robots import get_robot_spec
from upright.scenarios import load_scenario, scenario_names
from upright.scenarios.build import build
from upright.scenarios.run import run_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", params=scenario_names())
def nominal(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp(request.param)
    scenario = load_scenario(request.param)
    return run_scenario(scenario, out, video=False, plots=True), out, scenario


def test_every_scenario_stands_up(nominal) -> None:
    """Each shipped scenario succeeds with its metrics inside the bounds the README states."""
    result, out, scenario = nominal
    m = result.metrics
    # A lean, not a stance: the CoM starts at least 5 cm beyond the feet's edge (x_cor), whatever the robot.
    assert abs(scenario.initial.com_x) >= get_robot_spec(scenario.robot.name).soles[0].x_cor + 0.05
    assert m.success and not m.fall, m.failure_reason
    ev = m.events
    assert ev.push_start is not None and ev.switch is not None and ev.settled is not None
    # Events in the paper's order: push, hands detach, switch, settled. On the wall the arms reach the elbow
    # threshold during the push and the hands let go before the switch (IV-B1); elsewhere they let go with it.
    assert ev.push_start < ev.switch < ev.settled <= 3.1
    cause = "singularity" if scenario.name in ("wall", "g1-wall", "g1-wall-50n", "icub-wall") else "switch"
    assert ev.detach_cause == {"left_hand": cause, "right_hand": cause}
    for detach in (ev.hand_detach_left, ev.hand_detach_right):
        assert detach is not None and ev.push_start < detach <= ev.switch
        # The singularity's release is decided before (17) in a tick, so it may share the switch's tick
        # (g1-wall-50n: both at 0.253 s); a release by the switch comes with it.
        if cause == "switch":
            assert detach == ev.switch
    # The QP's rows (22) hold the torques of the contact chains within 75 % of the limits: the final clip never
    # acts on them in a nominal run (it may on a free joint: `wbc.free_joint_torque_rows = false`).
    assert result.log["chain_clipped"].max() < 1e-6
    if scenario.wbc.free_joint_torque_rows:
        assert result.log["tau_clipped"].max() < 1e-6
    assert m.max_foot_tilt_deg < 3.0  # the feet stay flat: no rocking onto the toes
    assert m.qp_failures == 0
    assert m.max_com_vel_x > 0.2  # an agile push, not a slow creep
    np.testing.assert_allclose(m.final_com[:2], 0.0, atol=0.02)
    log = result.log
    # The push drives the CoM toward the feet (back from the wall, forward out of the chair): the simulated CoM
    # accelerates that way, and at the switch it moves that way, past where it started. (Asserted on the
    # physics: while the arms sit at their 75 % torque bound the QP's planned CoM wrench differs from what the
    # contacts deliver, see the README.)
    toward = -np.sign(scenario.initial.com_x)
    push = (log["phase"] == 1) & (log["t"] > 0.15)
    acc = toward * np.gradient(log["com_velocity"][:, 0], log["t"])
    assert np.convolve(acc[push], np.ones(20) / 20, mode="valid").max() > 1.0
    assert m.max_com_acc_x_measured > 1.0
    k_switch = int(np.argmax(log["phase"] == 2))
    assert toward * log["com_velocity"][k_switch, 0] > 0.2
    assert toward * (log["com"][k_switch, 0] - log["com"][0, 0]) > 0.02
    # (17) held at the switch tick and not before.
    k = int(np.argmax(log["phase"] == 2))
    xi, cut = log["dcm_estimate"][:, 0], log["dcm_cutoff_x"]
    assert (cut[k] - xi[k]) * cut[k] > 0.0
    assert np.all((cut[:k] - xi[:k]) * cut[:k] <= 0.0)
    # The plots named after the paper's figures they reproduce (the scenario's [figures]).
    names = {
        # the wall's standing balance from the switch on (strategy.cmp_limit = "rising") acts in its rise, for 11
        # ticks 0.03 s after the switch, the trunk pitching back as planned; the chair's (the same) no longer,
        # since its waist keeps nearer its plan ((9) weighted 0.001 while (20) does not act)
        "wall": ("fig6_com_wrench.png", "fig7_tracking.png", "fig8_cam.png", "fig9_waist_arm.png", "balance.png"),
        "chair": ("fig11a_com_wrench.png", "fig11b_tracking.png", "cam.png", "waist_arm.png"),
        "wall-50n": ("fig13_com_wrench.png", "fig14_tracking.png", "fig15a_cam.png", "fig15b_waist_arm.png"),
        "g1-chair": ("fig11a_com_wrench.png", "fig11b_tracking.png", "cam.png", "waist_arm.png", "balance.png"),
        "g1-wall": ("fig6_com_wrench.png", "fig7_tracking.png", "fig8_cam.png", "fig9_waist_arm.png"),
        "g1-wall-50n": ("fig13_com_wrench.png", "fig14_tracking.png", "fig15a_cam.png", "fig15b_waist_arm.png"),
        "icub-wall": ("fig6_com_wrench.png", "fig7_tracking.png", "fig8_cam.png", "fig9_waist_arm.png"),
    }[scenario.name]
    for name in names:  # each figure has its data drawn: its blue and its red lines (a command and its outcome)
        image = (plt.imread(out / name)[..., :3] * 255).astype(int)
        for rgb in ((31, 119, 180), (214, 39, 40)):  # matplotlib's tab:blue and tab:red
            assert (np.abs(image - rgb).sum(axis=-1) < 30).sum() > 200, (name, rgb)
    assert {p.name for p in out.glob("*.png")} == set(names)
    written = json.loads((out / "metrics.json").read_text())
    assert written["success"] is True and set(written["events"]) >= {"push_start", "switch", "settled", "detach_cause"}


def test_same_scenario_and_seed_give_identical_logs(tmp_path: Path) -> None:
    scenario = load_scenario("wall", ["run.duration=0.6"])
    a = run_scenario(scenario, tmp_path / "a", video=False, plots=False).log
    b = run_scenario(scenario, tmp_path / "b", video=False, plots=False).log
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_the_seed_draws_the_sensor_noise(tmp_path: Path) -> None:
    noisy = ["run.duration=0.3", "sensors.joint_position_noise=0.001", "sensors.joint_velocity_noise=0.01"]
    a = run_scenario(load_scenario("wall", [*noisy, "run.seed=1"]), tmp_path / "a", video=False, plots=False).log
    b = run_scenario(load_scenario("wall", [*noisy, "run.seed=1"]), tmp_path / "b", video=False, plots=False).log
    c = run_scenario(load_scenario("wall", [*noisy, "run.seed=2"]), tmp_path / "c", video=False, plots=False).log
    np.testing.assert_array_equal(a["tau"], b["tau"])
    assert np.abs(a["tau"] - c["tau"]).max() > 1e-3


def test_no_push_is_not_a_success(tmp_path: Path) -> None:
    scenario = load_scenario("wall", ["strategy.push_acceleration=0.01", "run.duration=2.0"])
    m = run_scenario(scenario, tmp_path, video=False, plots=False).metrics
    assert not m.success and not m.fall
    assert m.events.switch is None and "did not settle" in (m.failure_reason or "")


def test_a_hard_backward_shove_is_a_fall(tmp_path: Path) -> None:
    scenario = load_scenario(
        "wall",
        [
            "disturbance.push_force=[-500, 0, 0]",
            "disturbance.push_duration=0.3",
            "disturbance.push_time=1.0",
            "run.duration=2.5",
        ],
    )
    m = run_scenario(scenario, tmp_path, video=False, plots=False).metrics
    assert m.fall and not m.success
    assert "tilted more than 45 degrees" in (m.failure_reason or "") or "touched" in (m.failure_reason or "")


def test_with_the_wall_near_the_bent_arms_let_go_at_the_switch(tmp_path: Path) -> None:
    """The nominal wall lets the arms straighten to the 40 degree threshold before (17) fires (asserted in
    `test_every_scenario_stands_up`). With the wall at 0.7 m and the hands at 1.1 m the arms start 76 degrees
    from straight and bend further while the trunk pitches: the hands let go at the switch instead."""
    overrides = ["scene.wall_distance=0.7", "initial.hand_height=1.1", "initial.com_x=0.27", "run.duration=1.4"]
    result = run_scenario(load_scenario("wall", overrides), tmp_path, video=False, plots=False)
    ev = result.metrics.events
    assert ev.detach_cause == {"left_hand": "switch", "right_hand": "switch"}
    assert ev.switch is not None and ev.hand_detach_left == ev.hand_detach_right == ev.switch
    # An arm let go at the switch returns in posture_time (1 s), not in the scenario's arm_return_time (0.45 s).
    assert _arm_from_standing(result, ev.switch + 0.5) > 0.1


def _right_arm(result) -> tuple[np.ndarray, np.ndarray]:
    """The right arm's commanded joints per tick (``joint_cmd``) and its standing pose."""
    spec = get_robot_spec("talos")
    names = [name for name in spec.actuated_joints if name.startswith("arm_right_")]
    standing = np.array([spec.standing_pose.get(name, 0.0) for name in names])
    return result.log["joint_cmd"][:, [spec.actuated_joints.index(n) for n in names]], standing


def _arm_from_standing(result, t: float) -> float:
    """How far (rad, the largest joint) the right arm's commanded joints are from the standing pose at ``t`` (s)."""
    cmd, standing = _right_arm(result)
    return float(np.abs(cmd[int(np.searchsorted(result.log["t"], t))] - standing).max())


def _arm_return(result, released: float) -> float:
    """How long after ``released`` (s) the right arm's commanded joints (``joint_cmd``) reach the standing pose
    (to 1e-9 rad): the end of its return ramp."""
    cmd, standing = _right_arm(result)
    t = result.log["t"]
    there = np.flatnonzero((np.abs(cmd - standing).max(axis=1) < 1e-9) & (t > released))
    assert there.size, "the arm never reached the standing pose"
    return float(t[there[0]] - released)


def test_an_arm_let_go_at_the_singularity_with_the_dcm_outside_returns_in_arm_return_time(tmp_path: Path) -> None:
    """From the far wall (1.10 m, CoM 0.22 m) the hands let go at the singularity with the DCM 0.15 m ahead of the
    feet centre, outside the polygon shrunk by x_off: each arm's reference then reaches the standing pose in
    ``strategy.arm_return_time`` (the scenario's 0.45 s, or as set). At the default start the DCM is inside
    (0.04 m) when they let go, and the arms return in posture_time (1 s), as after the switch (above)."""
    far = ["initial.com_x=0.22", "scene.wall_distance=1.10", "run.duration=1.0"]
    cases: list[tuple[list[str], float | None]] = [
        (far, 0.45),
        ([*far, "strategy.arm_return_time=0.3"], 0.3),
        (["run.duration=1.0"], None),
    ]
    for overrides, expected in cases:
        result = run_scenario(load_scenario("wall", overrides), tmp_path, video=False, plots=False)
        ev = result.metrics.events
        assert ev.detach_cause == {"left_hand": "singularity", "right_hand": "singularity"}
        assert ev.hand_detach_right is not None
        k = int(np.searchsorted(result.log["t"], ev.hand_detach_right))
        assert (result.log["dcm_estimate"][k, 0] > 0.1) == (expected is not None)
        if expected is not None:
            assert _arm_return(result, ev.hand_detach_right) == pytest.approx(expected, abs=0.002)
        else:  # 0.5 s later still on its way (the robot settles before the 1 s, and the standing posture takes over)
            assert _arm_from_standing(result, ev.hand_detach_right + 0.5) > 0.1


def _wall_runs(tmp_path: Path, base: list[str], variants: dict) -> dict:  # type: ignore[type-arg]
    """One wall run (no video, no plots) per variant: its key and its overrides beside ``base``."""
    return {
        key: run_scenario(load_scenario("wall", [*base, *sets]), tmp_path / str(key), video=False, plots=False)
        for key, sets in variants.items()
    }


def test_the_vertical_force_weighted_5x_keeps_the_far_lean_s_base_under_the_fall_tilt(tmp_path: Path) -> None:
    """From the far wall (1.10 m, CoM 0.22 m), where the hands let go with the DCM beyond the toes: with the
    wrench QP's force weights equal (as printed) the base tilts past the 45 degree fall criterion 1.0-1.2 s
    into the run (48 degrees at 1.17 s); with the wall's vertical weight of 5 it stays under 40 and the robot
    has settled by 1.6 s (1.50 s; 0.98 s with (9) weighted as in the push through the rise, before
    `cam.rising_weight`: the waist, folded onto its limit, comes back later)."""
    far = ["initial.com_x=0.22", "scene.wall_distance=1.10", "run.duration=1.6"]
    runs = _wall_runs(tmp_path, far, {weight: [f"wbc.qp.force_weight=[1.0, 1.0, {weight}]"] for weight in (1.0, 5.0)})
    tilt = {weight: float(tilt_degrees(run.log["q"]).max()) for weight, run in runs.items()}
    assert load_scenario("wall").wbc.qp.force_weight == (1.0, 1.0, 5.0)
    assert tilt[1.0] > 45.0 and tilt[5.0] < 40.0, tilt
    settled = runs[5.0].metrics.events.settled
    assert settled is not None and settled < 1.6


def test_the_verdict_is_judged_on_the_truth_whatever_the_noise_seed(tmp_path: Path) -> None:
    """With noisy, delayed sensors, log.npz keeps the truth in q, v, com, dcm and what the controller saw in
    *_measured; far from the edge (wall-50n) the verdict does not depend on the noise seed."""
    noisy = ["run.duration=2.0", "sensors.joint_position_noise=0.001", "sensors.joint_velocity_noise=0.01",
             "sensors.delay_ticks=2"]  # fmt: skip
    verdicts = []
    for seed in (1, 2):
        result = run_scenario(load_scenario("wall-50n", [*noisy, f"run.seed={seed}"]), tmp_path / str(seed),
                              video=False, plots=False)  # fmt: skip
        log = result.log
        assert np.abs(log["q"][:, 7:] - log["q_measured"][:, 7:]).max() > 1e-3  # the controller saw noise
        np.testing.assert_allclose(log["q_measured"][10:, :3], log["q"][8:-2, :3], atol=1e-12)  # 2 ticks late
        assert np.abs(log["dcm"] - log["dcm_measured"]).max() > 1e-4
        verdicts.append((result.metrics.success, result.metrics.category))
    assert verdicts == [(True, None), (True, None)]


def test_the_switch_on_the_feet_vrp_stands_up_where_the_paper_s_switch_falls(tmp_path: Path) -> None:
    """Wall, CoM 0.25 m: (16)-(17) with the observer's VRP (as printed) fire while the hands' push is still in
    it; the hands let go at the switch with a DCM the feet cannot bring back, and Talos falls forward. With the
    VRP clamped to what the feet can hold (the wall scenario's setting) the push goes on until the elbows
    reach the singularity, and it stands up. (Both on the paper's wrench QP through the rise, its equal force
    weights and every joint's torque row (22), its fixed elbow threshold and its CAM optimizer with zero
    acceleration feedforward: with the scenario's, with only its balance from the switch on, or with the plan's
    acceleration under the optimized trajectory, the paper's switch stands up there too, see the README.)"""
    start = ["initial.com_x=0.25", "wbc.free_joint_torque_rows=true", "strategy.elbow_extension=0", "cam.weight=-1",
             "cam.arms=true", "strategy.cmp_limit=standing", "strategy.standing_cop_margin_from=standing",
             "wbc.qp.force_weight=[1.0, 1.0, 1.0]", "cam.planned_acceleration=off"]  # fmt: skip
    paper = run_scenario(load_scenario("wall", [*start, "strategy.switch_vrp_on_feet=false"]), tmp_path / "p",
                         video=False, plots=False)  # fmt: skip
    feet = run_scenario(load_scenario("wall", start), tmp_path / "f", video=False, plots=False)
    assert not paper.metrics.success and paper.metrics.category == "fell_forward"
    assert paper.metrics.events.detach_cause == {"left_hand": "switch", "right_hand": "switch"}
    k = int(np.argmax(paper.log["phase"] == 2))
    assert paper.log["dcm_estimate"][k, 0] > 0.06  # the DCM at the paper's switch, near the usable CoP edge
    m = feet.metrics
    assert m.success, m.failure_reason
    assert m.events.detach_cause == {"left_hand": "singularity", "right_hand": "singularity"}
    assert m.events.switch is not None and m.events.hand_detach_left is not None
    assert 0.0 < m.events.switch - m.events.hand_detach_left <= 0.05  # the paper's order, within 50 ms


def test_an_arm_that_starts_near_straight_lets_go_after_extending(tmp_path: Path) -> None:
    """With the wall at 1.055 m the arms start within 40 degrees of straight: the paper's fixed threshold lets
    go at the push's first tick (0.1 s), before any push. With ``strategy.elbow_extension = 0.3`` each hand
    lets go once its elbow has come within 70 % of its starting angle from straight, after the push has begun
    (the default wall's arms start 48 degrees from straight: there the threshold is 34 degrees, not 40)."""
    far = ["initial.com_x=0.21", "scene.wall_distance=1.055", "run.duration=0.5"]
    paper = run_scenario(load_scenario("wall", [*far, "strategy.elbow_extension=0"]), tmp_path / "a", video=False)
    assert paper.metrics.events.hand_detach_left == pytest.approx(0.1, abs=1e-9)
    result = run_scenario(load_scenario("wall", [*far, "strategy.elbow_extension=0.3"]), tmp_path / "b", video=False)
    ev, log = result.metrics.events, result.log
    spec = get_robot_spec("talos")
    for side, detach in (("left", ev.hand_detach_left), ("right", ev.hand_detach_right)):
        assert detach is not None and detach > 0.15 and ev.detach_cause[f"{side}_hand"] == "singularity"
        elbow = 7 + spec.actuated_joints.index(f"arm_{side}_4_joint")
        k = int(np.argmin(np.abs(log["t"] - detach)))
        start = abs(log["q"][0, elbow] - spec.elbow_straight)
        assert start < np.radians(40.0)
        assert abs(log["q"][k, elbow] - spec.elbow_straight) == pytest.approx(0.7 * start, abs=np.radians(0.5))


def test_with_the_paper_s_switch_the_cam_reference_of_eq20_acts_in_the_rise(tmp_path: Path) -> None:
    """The wall with (16)-(17) as printed (the observer's VRP): the switch comes with the DCM beyond the shrunk
    support (x_cor - x_off = 0.075 m on Talos), so tau_y^ref of (20) acts from the switch on, equal to
    (xi_x - (x_cor - x_off)) w_c^z with the previous tick's QP force, and Talos still stands up."""
    scenario = load_scenario("wall", ["strategy.switch_vrp_on_feet=false", "run.duration=3.2"])
    result = run_scenario(scenario, tmp_path, video=False, plots=False)
    assert result.metrics.success, result.metrics.failure_reason
    log = result.log
    k = int(np.argmax(log["phase"] == 2))
    edge = 0.1 - 0.025
    xi, tau = log["dcm_estimate"][:, 0], log["tau_y_ref"]
    assert xi[k] > edge + 0.005
    outside = np.flatnonzero((log["phase"] == 2) & (xi >= edge))
    assert outside.size >= 5 and outside[0] == k
    np.testing.assert_allclose(tau[outside], (xi[outside] - edge) * log["com_wrench"][outside - 1, 2], rtol=1e-9)
    assert tau[outside].max() > 5.0  # N m
    assert not tau[log["phase"] < 2].any()  # (19): zero in the push


def test_the_wall_s_cam_optimizer_settles_no_later_than_none(tmp_path: Path) -> None:
    """The paper's claim for its CAM optimizer (it supports the rise), at the wall's default start: with the
    scenario's optimizer ((9) weighted 0.1 in the push, 0.01 from the switch on, 0 while (20) does not act)
    Talos settles no later than without an optimizer; with the push's weight kept through the rise (and zero
    acceleration feedforward, as before `cam.planned_acceleration`) it settles later than without (0.734
    against 0.674 s): the waist keeps the forward pitch it took in the push, the base tilted more than the 10
    degrees that count as upright, for 0.06 s after the CoM is over the feet."""
    short = ["run.duration=1.5"]
    push_weight = ["cam.rising_weight=0.1", "cam.inside_weight=0.1", "cam.planned_acceleration=off"]
    variants = {"shipped": [], "push_weight": push_weight, "none": ["strategy.use_cam=false"]}
    settled = {}
    for name, sets in variants.items():
        run = run_scenario(load_scenario("wall", [*short, *sets]), tmp_path / name, video=False, plots=False)
        settled[name] = run.metrics.events.settled
    assert load_scenario("wall").cam.rising_weight == 0.01
    assert None not in settled.values(), settled
    assert settled["shipped"] <= settled["none"] < settled["push_weight"], settled


def test_the_plan_s_acceleration_under_the_optimized_trunk_settles_the_far_lean_sooner(tmp_path: Path) -> None:
    """Wall at 1.05 m, CoM 0.12 m (a far lean, the pelvis pitched 35 degrees): the plan pitches the trunk back
    within 0.8 s of the switch. With the optimized trajectory's acceleration feedforward zero
    (`cam.planned_acceleration = "off"`) the hips do not start that rotation, the CoP stays on the toes, the
    knees stay locked straight for a second and the robot has not settled by 1.3 s (1.47 s). With the plan's
    acceleration from the switch on (``"rising"``, the wall's) the trunk comes upright sooner (6 against 18
    degrees of base tilt at 1.1 s), the knees still straight, and it settles before 1.1 s (1.03 s); with it in
    the push too (``"always"``) the knees bend from 0.4 s and it settles before 0.7 s (0.60 s; 0.59 s without
    an optimizer), but from other starts that costs falls and relaxed wrench QPs (`CamConfig`)."""
    far = ["initial.com_x=0.12", "scene.wall_distance=1.05", "run.duration=1.3"]
    knee = 7 + get_robot_spec("talos").actuated_joints.index("leg_left_4_joint")
    variants = {planned: [f"cam.planned_acceleration={planned}"] for planned in ("off", "rising", "always")}
    runs = _wall_runs(tmp_path, far, variants)
    assert load_scenario("wall").cam.planned_acceleration == "rising"
    t = runs["off"].log["t"]
    early = (t > 0.3) & (t < 1.0)
    for planned in ("off", "rising"):
        assert runs[planned].log["q"][early, knee].max() < 0.05, planned  # locked straight
    assert runs["off"].metrics.events.settled is None
    tilt = {planned: float(tilt_degrees(run.log["q"])[np.searchsorted(t, 1.1)]) for planned, run in runs.items()}
    assert tilt["rising"] < 10.0 < tilt["off"], tilt
    rising = runs["rising"].metrics.events.settled
    assert rising is not None and rising < 1.1
    assert runs["always"].log["q"][np.searchsorted(t, 0.8), knee] > 0.5
    always = runs["always"].metrics.events.settled
    assert always is not None and always < 0.7


def test_a_rise_that_ends_crouched_stands_up_to_the_upper_height_clip_once_settled(tmp_path: Path) -> None:
    """The wall's default start with the optimizer on the plan's acceleration in the push too (``"always"``)
    and (9) weighted 0 while (20) does not act: at the switch the DCM moves down (1.7 m/s), and (18) gives
    0.80 m, clipped to the lowest final height (the nominal standing CoM height minus 6 cm). Held, as printed
    (`strategy.standing_height_time` 0), Talos stands there for good, knees bent 1.25 rad; with 1 s (the
    wall's) it rises to (18)'s upper clip once settled (where most starts' rise ends), settling at the same
    time."""
    cam = ["run.duration=2.5", "cam.planned_acceleration=always", "cam.inside_weight=0"]
    runs = _wall_runs(tmp_path, cam, {h: [f"strategy.standing_height_time={h}"] for h in (0.0, 1.0)})
    spec = get_robot_spec("talos")
    built = build(load_scenario("wall"))
    upper, lowest = built.controller.max_height, built.controller.min_height
    assert load_scenario("wall").strategy.standing_height_time == 1.0
    held, raised = runs[0.0], runs[1.0]
    assert held.metrics.events.settled == raised.metrics.events.settled
    assert abs(held.log["com"][-1, 2] - lowest) < 0.005
    assert abs(raised.log["com"][-1, 2] - upper) < 0.005
    knees = [7 + spec.actuated_joints.index(f"leg_{side}_4_joint") for side in ("left", "right")]
    assert held.log["q"][-1, knees].min() > 1.1 and raised.log["q"][-1, knees].max() < 1.0
    assert raised.metrics.success and held.metrics.success


def test_arms_in_the_cam_optimizer_fold_the_trunk_onto_its_joint_limit(tmp_path: Path) -> None:
    """After the hands let go, Talos's shoulders sit at their torque bound and cannot execute the arm motion of
    the (kinematic) CAM optimizer: with the arms adjusted (the paper's set, `cam.arms = true`) the arms held
    out overload the waist joint `torso_2`, which folds the trunk onto its 0.785 rad joint limit. The waist-only
    optimizer with (9) weighted (the wall scenario's `[cam]`) keeps the trunk within 0.2 rad of upright. (Both with
    the arms let go returning in posture_time, 1 s, as the optimizer's arms do: with the scenario's quicker
    `strategy.arm_return_time` the waist flexes to 0.43 rad, still 0.35 rad off its limit.)"""
    short = ["run.duration=1.3", "strategy.arm_return_time=1.0"]
    joint = 7 + get_robot_spec("talos").actuated_joints.index("torso_2_joint")
    as_printed = ["cam.arms=true", "cam.weight=-1", "cam.planned_acceleration=off"]
    paper = run_scenario(load_scenario("wall", [*short, *as_printed]), tmp_path / "p", video=False, plots=False)
    shipped = run_scenario(load_scenario("wall", short), tmp_path / "s", video=False, plots=False)
    assert paper.log["q"][:, joint].max() > 0.75
    assert shipped.log["q"][:, joint].max() < 0.2


def test_the_strategy_s_sized_constants_follow_the_robot_s_size(robot) -> None:
    """Left unset, the strategy's lengths scale with the standing CoM height h and its times and speeds with
    sqrt(h) (a pendulum's b = sqrt(h/g)): in units of h and b they are the same on every robot, and on Talos
    they are the values it was tuned with. Given, a value is used as it is."""
    from upright.control.standup import StandUp, StandUpConfig
    from upright.control.wbc import PassivityWbc
    from upright.physics import GRAVITY

    q0 = robot.standing_configuration()
    standup = StandUp(robot, PassivityWbc(robot), q0)
    h = robot.standing_com_height
    b = np.sqrt(h / GRAVITY)
    talos_h = 0.876683554301782
    talos_b = np.sqrt(talos_h / GRAVITY)
    assert standup.horizon / b == pytest.approx(0.15 / talos_b, rel=1e-12)
    assert (standup.max_height - h) / h == pytest.approx(0.02 / talos_h, rel=1e-12)
    assert (h - standup.min_height) / h == pytest.approx(0.06 / talos_h, rel=1e-12)
    config = StandUpConfig()
    assert config.sized("settle_speed", h) / np.sqrt(GRAVITY * h) == pytest.approx(0.05 / np.sqrt(GRAVITY * talos_h))
    assert config.sized("cmp_max_offset", h) / h == pytest.approx(0.2 / talos_h, rel=1e-12)
    if robot.spec.name == "talos":  # the tuned values, to the bit
        tuned = {"push_smoothing": 0.05, "switch_horizon": 0.15, "max_height_gain": 0.02, "cmp_max_offset": 0.2}
        assert {k: config.sized(k, h) for k in tuned} == tuned
    given = StandUp(robot, PassivityWbc(robot), q0, StandUpConfig(switch_horizon=0.2, max_height_gain=0.01))
    assert given.horizon == 0.2 and given.max_height == pytest.approx(h + 0.01)


@pytest.mark.parametrize("start, margin", [("standing", 0.03), ("rising", 0.01)])
def test_the_standing_cop_margin_holds_from_the_phase_asked(start: str, margin: float) -> None:
    """``strategy.standing_cop_margin_from``: the feet's 1 cm standing margin from settling (the wall's 3 cm
    margin through the rise) or from the switch on."""
    from upright.scenarios.run import record

    built = build(load_scenario("wall", [f"strategy.standing_cop_margin_from={start}", "run.duration=0.5"]))
    log, _ = record(built)
    assert (log["phase"] == 2).any() and not (log["phase"] == 3).any()  # risen, not yet settled
    soles = [built.controller.wbc.contacts[s.name] for s in built.robot.spec.soles]
    assert [s.cop_margin for s in soles] == [margin, margin]

"""Push recovery without a step (issue 13): the standing balance (the CoM wrench limited to what the feet can
do, `control/cmp.py`, with the feet's standing CoP margin) keeps Talos up after shoves on the torso, feet
flat; the paper's QP alone does not."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from upright.control import dcm
from upright.control.balance import BalanceController, foot_contacts, quintic
from upright.control.cmp import CmpLimitConfig
from upright.control.contacts import SurfaceContactConfig
from upright.control.wbc import PassivityWbc, WbcReference
from upright.model import RobotModel
from upright.posture import PostureTargets, solve_posture
from upright.run import simulate
from upright.scenarios import load_scenario
from upright.scenarios.build import build
from upright.scenarios.config import DisturbanceSection
from upright.scenarios.run import record, run_scenario
from upright.sim.scene import FloorScene
from upright.sim.simulator import Push, Simulator

pytestmark = pytest.mark.slow

IMPULSE, DURATION = 20.0, 0.1  # N s over s: a 0.22 m/s shove of the 90 kg robot


def _shove(angle_deg: float, impulse: float = IMPULSE) -> tuple[float, float, float]:
    """The force of a scenario's shove of ``impulse`` N s toward ``angle_deg`` over `DURATION` s."""
    return DisturbanceSection(push_duration=DURATION, push_impulse=impulse, push_angle=angle_deg).force


@pytest.mark.parametrize("angle", range(0, 360, 45))
def test_standing_talos_recovers_a_20_Ns_shove_in_every_direction(talos: RobotModel, angle: int) -> None:
    push = Push(force=_shove(angle), start=0.3, duration=DURATION, body=talos.spec.torso_link)
    sim = Simulator(talos, FloorScene(), pushes=(push,))
    q0 = talos.standing_configuration()
    sim.reset(q0)
    wbc = PassivityWbc(talos)
    for c in foot_contacts(talos, 0.8, SurfaceContactConfig(cop_margin=0.01)):
        wbc.add_contact(c)
    wbc.set_cmp_limit(CmpLimitConfig())
    com0 = talos.com(q0)
    controller = BalanceController(wbc, lambda t: WbcReference.hold(com0, np.eye(3), q0[7:]))
    log = simulate(sim, talos, controller, 2.3)
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    assert log.touched == feet  # no fall, nothing else touched
    moved = np.linalg.norm(log.com[:, :2] - com0[:2], axis=1)
    assert moved.max() > 0.02  # the shove did move it
    assert moved[log.t >= 2.2].max() < 0.02  # and it came back
    limited = [h for h in controller.history if np.any(h.desired_wrench != h.com_wrench)]
    assert limited  # the limit acted
    sole_z = [talos.frame_placement(q, s.name).translation for q in log.q[::50] for s in talos.spec.soles]
    assert np.ptp(np.array(sole_z)[:, 2]) < 0.003  # feet flat: no heel or toe lifted


def _wall_shoved(standing_balance: bool) -> list[str]:
    overrides = [
        f"disturbance.push_impulse={IMPULSE}",
        "disturbance.push_time=2.6",  # after settling (1.68 s; 2.21 s on the paper's QP)
        f"disturbance.push_duration={DURATION}",
        "run.duration=4.6",
    ]
    if not standing_balance:  # the paper's wrench QP as printed
        overrides += ["strategy.cmp_limit=off", "strategy.standing_cop_margin=-1", "wbc.free_joint_torque_rows=true"]
    return overrides


def test_after_the_wall_run_a_forward_20_Ns_shove_is_recovered_and_without_the_limit_it_is_not(tmp_path: Path) -> None:
    """The failure the issue measured: standing after the wall run, a forward shove took the DCM past the usable
    toe edge while the QP delivered almost none of the backward force asked; it fell into the wall."""
    kept = run_scenario(load_scenario("wall", _wall_shoved(True)), tmp_path / "kept", video=False)
    log, metrics = kept.log, kept.metrics
    assert metrics.success, metrics.failure_reason
    after = log["t"] >= 2.6
    assert log["foot_tilt_deg"][after].max() < 1.0
    assert np.abs(log["dcm"][after, 0]).max() > 0.05  # pushed near the edge (the usable toe: 0.09 m)
    image = (plt.imread(tmp_path / "kept" / "balance.png")[..., :3] * 255).astype(int)
    for rgb in ((31, 119, 180), (214, 39, 40), (44, 160, 44)):  # tab:blue, tab:red, tab:green lines drawn
        assert (np.abs(image - rgb).sum(axis=-1) < 30).sum() > 200, rgb
    _, paper = record(build(load_scenario("wall", _wall_shoved(False))))
    assert paper.fall


def _shoved(angle: float, impulse: float, at: float, duration: float) -> list[str]:
    return [
        f"disturbance.push_impulse={impulse}",
        f"disturbance.push_angle={angle}",
        f"disturbance.push_time={at}",
        f"disturbance.push_duration={DURATION}",
        f"run.duration={duration}",
    ]


@pytest.mark.parametrize("angle", range(0, 360, 45))
def test_the_wall_rise_recovers_a_10_Ns_shove_in_every_direction(angle: int) -> None:
    """Issue 13's shoves during the rise: 10 N s at 0.6 s (switch 0.35 s, settled 0.74 s unshoven), feet flat."""
    log, metrics = record(build(load_scenario("wall", _shoved(angle, 10.0, 0.6, 2.6))))
    assert metrics.success, metrics.failure_reason
    assert log["foot_tilt_deg"][log["t"] >= 0.6].max() < 1.0


@pytest.mark.parametrize("at", [0.6, 0.8])
def test_the_chair_rise_recovers_a_10_Ns_backward_shove(at: float) -> None:
    """The chair's rise (switch 0.45 s, settled 0.81 s unshoven) shoved 10 N s backward, toward the chair: as
    shipped it stands still again with the feet flat, and so it does with the 1 cm CoP margin only once settled
    (`strategy.standing_cop_margin_from = "standing"`) and, with (9) weighted 0.001 while (20) does not act
    (`cam.inside_weight`), even with the feedforward as printed as well; with the push's weight there too (0.1,
    the chair before that) those two changes each held it, but with neither the base passed 45 degrees (1.17 s
    and 1.21 s). 4 s: once settled the chair stands up from (18)'s lowest final height to its upper clip in
    1 s (`strategy.standing_height_time`)."""
    shove = _shoved(180, 10.0, at, 4.0)
    late_margin = "strategy.standing_cop_margin_from=standing"
    neither = [late_margin, "wbc.feedforward_speed_limit=1e9"]
    for overrides in ([], [late_margin], neither):
        log, metrics = record(build(load_scenario("chair", [*shove, *overrides])))
        assert metrics.success, (overrides, metrics.failure_reason)
        assert log["foot_tilt_deg"][log["t"] >= at].max() < 1.0
    _, before = record(build(load_scenario("chair", [*shove, *neither, "cam.inside_weight=0.1"])))
    assert before.fall


@pytest.mark.parametrize("angle", range(0, 360, 45))
def test_after_the_wall_run_a_20_Ns_shove_is_recovered_in_every_direction(angle: int) -> None:
    """Issue 13's shoves after settling: 20 N s at 3.5 s in the 8 horizontal directions, feet flat, standing
    still again (the README's push table; 30 N s forward still falls)."""
    log, metrics = record(build(load_scenario("wall", _shoved(angle, IMPULSE, 3.5, 6.0))))
    assert metrics.success, metrics.failure_reason
    after = log["t"] >= 3.5
    assert log["foot_tilt_deg"][after].max() < 1.0
    assert np.linalg.norm(log["com"][after][-1, :2] - log["com"][after][0, :2]) < 0.05  # back where it stood


@pytest.mark.parametrize("scenario", ["wall", "chair"])
def test_standing_a_30_Ns_backward_shove_is_recovered_with_the_arm_swing_and_without_it_is_not(scenario: str) -> None:
    """Issue 13's 30 N s backward on the torso at 3.5 s: the arms swing forward and up (`control/arm_swing.py`)
    and take its angular momentum, the base within 45 degrees, the feet flat; with the trunk alone it falls or
    rocks a foot."""
    shove = _shoved(180, 30.0, 3.5, 6.0)
    log, metrics = record(build(load_scenario(scenario, shove)))
    after = log["t"] >= 3.5
    assert metrics.success, metrics.failure_reason
    assert metrics.max_base_tilt_deg < 45.0 and log["foot_tilt_deg"][after].max() < 1.0
    swinging = log["t"][log["arm_swing"] > 0.0]
    assert 3.5 < swinging[0] < 3.53 and log["arm_swing"].max() == pytest.approx(0.8)  # fired, at full scale
    without, alone = record(build(load_scenario(scenario, [*shove, 'arm_swing.motion=""'])))
    assert not (alone.success and without["foot_tilt_deg"][after].max() < 1.0 and alone.max_base_tilt_deg < 45.0)
    assert not without["arm_swing"].any()


def test_standing_2_5_cm_further_back_a_30_Ns_forward_shove_is_recovered_and_the_backward_one_is_lost() -> None:
    """Issue 13's 30 N s forward on the torso at 3.5 s fails on `wall` as shipped: the paper's rise ends with the
    CoM over the ankles, 9 cm behind the toes' usable edge, and the shove's DCM goes 1.3 cm past it. Standing
    2.5 cm further back (`strategy.standing_com_x`, the CoM impedance damped at 0.8) the DCM stays inside and
    the shove is recovered with the feet flat; the heels' room is then too small for the backward one."""
    back = ["strategy.standing_com_x=-0.025", "wbc.com_damping_ratio=0.8"]
    log, forward = record(build(load_scenario("wall", [*_shoved(0, 30.0, 3.5, 6.0), *back])))
    after = log["t"] >= 3.5
    assert abs(log["com"][after][0, 0] + 0.025) < 0.003  # it stood there when shoved
    assert forward.success, forward.failure_reason
    assert forward.max_base_tilt_deg < 45.0 and log["foot_tilt_deg"][after].max() < 1.0
    assert log["dcm"][after][:, 0].max() < 0.09  # inside the toes' usable edge (0.100 m less the 1 cm margin)
    _, backward = record(build(load_scenario("wall", [*_shoved(180, 30.0, 3.5, 6.0), *back])))
    assert backward.fall


def test_standing_1_cm_further_back_the_forward_arm_swing_recovers_a_30_Ns_forward_shove() -> None:
    """Issue 13's 30 N s forward on the torso at 3.5 s, standing 1 cm further back (the CoM impedance damped at
    0.8): with the arm motion of the optimal recovery from that stance (`talos-arm-swing-forward`: the arms rise
    sideways and turn) the base stays within 45 degrees and the feet flat; with the trunk alone it does not."""
    stance = [*_shoved(0, 30.0, 3.5, 6.0), "strategy.standing_com_x=-0.01", "wbc.com_damping_ratio=0.8"]
    log, swung = record(build(load_scenario("wall", [*stance, 'arm_swing.motion="talos-arm-swing-forward"'])))
    after = log["t"] >= 3.5
    assert swung.success, swung.failure_reason
    assert swung.max_base_tilt_deg < 45.0 and log["foot_tilt_deg"][after].max() < 1.0
    assert 3.5 < log["t"][log["arm_swing"] > 0.0][0] < 3.53  # it fired on the shove
    without, alone = record(build(load_scenario("wall", [*stance, 'arm_swing.motion=""'])))
    assert not (alone.success and alone.max_base_tilt_deg < 45.0 and without["foot_tilt_deg"][after].max() < 1.0)


def test_a_standing_point_beyond_the_soles_is_refused_in_one_line() -> None:
    from upright.scenarios.config import ScenarioError

    with pytest.raises(ScenarioError, match=r"standing_com_x 0.09 m is not over g1's soles \(x from -0.085 to 0.085"):
        build(load_scenario("g1-wall", ["strategy.standing_com_x=0.09"]))
    build(load_scenario("wall", ["strategy.standing_com_x=0.09"]))  # within Talos's 0.100 m toes


@pytest.mark.parametrize("angle", [90, 270])
def test_standing_g1_rocks_a_foot_under_a_6_Ns_sideways_shove_and_with_the_rise_s_margin_not(angle: int) -> None:
    """G1's soles are 6 cm wide: shoved sideways once standing, the unloaded foot's CoP goes to its inner edge.
    With the 5 mm CoP margin `g1-wall` keeps once settled that foot rolls onto its edge by about 7 degrees,
    though the robot stands still again; with the rise's 1.5 cm margin kept (and the angular momentum in the
    limit) the feet stay flat. Not shipped: it costs the `wide` campaign under 7-10 ms of delay (README)."""
    shove = _shoved(angle, 6.0, 3.5, 6.0)
    _, shipped = record(build(load_scenario("g1-wall", shove)))
    assert shipped.success, shipped.failure_reason
    assert shipped.max_foot_tilt_after_push_deg is not None and shipped.max_foot_tilt_after_push_deg > 3.0
    wide = ["strategy.standing_cop_margin=0.015", "strategy.cmp_momentum=true"]
    _, margin = record(build(load_scenario("g1-wall", [*shove, *wide])))
    assert margin.success and margin.max_foot_tilt_after_push_deg is not None
    assert margin.max_foot_tilt_after_push_deg < 1.0


def _moving_start(talos: RobotModel, drop: float, margin: float, beyond: float) -> tuple[np.ndarray, np.ndarray]:
    """Talos with its feet where they stand, its CoM ``drop`` (m) below the standing one, moving forward as a
    whole so that its DCM lies ``beyond`` (m) the front edge of the CoP range its soles' ``margin`` leaves."""
    standing = talos.standing_configuration()
    soles = {s.name: talos.frame_placement(standing, s.name) for s in talos.spec.soles}
    com = talos.com(standing) - np.array([0.0, 0.0, drop])
    q0 = solve_posture(talos, PostureTargets(soles=soles, com=com, com_axes=(0, 1, 2)), standing).q
    c0 = talos.com(q0)
    ground = float(np.mean([p.translation[2] for p in soles.values()]))
    edge = float(np.mean([p.translation[0] for p in soles.values()])) + talos.spec.soles[0].x_range[1] - margin
    v0 = np.zeros(talos.nv)
    v0[0] = (edge + beyond - c0[0]) * math.sqrt(9.81 / (c0[2] - ground))  # the base's, and so every link's
    return q0, v0


def _rising(talos: RobotModel, q0: np.ndarray, v0: np.ndarray):  # noqa: ANN202
    """The rise of `StandUp` from (q0, v0): per axis the CoM of (15)'s linear-VRP plan from the DCM toward the
    standing CoM (over the switch horizon of 0.15 s), the joints from q0 to the standing pose over 1 s."""
    standing = talos.standing_configuration()
    c0 = talos.com(q0)
    b = math.sqrt(c0[2] / 9.81)
    xi0 = c0 + b * v0[:3]
    final = (0.0, 0.0, float(talos.com(standing)[2]))
    a = dcm.alpha(0.15, b)
    plans = [
        dcm.LinearVrpPlan(float(xi0[k]), (float(xi0[k]) - (1 - a) * final[k]) / a, final[k], 0.15, b) for k in range(3)
    ]
    state = {"t": 0.0, "com": c0.copy(), "vel": v0[:3].copy(), "acc": np.zeros(3)}
    dq = standing[7:] - q0[7:]

    def reference(t: float) -> WbcReference:
        if t > state["t"]:
            for k, plan in enumerate(plans):
                state["com"][k], state["vel"][k], state["acc"][k] = plan.com_step(
                    float(state["com"][k]), state["t"], t - state["t"]
                )
            state["t"] = t
        s, ds, dds = quintic(t, 0.0, 1.0)
        z3 = np.zeros(3)
        return WbcReference(
            state["com"].copy(), state["vel"].copy(), state["acc"].copy(), np.eye(3), z3, z3,
            q0[7:] + s * dq, ds * dq, dds * dq,
        )  # fmt: skip

    return reference


def _recovers(talos: RobotModel, drop: float, margin: float, beyond: float, momentum: bool) -> tuple[bool, float]:
    """Whether Talos started by `_moving_start` stands still again on its feet alone, flat, within 3 s (and
    the soles' largest height change, m): standing still (``drop`` 0, a held reference) or rising."""
    q0, v0 = _moving_start(talos, drop, margin, beyond)
    sim = Simulator(talos, FloorScene())
    sim.reset(q0, v0)
    wbc = PassivityWbc(talos)
    for c in foot_contacts(talos, 0.8, SurfaceContactConfig(cop_margin=margin)):
        wbc.add_contact(c)
    wbc.set_cmp_limit(CmpLimitConfig(momentum=momentum))
    standing = talos.standing_configuration()
    held = lambda t: WbcReference.hold(talos.com(standing), np.eye(3), standing[7:])  # noqa: E731
    log = simulate(sim, talos, BalanceController(wbc, held if drop == 0.0 else _rising(talos, q0, v0)), 3.0)
    feet = {sim.body_of_contact(s.name) for s in talos.spec.soles}
    touched = log.touched
    sole_z = np.array([talos.frame_placement(q, s.name).translation[2] for q in log.q[::20] for s in talos.spec.soles])
    home = talos.com(standing)
    still = np.linalg.norm(log.com[-1] - home) < 0.02 and np.linalg.norm(log.com[-200] - log.com[-1]) < 0.005
    return bool(touched == feet and still), float(np.ptp(sole_z))


@pytest.mark.parametrize("momentum", [True, False])
def test_standing_talos_with_its_dcm_1_cm_beyond_the_usable_edge_recovers_with_the_angular_momentum(
    talos: RobotModel, momentum: bool
) -> None:
    """Issue 13: the DCM 1 cm beyond the usable toe edge (1 cm margin: at the toe itself), the robot standing.
    With the angular momentum in the limit (`CmpLimitConfig.momentum`) the trunk takes a moment at once and
    gives it back once the DCM is inside: it stands still again, feet flat. With the DCM alone the CMP waits on
    the edge while the trunk keeps pitching, and it falls."""
    recovered, lift = _recovers(talos, 0.0, 0.01, 0.01, momentum)
    assert recovered is momentum
    if momentum:
        assert lift < 0.003


@pytest.mark.parametrize(("beyond", "momentum"), [(0.01, True), (0.03, True), (0.03, False)])
def test_a_rise_whose_dcm_starts_beyond_the_usable_edge_recovers(
    talos: RobotModel, beyond: float, momentum: bool
) -> None:
    """Issue 13: the rise (from a crouch 8 cm below standing, the push's 3 cm CoP margin) with the DCM 1 cm
    beyond the usable edge stands up, feet flat; with it 3 cm beyond (at the toe) only the limit with the
    angular momentum brings it back, the DCM alone does not."""
    recovered, lift = _recovers(talos, 0.08, 0.03, beyond, momentum)
    assert recovered is momentum
    if momentum:
        assert lift < 0.003

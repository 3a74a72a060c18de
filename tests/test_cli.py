"""The command line as a user meets it: real processes, exit codes, one-line errors, files that open."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cli_helpers import one_line_error, upright
from upright.cli import NONLINEAR_HEADING
from upright.model import RobotModel


def test_export_mjcf_opens_in_mujoco(tmp_path: Path) -> None:
    out = tmp_path / "scene.xml"
    result = upright("export-mjcf", "wall", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert str(out) in result.stdout
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nu == model.nv - 6 and model.neq == 0
    assert model.geom("wall").size[0] > 0


def test_unknown_robot_scene_and_missing_data(tmp_path: Path) -> None:
    one_line_error(
        upright("export-mjcf", "wall", "--scene-only", "-o", str(tmp_path / "a.xml"), "--robot", "toro"),
        "unknown robot 'toro'",
    )
    one_line_error(upright("hold", "stairs"), "unknown scene 'stairs'")
    one_line_error(upright("hold", "wall", "--duration", "-1"), "--duration")
    empty = tmp_path / "erd"
    one_line_error(upright("robots", env={"EXAMPLE_ROBOT_DATA_DIR": str(empty)}), "has no robots/ folder")
    (empty / "robots").mkdir(parents=True)
    one_line_error(upright("robots", env={"EXAMPLE_ROBOT_DATA_DIR": str(empty)}), "URDF not found")
    blocker = tmp_path / "file"
    blocker.write_text("")
    one_line_error(upright("export-mjcf", "wall", "-o", str(blocker / "x.xml")), "is a file, not a directory")


@pytest.mark.slow
def test_hold_writes_its_summary_and_log(tmp_path: Path) -> None:
    result = upright("hold", "wall", "--duration", "0.3", "--out", str(tmp_path), "--no-video")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["held"] is True
    assert summary["max_torque_ratio"] < 0.5  # the pose is held with under half the limits (it measured 0.24)
    assert (tmp_path / "log.npz").is_file()


@pytest.mark.slow
def test_hold_renders_a_video_and_a_frame(tmp_path: Path) -> None:
    import imageio.v2 as imageio

    result = upright("hold", "chair", "--duration", "0.5", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    reader = imageio.get_reader(tmp_path / "video.mp4")
    assert reader.count_frames() == 15  # 0.5 s at 30 frames per second
    frame = imageio.imread(tmp_path / "frame.png")
    assert frame.shape == (540, 960, 3)
    assert frame.std() > 10.0  # a picture, not a blank image
    assert str(tmp_path / "video.mp4") in result.stdout


def test_bench_prints_its_figures_as_json() -> None:
    result = upright("bench", "--ticks", "200", "--standup", "0.5", "--json")
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    assert set(figures["stages"]) == {"model_update", "reference_and_feedforward", "qp_build", "qp_solve", "torques"}
    stage_sum = sum(s["median_us"] for s in figures["stages"].values())
    assert 0 < figures["tick_median_us"] <= figures["tick_p99_us"]
    assert 0.5 * stage_sum < figures["tick_median_us"] < 2.0 * stage_sum  # the stages account for the tick
    floors = [s["floor_us"] for s in figures["stages"].values()]
    assert all(f > 0 for f in floors) and figures["tick_floor_us"] == pytest.approx(sum(floors))
    assert figures["tick_floor_ratio"] == pytest.approx(figures["tick_median_us"] / figures["tick_floor_us"])
    assert figures["realtime_factor"] > 0 and figures["gc_collections"] >= 0 and figures["warmup_ticks"] > 0
    standup = figures["standup"]
    assert standup["rising_ticks"] > 100  # the wall's switch comes at 0.35 s
    assert 0 < standup["tick_median_us"] <= standup["tick_p99_us"]
    one_line_error(upright("bench", "--ticks", "5"), "--ticks")
    one_line_error(upright("bench", "--standup", "-1"), "--standup")


def test_bench_profile_ranks_the_tick_functions() -> None:
    result = upright("bench", "--ticks", "100", "--profile")
    assert result.returncode == 0, result.stderr
    assert "Ordered by: internal time" in result.stdout and "wbc.py" in result.stdout


def test_run_refuses_bad_input_with_one_line(tmp_path: Path) -> None:
    one_line_error(
        upright("run", "walls"),
        "unknown scenario 'walls' (known: chair, g1-chair, g1-wall, g1-wall-50n, icub-wall, wall, wall-50n; "
        "a file needs a / or .toml",
    )
    one_line_error(upright("run", "wall", "--set", "initial.com_y=1"), "unknown key 'initial.com_y'")
    one_line_error(upright("run", "wall", "--set", "run.duration=abc"), "run.duration must be a number")
    one_line_error(upright("run", "wall", "--set", "run.duration=-1"), "run.duration must be in [0.01, 60], got -1")
    one_line_error(upright("run", "wall", "--set", "disturbance.push_force=[1, 2]"), "list of 3 numbers")
    one_line_error(upright("run", "wall", "--set", "novalue"), "expected KEY=VALUE")
    one_line_error(upright("run", "wall", "--set", "figures.cam=../x"), "figures.cam must be up to 8 lowercase")
    one_line_error(
        upright("run", "wall", "--set", "scene.wall_distance=1.4"), "out of the arms' reach: bring the wall nearer"
    )
    no_display = {"DISPLAY": "", "WAYLAND_DISPLAY": ""}
    one_line_error(
        upright("run", "wall", "--view", env=no_display),
        "--view needs a display (DISPLAY is not set): run without --view",
    )
    one_line_error(upright("run", str(tmp_path / "missing.toml")), "scenario file not found")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene\nkind = 1")
    one_line_error(upright("run", str(bad)), "not valid TOML")
    one_line_error(
        upright(
            "run", "wall", "--set", "contact.hands.max_normal_force=5", "--set", "contact.hands.min_normal_force=1"
        ),
        "cannot be held at rest: it exceeds the hand normal-force limit of 5 N",
    )


def test_list_shows_every_scenario_with_a_line() -> None:
    result = upright("list")
    assert result.returncode == 0
    lines = result.stdout.strip().splitlines()
    assert any(line.startswith("wall ") and "IV-B1" in line for line in lines)
    assert any(line.startswith("chair ") and "IV-B2" in line for line in lines)
    name_end = [len(line.split()[0]) for line in lines]
    columns = {len(line) - len(line[end:].lstrip()) for line, end in zip(lines, name_end, strict=True)}
    assert len(columns) == 1 and min(columns) > max(name_end)  # the descriptions in one column


def test_a_directory_named_like_a_scenario_does_not_shadow_it(tmp_path: Path) -> None:
    """`upright run chair` from a folder that holds a `chair/` directory (an earlier run's output) still loads
    the shipped scenario: a path is read only when it is a file."""
    (tmp_path / "chair").mkdir()
    result = subprocess.run(
        [sys.executable, "-c", "from upright.scenarios import load_scenario; print(load_scenario('chair').name)"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "chair"


def test_capture_prints_the_least_trunk_excursion_per_shove() -> None:
    """`upright capture talos`: the flywheel model's numbers, then per impulse the least base tilt forward
    and backward at the torso's height and through the CoM (`upright.capture`), '-' where no recovery exists."""
    result = upright("capture", "talos", "--impulses", "10,30,60")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert (
        lines[0].startswith("talos: 90.3 kg") and "J = 4.94 kg m^2" in lines[0] and "J_waist = 2.42 kg m^2" in lines[0]
    )
    assert "J_arms = 0.49 kg m^2" in lines[0]
    rows = {float(line.split()[0]): line.split()[1:] for line in lines[4:]}
    assert set(rows) == {10.0, 30.0, 60.0}
    assert all(float(x) < 1.0 for x in rows[10.0])  # a light shove: hardly any trunk
    at_torso, through_com = float(rows[30.0][0]), float(rows[30.0][2])
    assert at_torso > 30.0 > through_com  # the shove's own angular momentum costs tens of degrees
    assert rows[60.0] == ["-", "-", "-", "-"]  # beyond any recovery without a step
    rigid = upright("capture", "talos", "--impulses", "30", "--rigid-arms")
    assert rigid.returncode == 0, rigid.stderr
    assert "J_waist" in rigid.stdout and "J_arms" not in rigid.stdout
    assert float(rigid.stdout.splitlines()[-1].split()[1]) > at_torso + 1.0  # the elbows' flywheel helps


def test_capture_whole_body_prints_the_linear_body_s_bound_on_the_torso_and_the_pelvis() -> None:
    """`upright capture talos --whole-body`: the linearized whole body's joints, then per impulse the least
    base tilt forward and backward on the torso and on the pelvis; a flywheel-only option is refused in a line."""
    result = upright("capture", "talos", "--whole-body", "--impulses", "20")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "9 joints" in lines[0] and "torso_2_joint" in lines[0] and "upright.linear_body" in lines[1]
    row = lines[-1].split()
    assert float(row[0]) == 20.0 and all(float(x) < 1.0 for x in row[1:])  # a light shove: hardly any tilt
    refused = upright("capture", "talos", "--whole-body", "--rigid-arms")
    assert refused.returncode == 2 and refused.stderr.strip() == "upright: error: --whole-body takes no --rigid-arms"


def test_capture_whole_body_nonlinear_says_whether_each_recovery_holds() -> None:
    """`upright capture talos --whole-body --nonlinear`: below the table, one line per recovery played through
    the nonlinear dynamics (upright.recovery_check); without --whole-body a one-line error."""
    result = upright("capture", "talos", "--whole-body", "--nonlinear", "--impulses", "10")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    checked = lines[lines.index(NONLINEAR_HEADING) + 1 :]
    assert [line.split(":")[0] for line in checked] == [
        f"  10 N s on the {body} {way} ({angle} deg)"
        for body, angle in (("torso", "0.1"), ("pelvis", "0.0"))
        for way in ("forward", "backward")
    ]
    assert all(": holds: the CoP " in line and "(the soles -0.113 to +0.100)" in line for line in checked)
    refused = upright("capture", "talos", "--nonlinear")
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        "upright: error: --nonlinear plays the whole-body recovery through the nonlinear dynamics: add --whole-body"
    )


def test_recover_says_in_one_line_what_it_needs_or_what_it_did() -> None:
    """`upright recover`: without crocoddyl (as in .venv) a one-line error naming `make ocp-venv`; with it (as in
    .venv-ocp, `make test-ocp`) the plan's and the play's lines."""
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        result = upright("recover", "talos", "--impulse", "-10")
        assert result.returncode == 2 and result.stdout == ""
        assert len(result.stderr.splitlines()) == 1 and "make ocp-venv" in result.stderr
        return
    result = upright("recover", "talos", "--impulse", "-10", "--horizon", "0.5", "--iterations", "20")
    assert result.returncode == 0, result.stderr
    assert "  plan       converged" in result.stdout
    assert "  touched    the feet only" in result.stdout
    assert "  recovered  True" in result.stdout


def test_recover_via_refuses_in_one_line_a_continuation_that_is_not_one() -> None:
    """`upright recover --via`: every step a shove of --impulse's sign and smaller, or a one-line error before
    anything is solved (also without crocoddyl, as in .venv)."""
    for via, impulse in (("20,35", "30"), ("-20", "30"), ("20,x", "30"), ("0", "30"), ("10", "-30")):
        result = upright("recover", "talos", "--impulse", impulse, "--via", via)
        assert result.returncode == 2 and result.stdout == "", (via, result.stderr)
        assert len(result.stderr.splitlines()) == 1 and "--via must be" in result.stderr, (via, result.stderr)


def test_recover_via_solves_each_easier_shove_first() -> None:
    """With crocoddyl (`make test-ocp`): a --via step's line, then the shove's plan and play, as without it."""
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        pytest.skip("upright recover needs crocoddyl (make ocp-venv)")
    args = ("--horizon", "0.5", "--iterations", "20")
    result = upright("recover", "talos", "--impulse", "-10", "--via", "-5", *args)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    via = [i for i, line in enumerate(lines) if line.startswith("  via -5 N s: ")]
    plan = [i for i, line in enumerate(lines) if line.startswith("  plan       ")]
    assert len(via) == 1 and len(plan) == 1 and via[0] < plan[0], result.stdout
    assert "first for -5 N s" in lines[via[0] - 1]
    assert "  recovered  True" in result.stdout


def _synthetic_run(
    path: Path,
    robot: str,
    t: list[float],
    x: list[float],
    xdot: list[float],
    cam: list[float],
    q: np.ndarray | None = None,
    v: np.ndarray | None = None,
) -> Path:
    """A run folder as `upright run` writes it, with only what `upright capture --from` and `load_run` read
    (and, given, the true configurations ``q`` and velocities ``v`` per tick that `--whole-body` reads)."""
    path.mkdir()
    n = len(t)
    zeros3 = np.zeros((n, 3))
    com, vel, l_c = zeros3.copy(), zeros3.copy(), zeros3.copy()
    com[:, 0], com[:, 2], vel[:, 0], l_c[:, 1] = x, 0.88, xdot, cam
    arrays = {k: zeros3 for k in ("dcm", "vrp", "com_ref", "dcm_ref", "vrp_ref")} | ({} if v is None else {"v": v})
    np.savez(path / "log.npz", t=np.array(t), q=np.zeros((n, 7)) if q is None else q, phase=np.zeros(n), com=com,
             com_velocity=vel, cam=l_c, **arrays)  # fmt: skip
    events = {"push_start": 0.1, "switch": t[2], "settled": None}
    metrics = {"complete": True, "scenario": {"robot": {"name": robot}}, "events": events}
    (path / "metrics.json").write_text(json.dumps(metrics))
    return path


def test_capture_from_a_run_bounds_the_state_it_reached(tmp_path: Path) -> None:
    """`upright capture talos --from RUN --at EVENT|T`: the least base tilt from the run's CoM, CoM velocity
    and angular momentum at the first tick at or after that time. A state at rest over the feet needs no trunk;
    the state a 30 N s shove at the torso leaves (CoM over the feet moving at I/m, L = I times the lever) needs what
    the shove table says for it (the same bound reached from the impulse instead of from a state)."""
    lever = 0.41  # m, about the torso's (the table's default)
    table = upright("capture", "talos", "--impulses", "30", "--lever", str(lever))
    assert table.returncode == 0, table.stderr
    forward = float(table.stdout.splitlines()[4].split()[1])
    mass = float(table.stdout.splitlines()[0].split()[1])
    run = _synthetic_run(
        tmp_path / "run", "talos", [0.0, 0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 30.0 / mass, 0.0],
        [0.0, 0.0, 30.0 * lever, 0.0],
    )  # fmt: skip
    at_rest = upright("capture", "talos", "--from", str(run), "--at", "0.1")
    assert at_rest.returncode == 0, at_rest.stderr
    assert at_rest.stdout.splitlines()[-1].endswith(": 0.0 deg")
    shoved = upright("capture", "talos", "--from", str(run), "--at", "switch")
    assert shoved.returncode == 0, shoved.stderr
    assert "at 0.200 s (switch)" in shoved.stdout
    assert forward > 40.0 and float(shoved.stdout.splitlines()[-1].split()[-2]) == pytest.approx(forward, abs=0.15)
    assert upright("capture", "talos", "--from", str(run), "--at", "0.15").stdout == shoved.stdout.replace(
        " (switch)", ""
    )  # the first tick at or after 0.15 s
    one_line_error(upright("capture", "g1", "--from", str(run)), "the run is of 'talos', not 'g1'")
    one_line_error(upright("capture", "talos", "--from", str(run), "--at", "settled"), "the run has no settled event")
    one_line_error(upright("capture", "talos", "--from", str(run), "--at", "2"), "the run covers 0.000 to 0.300 s")
    one_line_error(upright("capture", "talos", "--from", str(tmp_path)), "no log.npz")


def test_capture_whole_body_from_a_run_bounds_the_state_it_reached(tmp_path: Path, talos: RobotModel) -> None:
    """`upright capture talos --whole-body --from RUN --at T`: the motions' coordinates of the run's true state
    (`upright.linear_body.state_coordinates`), the angular momentum they carry beside the run's, and the least
    base tilt from there: none needed at rest, and from standing moving as a 25 N s shove on the torso leaves it,
    what `least_base_tilt` gives for that state."""
    import pinocchio as pin

    from upright.linear_body import least_base_tilt, linear_body, shove_rate, state_coordinates

    body = linear_body(talos, 0.01)
    q0, rate = talos.standing_configuration(), shove_rate(body, talos, 25.0)
    v = body.velocity @ rate
    data = talos.model.createData()
    pin.computeCentroidalMomentum(talos.model, data, q0, v)
    path = _synthetic_run(
        tmp_path / "run", "talos", [0.0, 0.1, 0.2], [0.0] * 3, [0.0] * 3, [0.0, 0.0, float(data.hg.angular[1])],
        q=np.tile(q0, (3, 1)), v=np.vstack([np.zeros((2, talos.nv)), v]),
    )  # fmt: skip
    at_rest = upright("capture", "talos", "--whole-body", "--from", str(path), "--at", "0.1")
    assert at_rest.returncode == 0, at_rest.stderr
    assert "from the run at 0.100 s: com_x +0.006 m (+0.00)" in at_rest.stdout  # standing's CoM, 6 mm ahead
    assert (
        at_rest.stdout.splitlines()[-1]
        == "least base tilt that recovers it without a step (upright.linear_body): 0.0 deg"
    )
    shoved = upright("capture", "talos", "--whole-body", "--from", str(path), "--at", "switch")
    assert shoved.returncode == 0, shoved.stderr
    lines = shoved.stdout.splitlines()
    assert "at 0.200 s (switch)" in lines[1] and "note:" not in shoved.stdout
    carried, runs = (float(w) for w in lines[2].replace(",", "").split() if w[0] in "+-")
    assert carried == pytest.approx(runs, abs=0.01) and carried > 5.0
    phi, start = state_coordinates(body, talos, q0, v)
    expected = math.degrees(least_base_tilt(body, start, start_phi=phi).peak_angle)
    assert float(lines[-1].split()[-2]) == pytest.approx(expected, abs=0.05) and expected > 5.0
    one_line_error(upright("capture", "talos", "--whole-body", "--from", str(path), "--impulses", "30"), "--impulses")


def test_the_run_summary_says_when_the_arm_swing_played_from_the_log() -> None:
    from upright.cli import _arm_swing_row

    t = np.arange(6) * 0.001
    assert _arm_swing_row({"t": t, "arm_swing": np.array([0.0, 0.0, 0.3, 0.8, 0.8, 0.0])}) == [
        ("arm swing", "from 0.002 s, amplitude 0.80")
    ]
    assert _arm_swing_row({"t": t, "arm_swing": np.zeros(6)}) == []
    assert _arm_swing_row({"t": t}) == []  # a log written before the swing

"""The ``upright`` command line.

    upright robots                               list the robots
    upright check-robot NAME                     what a robot's spec must pass before any scenario
    upright export-mjcf SCENARIO [--set K=V]... -o FILE   the scenario's robot, scene, start as MJCF
    upright replay RUN_DIR [--port P]            a finished run in 3D in the browser
    upright hold SCENE [--out DIR] [--no-video]  hold the standing pose with gravity compensation + joint PD
    upright bench [--ticks N] [--standup S] [--json] [--profile]   time the controller tick
    upright list                                 the shipped scenarios
    upright run SCENARIO [--out DIR] [--set KEY=VALUE]... [--no-video] [--view]   stand up, write outputs
    upright sweep SCENARIO [--grid KEY=START:STOP:N]... [--random PROFILE] [--trials N] [--set KEY=VALUE]...
                  [--workers K | --ray ADDRESS] [--out DIR] [--resume | --overwrite]   maps and campaigns
    upright sweep --profiles                     the randomization profiles

A user mistake prints one line ``upright: error: ...`` and exits with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import typing
from collections.abc import Sequence
from pathlib import Path

from upright.errors import UprightError
from upright.outputs import check_output_path, results_dir, write_file
from upright.physics import GRAVITY
from upright.robots import ROBOTS
from upright.scenarios.config import MIN_DURATION
from upright.sim.scene import SCENE_KINDS

if typing.TYPE_CHECKING:
    import numpy as np

    from upright.capture import Flywheel
    from upright.linear_body import BodyRecovery, LinearBody
    from upright.model import RobotModel

EXIT_USAGE = 2
DEFAULT_IMPULSES = "10,15,20,25,30,35,40"  # N s, the shoves `upright capture` tries
FAR_FROM_STANDING = (0.2, 0.05)  # rad, m: a run's state this far from standing makes the whole-body bound rough
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command whose reader went away


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line error of every other user mistake (not usage + error on two lines)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_USAGE, f"upright: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="upright", description="Agile standing-up of humanoids (3D DCM).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("robots", help="list the robots")

    check = sub.add_parser(
        "check-robot", help="check a robot's spec: models agree, frames, standing 5 s, wall leans at rest"
    )
    check.add_argument("name", metavar="NAME", help=f"a registered robot ({', '.join(sorted(ROBOTS))})")
    capture = sub.add_parser(
        "capture",
        help="the least base tilt with which a robot could recover shoves without a step (a bound)",
    )
    capture.add_argument("name", metavar="NAME", help=f"a registered robot ({', '.join(sorted(ROBOTS))})")
    capture.add_argument(
        "--impulses",
        default=None,
        metavar="N_S,...",
        help="shoves to try (N s, comma-separated; default: 10,15,20,25,30,35,40)",
    )
    capture.add_argument(
        "--cop-margin", type=float, default=0.01, metavar="M", help="the soles' CoP margin (m; default: 0.01)"
    )
    capture.add_argument(
        "--lever",
        type=float,
        default=None,
        metavar="M",
        help="height of the shove above the CoM (m; default: the torso link's CoM, where scenario pushes act)",
    )
    capture.add_argument(
        "--dcm-margin",
        type=float,
        default=0.0,
        metavar="M",
        help="keep the DCM this far inside the usable CoP range from --margin-after on (m; default: 0, only its end "
        "in the range)",
    )
    capture.add_argument(
        "--margin-after", type=float, default=0.3, metavar="T", help="with --dcm-margin: from when (s; default: 0.3)"
    )
    capture.add_argument(
        "--rigid-arms",
        action="store_true",
        help="hold the arms rigid on the trunk (the bound without the arms' flywheel, for comparison)",
    )
    capture.add_argument(
        "--whole-body",
        action="store_true",
        help="the whole body's sagittal dynamics linearized at standing, every joint's torque bounded "
        "(upright.linear_body), instead of the flywheels; shoves on the torso and on the pelvis, or with --from "
        "a run's state",
    )
    capture.add_argument(
        "--velocity-limits",
        action="store_true",
        help="hold every joint within its URDF velocity limit (a real motor's; the simulator does not enforce them)",
    )
    capture.add_argument(
        "--nonlinear",
        action="store_true",
        help="with --whole-body: play each recovery through the nonlinear dynamics with the soles held "
        "(upright.recovery_check) and say whether it holds: its poses, CoP and torques",
    )
    capture.add_argument(
        "--from",
        dest="from_run",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="instead of shoves: from the state a run (a folder of `upright run`) reached at --at",
    )
    capture.add_argument(
        "--at",
        default=None,
        metavar="T|EVENT",
        help="with --from: a time (s) or an event of the run (push_start, hand_detach_left, hand_detach_right, "
        "seat_off, switch, settled; default: switch)",
    )
    recover = sub.add_parser(
        "recover",
        help="solve a whole-body optimal recovery of a shove without a step (Crocoddyl) and play it in MuJoCo",
    )
    recover.add_argument("name", metavar="NAME", help=f"a registered robot ({', '.join(sorted(ROBOTS))})")
    recover.add_argument(
        "--impulse", type=float, required=True, metavar="N_S", help="the shove along x (N s; > 0 forward, < 0 back)"
    )
    recover.add_argument(
        "--body", default=None, metavar="LINK", help="the link shoved, 0.1 s (default: the torso, as scenario pushes)"
    )
    recover.add_argument(
        "--cop-margin", type=float, default=0.01, metavar="M", help="the soles' CoP margin (m; default: 0.01)"
    )
    recover.add_argument("--horizon", type=float, default=1.5, metavar="T", help="the plan's length (s; default: 1.5)")
    recover.add_argument(
        "--iterations", type=int, default=600, metavar="N", help="the solver's iterations at most (default: 600)"
    )
    recover.add_argument(
        "--no-velocity-limits",
        action="store_true",
        help="let the joints pass their URDF velocity limits (the simulator does not enforce them)",
    )
    recover.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="write the plan (xs, us, gains: .npz) to FILE"
    )
    recover.add_argument(
        "--warm",
        type=Path,
        default=None,
        metavar="FILE",
        help="start the solver from a plan --out wrote (e.g. an easier shove's: continuation) instead of standing",
    )
    recover.add_argument(
        "--via",
        default=None,
        metavar="N_S,...",
        help="solve these easier shoves first (N s, comma-separated, the sign of --impulse, smaller), each plan "
        "starting the next solve, the last the shove of --impulse: a continuation, e.g. 20,25,27.5 for 30 "
        "(backward with an equals sign: --via=-20,-25)",
    )
    recover.add_argument(
        "--swing-out",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="write the plan's arm motion as an arm swing, a scenario's [arm_swing] motion",
    )
    export = sub.add_parser(
        "export-mjcf",
        help="write a scenario's simulated robot and scene, at its starting posture, as an MJCF file",
    )
    export.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="a name from `upright list` or a scenario .toml file (a scene kind "
        f"with --scene-only: {', '.join(SCENE_KINDS)})",
    )
    export.add_argument("-o", "--output", type=Path, required=True, help="MJCF file to write")
    export.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, as for `upright run`",
    )
    export.add_argument(
        "--scene-only",
        action="store_true",
        help="the bare scene kind SCENARIO with its defaults and no keyframe (not a scenario)",
    )
    export.add_argument("--robot", default="talos", help="with --scene-only: the robot (default: talos)")

    replay = sub.add_parser("replay", help="serve a finished run as a 3D replay in the browser (viser)")
    replay.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a folder written by `upright run`")
    replay.add_argument("--port", type=int, default=8080, help="HTTP port on localhost (default: 8080)")
    replay.add_argument("--time", type=float, default=None, help="start at this time of the run (s)")
    replay.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="write a self-contained page that plays the run, and exit",
    )

    hold = sub.add_parser("hold", help="hold the standing pose (gravity compensation + joint PD baseline)")
    hold.add_argument("scene", metavar="SCENE", help=f"one of: {', '.join(SCENE_KINDS)}")
    hold.add_argument("--robot", default="talos", help="robot name (default: talos)")
    hold.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default: 5)")
    hold.add_argument("--out", type=Path, default=None, help="output folder (default: runs/hold-SCENE)")
    hold.add_argument("--no-video", action="store_true", help="do not render the video")
    hold.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    sub.add_parser("list", help="list the shipped scenarios")
    run = sub.add_parser("run", help="run a standing-up scenario; write metrics, log, plots and video")
    run.add_argument("scenario", metavar="SCENARIO", help="a name from `upright list`, or a scenario .toml file")
    run.add_argument("--out", type=Path, default=None, help="output folder (default: runs/SCENARIO)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key (dotted path, TOML value), e.g. --set initial.com_x=0.22",
    )
    run.add_argument("--no-video", action="store_true", help="do not render the video")
    run.add_argument("--no-plots", action="store_true", help="do not draw the plots")
    run.add_argument("--view", action="store_true", help="watch the run in MuJoCo's viewer (needs a display)")
    run.add_argument("--overwrite", action="store_true", help="replace the results already in --out")

    sweep = sub.add_parser(
        "sweep",
        help="run a scenario over a grid and/or randomized trials: success rates, feasibility map",
        description="Run many trials of a scenario (each one `upright run` without video or plots) over a grid "
        "of keys and/or draws of a randomization profile; write trials.parquet, summary.json and map.png.",
    )
    sweep.add_argument("scenario", metavar="SCENARIO", nargs="?", help="a name from `upright list`, or a .toml file")
    sweep.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=START:STOP:N",
        help="sweep a key over N evenly spaced values, both ends included (up to 3 keys: a Cartesian grid)",
    )
    sweep.add_argument("--random", metavar="PROFILE", default=None, help="draw each trial from a profile (--profiles)")
    sweep.add_argument("--trials", type=int, default=1, help="trials per grid cell (default: 1)")
    sweep.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="as for `upright run`"
    )
    sweep.add_argument("--seed", type=int, default=0, help="the sweep seed; each trial's seed derives from it")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="local processes (default: the machine's cores)")
    where.add_argument("--ray", metavar="ADDRESS", default=None, help="run on a Ray cluster (host:port or auto)")
    sweep.add_argument("--out", type=Path, default=None, help="output folder (default: sweeps/SCENARIO)")
    again = sweep.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="run only the trials not yet in --out")
    again.add_argument("--overwrite", action="store_true", help="replace the sweep in --out")
    sweep.add_argument("--profiles", action="store_true", help="list the shipped randomization profiles and exit")

    bench = sub.add_parser("bench", help="time each stage of the controller tick (two-hand wall lean)")
    bench.add_argument("--ticks", type=int, default=5000, help="control ticks to time (default: 5000)")
    bench.add_argument("--json", action="store_true", help="print the figures as JSON")
    bench.add_argument(
        "--standup",
        type=float,
        default=1.5,
        metavar="SECONDS",
        help="also time this much of the wall scenario's standing-up ticks (default: 1.5; 0: skip)",
    )
    bench.add_argument(
        "--profile", action="store_true", help="print the functions that take the tick's time (cProfile) instead"
    )
    return parser


def _cmd_list() -> int:
    from upright.scenarios import describe, scenario_names

    names = scenario_names()
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:{width}s}  {describe(name)}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from upright.scenarios import load_scenario
    from upright.scenarios.run import print_progress, run_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    out: Path = check_output_path(args.out if args.out is not None else Path("runs") / scenario.name)
    with results_dir(out, overwrite=args.overwrite) as tmp:
        print(f"running {scenario.name}: {scenario.description}")
        result = run_scenario(
            scenario, tmp, video=not args.no_video, plots=not args.no_plots, view=args.view, progress=print_progress
        )
    for note in result.notes:
        print(f"  note: {note}")
    m = result.metrics
    ev = m.events
    causes = ", ".join(f"{k}: {v}" for k, v in sorted(ev.detach_cause.items())) or "-"

    def fmt(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f} s"

    peak_at = "" if m.max_base_tilt_time is None else f" at {m.max_base_tilt_time:.2f} s"
    tilt = m.max_foot_tilt_after_push_deg
    after = "" if tilt is None else f" ({tilt:.2f} from the push on)"
    rows = [
        ("success", str(m.success) + ("" if m.success else f"  ({m.failure_reason})")),
        ("push start", fmt(ev.push_start)),
        ("hands detach (L / R)", f"{fmt(ev.hand_detach_left)} / {fmt(ev.hand_detach_right)}  ({causes})"),
        *([("seat-off", fmt(ev.seat_off))] if ev.seat_off is not None else []),
        ("switch", fmt(ev.switch)),
        ("settled", fmt(ev.settled)),
        *_arm_swing_row(result.log),
        ("peak CoM force x", f"{m.peak_com_wrench_x:.1f} N  ({m.max_com_acc_x / GRAVITY:.2f} m g)"),
        (
            "max CoM acceleration x",
            f"{m.max_com_acc_x:.2f} m/s^2 planned (QP), {m.max_com_acc_x_measured:.2f} measured",
        ),
        ("max CoM speed x", f"{m.max_com_vel_x:.3f} m/s"),
        ("max |tau| / limit", f"{m.max_torque_ratio:.3f}"),
        ("max tilt", f"base {m.max_base_tilt_deg:.1f} deg{peak_at}, soles {m.max_foot_tilt_deg:.2f} deg{after}"),
        ("QP failures", str(m.qp_failures)),
        ("final CoM", "[" + ", ".join(f"{x:.3f}" for x in m.final_com) + "] m"),
        ("wall time", f"{m.wall_time:.1f} s for {m.sim_time:.1f} s simulated"),
    ]
    for key, value in rows:
        print(f"  {key:24s} {value}")
    for path in result.written:
        print(f"  wrote {out / path.name}")
    return 0 if m.success else 1


def _arm_swing_row(log: dict[str, np.ndarray]) -> list[tuple[str, str]]:
    """The run summary's line for the arm swing (`upright.control.arm_swing`), from the log: when it first
    played and at what amplitude; none where it never did."""
    amplitude = log.get("arm_swing")
    if amplitude is None or not amplitude.any():
        return []
    start = float(log["t"][(amplitude > 0.0).argmax()])
    return [("arm swing", f"from {start:.3f} s, amplitude {float(amplitude.max()):.2f}")]


def _cmd_sweep(args: argparse.Namespace) -> int:
    from upright.sweep.engine import Progress, run_sweep
    from upright.sweep.plan import Plan, SweepSpec
    from upright.sweep.report import print_profiles, print_report, print_start

    if args.profiles:
        print_profiles()
        return 0
    if args.scenario is None:
        raise UprightError("sweep: give a SCENARIO (a name from `upright list` or a .toml file), or --profiles")
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if args.ray is None and not 1 <= workers <= 512:
        raise UprightError(f"--workers must be from 1 to 512, got {workers}")
    spec = SweepSpec(
        scenario=args.scenario,
        grid=tuple(args.grid),
        profile=args.random,
        trials=args.trials,
        sets=tuple(args.overrides),
        seed=args.seed,
    )
    name = Path(args.scenario).stem
    out: Path = args.out or Path("sweeps") / name
    progress: list[Progress] = []

    def on_start(plan: Plan, todo: int) -> None:
        print_start(plan, todo, out, "Ray " + args.ray if args.ray else f"{workers} local workers")
        progress.append(Progress(len(plan.trials), len(plan.trials) - todo))

    try:
        result = run_sweep(
            spec,
            out,
            workers=workers,
            ray_address=args.ray,
            resume=args.resume,
            overwrite=args.overwrite,
            on_row=lambda row: progress[0].update(row),
            on_start=on_start,
        )
    except KeyboardInterrupt:
        done = progress[0].done if progress else 0
        print(f"\nupright: interrupted; {done} finished trials kept in {out}; --resume runs the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    print_report(result)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from upright.bench import format_bench, run_bench

    if args.ticks < 100:
        raise UprightError(f"--ticks must be at least 100, got {args.ticks}")
    if not 0.0 <= args.standup <= 10.0:
        raise UprightError(f"--standup must be between 0 and 10 s, got {args.standup}")
    if args.profile:
        from upright.bench import profile_bench

        print(profile_bench(args.ticks))
        return 0
    result = run_bench(args.ticks, standup_duration=args.standup)
    print(json.dumps(result.as_json(), indent=2) if args.json else format_bench(result))
    return 0


def _cmd_robots() -> int:
    from upright.robots import get_robot_spec

    for name in sorted(ROBOTS):
        spec = get_robot_spec(name)
        print(f"{name:8s} {spec.urdf.name}  ({len(spec.actuated_joints)} actuated joints)")
    return 0


def _cmd_capture(args: argparse.Namespace) -> int:
    """Print `upright.capture`'s least base tilt per shove, forward and backward, at the lever and
    through the CoM."""
    from upright.capture import (
        CAPTURE_HORIZON,
        CaptureError,
        least_trunk_excursion,
        margin_fits,
        push_lever,
        robot_flywheel,
    )
    from upright.model import RobotModel
    from upright.robots import get_robot_spec

    if args.from_run is not None and (args.impulses is not None or args.lever is not None):
        raise CaptureError("--from bounds a run's state: it takes no --impulses or --lever")
    if args.from_run is None and args.at is not None:
        raise CaptureError("--at needs --from RUN_DIR")
    if args.nonlinear and not args.whole_body:
        raise CaptureError("--nonlinear plays the whole-body recovery through the nonlinear dynamics: add --whole-body")
    impulses = _numbers(args.impulses or DEFAULT_IMPULSES, "--impulses")
    if not impulses or min(impulses) <= 0.0 or not 0.0 <= args.cop_margin < 0.05:
        raise CaptureError("--impulses must be > 0 N s and --cop-margin within [0, 0.05) m")
    if args.whole_body:
        return _capture_whole_body(args, impulses)
    run = _capture_run(args) if args.from_run is not None else None
    robot = RobotModel(get_robot_spec(args.name), with_geometry=run is None)
    model = robot_flywheel(robot, args.cop_margin, arms=not args.rigid_arms, velocity_limits=args.velocity_limits)
    lo, hi = model.cop_range
    if not margin_fits(model, args.dcm_margin, args.margin_after):
        raise CaptureError(
            f"--dcm-margin must be within [0, {(hi - lo) / 2.0:.3f}) m (half the CoP range) and --margin-after "
            f"within [0, {CAPTURE_HORIZON:g}] s (the horizon)"
        )
    joints = [
        f"J_{j.name} = {j.inertia:.2f} kg m^2 ({j.max_moment:.1f} N m, {j.angle_range[0]:+.2f} to "
        f"{j.angle_range[1]:+.2f} rad)"
        for j in model.joints
    ]
    print(
        f"{args.name}: {model.mass:.1f} kg, CoM {model.height:.3f} m above the soles, CoP {lo:+.3f} to {hi:+.3f} m; "
        f"L = J theta' + sum_j J_j phi_j' + K c' with J = {model.inertia:.2f} kg m^2 (the base turning, the CoM "
        f"still; the hips' pitch {model.max_moment:.0f} N m), K = {model.com_momentum:.2f} N m s per m/s (the CoM "
        "moving), "
        + (", ".join(joints) if joints else "no joint pitching the upper body or the arms")
        + ("" if model.rate_limits is None else f"; {len(model.rate_limits.names)} joints within their velocity limits")
    )
    margin = {"dcm_margin": args.dcm_margin, "margin_after": args.margin_after}
    if run is not None:
        return _capture_from_run(model, *run, **margin)
    lever = push_lever(robot) if args.lever is None else args.lever
    print("least base tilt (deg) that recovers the shove without a step; '-': none within 90 deg (upright.capture)")
    print(f"  impulse    {lever:.2f} m above the CoM     through the CoM")
    print("  (N s)      forward   backward          forward   backward")

    def cell(impulse: float, arm: float, sign: float) -> str:
        rec = least_trunk_excursion(model, model.shove(sign * impulse, arm), **margin)
        return f"{math.degrees(rec.peak_angle):7.1f}" if rec.feasible else "      -"

    for impulse in impulses:
        row = [cell(impulse, arm, sign) for arm in (lever, 0.0) for sign in (1.0, -1.0)]
        print(f"  {impulse:6.1f}    {row[0]}   {row[1]}          {row[2]}   {row[3]}")
    return 0


def _capture_whole_body(args: argparse.Namespace, impulses: list[float]) -> int:
    """Print `upright.linear_body`'s least base tilt per shove, forward and backward, on the torso and on the
    pelvis (each at its body's CoM, where scenario pushes act)."""
    from upright.capture import CaptureError
    from upright.linear_body import least_base_tilt, linear_body, shove_rate
    from upright.model import RobotModel
    from upright.robots import get_robot_spec

    others = {
        "--lever": args.lever is not None,
        "--dcm-margin": args.dcm_margin != 0.0,
        "--rigid-arms": args.rigid_arms,
    }
    if any(others.values()):
        raise CaptureError(f"--whole-body takes no {', '.join(k for k, v in others.items() if v)}")
    tick = _run_tick(args) if args.from_run is not None else None
    robot = RobotModel(get_robot_spec(args.name), with_geometry=True)
    body = linear_body(robot, args.cop_margin, velocity_limits=args.velocity_limits)
    lo, hi = body.cop_range
    print(
        f"{args.name}: {body.mass:.1f} kg, CoM {body.height:.3f} m above the soles, CoP {lo:+.3f} to {hi:+.3f} m; "
        f"the motions {', '.join(body.motions)} (the CoM's height held) driven by {len(body.joints)} joints "
        f"({', '.join(body.joints)}) at 75 % of their effort"
        + (
            f" and within their URDF velocity limits ({', '.join(f'{w:.1f}' for w in body.velocity_limit)} rad/s)"
            if args.velocity_limits
            else ""
        )
    )
    if tick is not None:
        return _whole_body_from_run(robot, body, *tick, nonlinear=args.nonlinear)
    print("least base tilt (deg) that recovers the shove without a step; '-': none within 90 deg (upright.linear_body)")
    print("  impulse    on the torso              on the pelvis")
    print("  (N s)      forward   backward        forward   backward")

    checks: list[str] = []

    def cell(impulse: float, link: str | None) -> str:
        rec = least_base_tilt(body, shove_rate(body, robot, impulse, link))
        if not rec.feasible:
            return "      -"
        if args.nonlinear:
            where = f"{'on the pelvis' if link else 'on the torso'} {'forward' if impulse > 0 else 'backward'}"
            checks.append(f"  {abs(impulse):.0f} N s {where} ({math.degrees(rec.peak_angle):.1f} deg): ")
            checks[-1] += _checked(body, robot, rec)
        return f"{math.degrees(rec.peak_angle):7.1f}"

    for impulse in impulses:
        row = [cell(sign * impulse, link) for link in (None, robot.base_link) for sign in (1.0, -1.0)]
        print(f"  {impulse:6.1f}    {row[0]}   {row[1]}        {row[2]}   {row[3]}", flush=True)
    if checks:
        print(NONLINEAR_HEADING)
        print("\n".join(checks))
    return 0


NONLINEAR_HEADING = "each recovery played through the nonlinear dynamics, the soles held (upright.recovery_check):"


def _checked(body: LinearBody, robot: RobotModel, recovery: BodyRecovery) -> str:
    """One line: whether ``recovery`` holds in the nonlinear body (`upright.recovery_check.check_recovery`), and
    its CoP, normal force and torques up to where it stops holding."""
    from upright.recovery_check import check_recovery

    check = check_recovery(body, robot, recovery)
    lo, hi = check.sole_range
    verdict = "holds: " if check.holds else "does not hold: "
    if check.lost_at is not None:
        verdict += f"{check.lost_because} at {check.lost_at:.3f} s"
        if not len(check.t):
            return verdict
        verdict += "; until then "
    return (
        f"{verdict}the CoP {check.cop.min():+.3f} to {check.cop.max():+.3f} m (the soles {lo:+.3f} to {hi:+.3f}), "
        f"the normal force {check.normal_force.min():.0f} to {check.normal_force.max():.0f} N, the largest "
        f"|torque|/effort {check.torque_ratio.max():.2f} ({check.torque_joint})"
    )


def _whole_body_from_run(
    robot: RobotModel,
    body: LinearBody,
    label: str,
    t: float,
    log: dict[str, np.ndarray],
    k: int,
    *,
    nonlinear: bool = False,
) -> int:
    """Print `upright.linear_body`'s least base tilt from the state a recorded run reached at its tick ``k``
    (`_run_tick`): its motions' coordinates (`state_coordinates`) and the angular momentum they carry against
    the run's."""
    from upright.linear_body import least_base_tilt, state_coordinates

    phi, rate = state_coordinates(body, robot, log["q"][k], log["v"][k])
    shown = ", ".join(
        f"{name} {value:+.3f} {'m' if name.startswith('com') else 'rad'} ({speed:+.2f})"
        for name, value, speed in zip(body.motions, phi, rate, strict=True)
    )
    print(f"from the run at {t:.3f} s{label}: {shown} (their rates in brackets; per s)")
    print(
        f"  the angular momentum about y they carry {float(body.momentum @ rate):+.2f} N m s, the run's "
        f"{float(log['cam'][k, 1]):+.2f} (the rest is outside the model); the CoM's height held"
    )
    far = [
        name
        for name, value in zip(body.motions, phi, strict=True)
        if abs(value) > (FAR_FROM_STANDING[1] if name.startswith("com") else FAR_FROM_STANDING[0])
    ]
    if far:
        print(
            f"  note: {', '.join(far)} beyond {math.degrees(FAR_FROM_STANDING[0]):.0f} deg or "
            f"{FAR_FROM_STANDING[1] * 100:.0f} cm from standing, where the model is linearized: a rough figure"
        )
    rec = least_base_tilt(body, rate, start_phi=phi)
    bound = f"{math.degrees(rec.peak_angle):.1f} deg" if rec.feasible else "none within 90 deg"
    print(f"least base tilt that recovers it without a step (upright.linear_body): {bound}")
    if nonlinear and rec.feasible:
        played = "played through the nonlinear dynamics, the soles held (upright.recovery_check), it"
        print(f"{played} {_checked(body, robot, rec)}")
    return 0


def _capture_run(args: argparse.Namespace) -> tuple[str, float, float, float, float]:
    """``(label, t, x, xdot, L_y)`` of the run ``args.from_run`` at ``args.at`` (`_run_tick`): the simulator's
    true CoM along x, its velocity and the centroidal angular momentum about y."""
    label, t, log, k = _run_tick(args)
    return label, t, float(log["com"][k, 0]), float(log["com_velocity"][k, 0]), float(log["cam"][k, 1])


def _run_tick(args: argparse.Namespace) -> tuple[str, float, dict[str, np.ndarray], int]:
    """``(label, t, log, k)``: the log of the run ``args.from_run`` and its first tick ``k`` at or after
    ``args.at`` (a time or an event; label: the event's name in brackets, or empty); a `CaptureError` where the
    run is not ``args.name``'s, or the time is not in it."""
    import numpy as np

    from upright.capture import CaptureError
    from upright.replay import ReplayError, load_run

    try:
        run = load_run(args.from_run)
    except ReplayError as exc:
        raise CaptureError(str(exc)) from None
    robot = run.scenario.get("robot")
    robot_name = robot.get("name") if isinstance(robot, dict) else None
    if robot_name != args.name:
        raise CaptureError(f"{args.from_run}: the run is of {robot_name!r}, not {args.name!r}")
    at = args.at or "switch"
    if at in run.events:
        when = run.events[at]
        if when is None:
            raise CaptureError(f"{args.from_run}: the run has no {at} event")
        label = f" ({at})"
    else:
        try:
            when = float(at)
        except ValueError:
            raise CaptureError(f"--at must be a time (s) or one of {', '.join(run.events)}, got {at!r}") from None
        label = ""
    t = run.log["t"]
    if not t[0] <= when <= t[-1]:
        raise CaptureError(f"--at {at}: the run covers {t[0]:.3f} to {t[-1]:.3f} s")
    k = int(np.searchsorted(t, when - 1e-9))
    return label, float(t[k]), run.log, k


def _capture_from_run(model: Flywheel, label: str, t: float, x: float, xdot: float, cam: float, **margin: float) -> int:
    """Print the least base tilt from a run's state (`_capture_run`); ``margin``: `least_trunk_excursion`'s
    ``dcm_margin`` and ``margin_after``."""
    from upright.capture import Start, least_trunk_excursion

    xi = model.dcm(x, xdot)
    rec = least_trunk_excursion(model, Start(x, xdot, cam), **margin)
    bound = f"{math.degrees(rec.peak_angle):.1f} deg" if rec.feasible else "none within 90 deg"
    print(f"from the run at {t:.3f} s{label}: CoM x {x:+.3f} m, {xdot:+.3f} m/s, DCM {xi:+.3f} m, L_y {cam:+.2f} N m s")
    print(f"least base tilt that recovers it without a step (upright.capture): {bound}")
    return 0


def _numbers(text: str, option: str) -> list[float]:
    """The comma-separated numbers of ``option``'s value ``text``; an `UprightError` in one line otherwise."""
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise UprightError(f"{option} must be numbers separated by commas, got {text!r}") from None


def _continuation(impulse: float, via: str | None) -> list[float]:
    """The shoves ``upright recover --via`` solves before ``impulse`` (N s), checked: each of its sign and
    smaller; an `UprightError` in one line otherwise."""
    if via is None:
        return []
    steps = _numbers(via, "--via")
    if impulse == 0.0 or any(not (0.0 < x / impulse < 1.0) for x in steps):
        raise UprightError(f"--via must be shoves smaller than --impulse {impulse:g} and of its sign, got {via!r}")
    return steps


def _cmd_recover(args: argparse.Namespace) -> int:
    from upright import recovery_ocp
    from upright.model import RobotModel
    from upright.robots import get_robot_spec

    steps = _continuation(args.impulse, args.via)
    recovery_ocp.require_crocoddyl()
    config = recovery_ocp.OcpConfig(
        horizon=args.horizon,
        cop_margin=args.cop_margin,
        velocity_limits=not args.no_velocity_limits,
        iterations=args.iterations,
    )
    warm = recovery_ocp.load(args.warm) if args.warm is not None else None
    robot = RobotModel(get_robot_spec(args.name), with_geometry=True)
    shove = recovery_ocp.Shove(args.impulse, args.body)
    body = shove.body or robot.spec.torso_link
    print(
        f"{args.name}: {args.impulse:+g} N s on {body} over {shove.duration:g} s from {shove.start:g} s, "
        "standing on the floor under the standing balance"
    )
    print(
        f"solving {config.horizon:g} s of whole-body optimal control from {shove.end:g} s "
        f"(at most {config.iterations} iterations"
        + (
            f" each, first for {', '.join(f'{x:+g}' for x in steps)} N s, each plan starting the next solve)"
            if steps
            else ")"
        )
    )
    for step in (*steps, args.impulse):  # the continuation: each plan starts the next solve
        each = recovery_ocp.Shove(step, args.body)
        plan = recovery_ocp.solve(robot, recovery_ocp.shoved_state(robot, each), config, t0=each.end, warm=warm)
        warm = (plan.xs, plan.us)
        if each != shove:
            print(f"  via {step:+g} N s: {plan.summary()}, base pitch {plan.max_pitch:+.1f} deg at most")
    print(f"  plan       {plan.summary()}")
    print(
        f"             base pitch {plan.max_pitch:+.1f} deg at most; "
        f"the least sole normal force {plan.min_normal_force:.0f} N"
    )
    print(
        f"             past its limits by: CoP {plan.cop_excess * 1000:.1f} mm, "
        f"joint range {plan.limit_excess:.3f} rad, joint rate {plan.rate_excess:.2f} rad/s"
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        recovery_ocp.save(plan, args.out)
        print(f"  wrote {args.out}")
    if args.swing_out is not None:
        args.swing_out.parent.mkdir(parents=True, exist_ok=True)
        source = f"upright recover {args.name} --impulse {args.impulse:g} (its plan's arm joints every 0.02 s)"
        args.swing_out.write_text(recovery_ocp.arm_swing(robot, plan, source).to_toml())
        print(f"  wrote {args.swing_out}")
    played = recovery_ocp.play(robot, plan, shove)
    print(
        "played in MuJoCo (the standing balance, the plan's torques and feedback, the standing balance from its end):"
    )
    print(f"  base tilt  {played.max_base_tilt:.1f} deg at {played.max_base_tilt_time:.2f} s at most")
    print(f"  soles      tilting {played.max_sole_tilt:.2f} deg, heights within {played.sole_lift * 1000:.1f} mm")
    print(
        f"  tracking   the CoM within {played.tracking * 1000:.1f} mm of the plan's; "
        f"a torque at its effort in {played.saturated:.0%} of the ticks"
    )
    others = sorted(played.touched - played.feet)
    print(f"  touched    {'the feet only' if not others else ', '.join(others)}")
    print(
        f"  at the end the CoM {played.final_offset * 1000:.1f} mm from standing's, "
        f"{played.settled_motion * 1000:.1f} mm in the last 0.2 s"
    )
    print(
        f"  recovered  {played.recovered()}  "
        "(standing still on the feet, the base within 45 deg, the soles within 1 deg)"
    )
    return 0


def _cmd_check_robot(args: argparse.Namespace) -> int:
    """Print each check of `upright.check_robot` as it is done; exit 1 when one fails."""
    from upright.check_robot import Check, check_robot
    from upright.model import RobotModel
    from upright.robots import get_robot_spec

    robot = RobotModel(get_robot_spec(args.name), with_geometry=True)
    print(f"check-robot {args.name}: {robot.mass:.1f} kg, {robot.n_joints} actuated joints")

    def show(check: Check) -> None:
        print(f"  {'pass' if check.passed else 'FAIL'}  {check.name:13s} {check.figure}", flush=True)
        for row in check.rows:
            print(f"        {row}")

    results = check_robot(robot, show)
    failed = [c.name for c in results if not c.passed]
    print(f"{args.name}: {'all checks pass' if not failed else 'failed: ' + ', '.join(failed)}")
    return 1 if failed else 0


def _cmd_export(args: argparse.Namespace) -> int:
    from upright.model import RobotModel
    from upright.robots import get_robot_spec
    from upright.sim.mjcf import build_mjcf, with_keyframe
    from upright.sim.scene import ChairScene, default_scene

    if args.scene_only:
        if args.overrides:
            raise UprightError("--set applies to a scenario, not to --scene-only")
        scene = default_scene(args.scenario)
        robot = RobotModel(get_robot_spec(args.robot), with_geometry=True, with_seat=isinstance(scene, ChairScene))
        write_file(args.output, build_mjcf(robot, scene))
        print(
            f"wrote {args.output} ({args.robot} in the bare {args.scenario} scene, its defaults); open it with: "
            f"python -m mujoco.viewer --mjcf={args.output}"
        )
        return 0
    from upright.scenarios import load_scenario
    from upright.scenarios.build import build

    if args.robot != "talos":
        raise UprightError("--robot applies to --scene-only; a scenario names its robot (--set robot.name=...)")
    built = build(load_scenario(args.scenario, args.overrides))
    xml = with_keyframe(built.sim.xml, "initial", built.sim.qpos_from_pin(built.q0))
    write_file(args.output, xml)
    print(
        f"wrote {args.output} (scenario {built.scenario.name}: its scene, robot and starting posture as the keyframe "
        f"'initial'); open it with: python -m mujoco.viewer --mjcf={args.output}, then load the key"
    )
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    import time as _time

    from upright.replay import Replay, load_run

    if not 1 <= args.port <= 65535:
        raise UprightError(f"--port must be in [1, 65535], got {args.port}")
    run = load_run(args.run_dir)
    if args.html is not None:
        import socket

        with socket.socket() as probe:  # the recording needs a (local, unused) server
            probe.bind(("127.0.0.1", 0))
            port = int(probe.getsockname()[1])
        replay = Replay(run, port=port)
        try:
            write_file(args.html, replay.html(), "--html")
        finally:
            replay.stop()
        print(f"wrote {args.html} (open it in a browser: it plays the run, no server needed)")
        return 0
    try:
        replay = Replay(run, port=args.port)
    except OSError as exc:
        raise UprightError(f"cannot serve on port {args.port}: {exc.strerror or exc}") from None
    if args.time is not None:
        setattr(replay.slider, "value", float(args.time))  # noqa: B010 (read-only in viser's stubs)
    port = replay.server.get_port()
    taken = f" (port {args.port} was taken)" if port != args.port else ""
    print(f"replaying {args.run_dir} at http://localhost:{port}{taken} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            _time.sleep(1.0)
    except KeyboardInterrupt:
        replay.stop()
    return 0


def _cmd_hold(args: argparse.Namespace) -> int:
    from upright.model import RobotModel
    from upright.robots import get_robot_spec
    from upright.sim.scene import default_scene

    if not (MIN_DURATION <= args.duration <= 600.0):
        raise UprightError(f"--duration must be in [{MIN_DURATION:g}, 600] s, got {args.duration:g}")
    scene = default_scene(args.scene)
    robot = RobotModel(get_robot_spec(args.robot), with_geometry=True)
    out: Path = check_output_path(args.out if args.out is not None else Path("runs") / f"hold-{args.scene}")
    with results_dir(out, overwrite=args.overwrite) as tmp:
        written = _hold(args, robot, scene, tmp)
    for path in written:
        print(f"  wrote {out / path.name}")
    return 0


def _hold(args: argparse.Namespace, robot: typing.Any, scene: typing.Any, out: Path) -> list[Path]:
    """Simulate the hold baseline into ``out``; return the files written."""
    import numpy as np

    from upright.control.hold import HoldController
    from upright.run import simulate
    from upright.sim.simulator import Simulator

    sim = Simulator(robot, scene)
    q0 = robot.standing_configuration()
    sim.reset(q0)
    controller = HoldController(robot, q0)
    recorder = None
    if not args.no_video:
        from upright.video import VideoRecorder

        recorder = VideoRecorder(sim, out / "video.mp4")
    print(
        f"holding {args.robot} in the {args.scene} scene for {args.duration:g} s "
        "(the gravity compensation + joint PD baseline; `upright run` stands up)"
    )
    log = simulate(sim, robot, controller, args.duration, on_tick=recorder.capture if recorder else None)
    written = [out / "log.npz", out / "summary.json"]
    log.save(out / "log.npz")
    if recorder is not None:
        from upright.video import save_png

        frame = recorder.last_frame
        recorder.close()
        if frame is not None:
            save_png(frame, out / "frame.png")
        written[:0] = [out / "video.mp4", out / "frame.png"]
    drift = float(np.linalg.norm(log.com[-1] - log.com[0]))
    feet = {sim.body_of_contact(sole.name) for sole in robot.spec.soles}
    touched = log.touched
    summary = {
        "robot": args.robot,
        "scene": args.scene,
        "sim_time": float(args.duration),
        "wall_time": log.wall_time,
        "com_drift": drift,
        "max_torque_ratio": float(np.max(np.abs(log.tau) / robot.effort_limit)),
        "bodies_in_contact": sorted(touched),
        "held": bool(drift < 0.02 and touched <= feet),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"  held: {summary['held']}   CoM drift {drift * 1000:.1f} mm   max |tau|/limit "
        f"{summary['max_torque_ratio']:.2f}   {args.duration / log.wall_time:.1f}x real time"
    )
    return written


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "robots":
            return _cmd_robots()
        if args.command == "check-robot":
            return _cmd_check_robot(args)
        if args.command == "capture":
            return _cmd_capture(args)
        if args.command == "recover":
            return _cmd_recover(args)
        if args.command == "replay":
            return _cmd_replay(args)
        if args.command == "export-mjcf":
            return _cmd_export(args)
        if args.command == "hold":
            return _cmd_hold(args)
        if args.command == "bench":
            return _cmd_bench(args)
        if args.command == "list":
            return _cmd_list()
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
    except UprightError as exc:
        print(f"upright: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("\nupright: interrupted; nothing of this run was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (`upright run wall | head`): no traceback, as a shell tool
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    raise AssertionError(args.command)  # argparse guarantees a known command


if __name__ == "__main__":
    sys.exit(main())

"""Every user mistake and fault of the trustworthy-runs issue, tried as a user would: a real process, one line
``upright: error: ...`` naming what is wrong and what is allowed, exit 2, no traceback; runs whose results are
written whole or not at all."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import one_line_error, sigint_as_from_a_terminal, upright
from upright.scenarios import load_scenario
from upright.scenarios.build import build
from upright.scenarios.run import record
from upright.sim.simulator import Push, Simulator

QUICK = ("--no-video", "--no-plots", "--set", "run.duration=0.02")


def _file(tmp: Path, name: str, content: bytes = b"") -> Path:
    path = tmp / name
    path.write_bytes(content)
    return path


# (id, arguments given the tmp folder, what the one line must say)
CASES: list[tuple[str, Callable[[Path], list[str]], str]] = [
    ("scenario path is a directory", lambda t: ["run", str(t) + "/"], "is a directory, not a scenario file"),
    ("binary scenario file", lambda t: ["run", str(_file(t, "b.toml", b"\xff\xfe\x00\x81"))], "not a text (TOML)"),
    ("empty scenario file", lambda t: ["run", str(_file(t, "e.toml"))], "no scenario section"),
    ("scenario file without a section", lambda t: ["run", str(_file(t, "n.toml", b'name = "x"\n'))],
     "no scenario section"),
    ("--out is a file", lambda t: ["run", "wall", "--out", str(_file(t, "f")), *QUICK],
     "exists and is not a directory"),
    ("--out under a file", lambda t: ["run", "wall", "--out", str(_file(t, "f") / "x"), *QUICK],
     "is a file, not a directory"),
    ("--out under /proc", lambda t: ["run", "wall", "--out", "/proc/upright-run", *QUICK], "/proc"),
    ("--out empty", lambda t: ["run", "wall", "--out", "", *QUICK], "an empty path"),
    ("hold --out is a file", lambda t: ["hold", "wall", "--out", str(_file(t, "f")), "--no-video"],
     "exists and is not a directory"),
    ("run.duration too short", lambda t: ["run", "wall", "--set", "run.duration=0.0001"],
     "run.duration must be in [0.01, 60], got 0.0001"),
    ("hold --duration too short", lambda t: ["hold", "wall", "--duration", "0.0001"],
     "--duration must be in [0.01, 600]"),
    ("switch horizon huge", lambda t: ["run", "wall", "--set", "strategy.switch_horizon=1e300"],
     "strategy.switch_horizon must be in (0, 2], got 1e+300"),
    ("scenario name with ..", lambda t: ["run", "wall", "--set", "name=../../x"], "name '../../x' must be"),
    ("absolute scenario name", lambda t: ["run", "wall", "--set", "name=/tmp/x"], "name '/tmp/x' must be"),
    ("huge push force", lambda t: ["run", "wall", "--set", "disturbance.push_force=[1e300, 0, 0]"],
     "disturbance.push_force[0] must be in [-10000, 10000]"),
    ("huge mass scale", lambda t: ["run", "wall", "--set", "robot.sim_mass_scale=1e6"],
     "robot.sim_mass_scale must be in [0.5, 2]"),
    ("huge push acceleration", lambda t: ["run", "wall", "--set", "strategy.push_acceleration=1e300"],
     "strategy.push_acceleration must be in (0, 20]"),
    ("huge initial CoM", lambda t: ["run", "wall", "--set", "initial.com_x=1e10"],
     "initial.com_x must be in [-0.5, 0.5]"),
    ("huge wall distance", lambda t: ["run", "wall", "--set", "scene.wall_distance=1e10"],
     "scene.wall_distance must be in [0.2, 3]"),
    ("unknown CMP limit phase", lambda t: ["run", "wall", "--set", "strategy.cmp_limit=bogus"],
     "strategy.cmp_limit must be one of off, rising, standing, got 'bogus'"),
    ("boolean planned acceleration", lambda t: ["run", "wall", "--set", "cam.planned_acceleration=true"],
     "cam.planned_acceleration must be a string, got True"),
    ("unknown planned-acceleration value", lambda t: ["run", "wall", "--set", "cam.planned_acceleration=push"],
     "cam.planned_acceleration must be one of off, rising, always, got 'push'"),
    ("negative sensor noise", lambda t: ["run", "wall", "--set", "sensors.joint_position_noise=-1"],
     "sensors.joint_position_noise must be >= 0, got -1.0"),
    ("unknown friction cone", lambda t: ["run", "wall", "--set", "scene.friction_cone=square"],
     "scene.friction_cone must be one of elliptic, pyramidal, got 'square'"),
    ("multi-line --set", lambda t: ["run", "wall", "--set", "initial.com_x=0.2\nrun.duration=1"],
     "initial.com_x: the value must be on one line"),
    ("argparse: no scenario", lambda t: ["run"], "the following arguments are required: SCENARIO"),
    ("argparse: unknown option", lambda t: ["run", "wall", "--bogus"], "unrecognized arguments: --bogus"),
    ("argparse: unknown command", lambda t: ["bogus"], "invalid choice: 'bogus'"),
    ("export under a file", lambda t: ["export-mjcf", "wall", "-o", str(_file(t, "afile") / "s.xml")],
     "is a file, not a directory"),
    ("unknown scenario name", lambda t: ["run", "wal"], "a file needs a / or .toml"),
    ("unknown push body", lambda t: ["run", "wall", "--set", 'disturbance.push_body="head"'],
     "disturbance.push_body must be one of torso, base, got 'head'"),
    ("capture: unknown robot", lambda t: ["capture", "nao"], "unknown robot 'nao'"),
    ("capture: bad impulses", lambda t: ["capture", "talos", "--impulses", "3,x"],
     "--impulses must be numbers separated by commas"),
    ("capture: negative impulse", lambda t: ["capture", "talos", "--impulses", "-3"], "--impulses must be > 0"),
    ("capture: --at alone", lambda t: ["capture", "talos", "--at", "switch"], "--at needs --from RUN_DIR"),
    ("capture: --from with shoves", lambda t: ["capture", "talos", "--from", str(t), "--impulses", "30"],
     "--from bounds a run's state: it takes no --impulses or --lever"),
    ("capture: DCM margin too wide", lambda t: ["capture", "talos", "--dcm-margin", "0.1"],
     "--dcm-margin must be within [0, 0.097) m"),
    ("capture: margin after the horizon", lambda t: ["capture", "talos", "--margin-after", "3"],
     "--margin-after within [0, 2.5] s"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "pattern"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_user_mistake_is_one_line(tmp_path: Path, args: Callable[[Path], list[str]], pattern: str) -> None:
    one_line_error(upright(*args(tmp_path)), pattern)


@pytest.mark.skipif(os.geteuid() == 0 and shutil.which("setpriv") is None, reason="root, and no setpriv")
def test_unreadable_scenario_and_unwritable_out(tmp_path: Path) -> None:
    secret = _file(tmp_path, "secret.toml", b"[run]\nduration = 1.0\n")
    secret.chmod(0o000)
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    try:
        one_line_error(upright("run", str(secret), obey_permissions=True), "permission denied")
        one_line_error(
            upright("run", "wall", "--out", str(locked / "x"), *QUICK, obey_permissions=True), "not writable"
        )
    finally:
        secret.chmod(0o644)
        locked.chmod(0o755)


def test_a_file_named_like_a_shipped_scenario_does_not_replace_it(tmp_path: Path) -> None:
    _file(tmp_path, "wall")  # an empty file named wall in the current directory
    result = upright("run", "wall", *QUICK, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode in (0, 1), result.stderr
    assert result.stdout.startswith("running wall: Wall-assisted standing-up")


def test_earlier_results_are_refused_then_replaced_whole_with_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = upright("run", "wall", *QUICK, "--out", str(out))
    assert first.returncode in (0, 1), first.stderr
    (out / "stale-figure.png").write_bytes(b"old")
    one_line_error(upright("run", "wall", *QUICK, "--out", str(out)), "holds earlier results; --overwrite")
    again = upright("run", "wall", *QUICK, "--out", str(out), "--overwrite")
    assert again.returncode in (0, 1), again.stderr
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "metrics.json"]  # nothing stale beside them
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["scenario"]["run"]["duration"] == 0.02
    assert len(metrics["scenario_sha256"]) == 64 and metrics["upright_version"]
    assert not list(tmp_path.glob(".run.*"))  # no temporary or lock file left


def _popen(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "upright.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=sigint_as_from_a_terminal,
    )


def test_two_concurrent_runs_on_one_directory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ("run", "wall", "--no-video", "--no-plots", "--set", "run.duration=1.0", "--out", str(out))
    first = _popen(*args)
    lock = tmp_path / ".run.lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    second = upright(*args)
    one_line_error(second, "another upright process")
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode in (0, 1), stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["scenario"]["run"]["duration"] == 1.0


def test_ctrl_c_leaves_nothing_that_looks_finished(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # 30 s simulated (about 20 s of a free core) so that the interrupt lands inside the simulation even when a
    # busy host holds this test back: with 5 s (3.3 s of a core) a loaded run ended first and the interrupt hit
    # the interpreter's shutdown (exit -2).
    proc = _popen("run", "wall", "--no-video", "--no-plots", "--set", "run.duration=30.0", "--out", str(out))
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".run.tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(1.0)  # inside the simulation
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stdout[-1500:] + stderr[-1500:]
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("upright: interrupted")
    assert not out.exists() and not list(tmp_path.glob(".run.*"))


def test_a_diverging_simulation_ends_the_run_as_diverged() -> None:
    """A push MuJoCo cannot integrate (10^300 N, far beyond what a scenario accepts): MuJoCo resets its state;
    the run stops there and says so instead of logging the reset as motion."""
    built = build(load_scenario("wall", ["run.duration=0.5"]))
    sim = built.sim
    huge = (Push(force=(1e300, 0.0, 0.0), start=0.1, duration=0.05, body=built.robot.spec.torso_link),)
    built.sim = Simulator(built.robot, sim.scene, physics=sim.physics, sensors=sim.sensors, pushes=huge)
    built.sim.reset(built.q0)
    log, metrics = record(built)
    assert not metrics.success and metrics.fall and metrics.category == "diverged"
    assert "diverged at t = 0.1" in (metrics.failure_reason or "")
    assert 100 <= len(log["t"]) < 500 and np.all(np.diff(log["t"]) > 0)  # stopped there; time never went back


def test_a_closed_pipe_is_no_traceback(tmp_path: Path) -> None:
    """``upright hold ... | head -1``: the reader goes away after one line (unbuffered, so that the later lines
    are written after it left)."""
    args = [sys.executable, "-u", "-m", "upright.cli", "hold", "wall", "--duration", "0.2", "--no-video"]
    proc = subprocess.Popen([*args, "--out", str(tmp_path / "h")], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().startswith(b"holding talos")
    proc.stdout.close()  # what head does after its line
    _, stderr = proc.communicate(timeout=300)
    assert b"Traceback" not in stderr and proc.returncode == 141

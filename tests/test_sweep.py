"""`upright sweep`: the statistics, the profiles' draws, the plan's checks, and real sweeps on the pool and on a
local Ray instance (short runs), resumed after a kill."""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cli_helpers import one_line_error, sigint_as_from_a_terminal, upright
from upright.scenarios import load_scenario, read_scenario
from upright.scenarios.config import ScenarioError
from upright.sweep.grid import GridAxis
from upright.sweep.plan import SweepSpec, make_plan
from upright.sweep.profile import load_profile, profile_from_dict, robot_mass
from upright.sweep.stats import summarize, wilson_interval
from upright.sweep.trial import Trial, run_trial

SHORT = ("run.duration=0.25",)
# Columns that depend on the machine, not on the trial.
MACHINE_COLUMNS = {"wall_time"}


# -- statistics -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [  # Wilson score intervals, 95 %, as tabulated (Newcombe 1998, Wikipedia's 81 of 263)
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (81, 263, 0.2553, 0.3662),
        (47, 60, 0.6638, 0.8688),
    ],
)
def test_wilson_interval_matches_known_values(k: int, n: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=1e-4) and hi == pytest.approx(high, abs=1e-4)


@pytest.mark.parametrize("p", [0.5, 0.8, 0.9, 0.95])
def test_wilson_interval_covers_the_true_rate_near_95_percent(p: float) -> None:
    """Exact binomial coverage at n = 200 (Wilson's oscillates around the nominal level, never far below)."""
    from scipy.stats import binom

    n = 200
    coverage = sum(
        binom.pmf(k, n, p) for k in range(n + 1) if wilson_interval(k, n)[0] <= p <= wilson_interval(k, n)[1]
    )
    assert 0.935 <= coverage <= 0.975


def test_summary_counts_refused_apart_and_settle_times_of_successes_only() -> None:
    ok = {"status": "success", "success": True, "category": None}
    rows = [
        {**ok, "settled": 1.0, "max_torque_ratio": 0.5, "qp_failures": 0},
        {**ok, "settled": 3.0, "max_torque_ratio": 0.7, "qp_failures": 2},
        {"status": "failure", "success": False, "category": "fell_forward", "settled": 2.0, "max_torque_ratio": 0.75,
         "qp_failures": 0},
        {"status": "refused", "success": False, "category": None},
    ]  # fmt: skip
    s = summarize(rows)
    assert (s["trials"], s["refused"], s["run"], s["successes"]) == (4, 1, 3, 2)
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["wilson95"] == pytest.approx(list(wilson_interval(2, 3)))
    assert s["categories"] == {"fell_forward": 1}
    assert s["settled_median"] == 2.0 and s["worst_torque_ratio"] == 0.75
    assert (s["qp_fallback_ticks"], s["trials_with_qp_fallbacks"]) == (2, 1)


# -- grid, profiles, plan ---------------------------------------------------------------------------------------
def test_grid_axis_values_and_refusals() -> None:
    axis = GridAxis.parse("initial.com_x=0.18:0.28:6")
    assert axis.values == (0.18, 0.2, 0.22, 0.24, 0.26, 0.28)  # no 0.19999999999999998 in a --set
    assert GridAxis.parse("sensors.delay_ticks=0:4:3").override(2.0) == "sensors.delay_ticks=2"
    for bad, pattern in [
        ("initial.com_x=0.1:0.2:0", "N must be at least 1"),
        ("initial.com_x=0.1:0.2", "KEY=START:STOP:N"),
        ("initial.com_y=0.1:0.2:3", "unknown key"),
        ("strategy.use_cam=0:1:2", "not a number"),
        ("sensors.delay_ticks=0:1:3", "integer key"),
    ]:
        with pytest.raises(ScenarioError, match=pattern):
            GridAxis.parse(bad)


def test_lab_profile_draws_stay_in_their_ranges_and_shove_half_the_trials() -> None:
    lab = load_profile("lab")
    base = load_scenario("wall")
    shoves, impulses = 0, []
    for seed in range(300):
        params = Trial(0, 0, seed, tuple(lab.draw(np.random.default_rng(seed), base))).params()
        assert 0.6 <= params["scene.floor_friction"] <= 1.0 and 0.5 <= params["scene.hand_friction"] <= 0.9
        assert params["sensors.delay_ticks"] in (0, 1, 2)
        assert abs(params["initial.com_x"] - base.initial.com_x) <= 0.01 + 1e-12
        assert params["robot.sim_link_mass_spread"] == 0.05 and params["robot.sim_link_com_spread"] == 0.01
        if params["disturbance.push_duration"] > 0:
            shoves += 1
            force = np.asarray(params["disturbance.push_force"])
            assert force[2] == 0.0 and 0.2 <= params["disturbance.push_time"] <= 3.0
            impulses.append(float(np.linalg.norm(force)) * params["disturbance.push_duration"])
    assert 0.4 <= shoves / 300 <= 0.6  # binomial(300, 0.5): 4 standard deviations
    # 0.033-0.11 m/s of CoM velocity: 3-10 N s on Talos's 90.27 kg (to the profile's 6 digits)
    assert 3.0 - 1e-4 <= min(impulses) and max(impulses) <= 10.0 + 1e-4 and max(impulses) - min(impulses) > 5.0
    again = lab.draw(np.random.default_rng(7), base)
    assert again == lab.draw(np.random.default_rng(7), base) != lab.draw(np.random.default_rng(8), base)


def test_a_shove_given_as_velocity_scales_with_the_robot_s_mass() -> None:
    """The same draw on Talos and on G1: the impulse differs by the ratio of their masses, the velocity not."""
    lab = load_profile("lab")
    talos, g1 = load_scenario("wall"), load_scenario("g1-wall")
    ratio = robot_mass("g1") / robot_mass("talos")
    assert 0.3 < ratio < 0.4
    for seed in range(40):
        a = Trial(0, 0, seed, tuple(lab.draw(np.random.default_rng(seed), talos))).params()
        b = Trial(0, 0, seed, tuple(lab.draw(np.random.default_rng(seed), g1))).params()
        if a["disturbance.push_duration"] > 0:
            fa, fb = np.asarray(a["disturbance.push_force"]), np.asarray(b["disturbance.push_force"])
            np.testing.assert_allclose(fb, ratio * fa, rtol=1e-9)


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ({"uniform": {"scene.floor_frictio": [0.5, 0.9]}}, "unknown key 'scene.floor_frictio'"),
        ({"uniform": {"scene.floor_friction": [0.9, 0.5]}}, "low 0.9 > high 0.5"),
        ({"uniform": {"scene.floor_friction": 0.5}}, "must be [low, high]"),
        ({"uniform": {"strategy.use_cam": [0, 1]}}, "not a number key"),
        ({"uniform": {"sensors.delay_ticks": [0, 1.5]}}, "integer key"),
        ({"shove": {"probability": 2.0, "impulse": [1, 2], "time": [0, 1], "duration": 0.1}}, "probability"),
        (
            {"shove": {"probability": 0.5, "impulse": [1, 2], "velocity": [0, 1], "time": [0, 1], "duration": 0.1}},
            "and one of impulse",
        ),
        ({"random": {}}, "unknown section 'random'"),
    ],
)
def test_profile_errors_name_the_key(data: dict[str, object], pattern: str) -> None:
    with pytest.raises(ScenarioError, match=pattern.replace("[", r"\[").replace("]", r"\]")):
        profile_from_dict("p", data)


def test_plan_seeds_are_distinct_reproducible_and_the_draws_are_in_the_overrides() -> None:
    spec = SweepSpec("wall", grid=("initial.com_x=0.2:0.24:3",), profile="lab", trials=4, sets=SHORT, seed=3)
    plan, again = make_plan(spec), make_plan(spec)
    assert plan.trials == again.trials and len(plan.trials) == 12
    assert len({t.seed for t in plan.trials}) == 12
    assert plan.defaults == (0.23,)
    t = plan.trials[5]
    assert t.cell == 1 and t.overrides[:2] == ("run.duration=0.25", "initial.com_x=0.22")
    assert t.overrides[-1] == f"run.seed={t.seed}"
    assert abs(t.params()["initial.com_x"] - 0.22) <= 0.01 + 1e-12  # the offset is around the cell's value
    with pytest.raises(ScenarioError, match="drawn by profile lab"):
        make_plan(SweepSpec("wall", sets=("scene.floor_friction=0.5",), profile="lab"))
    with pytest.raises(ScenarioError, match=r"scene.hand_friction must be in \(0, 2\], got 0"):  # out of range
        make_plan(SweepSpec("wall", profile=str(_write_profile({"uniform": {"scene.hand_friction": [0.0, 1]}}))))


def _write_profile(data: dict[str, dict[str, list[float]]]) -> Path:
    import tempfile

    path = Path(tempfile.mkdtemp()) / "p.toml"
    lines = []
    for section, keys in data.items():
        lines.append(f"[{section}]")
        lines += [f'"{k}" = {v}' for k, v in keys.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_sweep_command_line_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[uniform]\n"scene.no_such_key" = [0, 1]\n')
    reversed_range = tmp_path / "rev.toml"
    reversed_range.write_text('[uniform]\n"scene.floor_friction" = [1.0, 0.5]\n')
    out = str(tmp_path / "s")
    for args, pattern in [
        (("wall", "--random", str(bad)), "unknown key 'scene.no_such_key'"),
        (("wall", "--random", str(reversed_range)), "low 1 > high 0.5"),
        (("wall", "--random", "nope"), "unknown profile 'nope'"),
        (("wall", "--grid", "initial.com_x=0.2:0.3:0"), "N must be at least 1"),
        (("wall", "--grid", "strategy.use_cam=0:1:2"), "not a number"),
        (("wall", "--grid", "initial.com_x=a:0.3:2"), "must be numbers"),
        (("wall", "--trials", "0"), "--trials must be from 1"),
        (("nowhere",), "unknown scenario 'nowhere'"),
        ((), "give a SCENARIO"),
        (("wall", "--ray", "127.0.0.1:1"), "no Ray head answers there"),
        (("wall", "--ray", "nohost"), "expected HOST:PORT"),
    ]:
        one_line_error(upright("sweep", *args, "--out", out), pattern)
    assert not Path(out).exists()  # a refused sweep leaves nothing behind
    listing = upright("sweep", "--profiles")
    assert listing.returncode == 0 and "lab" in listing.stdout and "wide" in listing.stdout


# -- trials ------------------------------------------------------------------------------------------------------
def test_a_start_that_cannot_be_held_is_refused_not_failed() -> None:
    trial = Trial(0, 0, 1, ("contact.hands.max_normal_force=1", "contact.hands.min_normal_force=0", *SHORT))
    row = run_trial("wall", read_scenario("wall"), trial)
    assert row["status"] == "refused" and row["success"] is False and row["category"] is None
    assert "hand normal-force limit of 1 N" in row["failure_reason"]


def test_a_trial_is_what_upright_run_does(tmp_path: Path) -> None:
    """The row's figures equal the metrics.json of the printed re-run command."""
    trial = make_plan(SweepSpec("wall", profile="lab", sets=("run.duration=0.4",), seed=5)).trials[0]
    row = run_trial("wall", read_scenario("wall"), trial)
    command = shlex.split(row["command"])
    assert command[:3] == ["upright", "run", "wall"] and command[-2] == "--out"
    ran = upright(*command[1:-2], "--out", str(tmp_path / "rerun"), "--no-video", "--no-plots")
    assert ran.returncode in (0, 1), ran.stderr
    metrics = json.loads((tmp_path / "rerun" / "metrics.json").read_text())
    assert metrics["category"] == row["category"] and metrics["failure_reason"] == row["failure_reason"]
    assert metrics["peak_com_wrench_x"] == row["peak_com_wrench_x"]
    assert metrics["final_com"] == [row["final_com_x"], row["final_com_y"], row["final_com_z"]]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rows(out: Path) -> list[dict[str, object]]:
    return [
        {k: v for k, v in r.items() if k not in MACHINE_COLUMNS}
        for r in pq.read_table(out / "trials.parquet").to_pylist()
    ]


GRID_2X2 = ("--grid", "initial.com_x=0.22:0.23:2", "--grid", "strategy.push_acceleration=0.01:5:2")


@pytest.mark.slow
def test_pool_and_ray_give_identical_rows(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    pool = upright("sweep", "wall", *GRID_2X2, "--set", "run.duration=0.45", "--workers", "2", "--out",
                    str(tmp_path / "pool"))  # fmt: skip
    assert pool.returncode == 0, pool.stderr
    rows = _rows(tmp_path / "pool")
    assert len(rows) == 4 and sorted(r["trial"] for r in rows) == [0, 1, 2, 3]
    never = [r for r in rows if r["strategy.push_acceleration"] == 0.01]
    assert all(r["category"] == "never_switched" for r in never)  # no push: the rising phase never begins
    summary = json.loads((tmp_path / "pool" / "summary.json").read_text())
    assert summary["complete"] and [c["trials"] for c in summary["cells"]] == [1, 1, 1, 1]
    assert (tmp_path / "pool" / "map.png").stat().st_size > 0

    ray_bin = Path(sys.executable).parent / "ray"
    port = _free_port()
    # A cluster as a user should run one: token authentication (Ray's default), bound to loopback here.
    token = secrets.token_hex(16)
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token}
    head = [str(ray_bin), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
            "--include-dashboard=false"]  # fmt: skip
    subprocess.run(head, check=True, capture_output=True, env=env, timeout=180)
    try:
        ray = subprocess.run(
            [sys.executable, "-m", "upright.cli", "sweep", "wall", *GRID_2X2, "--set", "run.duration=0.45",
             "--ray", f"127.0.0.1:{port}", "--out", str(tmp_path / "ray")],
            capture_output=True, text=True, env=env, timeout=600,
        )  # fmt: skip
    finally:
        subprocess.run([str(ray_bin), "stop", "--force"], capture_output=True, env=env, timeout=180)
    assert ray.returncode == 0, ray.stderr
    assert _rows(tmp_path / "ray") == rows


@pytest.mark.slow
def test_resume_after_a_kill_runs_only_what_is_missing(tmp_path: Path) -> None:
    out = tmp_path / "s"
    args = ("sweep", "wall", "--grid", "initial.com_x=0.21:0.24:4", "--set", "run.duration=0.3", "--workers", "1")
    proc = subprocess.Popen([sys.executable, "-m", "upright.cli", *args, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while not (out / "trials.parquet").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, no chance to clean up
    proc.wait()
    first = pq.read_table(out / "trials.parquet").to_pylist()
    assert 1 <= len(first) < 4
    refused = upright(*args, "--out", str(out))
    one_line_error(refused, "--resume finishes it")
    resumed = upright(*args, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(first)} already in" in resumed.stdout
    final = pq.read_table(out / "trials.parquet").to_pylist()
    assert sorted(r["trial"] for r in final) == [0, 1, 2, 3]  # complete, no duplicate
    kept = {r["trial"]: r for r in final}
    for row in first:  # not re-run: even the wall time is the first run's
        assert kept[row["trial"]] == row
    assert json.loads((out / "summary.json").read_text())["overall"]["trials"] == 4
    assert not (out / ".lock").exists()


def test_map_marks_refused_cells_and_the_default(tmp_path: Path) -> None:
    from upright.sweep.map import write_map

    cells = []
    for x in (0.1, 0.2):
        for y in (1.0, 2.0):
            refused = x == 0.1 and y == 1.0
            cells.append({"values": [x, y], "run": 0 if refused else 4, "refused": 4 if refused else 0,
                          "successes": 0 if refused else 3, "success_rate": None if refused else 0.75,
                          "wilson95": [0.3, 0.95]})  # fmt: skip
    summary = {
        "scenario": "wall",
        "profile": None,
        "trials_per_cell": 4,
        "grid": [
            {"key": "a", "values": [0.1, 0.2], "default": 0.2},
            {"key": "b", "values": [1.0, 2.0], "default": 1.0},
        ],
        "overall": {"successes": 9, "run": 12},
        "cells": cells,
    }
    path = write_map(summary, tmp_path)
    assert path is not None
    import matplotlib.image as mpimg

    image = mpimg.imread(path)
    grey = np.all(np.abs(image[..., :3] - 0.85) < 0.02, axis=-1).mean()
    assert grey > 0.02  # the refused cell is drawn, grey
    assert not math.isnan(float(image.mean()))


def _sweep_in_background(out: Path, trials: int = 6) -> subprocess.Popen[str]:
    args = ("sweep", "wall", "--random", "lab", "--trials", str(trials), "--set", "run.duration=0.6", "--workers", "1")
    return subprocess.Popen([sys.executable, "-m", "upright.cli", *args, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=sigint_as_from_a_terminal)  # fmt: skip


def _wait_for_rows(out: Path, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + 300
    while not (out / "trials.parquet").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_trials_and_says_so(tmp_path: Path) -> None:
    out = tmp_path / "s"
    proc = _sweep_in_background(out)
    _wait_for_rows(out, proc)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the sweep and its workers
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith("upright: interrupted;")
    kept = pq.read_table(out / "trials.parquet").num_rows
    summary = json.loads((out / "summary.json").read_text())
    assert 1 <= kept < 6 and summary["complete"] is False and summary["overall"]["trials"] == kept


@pytest.mark.slow
def test_a_worker_that_dies_is_one_line_and_the_rows_are_kept(tmp_path: Path) -> None:
    out = tmp_path / "s"
    proc = _sweep_in_background(out)
    _wait_for_rows(out, proc)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    workers = [int(p) for p in children if "resource_tracker" not in Path(f"/proc/{p}/cmdline").read_text()]
    assert workers
    for pid in workers:  # a crash of the worker (not of multiprocessing's resource tracker)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2 and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith("upright: error: a worker process died")  # after the progress
    assert pq.read_table(out / "trials.parquet").num_rows >= 1


def test_a_sweep_runs_the_scenario_as_it_was_when_it_began(tmp_path: Path) -> None:
    """The plan reads the scenario file once: an edit during the sweep changes no trial, and --resume after an
    edit is refused (the file's hash is in sweep.json)."""
    scenario = tmp_path / "mine.toml"
    scenario.write_text((Path(__file__).parents[1] / "src/upright/scenarios/wall.toml").read_text())
    plan = make_plan(SweepSpec(str(scenario), sets=("run.duration=0.02",)))
    scenario.write_text(scenario.read_text().replace("com_x = 0.23", "com_x = 0.30"))
    row = run_trial(str(scenario), plan.data, plan.trials[0])
    assert row["status"] != "refused" and plan.base.initial.com_x == 0.23
    out = str(tmp_path / "s")
    first = upright("sweep", str(scenario), "--set", "run.duration=0.02", "--out", out)
    assert first.returncode == 0, first.stderr
    assert (
        json.loads((Path(out) / "sweep.json").read_text())["scenario_sha256"]
        == make_plan(SweepSpec(str(scenario), sets=("run.duration=0.02",))).data_sha256
    )
    scenario.write_text(scenario.read_text().replace("com_x = 0.30", "com_x = 0.22"))
    one_line_error(upright("sweep", str(scenario), "--set", "run.duration=0.02", "--out", out, "--resume"),
                   "the scenario file changed since this sweep began")  # fmt: skip

"""`upright replay`: a finished run served in 3D, looked at in a real headless browser (Debian's Chromium,
driven by playwright); and the run folder it refuses."""

from __future__ import annotations

import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import one_line_error, upright
from upright.replay import Replay, load_run
from upright.scenarios import load_scenario
from upright.scenarios.run import run_scenario

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


DARK = 0.003  # of the 3D view's pixels darker than 90/255: the robot's meshes (the grid and sky are lighter)
MOVED = 0.5  # mean absolute pixel difference between the two slider positions


def _view(path: Path) -> np.ndarray:
    """The screenshot's 3D view (left of the panel), RGB as floats."""
    import imageio.v3 as iio

    return iio.imread(path)[:, :640, :3].astype(float)


def _dark(image: np.ndarray) -> float:
    return float((image.mean(axis=2) < 90).mean())


@pytest.fixture(scope="module")
def wall_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "wall"
    run_scenario(load_scenario("wall", ["run.duration=1.0"]), out, video=False, plots=False)
    return out


def test_the_replay_poses_the_robot_from_the_log(wall_run: Path) -> None:
    """Every frame's mesh poses come from the logged q by MuJoCo's kinematics: the robot moves between the lean
    and the rise, the markers sit at the logged CoM, and the events are the run's."""
    replay = Replay(load_run(wall_run), port=_free_port())
    try:
        early, late = replay.frame_at(0.05), replay.frame_at(0.95)
        moved = np.abs(replay._poses[late, :, :3] - replay._poses[early, :, :3]).max()
        assert moved > 0.05  # m: the rise
        replay.show(0.5)
        row = int(replay.frames[replay.frame_at(0.5)])
        np.testing.assert_allclose(replay._markers["com"].position, replay.run.log["com"][row], atol=1e-6)
        assert replay.run.events["switch"] is not None and 0.2 < replay.run.events["switch"] < 0.6
        assert "phase **rising**" in replay.status.content
    finally:
        replay.stop()


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (.ci/run installs Debian's chromium)")
def test_the_replay_renders_in_a_headless_browser_and_the_slider_moves_the_robot(
    wall_run: Path, tmp_path: Path
) -> None:
    from playwright.sync_api import sync_playwright

    replay = Replay(load_run(wall_run), port=_free_port())
    port = replay.server.get_port()
    views: list[np.ndarray] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                      "--disable-background-networking", "--disable-component-update", "--no-first-run"],
            )  # fmt: skip
            page = browser.new_page(viewport={"width": 960, "height": 640})
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("text=time (s)", timeout=60000)
            for t in (0.1, 0.95):
                replay.slider.value = t
                replay.show(t)
                # The software renderer draws the meshes when it gets to them (seconds on a loaded host): take
                # screenshots until the robot is in the picture and, for the second, has moved; 60 s at most.
                for attempt in range(30):
                    time.sleep(2.0)
                    path = tmp_path / f"t{t}-{attempt}.png"
                    page.screenshot(path=str(path))
                    image = _view(path)
                    if _dark(image) > DARK and (not views or np.abs(image - views[0]).mean() > MOVED):
                        break
                views.append(image)
            browser.close()
    finally:
        replay.stop()
    first, second = views
    for image in (first, second):
        assert _dark(image) > DARK, "no robot in the picture (a blank or all-grid canvas)"
    assert np.abs(first - second).mean() > MOVED  # the robot moved between the two slider positions


def test_replay_refuses_a_folder_that_is_not_a_finished_run(tmp_path: Path) -> None:
    one_line_error(upright("replay", str(tmp_path)), "no log.npz")
    one_line_error(upright("replay", str(tmp_path), "--port", "0"), "--port")


def test_replay_html_writes_a_page_with_the_recording_inside(wall_run: Path, tmp_path: Path) -> None:
    page = tmp_path / "wall.html"
    result = upright("replay", str(wall_run), "--html", str(page))
    assert result.returncode == 0, result.stderr
    assert str(page) in result.stdout and "Websocket" not in result.stdout  # one line, not viser's banner
    text = page.read_text()
    assert "window.__VISER_EMBED_DATA__=" in text and len(text) > 200_000  # the client, the meshes and 1 s of poses

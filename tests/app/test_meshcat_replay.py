"""Meshcat replays of logged arm runs: standalone HTML that draws the arm in headless Chromium."""

import numpy as np
import pytest

from powerassist.app.cli import main
from powerassist.app.meshcat_replay import arm_runs, replay_html, write_replays
from powerassist.core.logs import McapLog


@pytest.fixture(scope="module")
def arm_log(tmp_path_factory):
    """A 0.6 s infinity-norm step of 20 cm, logged to MCAP."""
    from powerassist.diagrams import make_arm_diagram, simulate_arms
    from powerassist.systems.arm.arm_controllers import desired_positions

    path = tmp_path_factory.mktemp("log") / "runs.mcap"
    q0 = np.radians([-30.0, 90.0])
    X_des = desired_positions(q0, np.radians(45.0), 0.2)[0]
    with McapLog(path) as log:
        simulate_arms(make_arm_diagram("infinity_norm"), q0, X_des, 0.6, log=log)
    return path


@pytest.fixture(scope="module")
def page(arm_log, tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    (path,) = write_replays(arm_log, out)
    return path


def test_runs_are_found_with_and_without_a_run_prefix():
    t = np.array([0.0, 1.0])
    joint = {"time": t, "q1": t, "q2": t}
    ee = {"time": t, "x_des": t, "y_des": t}
    logged = {
        "/fig7_pdc/arm0/joint": joint,
        "/fig7_pdc/arm0/end_effector": ee,
        "/arm1/joint": joint,
    }
    found = [(run, arm, e is not None) for run, arm, _, e in arm_runs(logged)]
    assert found == [("", 1, False), ("fig7_pdc", 0, True)]


def test_the_page_is_standalone_and_holds_the_animation(page):
    text = page.read_text()
    assert page.name == "replay_arm0.html"
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500].lower()
    # the scene and the recording are embedded as base64 Meshcat commands, the viewer inline
    assert text.count("handle_command_bytearray") > 5
    assert "<script src=" not in text  # nothing fetched from a server


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="increasing times"):
        replay_html([0.0, 1.0, 0.5], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="fps must be > 0"):
        replay_html([0.0, 1.0], np.zeros((2, 2)), fps=0)


def test_cli_replays_and_says_when_there_is_no_arm(arm_log, tmp_path, capsys):
    assert main(["replay", str(arm_log), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "replay_arm0.html").exists()
    door = tmp_path / "door.mcap"
    with McapLog(door) as log:
        log.channel("/door/plant", ("door_angle",))
        log.write("/door/plant", 0.0, [1.0])
    assert main(["replay", str(door)]) == 2
    assert "no arm joint channels" in capsys.readouterr().err


def test_the_arm_draws_in_headless_chromium(page, tmp_path, screenshot):
    rgb = screenshot(page, tmp_path / "replay.png", 800, 600, "--virtual-time-budget=5000")

    def pixels_near(color, tol=40):
        return int(np.sum(np.all(np.abs(rgb - color) < tol, axis=-1)))

    # the URDF's link colours, lit: link1 blue (0.16, 0.42, 0.78), link2 orange (0.93, 0.52, 0.16)
    assert pixels_near((41, 107, 199)) > 200
    assert pixels_near((237, 133, 41)) > 100


def test_the_nonredundant_tracking_run_logs_and_replays(tmp_path):
    from powerassist.core.logs import read_mcap
    from powerassist.diagrams import simulate_tracking

    path = tmp_path / "runs.mcap"
    with McapLog(path) as log:
        out = simulate_tracking("mono-bi", duration=1.0, log=log)
    logged = read_mcap(path)
    np.testing.assert_array_equal(logged["/arm0/joint"]["q1"], out["x"][0])
    assert logged["/arm0/end_effector"]["x_des"][-1] > 1.0  # on the path from x = 1 to 1.8 m
    assert [p.name for p in write_replays(path, tmp_path)] == ["replay_arm0.html"]

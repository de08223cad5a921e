"""`atg-worker robots` lists and shows robots; `--robot NAME|FILE` on demo-build, trial, demo and
experiment goes through the same loader: a bad file is its error (exit 2, one line, no
traceback), and a valid robot the Scene cannot build yet is refused naming it, before anything
starts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim_worker.cli.main import EXIT_ERROR, main
from sim_worker.errors import SimError
from sim_worker.robots.library import library_root
from sim_worker.sim.robot_body import TORSO, RobotDescription
from tests.conftest import LiveServer
from tests.sim_worker.robots.user_robot import spec, write_robot

TORSO_YAML = library_root() / "torso" / "robot.yaml"

#: A port nothing listens on: a command that got past the robot would fail on the service.
DEAD_SERVICE = "http://127.0.0.1:9"


def test_robots_lists_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:4] == ["NAME", "GRIPPER", "ARM", "DOF"]
    torso = next(line for line in lines if line.startswith("torso "))
    assert torso.split()[:4] == ["torso", "no", "7", "head"]
    assert "no gripper" in torso


def test_robots_show_prints_a_valid_spec_that_loads_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_robot(tmp_path / "mine")
    assert main(["robots", "show", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"# {path}: valid" in out
    assert "# runs in the Scene: no: " in out
    shown = yaml.safe_load(out)
    assert shown["name"] == "user-arm" and shown["gripper"]["max_force_n"] == 30.0
    assert main(["robots", "show", "torso"]) == 0
    assert "# runs in the Scene: yes" in capsys.readouterr().out


def _broken(tmp_path: Path) -> Path:
    robot = spec()
    robot["arm"]["actuators"][2]["kp"] = -1.0
    return write_robot(tmp_path / "broken", robot)


COMMANDS = {
    "robots show": ["robots", "show"],
    "demo-build": ["demo-build", "--service", DEAD_SERVICE, "--robot"],
    "trial": ["trial", "--robot"],
    "demo": ["demo", "--robot"],
    "experiment all": ["experiment", "all", "--quiet", "--robot"],
    "experiment identification": ["experiment", "identification", "--local", "--robot"],
}


@pytest.mark.parametrize("command", COMMANDS.values(), ids=COMMANDS.keys())
def test_a_bad_robot_file_is_the_loaders_error_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    path = _broken(tmp_path)
    assert main([*command, str(path)]) == EXIT_ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"{path}: arm.actuators[2].kp: Input should be greater than 0, got -1.0" in err


@pytest.mark.parametrize(
    "command", [c for k, c in COMMANDS.items() if k != "robots show"], ids=list(COMMANDS)[1:]
)
def test_a_valid_robot_the_scene_cannot_build_yet_is_refused_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    path = write_robot(tmp_path / "mine")
    assert main([*command, str(path)]) == EXIT_ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    if command[0] == "demo-build":  # a robot with a gripper is demonstrated by its grasps
        assert "robot 'user-arm' cannot run here yet: the Fetch world needs" in err, err
    else:
        assert (
            "robot 'user-arm' cannot run here yet: the scene cannot attach a robot-only MJCF"
            in (err)
        )


def test_an_unknown_robot_name_lists_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trial", "--robot", "r2d2"]) == EXIT_ERROR
    assert "r2d2: (file): no such file, and not a library robot; library: " in (
        capsys.readouterr().err
    )


def test_the_console_script_prints_no_traceback_for_a_bad_robot(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sim_worker.cli.main", "robots", "show", str(_broken(tmp_path))],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert done.returncode == EXIT_ERROR
    assert "Traceback" not in done.stderr
    assert done.stderr.startswith("atg-worker robots: ")


class _SceneReached(SimError):
    """Raised by the stand-in Scene: the command got as far as building its scene."""


def _capture_scene(monkeypatch: pytest.MonkeyPatch) -> list[RobotDescription]:
    """Replace the Scene by one that records the robot it is given and stops the command."""
    import sim_worker.sim.scene as scene_module

    given: list[RobotDescription] = []

    def scene(*args: object, robot: RobotDescription, **kwargs: object) -> None:
        given.append(robot)
        raise _SceneReached("stopped at the scene")

    monkeypatch.setattr(scene_module, "Scene", scene)
    return given


def test_trial_builds_its_scene_with_the_robot_it_was_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = yaml.safe_load(TORSO_YAML.read_text())
    robot["name"] = "stiff-torso"
    robot["arm"]["actuators"][0]["kp"] = 2500.0
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(robot))
    given = _capture_scene(monkeypatch)
    assert main(["trial", "--robot", str(tmp_path / "robot.yaml")]) == EXIT_ERROR
    assert given[0].name == "stiff-torso" and given[0].servos[0].kp == 2500.0
    assert main(["trial"]) == EXIT_ERROR
    assert given[1].name == "torso" and given[1].servos == TORSO.servos


def test_demo_build_builds_its_scene_with_the_robot_it_was_given(
    live_server: LiveServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    given = _capture_scene(monkeypatch)
    code = main(["demo-build", "--service", live_server.url, "--robot", "torso"])
    assert code == EXIT_ERROR
    assert [r.name for r in given] == ["torso"]
    assert given[0].loaded is not None and given[0].loaded.file.endswith("torso/robot.yaml")

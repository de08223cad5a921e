"""The robot library (sim_worker/robots/library/<name>/robot.yaml) and finding a robot by name
or file.

A library robot's spec names its folder; any other robot is a robot.yaml on disk (or a folder
holding one) over an MJCF beside it or anywhere. Every refusal is a RobotSpecError.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

from sim_worker.robots.errors import RobotSpecError
from sim_worker.robots.load import ROBOT_FILE, LoadedRobot, load_robot_file

#: The robot of every command that names none (the lead switches it when the Fetch runs).
DEFAULT_ROBOT = "torso"
#: The robot of the paper's reproduction: tool_stand.xml's arm-and-head torso.
TORSO_ROBOT = "torso"


def library_root() -> Path:
    return Path(str(resources.files("sim_worker.robots").joinpath("library")))


def library_names() -> tuple[str, ...]:
    """The library's robot names, sorted."""
    return tuple(sorted(p.name for p in library_root().iterdir() if (p / ROBOT_FILE).is_file()))


def _shown(name: str) -> str:
    # Errors name a library file by its place in the package, not this machine's path.
    return f"sim_worker/robots/library/{name}/{ROBOT_FILE}"


def resolve(name_or_file: str | Path) -> tuple[Path, str, str | None]:
    """(robot.yaml path, how errors name it, the library folder's name or None)."""
    text = str(name_or_file)
    if text in library_names():
        return library_root() / text / ROBOT_FILE, _shown(text), text
    path = Path(text)
    if path.is_dir():
        path = path / ROBOT_FILE
    if not path.is_file():
        raise RobotSpecError(
            text,
            "(file)",
            "no such file, and not a library robot; library: " + ", ".join(library_names()),
        )
    return path, str(path), None


def load_robot(name_or_file: str | Path, compile: bool = True) -> LoadedRobot:
    """A library robot by name, or a robot.yaml file (or a folder holding one), validated and,
    with compile, its MJCF compiled and checked against the spec."""
    path, shown, folder = resolve(name_or_file)
    return load_robot_file(path, shown=shown, folder_name=folder, compile=compile)


@lru_cache(maxsize=8)
def library_robot(name: str) -> LoadedRobot:
    """A library robot's validated spec, without compiling its MJCF (cached: import-time
    defaults such as robot_body.TORSO are built from it; tests compile every library robot)."""
    if name not in library_names():
        raise RobotSpecError(
            name, "(name)", "not a library robot; library: " + ", ".join(library_names())
        )
    return load_robot(name, compile=False)

"""robot.yaml -> a checked robot: the spec validated, its MJCF found and (by default) compiled.

Every refusal is a RobotSpecError naming the file and the field path. The YAML is read with the
object specs' bounded loader (no aliases, capped size, depth and node count).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from planner.objects.bounded_yaml import MAX_SPEC_BYTES, load_bounded
from planner.objects.spec_errors import SpecError, excerpt
from sim_worker.robots.errors import RobotSpecError, spec_error_from
from sim_worker.robots.spec import PACKAGE_PREFIX, RobotSpec

ROBOT_FILE = "robot.yaml"


@dataclass(frozen=True, slots=True)
class LoadedRobot:
    """A validated robot spec, the file it came from (as errors show it) and its MJCF's path."""

    spec: RobotSpec
    file: str
    mjcf_path: Path

    @property
    def name(self) -> str:
        return self.spec.name


def _read_text(path: Path, shown: str) -> str:
    try:
        if not path.is_file():
            raise FileNotFoundError(path)
        with path.open("rb") as f:
            data = f.read(MAX_SPEC_BYTES + 1)
        if len(data) > MAX_SPEC_BYTES:
            raise RobotSpecError(shown, "(file)", f"a spec file is at most {MAX_SPEC_BYTES} bytes")
        return data.decode("utf-8")
    except FileNotFoundError:
        raise RobotSpecError(shown, "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotSpecError(shown, "(file)", f"cannot read it: {excerpt(str(exc))}") from None


def parse_spec(raw: Any, shown: str) -> RobotSpec:
    """A RobotSpec from parsed YAML, or RobotSpecError naming `shown` and the field."""
    if not isinstance(raw, dict):
        raise RobotSpecError(shown, "(top level)", "a robot spec is a mapping of fields")
    try:
        return RobotSpec.model_validate(raw)
    except ValidationError as exc:
        raise spec_error_from(exc, shown) from None


def mjcf_path(spec: RobotSpec, spec_path: Path, shown: str) -> Path:
    """The MJCF file the spec names: `package:<module>/<file>`, an absolute path, or a path
    relative to robot.yaml's folder; RobotSpecError (field `mjcf`) when there is none."""
    text = spec.mjcf
    if text.startswith(PACKAGE_PREFIX):
        module, _, name = text.removeprefix(PACKAGE_PREFIX).partition("/")
        try:
            path = Path(str(resources.files(module).joinpath(name)))
        except (ModuleNotFoundError, TypeError, ValueError):
            raise RobotSpecError(shown, "mjcf", f"no package {module!r}") from None
    else:
        path = Path(text) if Path(text).is_absolute() else spec_path.parent / text
    if not path.is_file():
        raise RobotSpecError(shown, "mjcf", f"no such file {excerpt(text)!r} ({path})")
    return path


def load_robot_file(
    path: Path, shown: str | None = None, folder_name: str | None = None, compile: bool = True
) -> LoadedRobot:
    """The robot of the robot.yaml at `path`.

    shown: how errors name the file (default: the path). folder_name: the library folder the
    spec's name must equal. compile: also compile the MJCF and check every part the spec names
    in it (compile_check.check_robot).
    """
    shown = str(path) if shown is None else shown
    try:
        raw = load_bounded(_read_text(path, shown), shown)
    except SpecError as exc:  # the bounded loader's refusals, as this package's error
        raise RobotSpecError(shown, exc.field, exc.message) from None
    spec = parse_spec(raw, shown)
    if folder_name is not None and spec.name != folder_name:
        raise RobotSpecError(
            shown, "name", f"{spec.name!r} must equal its folder's name {folder_name!r}"
        )
    robot = LoadedRobot(spec=spec, file=shown, mjcf_path=mjcf_path(spec, path, shown))
    if compile:
        # MuJoCo only here: a spec can be read (and the CLI's --help run) without it.
        from sim_worker.robots.compile_check import check_robot

        check_robot(robot)
    return robot

"""The robot spec's errors, under sim_worker's root (SimError): each names the file and the field.

`RobotSpecError` is a bad robot.yaml or MJCF (refused at load, before anything runs);
`RobotUnsupported` a valid robot that a command cannot run yet (it names what is missing).
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from planner.objects.spec_errors import excerpt
from sim_worker.errors import SimError
from sim_worker.robots.spec import SpecProblem

#: At most this many further validation errors are listed after the first.
MAX_OTHER_ERRORS = 3


class RobotSpecError(SimError):
    """A bad robot spec: `file: field: message`, the field a path such as arm.actuators[2].kp."""

    def __init__(self, file: str, field: str, message: str) -> None:
        self.file = file
        self.field = field
        self.message = message
        super().__init__(f"{file}: {field}: {message}")


class RobotUnsupported(SimError):
    """A valid robot that this command (or the servo pipeline) cannot run yet."""

    def __init__(self, robot: str, missing: str) -> None:
        self.robot = robot
        self.missing = missing
        super().__init__(f"robot {robot!r} cannot run here yet: {missing}")


def field_path(loc: tuple[int | str, ...]) -> str:
    """('arm', 'actuators', 2, 'kp') -> 'arm.actuators[2].kp'; () -> '(top level)'."""
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return excerpt(text, 120) or "(top level)"


def _shown(value: Any) -> str:
    # A container's repr can be huge: give its size instead.
    if isinstance(value, dict | list | tuple):
        return f"a {type(value).__name__} of {len(value)} items"
    return excerpt(repr(value))


def _one(error: Any) -> tuple[str, str]:
    """(field path, message) of one of pydantic's errors."""
    loc = tuple(error["loc"])
    problem = (error.get("ctx") or {}).get("error")
    if isinstance(problem, SpecProblem):
        # Our own checks name the field inside the model they ran on.
        loc += tuple(problem.field.split("."))
        return field_path(loc), problem.detail
    message = str(error["msg"]).removeprefix("Value error, ")
    if error["type"] == "missing":
        return field_path(loc), "missing required key"
    if "input" in error and error["type"] != "value_error":  # our own messages say it
        message += f", got {_shown(error['input'])}"
    return field_path(loc), excerpt(message, 320)


def spec_error_from(exc: ValidationError, file: str) -> RobotSpecError:
    """The first of pydantic's errors as a RobotSpecError naming `file` and the field; the next
    few are appended to the message."""
    errors = exc.errors(include_url=False)
    field, message = _one(errors[0])
    others = [": ".join(_one(e)) for e in errors[1 : 1 + MAX_OTHER_ERRORS]]
    if others:
        more = len(errors) - 1 - len(others)
        message += "; also " + "; ".join(others) + (f"; and {more} more" if more else "")
    return RobotSpecError(file, field, message)

"""Robot specs: robot.yaml files that name a robot's parts in an MJCF, validated on load, and
the library of them (torso, fetch)."""

from sim_worker.robots.errors import RobotSpecError, RobotUnsupported
from sim_worker.robots.library import (
    DEFAULT_ROBOT,
    TORSO_ROBOT,
    library_names,
    library_robot,
    load_robot,
)
from sim_worker.robots.load import ROBOT_FILE, LoadedRobot, load_robot_file
from sim_worker.robots.spec import RobotSpec, SceneMode, WristForceKind

__all__ = [
    "DEFAULT_ROBOT",
    "ROBOT_FILE",
    "TORSO_ROBOT",
    "LoadedRobot",
    "RobotSpec",
    "RobotSpecError",
    "RobotUnsupported",
    "SceneMode",
    "WristForceKind",
    "library_names",
    "library_robot",
    "load_robot",
    "load_robot_file",
]

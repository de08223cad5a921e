"""`atg-worker robots` (the robot library, or one robot checked and shown) and the `--robot`
flag of the commands that build a Scene.

A robot is a library name or a robot.yaml file (or a folder holding one); either is loaded by
sim_worker.robots (validated, its MJCF compiled and checked). A bad spec is the loader's error
(exit 2, one line); a valid robot the Scene cannot build yet is RobotUnsupported, naming it.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from sim_worker.robots import (
    DEFAULT_ROBOT,
    LoadedRobot,
    RobotUnsupported,
    library_names,
    load_robot,
)

if TYPE_CHECKING:
    from sim_worker.sim.robot_body import RobotDescription


def add_robot_flag(p: argparse.ArgumentParser, what: str = "the scene is built with") -> None:
    p.add_argument(
        "--robot",
        default=DEFAULT_ROBOT,
        metavar="NAME_OR_FILE",
        help=f"the robot {what}: a library robot (atg-worker robots) or a robot.yaml "
        f"(default: {DEFAULT_ROBOT})",
    )


def scene_robot(name_or_file: str) -> RobotDescription:
    """The robot a command builds its Scene with: loaded and checked, then RobotUnsupported when
    the Scene cannot build it yet."""
    # MuJoCo is loaded here, not at import: `atg-worker --help` stays light.
    from sim_worker.sim.robot_body import scene_description

    return scene_description(load_robot(name_or_file))


def robot_argument(name_or_file: str) -> str:
    """--robot for a child process: a library name as it is, a file as an absolute path."""
    return name_or_file if name_or_file in library_names() else str(Path(name_or_file).resolve())


def _runs_here(robot: LoadedRobot) -> str:
    from sim_worker.sim.robot_body import scene_description

    try:
        scene_description(robot)
    except RobotUnsupported as exc:
        return f"no: {exc.missing}"
    return "yes"


def _list() -> int:
    rows = [("NAME", "GRIPPER", "ARM DOF", "CAMERA", "DESCRIPTION")]
    for name in library_names():
        spec = load_robot(name).spec
        gripper = "yes" if spec.gripper is not None else "no"
        rows.append((name, gripper, str(spec.arm_dof), spec.head.camera, spec.description))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:4], widths, strict=True)) + "  " + row[4])
    return 0


def _show(name_or_file: str) -> int:
    robot = load_robot(name_or_file)
    print(f"# {robot.file}: valid; MJCF {robot.mjcf_path} compiles with every named part")
    print(f"# runs in the Scene: {_runs_here(robot)}")
    dumped = yaml.safe_dump(
        robot.spec.model_dump(mode="json"), sort_keys=False, default_flow_style=None, width=100
    )
    print(dumped, end="")
    return 0


def _robots(args: argparse.Namespace) -> int:
    if args.robots_action == "show":
        return _show(args.robot)
    return _list()


def add_robots(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the robot library, or check and show one robot (robots show NAME|FILE)",
        description="Without an action: the library's robots (name, gripper, arm DOF, head "
        "camera, description). `show NAME|FILE`: load a library robot or a robot.yaml, "
        "validate it and compile its MJCF (every error names the file and the field), and "
        "print the spec.",
    )
    actions = p.add_subparsers(dest="robots_action", metavar="ACTION")
    show = actions.add_parser("show", help="validate one robot and print its spec")
    show.add_argument("robot", metavar="NAME_OR_FILE", help="a library robot or a robot.yaml")
    p.set_defaults(command=_robots, robots_action=None)

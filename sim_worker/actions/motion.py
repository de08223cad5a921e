"""What the manual-action controllers share: the object's cloud as the robot senses it, IK
reaches refused when out of reach, the approach-push-back-out motion, and the σ̃ layout of its
three vectors (approach, start, push)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim_worker.errors import SimError
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import GRASP_ROTATION, PARK_Q

#: A reach that misses its IK target by more than this is refused before the arm moves, m.
IK_TOLERANCE_M = 1e-3
#: σ̃ vector names of the manual actions (each as {name}_{dx,dy,dz}_m) and their axes.
VECTORS = ("approach", "start", "push")
AXES = ("dx", "dy", "dz")


class ManualActionFailed(SimError):
    """A manual action could not be carried out (a target out of reach, no object in view)."""


def reach(robot: Robot, target_m: np.ndarray, what: str, failure: type[ManualActionFailed]) -> None:
    """Move the hand to `target_m` (grasp orientation) in one reach; `failure` naming `what`
    when IK misses it by more than IK_TOLERANCE_M (the arm does not move)."""
    ik = robot.solve_ik(target_m, GRASP_ROTATION)
    if ik.position_error_m > IK_TOLERANCE_M:
        raise failure(
            f"{what}: {np.round(target_m, 3).tolist()} m is out of reach "
            f"(IK residual {ik.position_error_m * 1e3:.1f} mm)"
        )
    robot.move_joints(ik.q)


def straight(
    robot: Robot,
    start_m: np.ndarray,
    end_m: np.ndarray,
    steps: int,
    what: str,
    failure: type[ManualActionFailed],
) -> None:
    """A straight line from `start_m` to `end_m` in `steps` reaches."""
    for fraction in np.linspace(0.0, 1.0, steps + 1)[1:]:
        reach(robot, start_m + fraction * (end_m - start_m), what, failure)


def object_cloud(robot: Robot, what: str, failure: type[ManualActionFailed]) -> np.ndarray:
    """(N, 3) m: the points above the table in the parked arm's view; `failure` when none."""
    _, depth = robot.render_rgbd()
    points = robot.segment_cloud(depth)
    if len(points) == 0:
        raise failure(f"{what}: no object above the table in view")
    return np.asarray(points)


def push_and_park(
    robot: Robot,
    origin_m: np.ndarray,
    approach_m: np.ndarray,
    start_m: np.ndarray,
    push_m: np.ndarray,
    waypoints: int,
    what: str,
    failure: type[ManualActionFailed],
) -> None:
    """Reach origin + approach, go straight to origin + start, push by `push_m` in `waypoints`
    steps, back out the same way and park."""
    approach = origin_m + approach_m
    start = origin_m + start_m
    end = start + push_m
    reach(robot, approach, what, failure)
    straight(robot, approach, start, 4, what, failure)
    straight(robot, start, end, waypoints, what, failure)
    straight(robot, end, start, 2, what, failure)
    straight(robot, start, approach, 2, what, failure)
    robot.move_joints(PARK_Q.copy())


def vectors_from(
    parameters: Mapping[str, float], what: str, failure: type[ManualActionFailed]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """approach, start, push (3,) m and waypoints (>= 1) from a σ̃ keyed {vector}_{axis}_m."""
    try:
        approach, start, push = (
            np.array([float(parameters[f"{v}_{axis}_m"]) for axis in AXES]) for v in VECTORS
        )
        waypoints = int(parameters["waypoints"])
    except KeyError as exc:
        raise failure(f"{what} action parameters: missing {exc.args[0]!r}") from None
    return approach, start, push, max(1, waypoints)


def manual_parameters(
    approach_m: np.ndarray, start_m: np.ndarray, push_m: np.ndarray, waypoints: int
) -> dict[str, float]:
    """A manual action's σ̃: the three vectors by axis and the push's waypoints."""
    out: dict[str, float] = {"waypoints": float(waypoints)}
    for name, vector in zip(VECTORS, (approach_m, start_m, push_m), strict=True):
        for axis, value in zip(AXES, vector, strict=True):
            out[f"{name}_{axis}_m"] = float(value)
    return out

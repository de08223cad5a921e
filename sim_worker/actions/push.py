"""The push controller: a manual information-gathering action that moves the object by contact.

From the parked arm the robot measures the object's cloud centre (the object alone is in view),
reaches `approach` (relative to that centre), goes straight to `start`, pushes straight by `push`
through contacts, backs out the same way and parks again, so the next observation sees the
object alone where the push left it. Every target is relative to what the robot sensed; in the
ideal world nothing collides and the object does not move.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sim_worker.errors import SimError
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import GRASP_ROTATION, PARK_Q

#: The controller's name in a model's action.
PUSH = "push"
#: A reach that misses its IK target by more than this is refused before the arm moves, m.
IK_TOLERANCE_M = 1e-3
VECTORS = ("approach", "start", "push")


class PushFailed(SimError):
    """The push could not be carried out (a target out of reach, no object in view)."""


@dataclass(frozen=True, slots=True)
class PushParameters:
    """approach_m, start_m: (3,) m relative to the cloud centre; push_m: (3,) m; waypoints."""

    approach_m: np.ndarray
    start_m: np.ndarray
    push_m: np.ndarray
    waypoints: int

    @classmethod
    def from_action(cls, parameters: Mapping[str, float]) -> PushParameters:
        """From a model action's σ̃: {approach,start,push}_{dx,dy,dz}_m and waypoints."""
        try:
            vectors = [
                np.array([float(parameters[f"{v}_{axis}_m"]) for axis in ("dx", "dy", "dz")])
                for v in VECTORS
            ]
            waypoints = int(parameters["waypoints"])
        except KeyError as exc:
            raise PushFailed(f"push action parameters: missing {exc.args[0]!r}") from None
        return cls(vectors[0], vectors[1], vectors[2], max(1, waypoints))


def push_parameters(
    approach_m: np.ndarray, start_m: np.ndarray, push_m: np.ndarray, waypoints: int
) -> dict[str, float]:
    """The action's σ̃ for PushParameters.from_action."""
    out: dict[str, float] = {"waypoints": float(waypoints)}
    for name, vector in zip(VECTORS, (approach_m, start_m, push_m), strict=True):
        for axis, value in zip(("dx", "dy", "dz"), vector, strict=True):
            out[f"{name}_{axis}_m"] = float(value)
    return out


def _reach(robot: Robot, target_m: np.ndarray) -> None:
    ik = robot.solve_ik(target_m, GRASP_ROTATION)
    if ik.position_error_m > IK_TOLERANCE_M:
        raise PushFailed(
            f"push: {np.round(target_m, 3).tolist()} m is out of reach "
            f"(IK residual {ik.position_error_m * 1e3:.1f} mm)"
        )
    robot.move_joints(ik.q)


def _straight(robot: Robot, start_m: np.ndarray, end_m: np.ndarray, steps: int) -> None:
    for fraction in np.linspace(0.0, 1.0, steps + 1)[1:]:
        _reach(robot, start_m + fraction * (end_m - start_m))


def run_push(robot: Robot, parameters: PushParameters) -> np.ndarray:
    """Push the object as `parameters` say (the arm parked at the start); returns the cloud
    centre (3,) m the push was measured from."""
    _, depth = robot.render_rgbd()
    points = robot.segment_cloud(depth)
    if len(points) == 0:
        raise PushFailed("push: no object above the table in view")
    centre = points.mean(axis=0)
    approach = centre + parameters.approach_m
    start = centre + parameters.start_m
    end = start + parameters.push_m
    _reach(robot, approach)
    _straight(robot, approach, start, 4)
    _straight(robot, start, end, parameters.waypoints)
    _straight(robot, end, start, 2)
    _straight(robot, start, approach, 2)
    robot.move_joints(PARK_Q.copy())
    return np.asarray(centre)

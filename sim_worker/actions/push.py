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

from sim_worker.actions.motion import (
    IK_TOLERANCE_M,
    VECTORS,
    ManualActionFailed,
    manual_parameters,
    object_cloud,
    push_and_park,
    vectors_from,
)
from sim_worker.sim.robot import Robot

__all__ = [
    "IK_TOLERANCE_M",
    "VECTORS",
    "PushFailed",
    "PushParameters",
    "push_parameters",
    "run_push",
]


class PushFailed(ManualActionFailed):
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
        return cls(*vectors_from(parameters, "push", PushFailed))


#: The action's σ̃ for PushParameters.from_action.
push_parameters = manual_parameters


def run_push(robot: Robot, parameters: PushParameters) -> np.ndarray:
    """Push the object as `parameters` say (the arm parked at the start); returns the cloud
    centre (3,) m the push was measured from."""
    centre = object_cloud(robot, "push", PushFailed).mean(axis=0)
    p = parameters
    push_and_park(robot, centre, p.approach_m, p.start_m, p.push_m, p.waypoints, "push", PushFailed)
    return np.asarray(centre)

"""The topple controller: a manual information-gathering action that tips a standing object over.

From the parked arm the robot measures the object's cloud: its centre across the table and its
top (a high percentile of the points' heights, so depth noise does not set it). Targets are
relative to that top centre, because a topple's lever is the height it is pushed at: the hand
reaches `approach`, goes straight to `start` (below the top), pushes by `push` across the table
in `waypoints` steps through contacts, backs out the same way and parks. In the ideal world
nothing collides and the object stays standing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sim_worker.actions.motion import (
    ManualActionFailed,
    object_cloud,
    push_and_park,
    vectors_from,
)
from sim_worker.sim.robot import Robot

#: The cloud's top is this percentile of its points' heights.
TOP_PERCENTILE = 98.0


class ToppleFailed(ManualActionFailed):
    """The topple could not be carried out (a target out of reach, no object in view)."""


@dataclass(frozen=True, slots=True)
class ToppleParameters:
    """approach_m, start_m: (3,) m relative to the cloud's top centre; push_m: (3,) m;
    waypoints: the push's straight steps."""

    approach_m: np.ndarray
    start_m: np.ndarray
    push_m: np.ndarray
    waypoints: int

    @classmethod
    def from_action(cls, parameters: Mapping[str, float]) -> ToppleParameters:
        """From a model action's σ̃: {approach,start,push}_{dx,dy,dz}_m and waypoints."""
        return cls(*vectors_from(parameters, "topple", ToppleFailed))


def _top_centre(robot: Robot) -> np.ndarray:
    points = object_cloud(robot, "topple", ToppleFailed)
    centre = points.mean(axis=0)
    centre[2] = float(np.percentile(points[:, 2], TOP_PERCENTILE))
    return np.asarray(centre)


def run_topple(robot: Robot, parameters: ToppleParameters) -> np.ndarray:
    """Tip the object over as `parameters` say (the arm parked at the start); returns the
    cloud's top centre (3,) m the targets were measured from. ToppleFailed when a target is out
    of reach (before the arm moves there)."""
    top = _top_centre(robot)
    p = parameters
    push_and_park(
        robot, top, p.approach_m, p.start_m, p.push_m, p.waypoints, "topple", ToppleFailed
    )
    return top

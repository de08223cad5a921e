"""Runs a model's manual action by its controller (push, topple): one entry for the
demonstration and the identify trial."""

from __future__ import annotations

from planner.enums import MANUAL_CONTROLLERS, Controller
from planner.model import Action
from sim_worker.actions.push import PushParameters, run_push
from sim_worker.actions.topple import ToppleParameters, run_topple
from sim_worker.errors import SimError
from sim_worker.sim.robot import Robot

__all__ = ["MANUAL_CONTROLLERS", "run_manual_action"]


def run_manual_action(robot: Robot, action: Action) -> None:
    """Carry out `action` (a manual controller's) from the parked arm; PushFailed/ToppleFailed
    as its controller raises them."""
    if action.controller == Controller.PUSH:
        run_push(robot, PushParameters.from_action(action.parameters))
    elif action.controller == Controller.TOPPLE:
        run_topple(robot, ToppleParameters.from_action(action.parameters))
    else:
        raise SimError(
            f"action {action.name!r}: controller {action.controller!r} is not a manual one "
            f"(one of {', '.join(MANUAL_CONTROLLERS)})"
        )

"""An ObjectModel as the contract's JSON body (docs/contract.md, `POST /models`), and back.

The one (de)serialisation of a model: the worker, demo-build and the service's schema examples
all use it, so the body cannot drift between them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel

from planner.model import (
    TORSO,
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    ObjectModel,
    OutcomeStats,
    Robot,
)


def robot_to_body(robot: Robot) -> dict[str, Any]:
    """A model's `robot` as JSON: {"name", "actions": [kind, ...]}."""
    return {"name": robot.name, "actions": [k.value for k in robot.actions]}


def robot_from_body(body: Mapping[str, Any] | None) -> Robot:
    """The robot of a `robot` body; None (a body without one) is the torso."""
    if body is None:
        return TORSO
    return Robot(str(body["name"]), tuple(body["actions"]))


def _action_body(a: Action) -> dict[str, Any]:
    body: dict[str, Any] = {
        "name": a.name,
        "kind": a.kind.value,
        "controller": a.controller,
        "parameters": dict(a.parameters),
        "motor_resources": list(a.motor_resources),
    }
    if a.cost_s is not None:  # absent: the kind's default
        body["cost_s"] = a.cost_s
    return body


def model_to_body(model: ObjectModel, description: str = "") -> dict[str, Any]:
    """The `POST /models` body of a model (edge errors are learned state, so not posted)."""
    return {
        "name": model.name,
        "description": description,
        "robot": robot_to_body(model.robot),
        "aspects": [
            {
                "name": a.name,
                "epsilon_radius_m": a.epsilon_radius_m,
                "roa_radius_m": a.roa_radius_m,
                "appearance": a.appearance,
            }
            for a in model.aspects
        ],
        "actions": [_action_body(a) for a in model.actions],
        "edges": [
            {
                "source": e.source,
                "target": e.target,
                "action": e.action,
                "error_bound_m": e.error_bound_m,
                "successes": e.stats.successes,
                "failures": e.stats.failures,
            }
            for e in model.edges
        ],
    }


def model_from_body(body: Mapping[str, Any] | BaseModel) -> ObjectModel:
    """A model from a `POST /models` body or a `GET /models/{id}` response, as JSON or as the
    contract's ModelIn / ModelOut (extra keys ignored).

    Construction validates, so a malformed body raises a PlannerError naming the field. A body
    without `robot` is the torso's.
    """
    if isinstance(body, BaseModel):
        body = body.model_dump(mode="json")
    return ObjectModel(
        name=str(body["name"]),
        aspects=tuple(
            Aspect(
                name=a["name"],
                epsilon_radius_m=a["epsilon_radius_m"],
                roa_radius_m=a["roa_radius_m"],
                appearance=a["appearance"],
            )
            for a in body["aspects"]
        ),
        actions=tuple(
            Action(
                name=a["name"],
                kind=ActionKind(a["kind"]),
                controller=a.get("controller", ""),
                parameters=a.get("parameters", {}),
                motor_resources=tuple(a.get("motor_resources", ())),
                cost_s=a.get("cost_s"),
            )
            for a in body["actions"]
        ),
        edges=tuple(
            ActionEdge(
                source=e["source"],
                target=e["target"],
                action=e["action"],
                error_bound_m=e["error_bound_m"],
                stats=OutcomeStats(
                    successes=int(e.get("successes", 0)),
                    failures=int(e.get("failures", 0)),
                    errors_m=tuple(e.get("errors_m", ())),
                ),
            )
            for e in body["edges"]
        ),
        robot=robot_from_body(body.get("robot")),
    )

"""Schemas of models, their actions and their edges."""

# Pydantic copies field defaults per instance; ruff cannot see across modules that Strict is one.
# ruff: noqa: RUF012

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from planner.contract.aspects import AspectIn, AspectOut
from planner.contract.common import (
    ActionKindField,
    Count,
    Finite,
    Length,
    Name,
    Out,
    ShortText,
    Strict,
    Text,
)
from planner.errors import InvalidValue
from planner.examples import screwdriver_model
from planner.inspection import signature_from_parameters
from planner.model import DEFAULT_COST_S, TORSO, ActionKind
from planner.wire import model_to_body, robot_to_body

#: An action's time cost, seconds (a day at most).
# Above zero: the cost-aware identification policy divides the entropy removed by it.
CostS = Annotated[float, Field(gt=0.0, le=86_400.0)]
COST_DESCRIPTION = (
    "Its time cost in robot seconds, which the identification policy may weigh; null or "
    "absent: its kind's default ("
    + ", ".join(f"{k.value} {v:g} s" for k, v in DEFAULT_COST_S.items())
    + ")."
)
ROBOT_DESCRIPTION = (
    "The robot the model was built for: its name and the action kinds it can execute (a robot "
    "without a gripper: slide and funnel). Every action of the model must be of one of these "
    f"kinds. Absent: the torso, {robot_to_body(TORSO)}."
)


def _distinct(kinds: list[ActionKind]) -> list[ActionKind]:
    for kind in kinds:
        if kinds.count(kind) > 1:
            raise ValueError(f"list each action kind once; {kind.value} appears more than once")
    return kinds


class RobotIn(Strict):
    name: Name
    actions: Annotated[
        list[ActionKindField],
        Field(min_length=1, max_length=len(ActionKind)),
        AfterValidator(_distinct),
    ]


class RobotOut(Out):
    name: str
    actions: list[ActionKind]


class ActionIn(Strict):
    name: Name
    kind: ActionKindField
    controller: ShortText = ""
    parameters: Annotated[dict[Name, Finite], Field(max_length=64)] = {}
    motor_resources: Annotated[list[Name], Field(max_length=64)] = []
    cost_s: Annotated[CostS | None, Field(description=COST_DESCRIPTION)] = None

    @model_validator(mode="after")
    def _inspect_carries_its_signature(self) -> ActionIn:
        # An inspect's parameters are its signature (decision 0050): the turns it makes and
        # what its demonstration read at each, which identification compares a reading with.
        if self.kind == ActionKind.INSPECT:
            try:
                signature_from_parameters(self.parameters)
            except InvalidValue as exc:
                raise ValueError(f"an inspect action's parameters.{exc}") from exc
        return self


class ActionOut(Out):
    """`cost_s` as posted (null: the kind's default); `time_cost_s` what it costs, seconds."""

    name: str
    kind: str
    controller: str
    parameters: dict[str, float]
    motor_resources: list[str]
    cost_s: float | None = None
    time_cost_s: float


class EdgeIn(Strict):
    source: Name
    target: Name
    action: Name
    error_bound_m: Length
    successes: Count = 0
    failures: Count = 0

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "source": "tool-in-view",
                    "target": "hand-beside-tool",
                    "action": "slide-to-beside",
                    "error_bound_m": 0.015,
                    "successes": 0,
                    "failures": 0,
                }
            ]
        }
    )


class EdgePatch(Strict):
    error_bound_m: Length | None = None
    successes: Count | None = None
    failures: Count | None = None


class EdgeOut(Out):
    id: int
    source: str
    target: str
    action: str
    error_bound_m: float
    successes: int
    failures: int
    errors_m: list[float]


# The docs' example body: the paper's model through the one model serialisation.
SCREWDRIVER_EXAMPLE: dict[str, Any] = model_to_body(screwdriver_model(), "the paper's screwdriver")


def _torso() -> RobotIn:
    return RobotIn.model_validate(robot_to_body(TORSO), strict=False)


class ModelIn(Strict):
    name: Name
    description: Text = ""
    robot: Annotated[RobotIn, Field(default_factory=_torso, description=ROBOT_DESCRIPTION)]
    aspects: Annotated[list[AspectIn], Field(min_length=1, max_length=5000)]
    actions: Annotated[list[ActionIn], Field(max_length=1000)] = []
    edges: Annotated[list[EdgeIn], Field(max_length=50_000)] = []
    # The object spec's wire form (planner.objects.object_to_wire), checked by
    # planner.objects.object_from_wire when the model is created; null for none.
    object: dict[str, Any] | None = None

    model_config = ConfigDict(json_schema_extra={"examples": [SCREWDRIVER_EXAMPLE]})


class ModelOut(Out):
    id: int
    name: str
    description: str
    robot: Annotated[RobotOut, Field(description=ROBOT_DESCRIPTION)]
    aspects: list[AspectOut]
    actions: list[ActionOut]
    edges: list[EdgeOut]
    object: dict[str, Any] | None = None
    created_at: datetime


class ModelSummary(Out):
    id: int
    name: str
    aspects: int
    edges: int


class ModelList(BaseModel):
    items: list[ModelSummary]
    total: int

"""Schemas of plans and model analysis."""

from __future__ import annotations

from typing import Annotated

from pydantic import ConfigDict, Field

from planner.contract.common import Name, Out, Probability, Strict, StructureField
from planner.model import ActionKind, Structure


class PlanIn(Strict):
    goal: Name
    structure: StructureField
    start: Name | None = None
    belief: Annotated[dict[Name, Probability], Field(max_length=5000)] | None = None

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"goal": "pregrasp", "structure": "funnel-slide-funnel", "start": "tool-in-view"}
            ]
        }
    )


class PlanStepOut(Out):
    index: int
    kind: ActionKind
    action: str
    source: str
    target: str
    error_bound_m: float
    target_roa_radius_m: float
    certified: bool


class BrokenStepOut(Out):
    index: int
    reason: str


class PlanOut(Out):
    structure: Structure
    start: str
    goal: str
    steps: list[PlanStepOut]
    success_probability: float
    guaranteed: bool
    broken: list[BrokenStepOut]

    model_config = ConfigDict(
        from_attributes=True,
        json_schema_extra={
            "examples": [
                {
                    "structure": "funnel-slide-funnel",
                    "start": "tool-in-view",
                    "goal": "pregrasp",
                    "steps": [
                        {
                            "index": 0,
                            "kind": "slide",
                            "action": "slide-to-beside",
                            "source": "tool-in-view",
                            "target": "hand-beside-tool",
                            "error_bound_m": 0.015,
                            "target_roa_radius_m": 0.015,
                            "certified": True,
                        },
                        {
                            "index": 1,
                            "kind": "funnel",
                            "action": "servo",
                            "source": "hand-beside-tool",
                            "target": "hand-beside-tool",
                            "error_bound_m": 0.002,
                            "target_roa_radius_m": 0.015,
                            "certified": True,
                        },
                    ],
                    "success_probability": 0.75,
                    "guaranteed": True,
                    "broken": [],
                }
            ]
        },
    )


class AnalysisOut(Out):
    complete: bool
    complete_reasons: list[str]
    sufficient: bool
    sufficient_reasons: list[str]

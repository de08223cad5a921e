"""Shared schema types: bounded names, lengths and ids, the strict request base, the error body.

Requests are strict (no str -> int coercion, no NaN/inf, no extra keys). Bounds keep every value
inside what the database and the planner can hold: lengths in metres are at most MAX_LENGTH_M,
counts and ids fit a signed 63-bit integer, names fit the URL path.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from planner.enums import (
    ExperimentKind,
    FunnelStop,
    IdentifyStop,
    Outcome,
    Policy,
    ProfileName,
    RoaNoise,
    TrialKind,
)
from planner.model import ActionKind, ServoMode, Structure

MAX_LENGTH_M = 1000.0
MAX_INT = 2**62
NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$"

Name = Annotated[str, StringConstraints(pattern=NAME_PATTERN, min_length=1, max_length=128)]
Label = Annotated[str, StringConstraints(min_length=1, max_length=128, pattern=r"\S")]
Text = Annotated[str, Field(max_length=10_000)]
ShortText = Annotated[str, Field(max_length=128)]
Length = Annotated[float, Field(ge=0.0, le=MAX_LENGTH_M)]
Finite = Annotated[float, Field(ge=-1e9, le=1e9)]
Offset = Annotated[float, Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
Count = Annotated[int, Field(ge=0, le=MAX_INT)]
Id = Annotated[int, Field(ge=1, le=MAX_INT)]
Token = Annotated[str, Field(min_length=1, max_length=128)]
# Enums parse from their JSON strings even in strict models.
StructureField = Annotated[Structure, Field(strict=False)]
ServoModeField = Annotated[ServoMode, Field(strict=False)]
ActionKindField = Annotated[ActionKind, Field(strict=False)]
TrialKindField = Annotated[TrialKind, Field(strict=False)]
PolicyField = Annotated[Policy, Field(strict=False)]
ProfileField = Annotated[ProfileName, Field(strict=False)]
RoaNoiseField = Annotated[RoaNoise, Field(strict=False)]
ExperimentKindField = Annotated[ExperimentKind, Field(strict=False)]
OutcomeField = Annotated[Outcome, Field(strict=False)]
IdentifyStopField = Annotated[IdentifyStop, Field(strict=False)]
FunnelStopField = Annotated[FunnelStop, Field(strict=False)]
B64 = Annotated[str, Field(max_length=32 * 1024 * 1024)]


class Strict(BaseModel):
    model_config = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")


class Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class ErrorBody(BaseModel):
    """Every error: a message naming the field and the valid choices (or FastAPI's 422 list)."""

    detail: str | list[dict[str, Any]]
    field: str | None = None
    choices: list[str] | None = None


class Health(BaseModel):
    status: str
    database: str

    model_config = ConfigDict(json_schema_extra={"examples": [{"status": "ok", "database": "ok"}]})

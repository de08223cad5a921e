"""API schemas of experiments (POST /experiments ...). Requests strict, as in service/schemas/."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from planner.contract.common import (
    ExperimentKindField,
    Id,
    Name,
    PolicyField,
    ProfileField,
    RoaNoiseField,
    ServoModeField,
    Strict,
    StructureField,
    TrialKindField,
)
from planner.contract.trials import IDENTIFY_DEFAULTS
from planner.enums import ExperimentStatus, Policy, ProfileName, TrialKind
from planner.model import ServoMode, Structure
from planner.paper import (
    CONVERGENCE_STRUCTURES,
    PAPER_DIRECTIONS,
    PAPER_GRID_SIZE,
    PAPER_SLIDE1_MAGNITUDES_M,
    PAPER_SLIDE2_MAGNITUDES_M,
)

MAX_GRID_SIZE = 41
MaxIterations = Annotated[int, Field(ge=1, le=10_000)]
NoiseMagnitude = Annotated[float, Field(ge=0.0, le=0.1)]
Magnitudes = Annotated[list[NoiseMagnitude], Field(min_length=1, max_length=10)]


class ExperimentIn(Strict):
    """`model_id` is the model the experiment is about (required for roa and convergence; an
    identification experiment's is its first candidate)."""

    kind: ExperimentKindField
    model_id: Id | None = None
    params: dict[str, Any] = Field(default_factory=dict)
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    servo_mode: ServoModeField = ServoMode.PROBE_GN
    max_attempts: Annotated[int, Field(ge=1, le=100)] = 3

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "kind": "roa",
                    "model_id": 1,
                    "params": {
                        "aspect": "hand-beside-tool",
                        "noise": "post-slide",
                        "grid_size": 17,
                        "noise_profile": "realistic",
                    },
                    "seed": 0,
                    "servo_mode": "probe-gn",
                },
                {
                    "kind": "convergence",
                    "model_id": 1,
                    "params": {"noise_profile": "ideal"},
                    "seed": 0,
                    "servo_mode": "probe-gn",
                },
                {
                    "kind": "identification",
                    "params": {
                        "models": [1, 2, 3],
                        "seeds_per_object": 5,
                        "policies": ["entropy", "random", "pouct"],
                        "noise_profile": "realistic",
                    },
                    "seed": 0,
                },
            ]
        }
    )


class RoaParams(Strict):
    """Region of attraction (Figures 7-9): a grid_size² grid of X-Y offsets, one trial each.
    noise "post-slide": the offset is added to the slide into the aspect from its predecessor
    (a funnel-slide-funnel trial from the predecessor; the case is the last funnel)."""

    aspect: Name
    noise: RoaNoiseField
    # The world every trial of the experiment runs in (planner.noise_profile.PROFILES).
    noise_profile: ProfileField = ProfileName.IDEAL
    # Default: 0.06 m for hand-beside-tool and pregrasp, else four times the stored radius.
    half_range_m: Annotated[float, Field(gt=0.0, le=0.2)] | None = None
    grid_size: Annotated[int, Field(ge=1, le=MAX_GRID_SIZE)] = PAPER_GRID_SIZE
    max_iterations: MaxIterations = 1000
    # A converged cell counts towards accurate_radius_m when it ends within this X-Y error.
    accuracy_tolerance_cm: Annotated[float, Field(gt=0.0, le=100.0)] = 1.0


class ConvergenceParams(Strict):
    """Convergence (Figure 10, Table 1): magnitudes x magnitudes x directions, every structure."""

    start: Name = "tool-in-view"
    goal: Name = "pregrasp"
    slide1_magnitudes_m: Magnitudes = Field(default_factory=lambda: list(PAPER_SLIDE1_MAGNITUDES_M))
    slide2_magnitudes_m: Magnitudes = Field(default_factory=lambda: list(PAPER_SLIDE2_MAGNITUDES_M))
    directions: Annotated[int, Field(ge=1, le=64)] = PAPER_DIRECTIONS
    direction_phase_rad: Annotated[float, Field(ge=-7.0, le=7.0)] = 0.0
    structures: Annotated[list[StructureField], Field(min_length=1, max_length=2)] = Field(
        default_factory=lambda: list(CONVERGENCE_STRUCTURES)
    )
    max_iterations: MaxIterations = 1000
    noise_profile: ProfileField = ProfileName.IDEAL


def _identifies(kind: TrialKind) -> TrialKind:
    if not kind.identifies:
        raise ValueError(
            "an identification experiment runs "
            + " or ".join(k.value for k in TrialKind if k.identifies)
            + " trials"
        )
    return kind


IdentifyTrialKindField = Annotated[TrialKindField, AfterValidator(_identifies)]


class IdentificationParams(Strict):
    """Identification (issue 14): every scene object x `seeds_per_object` seeds x every policy,
    one identify trial each, with every candidate model in its belief. `models` default: the
    newest posted model of each library object (by its object spec, else its name);
    `scene_objects` default: each candidate's object. Seeds are the experiment's seed plus the
    case's seed index, the same for every policy (paired cases)."""

    models: Annotated[list[Id], Field(min_length=2, max_length=64)] | None = None
    scene_objects: Annotated[list[Name], Field(min_length=1, max_length=64)] | None = None
    seeds_per_object: Annotated[int, Field(ge=1, le=1000)] = 5
    policies: Annotated[list[PolicyField], Field(min_length=1, max_length=3)] = Field(
        default_factory=lambda: list(Policy)
    )
    trial_kind: IdentifyTrialKindField = TrialKind.IDENTIFY
    noise_profile: ProfileField = ProfileName.REALISTIC
    max_actions: Annotated[int, Field(ge=1, le=10_000)] = IDENTIFY_DEFAULTS["max_actions"]
    stop_entropy_bits: Annotated[float, Field(ge=0.0, le=64.0)] = IDENTIFY_DEFAULTS[
        "stop_entropy_bits"
    ]
    horizon: Annotated[int, Field(ge=1, le=3)] = IDENTIFY_DEFAULTS["horizon"]
    start: Name = "tool-in-view"
    goal: Name = "pregrasp"
    structure: StructureField = Structure.FUNNEL_SLIDE_FUNNEL
    max_iterations: MaxIterations = 1000


class Progress(BaseModel):
    total: int
    queued: int
    leased: int
    done: int
    dead: int
    cancelled: int = 0
    finished: int  # done + dead + cancelled


class ExperimentOut(BaseModel):
    id: int
    model_id: int
    kind: str
    servo_mode: str
    seed: int
    params: dict[str, Any]
    status: ExperimentStatus
    progress: Progress
    summary: dict[str, Any] | None
    written_roa_radius_m: float | None
    plots: list[str]  # names for GET /experiments/{id}/plots/{name}.png (when done)
    created_at: datetime
    updated_at: datetime
    completed_at: datetime | None


class ExperimentList(BaseModel):
    items: list[ExperimentOut]  # without the summary (GET one experiment for it)
    total: int


class CaseOut(BaseModel):
    case_index: int
    trial_id: int
    status: str
    params: dict[str, Any]
    outcome: str | None
    converged: bool | None  # every funnel of the trial converged (None: no funnel ran)
    iterations: int | None  # of the first funnel
    final_error_xy_cm: float | None
    funnels: list[dict[str, Any]]  # [{"aspect", "converged", "iterations"}] in step order


class CaseList(BaseModel):
    items: list[CaseOut]
    total: int

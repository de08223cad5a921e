"""API schemas of experiments (POST /experiments ...). Requests strict, as in service/schemas/."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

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
from planner.contract.summaries import Summary, parse_summary
from planner.contract.trials import IDENTIFY_DEFAULTS
from planner.enums import (
    ExperimentKind,
    ExperimentStatus,
    Policy,
    ProfileName,
    RoaNoise,
    TrialKind,
)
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
                {
                    "kind": "grasp",
                    "params": {"trials_per_model": 100, "noise_profile": "realistic"},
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


class GraspParams(Strict):
    """The grasp experiment (issue 26, decision 0046): `trials_per_model` seeded grasp trials
    of each model (a model of a robot with a gripper; default: the newest such model of each
    library object), from `start` to `goal` in `structure`. Seeds are the experiment's seed
    plus the trial's index, the same for every model."""

    models: Annotated[list[Id], Field(min_length=1, max_length=64)] | None = None
    trials_per_model: Annotated[int, Field(ge=1, le=1000)] = 100
    noise_profile: ProfileField = ProfileName.REALISTIC
    start: Name = "tool-in-view"
    goal: Name = "placed"
    structure: StructureField = Structure.SLIDE_SLIDE


class RoaParamsOut(BaseModel):
    """A region-of-attraction experiment's params as the service stores them (RoaParams with
    its defaults resolved, and what it derived). None: a key that experiments from before it
    was stored lack."""

    aspect: str
    noise: RoaNoise
    noise_profile: ProfileName | None = None  # None: before noise profiles (the ideal world)
    half_range_m: float
    grid_size: int
    max_iterations: int
    accuracy_tolerance_cm: float | None = None
    cell_spacing_m: float
    previous_roa_radius_m: float | None = None  # the aspect's radius when it was created
    roa_radii_m: dict[str, float] | None = None  # every aspect's, likewise
    predecessor: str | None = None  # post-slide noise: the aspect the slide starts from
    slide_action: str | None = None


class ConvergenceParamsOut(BaseModel):
    """A convergence experiment's params as stored (ConvergenceParams resolved, with the plan's
    two slides and its funnel aspects)."""

    start: str
    goal: str
    slide1_magnitudes_m: list[float]
    slide2_magnitudes_m: list[float]
    directions: int
    direction_phase_rad: float
    structures: list[str]
    max_iterations: int
    noise_profile: ProfileName | None = None
    slide_actions: list[str]
    funnel_aspects: list[str]
    roa_radii_m: dict[str, float] | None = None


class IdentificationParamsOut(BaseModel):
    """An identification experiment's params as stored (IdentificationParams resolved: the
    candidates, the scene objects, and each candidate's object by model id)."""

    models: list[int]
    scene_objects: list[str] = Field(default_factory=list)
    seeds_per_object: int | None = None
    policies: list[str]
    trial_kind: TrialKind | None = None
    noise_profile: ProfileName | None = None
    max_actions: int | None = None
    stop_entropy_bits: float | None = None
    horizon: int | None = None
    start: str | None = None
    goal: str | None = None
    structure: str | None = None
    max_iterations: int | None = None
    candidate_objects: dict[str, str]  # model id -> library object


class GraspParamsOut(BaseModel):
    """A grasp experiment's params as stored (GraspParams resolved: the models and each
    model's object by model id)."""

    models: list[int]
    trials_per_model: int
    noise_profile: ProfileName
    start: str
    goal: str
    structure: str
    model_objects: dict[str, str]  # model id -> library object


ResolvedParams = RoaParamsOut | ConvergenceParamsOut | IdentificationParamsOut | GraspParamsOut
RESOLVED_PARAMS: dict[str, type[ResolvedParams]] = {
    ExperimentKind.ROA: RoaParamsOut,
    ExperimentKind.CONVERGENCE: ConvergenceParamsOut,
    ExperimentKind.IDENTIFICATION: IdentificationParamsOut,
    ExperimentKind.GRASP: GraspParamsOut,
}


class Progress(BaseModel):
    total: int
    queued: int
    leased: int
    done: int
    dead: int
    cancelled: int = 0
    finished: int  # done + dead + cancelled


class ExperimentOut(BaseModel):
    """`summary` is the model of the experiment's kind (planner.contract.summaries), None until
    the experiment is done and in lists."""

    id: int
    model_id: int
    kind: ExperimentKind
    servo_mode: str
    seed: int
    params: dict[str, Any]
    status: ExperimentStatus
    progress: Progress
    summary: Summary | None
    written_roa_radius_m: float | None
    plots: list[str]  # names for GET /experiments/{id}/plots/{name}.png (when done)
    created_at: datetime
    updated_at: datetime
    completed_at: datetime | None

    @property
    def resolved(self) -> ResolvedParams:
        """`params` parsed as the model of the experiment's kind (the stored JSON is served as
        it is; readers use this)."""
        return RESOLVED_PARAMS[self.kind].model_validate(self.params)

    @model_validator(mode="before")
    @classmethod
    def _summary_of_its_kind(cls, data: Any) -> Any:
        # The kind discriminates the summary (the summaries carry no kind of their own).
        if isinstance(data, dict) and isinstance(data.get("summary"), dict):
            data = {**data, "summary": parse_summary(str(data.get("kind")), data["summary"])}
        return data


class ExperimentList(BaseModel):
    items: list[ExperimentOut]  # without the summary (GET one experiment for it)
    total: int


class CaseFunnel(BaseModel):
    """One funnel step of a case's trial (None: the step did not report it)."""

    aspect: str | None
    converged: bool
    iterations: int | None


class CaseOut(BaseModel):
    case_index: int
    trial_id: int
    status: str
    params: dict[str, Any]
    outcome: str | None
    converged: bool | None  # every funnel of the trial converged (None: no funnel ran)
    iterations: int | None  # of the first funnel
    final_error_xy_cm: float | None
    funnels: list[CaseFunnel]  # in step order


class CaseList(BaseModel):
    items: list[CaseOut]
    total: int

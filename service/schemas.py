"""API schemas (pydantic). Requests are strict (no str -> int coercion, no NaN/inf, no extra keys).

Bounds keep every value inside what the database and the planner can hold: lengths in metres are
at most MAX_LENGTH_M, counts and ids fit a signed 63-bit integer, names fit the URL path.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from planner.model import ServoMode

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
Structure = Literal["funnel-slide-funnel", "slide-slide"]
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


# --- models -----------------------------------------------------------------------------------


class AspectIn(Strict):
    name: Name
    epsilon_radius_m: Length
    roa_radius_m: Length
    appearance: Label

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "name": "hand-beside-tool",
                    "epsilon_radius_m": 0.002,
                    "roa_radius_m": 0.015,
                    "appearance": "hand-beside",
                }
            ]
        }
    )


class AspectPatch(Strict):
    epsilon_radius_m: Length | None = None
    roa_radius_m: Length | None = None
    appearance: Label | None = None


class AspectOut(Out):
    name: str
    epsilon_radius_m: float
    roa_radius_m: float
    appearance: str
    has_observation: bool


class ActionIn(Strict):
    name: Name
    kind: Literal["slide", "funnel"]
    controller: ShortText = ""
    parameters: Annotated[dict[Name, Finite], Field(max_length=64)] = {}
    motor_resources: Annotated[list[Name], Field(max_length=64)] = []


class ActionOut(Out):
    name: str
    kind: str
    controller: str
    parameters: dict[str, float]
    motor_resources: list[str]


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


SCREWDRIVER_EXAMPLE: dict[str, Any] = {
    "name": "screwdriver",
    "description": "the paper's screwdriver",
    "aspects": [
        {
            "name": "tool-in-view",
            "epsilon_radius_m": 0.002,
            "roa_radius_m": 0.0,
            "appearance": "tool",
        },
        {
            "name": "hand-beside-tool",
            "epsilon_radius_m": 0.002,
            "roa_radius_m": 0.015,
            "appearance": "hand-beside",
        },
        {
            "name": "pregrasp",
            "epsilon_radius_m": 0.002,
            "roa_radius_m": 0.005,
            "appearance": "pregrasp",
        },
    ],
    "actions": [
        {
            "name": "slide-to-beside",
            "kind": "slide",
            "controller": "relative_to_cloud_centre",
            "parameters": {"dx_m": 0.0, "dy_m": -0.06, "dz_m": 0.05},
            "motor_resources": ["arm"],
        },
        {
            "name": "slide-to-pregrasp",
            "kind": "slide",
            "controller": "relative_to_hand",
            "parameters": {"dx_m": 0.0, "dy_m": 0.04, "dz_m": -0.03},
            "motor_resources": ["arm"],
        },
        {"name": "servo", "kind": "funnel", "controller": "visual_servo", "parameters": {}},
    ],
    "edges": [
        {
            "source": "tool-in-view",
            "target": "hand-beside-tool",
            "action": "slide-to-beside",
            "error_bound_m": 0.015,
        },
        {
            "source": "hand-beside-tool",
            "target": "pregrasp",
            "action": "slide-to-pregrasp",
            "error_bound_m": 0.003,
        },
    ],
}


class ModelIn(Strict):
    name: Name
    description: Text = ""
    aspects: Annotated[list[AspectIn], Field(min_length=1, max_length=5000)]
    actions: Annotated[list[ActionIn], Field(max_length=1000)] = []
    edges: Annotated[list[EdgeIn], Field(max_length=50_000)] = []

    model_config = ConfigDict(json_schema_extra={"examples": [SCREWDRIVER_EXAMPLE]})


class ModelOut(Out):
    id: int
    name: str
    description: str
    aspects: list[AspectOut]
    actions: list[ActionOut]
    edges: list[EdgeOut]
    created_at: datetime


class ModelSummary(Out):
    id: int
    name: str
    aspects: int
    edges: int


class ModelList(BaseModel):
    items: list[ModelSummary]
    total: int


# --- observations and jacobians ---------------------------------------------------------------


class Intrinsics(Strict):
    fx: Annotated[float, Field(gt=0.0, le=1e6)]
    fy: Annotated[float, Field(gt=0.0, le=1e6)]
    cx: Annotated[float, Field(ge=-1e6, le=1e6)]
    cy: Annotated[float, Field(ge=-1e6, le=1e6)]


class HandPose(Strict):
    x_m: Offset
    y_m: Offset
    z_m: Offset


Keypoint = Annotated[list[Finite], Field(min_length=6, max_length=6)]
Pixels = Annotated[int, Field(ge=1, le=8192)]


class ObservationIn(Strict):
    """A stored observation: keypoints (N, 6) [x_px, y_px, size_px, angle_deg, response, octave],
    descriptors (N, 32) uint8 for orb or (N, 128) float32 for sift, an RGB PNG (H, W, 3), and a
    depth buffer (H, W) little-endian float32 metres, all base64."""

    width: Pixels
    height: Pixels
    intrinsics: Intrinsics
    descriptor_kind: Literal["orb", "sift"]
    keypoints: Annotated[list[Keypoint], Field(max_length=100_000)]
    descriptors_b64: B64
    rgb_png_b64: B64
    depth_b64: B64
    joint_positions: Annotated[list[Finite], Field(min_length=7, max_length=7)] | None = None
    hand_pose_truth: HandPose | None = None


class ObservationOut(BaseModel):
    width: int
    height: int
    intrinsics: dict[str, float]
    descriptor_kind: str
    keypoints: list[list[float]]
    descriptors_b64: str
    rgb_png_b64: str
    depth_b64: str
    joint_positions: list[float] | None
    hand_pose_truth: dict[str, float] | None


MAX_JACOBIAN_ROWS = 20_000
Matrix = Annotated[
    list[Annotated[list[Finite], Field(min_length=1, max_length=256)]],
    # rows: (x, y, angle[, depth]) per target keypoint, so up to 4 x 5000 keypoints.
    Field(min_length=1, max_length=MAX_JACOBIAN_ROWS),
]


class JacobianValues(Strict):
    rows: Annotated[int, Field(ge=1, le=MAX_JACOBIAN_ROWS)]
    cols: Annotated[int, Field(ge=1, le=256)]
    values: Matrix


class JacobianIn(JacobianValues):
    runs: Count = 0


class JacobianOut(Out):
    rows: int
    cols: int
    values: list[list[float]]
    runs: int


# --- plans and analysis -----------------------------------------------------------------------


class PlanIn(Strict):
    goal: Name
    structure: Structure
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
    kind: str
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
    structure: str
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


# --- beliefs ----------------------------------------------------------------------------------


class Hypothesis(Strict):
    model_id: Id
    aspect: Name
    p: Probability


class BeliefIn(Strict):
    models: Annotated[list[Id], Field(min_length=1, max_length=64)]
    prior: Annotated[list[Hypothesis], Field(max_length=10_000)] | None = None


class HypothesisOut(BaseModel):
    model_id: int
    aspect: str
    p: float


class BeliefOut(BaseModel):
    id: int
    distribution: list[HypothesisOut]
    most_likely: HypothesisOut
    entropy_bits: float
    model_entropy_bits: float


class PredictIn(Strict):
    action: Name


class Likelihood(Strict):
    model_id: Id
    aspect: Name
    likelihood: Annotated[float, Field(ge=0.0, le=1e6)]


class LikelihoodUpdate(Strict):
    likelihoods: Annotated[list[Likelihood], Field(min_length=1, max_length=10_000)]


class AppearanceUpdate(Strict):
    appearance: Label
    delta: Probability = 0.1


class NextActionIn(Strict):
    horizon: Annotated[int, Field(ge=1, le=3)] = 1


class NextActionOut(BaseModel):
    action: str
    expected_entropy_bits: float
    candidates: dict[str, float]


# --- trials and workers -----------------------------------------------------------------------

XY = Annotated[list[Offset], Field(min_length=2, max_length=2)]


class Noise(Strict):
    slide_offsets_m: Annotated[dict[Name, XY], Field(max_length=1000)] = {}
    object_offset_m: XY = [0.0, 0.0]
    # The hand displaced from the start aspect's demonstrated pose (regions of attraction).
    start_offset_m: XY = [0.0, 0.0]


class TrialIn(Strict):
    model_id: Id
    start: Name
    goal: Name
    structure: Structure
    servo_mode: Annotated[ServoMode, Field(strict=False)] = ServoMode.PAPER
    noise: Noise = Noise()
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    max_attempts: Annotated[int, Field(ge=1, le=100)] = 3

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "model_id": 1,
                    "start": "tool-in-view",
                    "goal": "pregrasp",
                    "structure": "funnel-slide-funnel",
                    "servo_mode": "paper",
                    "noise": {"slide_offsets_m": {"slide-to-beside": [0.004, -0.002]}},
                    "seed": 7,
                    "max_attempts": 3,
                }
            ]
        }
    )


# [potential, matched keypoints, joint step norm rad] per servo iteration; null where the
# iteration had no value (no keypoints matched, so no potential).
Record = Annotated[
    list[Annotated[float, Field(ge=-1e15, le=1e15)] | None], Field(min_length=3, max_length=3)
]
OptionalCm = Annotated[float, Field(ge=0.0, le=1e5)] | None


class StepResult(Strict):
    index: Annotated[int, Field(ge=0, le=10_000)]
    kind: Literal["slide", "funnel"]
    action: Name
    aspect: Name
    converged: bool | None = None
    iterations: Annotated[int, Field(ge=0, le=10_000_000)] | None = None
    error_xy_cm: OptionalCm = None
    most_likely_aspect: Name | None = None
    records: Annotated[list[Record], Field(max_length=100_000)] = []


class EdgeOutcome(Strict):
    source: Name
    target: Name
    action: Name
    landed_in_roa: bool
    error_m: Length


class TrialResultIn(Strict):
    outcome: Literal["succeeded", "failed"]
    reason: Text | None = None
    final_error_xy_cm: OptionalCm = None
    steps: Annotated[list[StepResult], Field(max_length=1000)] = []
    edge_outcomes: Annotated[list[EdgeOutcome], Field(max_length=1000)] = []
    jacobians: Annotated[dict[Name, JacobianValues], Field(max_length=1000)] = {}
    images: Annotated[dict[Name, B64], Field(max_length=64)] = {}


class TrialResultOut(BaseModel):
    """The stored result: as posted, with image names instead of their bytes."""

    outcome: str
    reason: str | None
    final_error_xy_cm: float | None
    steps: list[dict[str, Any]]
    edge_outcomes: list[dict[str, Any]]
    jacobians: dict[str, dict[str, Any]]
    images: list[str]


class TrialOut(BaseModel):
    id: int
    model_id: int
    start: str
    goal: str
    structure: str
    servo_mode: str
    noise: dict[str, Any]
    seed: int
    status: Literal["queued", "leased", "done", "dead"]
    attempts: int
    max_attempts: int
    plan: PlanOut
    result: TrialResultOut | None
    dead_reason: str | None
    created_at: datetime
    updated_at: datetime


class TrialList(BaseModel):
    items: list[TrialOut]
    total: int


class ClaimIn(Strict):
    worker_id: Label
    lease_s: Annotated[float, Field(gt=0.0, le=86_400.0)] = 30.0


class ClaimOut(BaseModel):
    trial: TrialOut
    lease_token: str
    lease_expires_at: datetime


class LeaseIn(Strict):
    lease_token: Token


class HeartbeatOut(BaseModel):
    lease_expires_at: datetime


class ResultIn(Strict):
    lease_token: Token
    result: TrialResultIn


class Health(BaseModel):
    status: str
    database: str

    model_config = ConfigDict(json_schema_extra={"examples": [{"status": "ok", "database": "ok"}]})

"""Schemas of trials and the worker lease queue (claim, heartbeat, result)."""

# Pydantic copies field defaults per instance; ruff cannot see across modules that Strict is one.
# ruff: noqa: RUF012

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from planner.contract.aspects import JacobianValues
from planner.contract.common import (
    B64,
    ActionKindField,
    FunnelStopField,
    Id,
    IdentifyStopField,
    Label,
    Length,
    Name,
    Offset,
    OutcomeField,
    PolicyField,
    ProfileField,
    ServoModeField,
    Strict,
    StructureField,
    Text,
    Token,
    TrialKindField,
)
from planner.contract.plans import PlanOut
from planner.enums import Policy, TrialKind, TrialStatus
from planner.model import ServoMode, Structure
from planner.paper import DEFAULT_MAX_ITERATIONS

XY = Annotated[list[Offset], Field(min_length=2, max_length=2)]
MaxIterations = Annotated[int, Field(ge=1, le=100_000)]
#: The largest trial video the service stores, bytes (decoded): the worker drops frames to fit.
VIDEO_MAX_BYTES = 1024 * 1024
#: The one container a trial video may be (decision 0044), and the type it is served with.
VIDEO_MEDIA_TYPE = "video/webm"

IDENTIFY_KINDS: tuple[TrialKind, ...] = tuple(k for k in TrialKind if k.identifies)
# The identify kinds' settings a body may leave out, and what they become.
IDENTIFY_DEFAULTS: dict[str, Any] = {
    "policy": Policy.ENTROPY,
    "max_actions": 20,
    "stop_entropy_bits": 0.2,
    "horizon": 2,
}


#: The keys of a trial's noise that are injected offsets, not noise-profile parameters.
NOISE_OFFSET_KEYS = ("slide_offsets_m", "object_offset_m", "start_offset_m")


class Noise(Strict):
    """The trial's world: injected offsets, plus `profile` ("ideal" | "realistic", default
    ideal) and any override of the profile's parameters (`depth_sigma_scale`, ...). The extra
    keys are checked by planner.profile_from_body when the trial is created."""

    slide_offsets_m: Annotated[dict[Name, XY], Field(max_length=1000)] = {}
    object_offset_m: XY = [0.0, 0.0]
    # The hand displaced from the start aspect's demonstrated pose (regions of attraction).
    start_offset_m: XY = [0.0, 0.0]

    model_config = ConfigDict(extra="allow")


class TrialIn(Strict):
    """A trial. `kind` "manipulate" (default) runs the plan on `model_id`; "grasp" does too,
    with a plan that must pass a grasp edge (its robot needs a gripper), and reports `grasp`
    in its result; the identify kinds
    take the candidate set `models` (two or more; `model_id`, if given, is one of them, else
    the first) and the settings `policy`, `max_actions`, `stop_entropy_bits` and `horizon`,
    which a manipulate trial may not carry. `scene_object` is the library object placed in the
    scene instead of the model's own (what is really there: evaluation only). `replan` false
    runs a funnel-slide-funnel plan as planned when the filter believes a slide landed in
    another aspect (a region-of-attraction measurement); true (default) replans from there."""

    kind: TrialKindField = TrialKind.MANIPULATE
    model_id: Id | None = None
    models: Annotated[list[Id], Field(min_length=2, max_length=64)] | None = None
    scene_object: Name | None = None
    policy: PolicyField | None = None
    max_actions: Annotated[int, Field(ge=1, le=10_000)] | None = None
    stop_entropy_bits: Annotated[float, Field(ge=0.0, le=64.0)] | None = None
    horizon: Annotated[int, Field(ge=1, le=3)] | None = None
    start: Name
    goal: Name
    structure: StructureField
    servo_mode: ServoModeField = ServoMode.PROBE_GN
    noise: Noise = Noise()
    # The funnel iteration cap of every funnel of the trial.
    max_iterations: MaxIterations = DEFAULT_MAX_ITERATIONS
    replan: bool = True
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
                    "servo_mode": "probe-gn",
                    "noise": {
                        "profile": "realistic",
                        "depth_sigma_scale": 0.5,
                        "slide_offsets_m": {"slide-to-beside": [0.004, -0.002]},
                    },
                    "max_iterations": 1000,
                    "seed": 7,
                    "max_attempts": 3,
                },
                {
                    "kind": "identify-then-manipulate",
                    "models": [1, 2, 3],
                    "scene_object": "awl",
                    "policy": "entropy",
                    "max_actions": 10,
                    "stop_entropy_bits": 0.2,
                    "horizon": 2,
                    "start": "tool-in-view",
                    "goal": "pregrasp",
                    "structure": "funnel-slide-funnel",
                    "noise": {"profile": "realistic"},
                    "seed": 7,
                },
            ]
        }
    )


# [potential, matched keypoints, joint step norm rad] per servo iteration; null where the
# iteration had no value (no keypoints matched, so no potential).
Record = Annotated[
    list[Annotated[float, Field(ge=-1e15, le=1e15)] | None], Field(min_length=3, max_length=3)
]
OptionalCm = Annotated[float, Field(ge=0.0, le=1e5)] | None
OptionalForce = Annotated[float, Field(ge=0.0, le=1e9)] | None


class StepResult(Strict):
    """One step of a trial. The ground-truth fields (for evaluation, never for control):
    contact force and tool displacement over the step, the 3-D hand error after it; funnels also
    the errors when they started, the largest excursion from where they started and whether
    they stopped by their divergence or excursion test. Slides and funnels say whether a guarded
    move stopped on a contact the forearm load cell sensed (`guard_stopped`: the robot's
    reading), and slides how often a stopped slide tried again by another route
    (`guard_retries`). Funnels say which test stopped them (`stop`; `converged` when the ε-test
    passed; null from older workers), beside the reason in words."""

    index: Annotated[int, Field(ge=0, le=10_000)]
    kind: ActionKindField
    action: Name
    aspect: Name
    converged: bool | None = None
    iterations: Annotated[int, Field(ge=0, le=10_000_000)] | None = None
    error_xy_cm: OptionalCm = None
    most_likely_aspect: Name | None = None
    records: Annotated[list[Record], Field(max_length=100_000)] = []
    max_contact_force_n: OptionalForce = None
    tool_displacement_cm: OptionalCm = None
    error_cm: OptionalCm = None
    start_error_cm: OptionalCm = None
    start_error_xy_cm: OptionalCm = None
    max_excursion_cm: OptionalCm = None
    diverged: bool | None = None
    guard_stopped: bool | None = None
    guard_retries: Annotated[int, Field(ge=0, le=10)] | None = None
    stop: FunnelStopField | None = None


class EdgeOutcome(Strict):
    """A planned slide `source -> target` by `action`. `landed_in`: the aspect it landed in,
    by the trial's belief after the observation that followed (what is booked: the planned
    edge's success, its stay, or an off-plan edge). Without it (older workers) only a converged
    funnel after the slide (`landed_in_roa`) books a success: a funnel that failed says nothing
    about where the slide landed. `error_m`: how far the funnel into the landed aspect moved
    the hand (null when no converged funnel into it followed). `model_id`: the model whose edge
    it is (default the trial's; an identify-then-manipulate trial names the identified
    candidate)."""

    source: Name
    target: Name
    action: Name
    landed_in_roa: bool
    error_m: Length | None = None
    landed_in: Name | None = None
    model_id: Id | None = None


Bits = Annotated[float, Field(ge=0.0, le=64.0)]
Millis = Annotated[float, Field(ge=0.0, le=1e9)]


class IdentifyAction(Strict):
    """One executed action of an identify trial, in order. `model_entropy_bits`: the model
    entropy of the trial's belief after the update with the observation that followed the
    action. `decision_ms`: the next-action reply's `decision_ms` (the policy's own time);
    `request_ms`: the worker's wall time around that call (HTTP included). The policy's
    `expected_entropy_bits` (the reply's; null for random and pouct)."""

    action: Name
    model_entropy_bits: Bits
    decision_ms: Millis
    expected_entropy_bits: Bits | None = None
    request_ms: Millis | None = None


class IdentificationIn(Strict):
    """What an identify kind's worker reports of its identification (ground truth, such as
    whether it was right, is the service's to add). `identified_model_id`: the candidate most
    likely (largest model marginal) after the trial belief's last update. `stop_reason`:
    "entropy" (next-action said stop: model entropy < stop_entropy_bits), "max_actions", or
    "no_runnable_action" (the proposed action has no edge from the believed aspect)."""

    actions: Annotated[list[IdentifyAction], Field(max_length=10_000)] = []
    identified_model_id: Id
    stop_reason: IdentifyStopField


class ReplansIn(Strict):
    """How often the worker replanned after a slide landed off its plan, and its bound."""

    count: Annotated[int, Field(ge=0, le=1000)]
    max: Annotated[int, Field(ge=0, le=1000)]


Cm = Annotated[float, Field(ge=0.0, le=1e5)]
Degrees = Annotated[float, Field(ge=0.0, le=180.0)]
Newtons = Annotated[float, Field(ge=0.0, le=1e5)]


class RobotVerdict(Strict):
    """What the robot's own sensing decided (finger encoders, the wrist force-torque reading,
    the depth image; never ground truth): the tool in hand (`grasped`: the fingers stopped
    short of closed and the force held), risen with the hand (`lifted`: the wrist load rose by
    its weight and the depth image shows it rose), set down in the socket (`placed`; null when
    no place ran), and why it judged a step failed (`reason`)."""

    grasped: bool
    lifted: bool | None = None
    placed: bool | None = None
    wrist_load_rise_n: Annotated[float, Field(ge=-1e5, le=1e5)] | None = None
    reason: Text | None = None


class GraspResult(Strict):
    """A grasp trial's grasp, lift, hold and place judged by ground truth (evaluation only),
    with the robot's own verdict beside it. `lift_height_cm`: how far the tool rose;
    `slip_cm`: how far it moved in the hand during the hold; `place_tilt_deg`: its tilt from
    upright once placed; `dropped`: it left the hand before the place; `max_grip_force_n`:
    the largest finger force. A lift, hold or place that did not run reports 0 and false."""

    grasped: bool
    lifted: bool
    lift_height_cm: Cm
    slip_cm: Cm
    placed: bool
    place_tilt_deg: Degrees
    dropped: bool
    max_grip_force_n: Newtons
    robot_verdict: RobotVerdict


class TrialResultIn(Strict):
    """A trial's result. The identify kinds add `identification`; identify-then-manipulate
    reports the manipulation of the identified model in the manipulate fields (outcome, steps,
    edge_outcomes naming that model, final error); for "identify" the outcome is "succeeded"
    exactly when it stopped by entropy."""

    outcome: OutcomeField
    reason: Text | None = None
    final_error_xy_cm: OptionalCm = None
    steps: Annotated[list[StepResult], Field(max_length=1000)] = []
    edge_outcomes: Annotated[list[EdgeOutcome], Field(max_length=1000)] = []
    jacobians: Annotated[dict[Name, JacobianValues], Field(max_length=1000)] = {}
    images: Annotated[dict[Name, B64], Field(max_length=64)] = {}
    # The resolved noise profile the trial ran in, and (ground truth) whether the tool ended
    # off its stand.
    noise_profile: ProfileField | None = None
    tool_out_of_stand: bool | None = None
    identification: IdentificationIn | None = None
    replans: ReplansIn | None = None
    # The start state could not be set up (an experiment's judgement, with ground truth): the
    # trial is no case of its funnel, and the experiment's summaries leave it out.
    start_unreachable: bool | None = None
    # A trial that grasps (its plan passes a grasp edge): the grasp's result; null otherwise.
    grasp: GraspResult | None = None
    # The head-camera video of the trial: WebM (VIDEO_MEDIA_TYPE) in base64, at most
    # VIDEO_MAX_BYTES decoded (413 over it); served by GET /trials/{id}/video.
    video: B64 | None = None


#: A stored body read back: what the database holds was validated when it was posted, so it is
#: read leniently (numbers as stored; keys that an older schema had are ignored).
STORED = ConfigDict(strict=False, extra="ignore")


class StepResultOut(StepResult):
    model_config = STORED


class EdgeOutcomeOut(EdgeOutcome):
    model_config = STORED


class IdentifyActionOut(IdentifyAction):
    model_config = STORED


class IdentificationOut(IdentificationIn):
    """As posted, plus the service's evaluation: `identified_object` (the identified model's
    object), `true_object` (the scene's: scene_object, else the trial model's object) and
    `correct` (the two are the same library object)."""

    model_config = STORED

    actions: list[IdentifyActionOut] = []  # type: ignore[assignment]
    identified_object: str | None = None
    true_object: str | None = None
    correct: bool | None = None


class ReplansOut(ReplansIn):
    model_config = STORED


class RobotVerdictOut(RobotVerdict):
    model_config = STORED


class GraspResultOut(GraspResult):
    model_config = STORED

    robot_verdict: RobotVerdictOut


class JacobianValuesOut(JacobianValues):
    model_config = STORED


class TrialResultOut(TrialResultIn):
    """The stored result: as posted, with image names instead of their bytes, and an identify
    kind's identification evaluated by the service."""

    model_config = STORED

    # The read-back forms of the posted parts (mypy sees a narrowing of the posted types).
    steps: list[StepResultOut] = []  # type: ignore[assignment]
    edge_outcomes: list[EdgeOutcomeOut] = []  # type: ignore[assignment]
    jacobians: dict[str, JacobianValuesOut] = {}  # type: ignore[assignment]
    images: list[str] = []  # type: ignore[assignment]  # names for GET /trials/{id}/images/
    identification: IdentificationOut | None = None
    replans: ReplansOut | None = None
    grasp: GraspResultOut | None = None
    # The video's media type (VIDEO_MEDIA_TYPE), null without one: the bytes are
    # GET /trials/{id}/video.
    video: str | None = None


class TrialFields(BaseModel):
    """What every view of a trial shows: its request as stored and where it is in the queue."""

    id: int
    kind: TrialKind = TrialKind.MANIPULATE
    model_id: int
    models: list[int] | None = None
    scene_object: str | None = None
    policy: Policy | None = None
    max_actions: int | None = None
    stop_entropy_bits: float | None = None
    horizon: int | None = None
    belief_id: int | None = None
    start: str
    goal: str
    structure: Structure
    servo_mode: ServoMode
    noise: dict[str, Any]
    max_iterations: int
    replan: bool = True
    seed: int
    status: TrialStatus
    attempts: int
    max_attempts: int
    dead_reason: str | None
    created_at: datetime
    updated_at: datetime


class TrialOut(TrialFields):
    """A trial. `belief_history` (the trial belief's steps) is filled by GET /trials/{id} and is
    null in lists and claims."""

    belief_history: list[dict[str, Any]] | None = None
    plan: PlanOut
    result: TrialResultOut | None


class TrialSummary(TrialFields):
    """A trial in a list: no plan and no result (a result can hold megabytes of steps and
    images' names); `outcome` is the result's, null until it has one. GET /trials/{id} has all."""

    outcome: str | None = None


class TrialList(BaseModel):
    items: list[TrialSummary]
    total: int


#: The shortest lease a claim may ask for, seconds: a worker heartbeats well within it.
MIN_LEASE_S = 1.0


class ClaimIn(Strict):
    worker_id: Label
    lease_s: Annotated[float, Field(ge=MIN_LEASE_S, le=86_400.0)] = 30.0


class ClaimedTrialOut(TrialOut):
    """The claimed trial carries its lease token, so that what runs it can post its belief's
    steps (POST /trials/{id}/belief/predict|update)."""

    lease_token: str


class ClaimOut(BaseModel):
    trial: ClaimedTrialOut
    lease_token: str
    lease_expires_at: datetime


class LeaseIn(Strict):
    lease_token: Token


class HeartbeatOut(BaseModel):
    lease_expires_at: datetime


class ResultIn(Strict):
    lease_token: Token
    result: TrialResultIn


class TrialPredictIn(Strict):
    """Predict the trial's belief through an executed action."""

    lease_token: Token
    action: Name
    #: P(the action lands in an aspect its outcome distribution does not name), spread over the
    #: other aspects of the model (planner.predict); 0: the model as learned.
    slip: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class TrialLikelihood(Strict):
    model_id: Id
    aspect: Name
    likelihood: Annotated[float, Field(ge=0.0, le=1e6)]


class TrialUpdateIn(Strict):
    """Update the trial's belief with an observation's likelihoods (hypotheses left out get 0)."""

    lease_token: Token
    likelihoods: Annotated[list[TrialLikelihood], Field(min_length=1, max_length=10_000)]

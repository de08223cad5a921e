"""The closed sets of names that cross the API, the specs or the experiments: each defined once.

Every one is a StrEnum, so a member is its JSON string and compares equal to it. Servo modes,
plan structures and action kinds live with the model they describe (planner.model).
"""

from __future__ import annotations

from enum import StrEnum


class TrialKind(StrEnum):
    """What a trial does: run the plan on its model, identify the object among candidate
    models, identify it and then manipulate the identified model, or grasp: run a plan on its
    model that passes a grasp edge (pregrasp, grasp, lift, hold, place: decision 0043) and
    report the grasp's result."""

    MANIPULATE = "manipulate"
    IDENTIFY = "identify"
    IDENTIFY_THEN_MANIPULATE = "identify-then-manipulate"
    GRASP = "grasp"

    @property
    def identifies(self) -> bool:
        return self in (TrialKind.IDENTIFY, TrialKind.IDENTIFY_THEN_MANIPULATE)


class Policy(StrEnum):
    """How the next action of an identification is chosen (planner.identification)."""

    ENTROPY = "entropy"
    RANDOM = "random"
    POUCT = "pouct"


class ProfileName(StrEnum):
    """The noise profiles (planner.noise_profile.PROFILES): the world a trial runs in."""

    IDEAL = "ideal"
    REALISTIC = "realistic"


class RoaNoise(StrEnum):
    """Where a region-of-attraction grid's offset goes: the hand relative to the object, the
    object, or the slide into the aspect (planner.paper)."""

    RELATIVE = "relative"
    OBJECT = "object"
    POST_SLIDE = "post-slide"


class Controller(StrEnum):
    """The code an action runs (planner.model.Action.controller): the two slides (a target
    relative to the segmented object cloud's centre from the parked arm, or relative to where
    the hand is), the funnel's visual servo, the head's viewpoint change (look actions) and the
    manual actions that move the object (push, topple)."""

    RELATIVE_TO_CLOUD_CENTRE = "relative_to_cloud_centre"
    RELATIVE_TO_HAND = "relative_to_hand"
    VISUAL_SERVO = "visual_servo"
    HEAD_VIEWPOINT = "head_viewpoint"
    PUSH = "push"
    TOPPLE = "topple"


#: The controllers of slides, and of the manual actions that move the object.
SLIDE_CONTROLLERS = (Controller.RELATIVE_TO_CLOUD_CENTRE, Controller.RELATIVE_TO_HAND)
MANUAL_CONTROLLERS = (Controller.PUSH, Controller.TOPPLE)


class FunnelStop(StrEnum):
    """Why a funnel stopped. `converged` is the ε-test passing; every other member is a stop
    test of the servo loop (sim_worker.servo.stops), whose detail says more."""

    CONVERGED = "converged"
    START_REFUSED = "start-refused"
    LOST_KEYPOINTS = "lost-keypoints"
    POTENTIAL_NOT_FINITE = "potential-not-finite"
    REFERENCE_INCONSISTENT = "reference-inconsistent"
    DIVERGED = "diverged"
    MAX_ITERATIONS = "max-iterations"
    EXCURSION = "excursion"
    CONTACT = "contact"


class Outcome(StrEnum):
    """A trial's outcome as its worker reports it."""

    SUCCEEDED = "succeeded"
    FAILED = "failed"


class IdentifyStop(StrEnum):
    """Why an identification stopped: the model entropy fell below the stop threshold, the
    action cap was reached, or the proposed action cannot run from the believed aspect (the
    service proposes only runnable ones, so none can: decision 0045)."""

    ENTROPY = "entropy"
    MAX_ACTIONS = "max_actions"
    NO_RUNNABLE_ACTION = "no_runnable_action"


class TrialStatus(StrEnum):
    """Where a trial is in the lease queue; `done`, `dead` and `cancelled` are final.

    `cancelled`: taken off the queue while queued (DELETE /trials/{id}, or its experiment's
    cancel); no claim hands it out.
    """

    QUEUED = "queued"
    LEASED = "leased"
    DONE = "done"
    DEAD = "dead"
    CANCELLED = "cancelled"


class ExperimentKind(StrEnum):
    """The experiments the service runs (planner.paper, the identification experiment and the
    grasp experiment: decision 0046)."""

    ROA = "roa"
    CONVERGENCE = "convergence"
    IDENTIFICATION = "identification"
    GRASP = "grasp"


class ExperimentStatus(StrEnum):
    """`done` once every case's trial is done or dead and the summary is stored."""

    RUNNING = "running"
    DONE = "done"

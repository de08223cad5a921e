"""Belief-space planning over Aspect Transition Graph object models (pure library).

Imports no db, service, sim_worker, sqlalchemy, fastapi, mujoco or cv2.
"""

from planner.active import ActionChoice, next_action, random_action
from planner.analysis import Analysis, analyse
from planner.belief import (
    Belief,
    belief_from,
    entropy_bits,
    model_entropy_bits,
    model_probabilities,
    most_likely,
    point_belief,
    predict,
    uniform_belief,
    update_appearance,
    update_likelihood,
)
from planner.errors import (
    CrossModelEdge,
    DuplicateName,
    InvalidValue,
    NotExecutable,
    PlannerError,
    UnexplainedObservation,
    UnknownAction,
    UnknownAspect,
    UnknownEdge,
    UnknownModel,
    UnknownName,
    UnknownNoiseParameter,
    UnknownNoiseProfile,
    UnreachableGoal,
)
from planner.examples import screwdriver_model
from planner.learning import record_outcome
from planner.model import (
    DEFAULT_COST_S,
    GRIPPER_KINDS,
    TORSO,
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    ObjectModel,
    OutcomeStats,
    Robot,
    ServoMode,
    Structure,
)
from planner.noise_profile import (
    DEFAULT_PROFILE,
    IDEAL,
    PROFILES,
    REALISTIC,
    NoiseProfile,
    profile_from_body,
)
from planner.plan import BrokenStep, Plan, PlanStep, plan
from planner.transition import outcome_distribution
from planner.wire import model_from_body, model_to_body, robot_from_body, robot_to_body

__all__ = [
    "DEFAULT_COST_S",
    "DEFAULT_PROFILE",
    "GRIPPER_KINDS",
    "IDEAL",
    "PROFILES",
    "REALISTIC",
    "TORSO",
    "Action",
    "ActionChoice",
    "ActionEdge",
    "ActionKind",
    "Analysis",
    "Aspect",
    "Belief",
    "BrokenStep",
    "CrossModelEdge",
    "DuplicateName",
    "InvalidValue",
    "NoiseProfile",
    "NotExecutable",
    "ObjectModel",
    "OutcomeStats",
    "Plan",
    "PlanStep",
    "PlannerError",
    "Robot",
    "ServoMode",
    "Structure",
    "UnexplainedObservation",
    "UnknownAction",
    "UnknownAspect",
    "UnknownEdge",
    "UnknownModel",
    "UnknownName",
    "UnknownNoiseParameter",
    "UnknownNoiseProfile",
    "UnreachableGoal",
    "analyse",
    "belief_from",
    "entropy_bits",
    "model_entropy_bits",
    "model_from_body",
    "model_probabilities",
    "model_to_body",
    "most_likely",
    "next_action",
    "outcome_distribution",
    "plan",
    "point_belief",
    "predict",
    "profile_from_body",
    "random_action",
    "record_outcome",
    "robot_from_body",
    "robot_to_body",
    "screwdriver_model",
    "uniform_belief",
    "update_appearance",
    "update_likelihood",
]

# Active identification: the action choosers and the stop test.
from planner.identification import (
    POLICIES,
    STOP_ENTROPY_BITS,
    Decision,
    PouctBudget,
    choose_action,
    should_stop,
)

__all__ += [
    "POLICIES",
    "STOP_ENTROPY_BITS",
    "Decision",
    "PouctBudget",
    "choose_action",
    "should_stop",
]

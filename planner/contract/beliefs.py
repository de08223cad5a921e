"""Schemas of beliefs: creation, prediction, updates and the next action to identify a model."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, Field

from planner.active import DEFAULT_SENSOR, Sensor
from planner.contract.common import MAX_INT, Id, Label, Name, PolicyField, Probability, Strict
from planner.enums import Policy

#: A belief's (model, aspect) pairs at most: four models at the aspect limit (ModelIn).
MAX_HYPOTHESES = 20_000
#: Hypotheses x actions of one next-action decision at most: the first depth of the look-ahead
#: holds several arrays of that many floats (40 MB each). A model at the size limits has 5 M.
MAX_DECISION_VALUES = 5_000_000
#: POUCT's simulations x actions at most: every node of its tree holds one child per action
#: (about 250 bytes each), so pouct_sims is capped at this over the models' actions.
MAX_POUCT_NODES = 250_000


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
    #: P(the action lands in an aspect its outcome distribution does not name), spread over the
    #: other aspects of the model (planner.predict); 0: the model as learned.
    slip: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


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
    """How to choose: the policy and its settings (each applies to the policies it names)."""

    policy: PolicyField = Policy.ENTROPY
    # entropy: look-ahead in actions.
    horizon: Annotated[int, Field(ge=1, le=3)] = 2
    # entropy and pouct: the sensor's chance of reporting a wrong appearance label.
    delta: Probability = 0.1
    # entropy: the look-ahead's sensor model, "per-look" (every look new evidence, as the filter
    # counts it) or "per-view" (a view already seen tells nothing new); decision 0045.
    sensor: Sensor = DEFAULT_SENSOR
    # entropy: take the action that removes the most expected entropy per second of robot time
    # (each action's cost from its model), not the most entropy; decision 0045.
    cost_aware: bool = False
    # Every policy: propose only actions that can run from the believed aspect (false: any).
    only_runnable: bool = True
    # random and pouct: the seed of the choice (null: fresh entropy).
    seed: Annotated[int, Field(ge=0, le=MAX_INT)] | None = None
    # pouct: simulations per decision, tree depth, and a wall-time bound on the search.
    pouct_sims: Annotated[int, Field(ge=1, le=100_000)] = 1000
    pouct_depth: Annotated[int, Field(ge=1, le=20)] = 6
    max_decision_ms: Annotated[float, Field(gt=0.0, le=60_000.0)] | None = None
    # The stop test: the belief's model entropy below this says stop.
    stop_entropy_bits: Annotated[float, Field(ge=0.0, le=64.0)] = 0.2


class NextActionOut(BaseModel):
    """The chosen action, every candidate's score (its meaning in `score`), the stop test.

    expected_entropy_bits: the expected model entropy after the chosen action (entropy policy
    only; null for random and pouct, which do not compute it).
    candidates: only the actions that can run from the believed aspect
    (planner.identification.runnable); the others are not proposed.
    expected_cost_s: cost-aware entropy only, the expected seconds of the chosen look-ahead path.
    """

    policy: Policy
    action: str
    expected_entropy_bits: float | None
    candidates: dict[str, float]
    score: Literal[
        "expected_model_entropy_bits", "probability", "q_value", "entropy_gain_bits_per_s"
    ]
    model_entropy_bits: float
    stop: bool
    stop_entropy_bits: float
    decision_ms: float
    simulations: int
    #: The service's decision deadline (ATG_DECISION_DEADLINE_S) cut the search short: the
    #: action is the best one found in time; truncated_reason says what was cut.
    truncated: bool = False
    truncated_reason: str | None = None
    #: entropy: the look-ahead actually searched (less than `horizon` when truncated).
    searched_horizon: int | None = None
    expected_cost_s: float | None = None


class BeliefStepOut(BaseModel):
    """One predict or update of a belief, and the belief after it.

    kind: "create", "predict" or "update"; action: the predicted action; observation: the
    update's kind ("likelihoods" or "appearance:<label>").
    """

    index: int
    kind: Literal["create", "predict", "update"]
    action: str | None
    observation: str | None
    distribution: list[HypothesisOut]
    entropy_bits: float
    model_entropy_bits: float
    at: datetime


class BeliefHistoryOut(BaseModel):
    belief_id: int
    steps: list[BeliefStepOut]

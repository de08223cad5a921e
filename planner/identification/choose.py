"""One entry point for the three action choosers of active identification, and the stop test.

"entropy": planner.active.next_action, the action minimising the expected entropy over model
identity `horizon` actions ahead (exact enumeration, under the per-look sensor by default: every
look a fresh δ-model label, as the filter counts it). "random": a uniformly random action.
"pouct": pomdp_py's POUCT over the same models and the per-look δ sensor model
(planner.identification.pouct).
Every policy proposes only actions that can run from the believed aspect
(planner.identification.runnable). With cost_aware, the entropy policy takes the action that
removes the most expected entropy per second of robot time (decision 0045).
Every decision is timed; the stop test (model entropy < stop_entropy_bits) is reported with it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from planner.active import CUT_DEADLINE, DEFAULT_SENSOR, ActionChoice, Sensor, next_action
from planner.belief import Belief, Joint, Models, joint, model_entropy_bits
from planner.deadline import Deadline
from planner.enums import Policy
from planner.errors import InvalidValue
from planner.identification.budget import PouctBudget
from planner.identification.costs import action_costs_s
from planner.identification.runnable import runnable_actions
from planner.model import check_probability

POLICIES: tuple[Policy, ...] = tuple(Policy)
DEFAULT_HORIZON = 2
STOP_ENTROPY_BITS = 0.2

# What a candidate's score means under each policy.
SCORES: Mapping[Policy, str] = MappingProxyType(
    {
        Policy.ENTROPY: "expected_model_entropy_bits",  # lower is better
        Policy.RANDOM: "probability",  # each action's chance of being drawn
        Policy.POUCT: "q_value",  # POUCT's root value estimate, higher is better
    }
)
#: What the entropy policy's candidates mean when it is cost-aware (higher is better).
COST_AWARE_SCORE = "entropy_gain_bits_per_s"


@dataclass(frozen=True, slots=True)
class Decision:
    """One choice of the next action.

    candidates: action -> score, meaning SCORES[policy].
    expected_entropy_bits: the entropy policy's expected model entropy after the chosen action
        (`horizon` steps ahead); None for the other policies, which do not compute it.
    model_entropy_bits: the belief's model entropy now; stop: it is below stop_entropy_bits.
    decision_ms: wall time of the choice, milliseconds.
    simulations: POUCT's simulations in this search (0 for the other policies).
    horizon: the entropy policy's look-ahead that was searched (None for the others).
    truncated: why the search stopped short under its deadline ("deadline", or "size" when the
        next horizon would not fit), None when it went the whole way.
    score: what the candidates' numbers mean (SCORES[policy], or COST_AWARE_SCORE).
    expected_cost_s: cost-aware entropy only, the expected seconds of the chosen look-ahead
        path (None otherwise).
    """

    policy: Policy
    action: str
    candidates: Mapping[str, float]
    expected_entropy_bits: float | None
    model_entropy_bits: float
    stop: bool
    decision_ms: float
    simulations: int = 0
    horizon: int | None = None
    truncated: str | None = None
    score: str = ""
    expected_cost_s: float | None = None

    def __post_init__(self) -> None:
        if not self.score:
            object.__setattr__(self, "score", SCORES[self.policy])


def check_stop_entropy_bits(stop_entropy_bits: float) -> float:
    if isinstance(stop_entropy_bits, bool) or not isinstance(stop_entropy_bits, int | float):
        raise InvalidValue("stop_entropy_bits", stop_entropy_bits, "a number of bits >= 0")
    value = float(stop_entropy_bits)
    if not (math.isfinite(value) and value >= 0.0):
        raise InvalidValue("stop_entropy_bits", stop_entropy_bits, "a number of bits >= 0")
    return value


def should_stop(belief: Belief, stop_entropy_bits: float = STOP_ENTROPY_BITS) -> bool:
    """True when the entropy over model identity is below stop_entropy_bits."""
    return model_entropy_bits(belief) < check_stop_entropy_bits(stop_entropy_bits)


def check_policy(policy: object) -> Policy:
    if policy not in POLICIES:
        raise InvalidValue("policy", policy, "one of " + ", ".join(POLICIES))
    return Policy(str(policy))


def choose_action(
    belief: Belief,
    models: Models,
    policy: Policy = Policy.ENTROPY,
    *,
    horizon: int = DEFAULT_HORIZON,
    delta: float = 0.1,
    seed: int | np.random.Generator | None = None,
    pouct: PouctBudget | None = None,
    stop_entropy_bits: float = STOP_ENTROPY_BITS,
    sensor: Sensor = DEFAULT_SENSOR,
    history: Sequence[Belief] = (),
    deadline: Deadline | None = None,
    cost_aware: bool = False,
    costs_s: Mapping[str, float] | None = None,
    only_runnable: bool = True,
) -> Decision:
    """The next action under `policy`, its scores, the stop test and the decision's wall time.

    horizon: look-ahead of the entropy policy, in actions (planner.active.MAX_HORIZON at most).
    delta: the sensor's chance of reporting a wrong appearance label (entropy and pouct).
    seed: seeds the random and pouct policies (an int, a numpy Generator, or None for fresh
        entropy); the entropy policy is deterministic.
    pouct: POUCT's budget (PouctBudget() when None).
    sensor, history: the entropy policy's sensor model and the earlier beliefs that say which
        views were seen (planner.active.next_action).
    deadline: a bound on the entropy and pouct searches (checked between batches); past it they
        return the best action found so far, marked in `truncated` (DeadlineExceeded when there
        is none). None: no bound.
    cost_aware: the entropy policy maximises expected entropy removed per second of its
        look-ahead path (ignored by the other policies); costs_s: action name -> seconds, None
        for the models' own (planner.identification.costs.action_costs_s).
    only_runnable: propose only actions that can run from the believed aspect (runnable_actions;
        the entropy look-ahead also plans with only those, next_action); False: any action.
    """
    policy = check_policy(policy)
    delta = check_probability("delta", delta)
    stop_bits = check_stop_entropy_bits(stop_entropy_bits)
    budget = PouctBudget() if pouct is None else pouct
    if not isinstance(budget, PouctBudget):
        raise InvalidValue("pouct", type(budget).__name__, "a PouctBudget")
    j = joint(belief, models)
    if not j.actions:
        raise InvalidValue("models", "no actions", "models with at least one action")
    if not isinstance(cost_aware, bool):
        raise InvalidValue("cost_aware", cost_aware, "true or false")
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    may = runnable_actions(belief, models) if only_runnable else j.actions
    if policy == Policy.ENTROPY:
        costs = (action_costs_s(models) if costs_s is None else costs_s) if cost_aware else None
        choice = next_action(
            belief, models, horizon, delta, sensor, history, deadline, costs, only_runnable
        )
        chosen = _entropy_choice(choice)
    elif policy == Policy.RANDOM:
        candidates = {a: 1.0 / len(may) for a in may}
        chosen = _Chosen(may[int(rng.integers(len(may)))], candidates, SCORES[policy])
    else:
        chosen = _pouct_choice(
            belief, j, delta, budget, int(rng.integers(2**63 - 1)), deadline, may
        )
    decision_ms = (time.perf_counter() - t0) * 1e3
    h_m = model_entropy_bits(belief)
    return Decision(
        policy=policy,
        action=chosen.action,
        candidates=MappingProxyType(chosen.candidates),
        expected_entropy_bits=chosen.expected_entropy_bits,
        model_entropy_bits=h_m,
        stop=h_m < stop_bits,
        decision_ms=decision_ms,
        simulations=chosen.simulations,
        horizon=chosen.horizon,
        truncated=chosen.truncated,
        score=chosen.score,
        expected_cost_s=chosen.expected_cost_s,
    )


@dataclass(frozen=True, slots=True)
class _Chosen:
    """What one policy chose: Decision's fields that differ between the policies."""

    action: str
    candidates: dict[str, float]
    score: str
    expected_entropy_bits: float | None = None
    expected_cost_s: float | None = None
    simulations: int = 0
    horizon: int | None = None
    truncated: str | None = None


def _pouct_choice(
    belief: Belief,
    j: Joint,
    delta: float,
    budget: PouctBudget,
    seed: int,
    deadline: Deadline | None,
    may: Sequence[str],
) -> _Chosen:
    # Imported here: pomdp_py takes most of a second to import, and only this policy uses it.
    from planner.identification.pouct import pouct_scores

    q, simulations, cut = pouct_scores(belief, j, delta, budget, seed, deadline)
    candidates = {a: v for a, v in q.items() if a in may}
    # Highest Q-value; the first action in name order wins a tie.
    action = max(may, key=lambda a: candidates.get(a, -math.inf))
    truncated = CUT_DEADLINE if cut else None
    return _Chosen(
        action, candidates, SCORES[Policy.POUCT], simulations=simulations, truncated=truncated
    )


def _entropy_choice(choice: ActionChoice) -> _Chosen:
    cost_aware = choice.gain_rates_bits_per_s is not None
    return _Chosen(
        choice.action,
        dict(choice.gain_rates_bits_per_s or choice.candidates),
        COST_AWARE_SCORE if cost_aware else SCORES[Policy.ENTROPY],
        expected_entropy_bits=choice.expected_entropy_bits,
        expected_cost_s=choice.expected_cost_s,
        horizon=choice.horizon,
        truncated=choice.truncated,
    )

"""One entry point for the three action choosers of active identification, and the stop test.

"entropy": planner.active.next_action, the action minimising the expected entropy over model
identity `horizon` actions ahead (exact enumeration, under the per-view sensor by default: a view
already observed tells nothing new). "random": a uniformly random action.
"pouct": pomdp_py's POUCT over the same models and the per-look δ sensor model
(planner.identification.pouct).
Every decision is timed; the stop test (model entropy < stop_entropy_bits) is reported with it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from planner.active import CUT_DEADLINE, DEFAULT_SENSOR, Sensor, next_action
from planner.belief import Belief, Models, joint, model_entropy_bits
from planner.deadline import Deadline
from planner.enums import Policy
from planner.errors import InvalidValue
from planner.identification.budget import PouctBudget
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
    rng = np.random.default_rng(seed)
    expected: float | None = None
    simulations = 0
    searched: int | None = None
    truncated: str | None = None
    t0 = time.perf_counter()
    if policy == Policy.ENTROPY:
        choice = next_action(belief, models, horizon, delta, sensor, history, deadline)
        action, candidates = choice.action, dict(choice.candidates)
        expected, searched, truncated = (
            choice.expected_entropy_bits,
            choice.horizon,
            choice.truncated,
        )
    elif policy == Policy.RANDOM:
        action = j.actions[int(rng.integers(len(j.actions)))]
        candidates = {a: 1.0 / len(j.actions) for a in j.actions}
    else:
        # Imported here: pomdp_py takes most of a second to import, and only this policy uses it.
        from planner.identification.pouct import pouct_scores

        candidates, simulations, cut = pouct_scores(
            belief, j, delta, budget, int(rng.integers(2**63 - 1)), deadline
        )
        truncated = CUT_DEADLINE if cut else None
        # Highest Q-value; the first action in name order wins a tie.
        action = max(j.actions, key=lambda a: candidates.get(a, -math.inf))
    decision_ms = (time.perf_counter() - t0) * 1e3
    h_m = model_entropy_bits(belief)
    return Decision(
        policy=policy,
        action=action,
        candidates=MappingProxyType(candidates),
        expected_entropy_bits=expected,
        model_entropy_bits=h_m,
        stop=h_m < stop_bits,
        decision_ms=decision_ms,
        simulations=simulations,
        horizon=searched,
        truncated=truncated,
    )

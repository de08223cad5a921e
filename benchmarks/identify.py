"""Active identification of one object among N: our next_action vs pomdp_py's POUCT vs random.

Each problem draws N_MODELS seeded random models whose aspects share a few appearance labels
(so one look is ambiguous) and whose actions are shared by name. The hidden object is one model
at a random aspect; the robot starts with a uniform belief over all (model, aspect) pairs and
one look. Every policy runs the same filter (planner.predict / update_appearance) and the same
stop rule: stop when the largest model posterior >= STOP_P or after MAX_ACTIONS actions, then
declare the argmax model. The environment of each problem uses the same seed for every policy.

POUCT plans on a POMDP whose state is (model, aspect) (plus a terminal state), whose actions
are the shared actions (cost 1) and "declare model i" (+DECLARE_REWARD if right, -DECLARE_REWARD
if wrong, then terminal), with the planner's belief handed over as a pomdp_py Histogram before
every decision. Because the stop rule, not POUCT, decides when to stop, the action executed is
the shared action with the highest Q-value at the root of POUCT's tree.

"ours" is next_action with horizon 1 (the headline); "ours_h2" is horizon 2, reported alongside.
The last line printed is one JSON object; decision times are medians in milliseconds.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pomdp_py

from planner import (
    Belief,
    ObjectModel,
    model_probabilities,
    next_action,
    outcome_distribution,
    predict,
    random_action,
    uniform_belief,
    update_appearance,
)
from planner.examples import random_model

SEED = 7
N_PROBLEMS = 30
N_MODELS = 6
N_ASPECTS = 6
N_ACTIONS = 4
N_EDGES = 20
LABELS = ("red", "green", "blue")
DELTA = 0.1
STOP_P = 0.95
MAX_ACTIONS = 30
DECLARE_REWARD = 20.0
POUCT_SIMS = 1000
POUCT_DEPTH = 6

Policy = Callable[[Belief], str]


def make_problem(rng: np.random.Generator, index: int) -> list[ObjectModel]:
    return [
        random_model(rng, f"p{index}m{i}", N_ASPECTS, N_EDGES, N_ACTIONS, labels=LABELS)
        for i in range(N_MODELS)
    ]


def step_truth(
    model: ObjectModel, aspect: str, action: str, rng: np.random.Generator
) -> tuple[str, str]:
    """Sample where the action takes the hidden object, and the label the sensor reports."""
    dist = outcome_distribution(model, aspect, action)
    names = list(dist)
    nxt = names[int(rng.choice(len(names), p=np.array([dist[n] for n in names])))]
    return nxt, sense(model.aspect(nxt).appearance, rng)


def sense(true_label: str, rng: np.random.Generator) -> str:
    if rng.random() < 1.0 - DELTA:
        return true_label
    others = [x for x in LABELS if x != true_label]
    return others[int(rng.integers(len(others)))]


@dataclass(frozen=True, slots=True)
class Episode:
    actions: int
    correct: bool
    decision_s: tuple[float, ...]


def run(models: list[ObjectModel], truth: tuple[int, str], policy: Policy, seed: int) -> Episode:
    rng = np.random.default_rng(seed)
    model, aspect = models[truth[0]], truth[1]
    belief = update_appearance(
        uniform_belief(models), models, sense(model.aspect(aspect).appearance, rng), DELTA
    )
    times: list[float] = []
    n = 0
    while n < MAX_ACTIONS and max(model_probabilities(belief).values()) < STOP_P:
        t0 = time.perf_counter()
        action = policy(belief)
        times.append(time.perf_counter() - t0)
        aspect, label = step_truth(model, aspect, action, rng)
        belief = update_appearance(predict(belief, models, action), models, label, DELTA)
        n += 1
    probs = model_probabilities(belief)
    return Episode(n, max(probs, key=probs.__getitem__) == model.name, tuple(times))


# --- pomdp_py formulation -------------------------------------------------------------------


class State(pomdp_py.State):
    def __init__(self, model: int, aspect: str) -> None:
        self.model = model
        self.aspect = aspect
        self._key = (model, aspect)

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, State) and self._key == other._key


TERMINAL = State(-1, "")


class Act(pomdp_py.Action):
    def __init__(self, name: str, declare: int = -1) -> None:
        self.name = name
        self.declare = declare

    def __hash__(self) -> int:
        return hash(self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Act) and self.name == other.name


class Obs(pomdp_py.Observation):
    def __init__(self, label: str) -> None:
        self.label = label

    def __hash__(self) -> int:
        return hash(self.label)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Obs) and self.label == other.label


class Transition(pomdp_py.TransitionModel):
    def __init__(self, models: Sequence[ObjectModel]) -> None:
        # Precomputed outcome tables so the simulator is not the bottleneck.
        self.table: dict[tuple[int, str, str], tuple[list[str], list[float]]] = {}
        for i, m in enumerate(models):
            for a in m.aspects:
                for act in m.actions:
                    d = outcome_distribution(m, a.name, act.name)
                    self.table[(i, a.name, act.name)] = (list(d), list(np.cumsum(list(d.values()))))

    def sample(self, state: State, action: Act) -> State:
        if state is TERMINAL or state.model < 0 or action.declare >= 0:
            return TERMINAL
        names, cum = self.table[(state.model, state.aspect, action.name)]
        u = random.random()
        for n, c in zip(names, cum, strict=True):
            if u <= c:
                return State(state.model, n)
        return State(state.model, names[-1])


class Observe(pomdp_py.ObservationModel):
    def __init__(self, models: Sequence[ObjectModel]) -> None:
        self.label = {(i, a.name): a.appearance for i, m in enumerate(models) for a in m.aspects}

    def sample(self, next_state: State, action: Act) -> Obs:
        if next_state.model < 0:
            return Obs("none")
        true = self.label[(next_state.model, next_state.aspect)]
        if random.random() < 1.0 - DELTA:
            return Obs(true)
        others = [x for x in LABELS if x != true]
        return Obs(others[random.randrange(len(others))])

    def probability(self, observation: Obs, next_state: State, action: Act) -> float:
        if next_state.model < 0:
            return 1.0 if observation.label == "none" else 0.0
        true = self.label[(next_state.model, next_state.aspect)]
        return 1.0 - DELTA if observation.label == true else DELTA / (len(LABELS) - 1)


class Reward(pomdp_py.RewardModel):
    def sample(self, state: State, action: Act, next_state: State) -> float:
        if state.model < 0:
            return 0.0
        if action.declare >= 0:
            return DECLARE_REWARD if action.declare == state.model else -DECLARE_REWARD
        return -1.0


class UniformRollout(pomdp_py.RolloutPolicy):
    def __init__(self, actions: list[Act]) -> None:
        self.actions = actions

    def sample(self, state: State) -> Act:
        return random.choice(self.actions)

    def rollout(self, state: State, history: object = None) -> Act:
        return random.choice(self.actions)

    def get_all_actions(self, state: object = None, history: object = None) -> list[Act]:
        return self.actions


def pouct_policy(models: list[ObjectModel]) -> Policy:
    shared = [Act(a) for a in sorted({a.name for m in models for a in m.actions})]
    actions = shared + [Act(f"declare-{i}", i) for i in range(len(models))]
    index = {m.name: i for i, m in enumerate(models)}
    policy_model = UniformRollout(actions)
    agent = pomdp_py.Agent(
        pomdp_py.Histogram({TERMINAL: 1.0}),
        policy_model,
        Transition(models),
        Observe(models),
        Reward(),
    )
    planner = pomdp_py.POUCT(
        max_depth=POUCT_DEPTH,
        discount_factor=0.95,
        num_sims=POUCT_SIMS,
        exploration_const=DECLARE_REWARD,
        rollout_policy=policy_model,
    )

    def choose(belief: Belief) -> str:
        hist = {
            State(index[m], a): float(p)
            for (m, a), p in zip(belief.hypotheses, belief.probabilities, strict=True)
            if p > 0.0
        }
        agent.set_belief(pomdp_py.Histogram(hist), prior=True)
        agent.tree = None
        planner.plan(agent)
        root = agent.tree
        best = max(shared, key=lambda a: root[a].value if a in root.children else -np.inf)
        return best.name

    return choose


def ours_policy(models: list[ObjectModel], horizon: int) -> Policy:
    return lambda b: next_action(b, models, horizon=horizon, delta=DELTA).action


def random_policy(models: list[ObjectModel], rng: np.random.Generator) -> Policy:
    return lambda b: random_action(b, models, rng)


def main() -> None:
    random.seed(SEED)
    rng = np.random.default_rng(SEED)
    results: dict[str, list[Episode]] = {"ours": [], "ours_h2": [], "pomdp_py": [], "random": []}
    for k in range(N_PROBLEMS):
        models = make_problem(rng, k)
        truth = (int(rng.integers(N_MODELS)), f"x{int(rng.integers(N_ASPECTS))}")
        env_seed = int(rng.integers(2**31))
        policies: dict[str, Policy] = {
            "ours": ours_policy(models, 1),
            "ours_h2": ours_policy(models, 2),
            "pomdp_py": pouct_policy(models),
            "random": random_policy(models, np.random.default_rng(env_seed + 1)),
        }
        for name, policy in policies.items():
            results[name].append(run(models, truth, policy, env_seed))

    def mean_actions(name: str) -> float:
        return float(np.mean([e.actions for e in results[name]]))

    def accuracy(name: str) -> float:
        return float(np.mean([e.correct for e in results[name]]))

    def decision_ms(name: str) -> float:
        times = [t for e in results[name] for t in e.decision_s]
        return float(np.median(times) * 1e3) if times else float("nan")

    print(
        json.dumps(
            {
                "problems": N_PROBLEMS,
                "models": N_MODELS,
                "aspects_per_model": N_ASPECTS,
                "labels": len(LABELS),
                "ours_actions_mean": round(mean_actions("ours"), 3),
                "pomdp_py_actions_mean": round(mean_actions("pomdp_py"), 3),
                "random_actions_mean": round(mean_actions("random"), 3),
                "ours_accuracy": round(accuracy("ours"), 3),
                "pomdp_py_accuracy": round(accuracy("pomdp_py"), 3),
                "random_accuracy": round(accuracy("random"), 3),
                "ours_decision_ms": round(decision_ms("ours"), 4),
                "pomdp_py_decision_ms": round(decision_ms("pomdp_py"), 4),
                "ours_h2_actions_mean": round(mean_actions("ours_h2"), 3),
                "ours_h2_accuracy": round(accuracy("ours_h2"), 3),
                "ours_h2_decision_ms": round(decision_ms("ours_h2"), 4),
                "capped_at_max_actions": {
                    k: sum(e.actions == MAX_ACTIONS for e in v) for k, v in results.items()
                },
                "pomdp_py_sims_per_decision": POUCT_SIMS,
            }
        )
    )


if __name__ == "__main__":
    main()

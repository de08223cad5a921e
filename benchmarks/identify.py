"""Active identification of one object among N: the entropy policy vs pomdp_py's POUCT vs random.

Each problem draws N_MODELS seeded random models whose aspects share a few appearance labels
(so one look is ambiguous) and whose actions are shared by name. The hidden object is one model
at a random aspect; the robot starts with a uniform belief over all (model, aspect) pairs and
one look. Every policy runs the same filter (planner.predict / update_appearance), chooses with
planner.choose_action, and stops by the same test (planner.should_stop: model entropy below
STOP_ENTROPY_BITS) or after MAX_ACTIONS actions, then declares the argmax model. The
environment of each problem uses the same seed for every policy.

"entropy" is the expected-model-entropy policy at its default horizon (2), "entropy_h1" the
same at horizon 1; "pouct" is pomdp_py's POUCT over the same models and sensor model
(planner.identification.pouct, POUCT_SIMS simulations per decision); "random" draws uniformly.
The last line printed is one JSON object; decision times are medians in milliseconds, and the
ratios compare the entropy policy with POUCT in this run.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner import (
    STOP_ENTROPY_BITS,
    Belief,
    Decision,
    ObjectModel,
    PouctBudget,
    choose_action,
    model_probabilities,
    outcome_distribution,
    predict,
    should_stop,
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
MAX_ACTIONS = 30
POUCT_SIMS = 1000
POLICIES = ("entropy", "entropy_h1", "pouct", "random")

Chooser = Callable[[Belief, np.random.Generator], Decision]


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
    decision_ms: tuple[float, ...]


def run(models: list[ObjectModel], truth: tuple[int, str], choose: Chooser, seed: int) -> Episode:
    """One identification: the environment and the chooser have their own seeded generators."""
    rng = np.random.default_rng(seed)
    chooser_rng = np.random.default_rng(seed + 1)
    model, aspect = models[truth[0]], truth[1]
    belief = update_appearance(
        uniform_belief(models), models, sense(model.aspect(aspect).appearance, rng), DELTA
    )
    times_ms: list[float] = []
    n = 0
    while n < MAX_ACTIONS and not should_stop(belief, STOP_ENTROPY_BITS):
        decision = choose(belief, chooser_rng)
        times_ms.append(decision.decision_ms)
        aspect, label = step_truth(model, aspect, decision.action, rng)
        belief = update_appearance(predict(belief, models, decision.action), models, label, DELTA)
        n += 1
    probs = model_probabilities(belief)
    return Episode(n, max(probs, key=probs.__getitem__) == model.name, tuple(times_ms))


def choosers(models: list[ObjectModel], pouct_sims: int) -> dict[str, Chooser]:
    budget = PouctBudget(num_sims=pouct_sims)
    return {
        "entropy": lambda b, rng: choose_action(b, models, "entropy", delta=DELTA),
        "entropy_h1": lambda b, rng: choose_action(b, models, "entropy", horizon=1, delta=DELTA),
        "pouct": lambda b, rng: choose_action(
            b, models, "pouct", delta=DELTA, seed=rng, pouct=budget
        ),
        "random": lambda b, rng: choose_action(b, models, "random", seed=rng),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=N_PROBLEMS, help="random problems")
    parser.add_argument("--pouct-sims", type=int, default=POUCT_SIMS, help="per decision")
    args = parser.parse_args()
    rng = np.random.default_rng(SEED)
    results: dict[str, list[Episode]] = {name: [] for name in POLICIES}
    for k in range(args.problems):
        models = make_problem(rng, k)
        truth = (int(rng.integers(N_MODELS)), f"x{int(rng.integers(N_ASPECTS))}")
        env_seed = int(rng.integers(2**31))
        for name, choose in choosers(models, args.pouct_sims).items():
            results[name].append(run(models, truth, choose, env_seed))

    def mean_actions(name: str) -> float:
        return float(np.mean([e.actions for e in results[name]]))

    def accuracy(name: str) -> float:
        return float(np.mean([e.correct for e in results[name]]))

    def decision_ms(name: str) -> float:
        times = [t for e in results[name] for t in e.decision_ms]
        return float(np.median(times)) if times else float("nan")

    out: dict[str, object] = {
        "problems": args.problems,
        "models": N_MODELS,
        "aspects_per_model": N_ASPECTS,
        "labels": len(LABELS),
        "stop_entropy_bits": STOP_ENTROPY_BITS,
        "max_actions": MAX_ACTIONS,
        "pouct_sims_per_decision": args.pouct_sims,
    }
    for name in POLICIES:
        out[f"{name}_actions_mean"] = round(mean_actions(name), 3)
        out[f"{name}_actions_median"] = float(np.median([e.actions for e in results[name]]))
        out[f"{name}_accuracy"] = round(accuracy(name), 3)
        out[f"{name}_decision_ms_median"] = round(decision_ms(name), 4)
    out["capped_at_max_actions"] = {
        k: sum(e.actions == MAX_ACTIONS for e in v) for k, v in results.items()
    }
    out["entropy_vs_random_actions_ratio"] = round(
        mean_actions("entropy") / mean_actions("random"), 3
    )
    out["entropy_vs_pouct_actions_ratio"] = round(
        mean_actions("entropy") / mean_actions("pouct"), 3
    )
    out["pouct_vs_entropy_decision_time_ratio"] = round(
        decision_ms("pouct") / decision_ms("entropy"), 1
    )
    print(json.dumps(out))


if __name__ == "__main__":
    main()

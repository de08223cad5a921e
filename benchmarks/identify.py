"""Active identification of one object among N: the entropy policy vs pomdp_py's POUCT vs random.

Each problem draws N_MODELS seeded random models whose aspects share a few appearance labels
(so one look is ambiguous) and whose actions are shared by name. The hidden object is one model
at a random aspect; the robot starts with a uniform belief over all (model, aspect) pairs and
one look. Every policy runs the same filter (planner.predict / update_appearance), chooses with
planner.choose_action, and stops by the same test (planner.should_stop: model entropy below
STOP_ENTROPY_BITS) or after MAX_ACTIONS actions, then declares the argmax model. The
environment of each problem uses the same seed for every policy.

"entropy" is the expected-model-entropy policy at its default horizon (2) and sensor model
("per-view": a view already seen tells nothing new; it gets the episode's earlier beliefs as
history), "entropy_h1" the same at horizon 1, "entropy_per_look" horizon 2 with the per-look
sensor (every look a fresh label); "pouct" is pomdp_py's POUCT over the same models and the
per-look sensor (planner.identification.pouct, POUCT_SIMS simulations per decision); "random"
draws uniformly.

--world says what the environment's sensor does: "per-look" (default) draws each look's label
afresh, so repeating a look is new evidence; "per-view" draws a label once per aspect and
episode and reports it again whenever the object is at that aspect (a repeated frame shows the
same thing), the case the per-view sensor model describes.

--library instead times choose_action at the identification experiment's size: the six library
models (6-7 aspects, 8 shared actions, 40 hypotheses), each decision on a belief object built
afresh as the service does per request.

The last line printed is one JSON object; decision times are medians in milliseconds, and the
ratios compare the entropy policy with POUCT in this run.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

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
from planner.belief import joint
from planner.enums import Policy
from planner.examples import random_model
from planner.identification import DEFAULT_HORIZON
from planner.objects import demonstrated_model, library_names, load_demonstration, slide_actions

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
POLICIES = ("entropy", "entropy_h1", "entropy_per_look", "pouct", "random")
WORLDS = ("per-look", "per-view")
LIBRARY_DECISIONS = 30

Chooser = Callable[[Belief, Sequence[Belief], np.random.Generator], Decision]


def make_problem(rng: np.random.Generator, index: int) -> list[ObjectModel]:
    return [
        random_model(rng, f"p{index}m{i}", N_ASPECTS, N_EDGES, N_ACTIONS, labels=LABELS)
        for i in range(N_MODELS)
    ]


@dataclass
class Sensor:
    """The environment's sensor: per-look draws every label afresh; per-view remembers the
    label it reported at each aspect and reports it again."""

    world: str
    rng: np.random.Generator
    labels: tuple[str, ...] = LABELS
    reported: dict[str, str] = field(default_factory=dict)

    def look(self, model: ObjectModel, aspect: str) -> str:
        if self.world == "per-view" and aspect in self.reported:
            return self.reported[aspect]
        label = sense(model.aspect(aspect).appearance, self.rng, self.labels)
        self.reported[aspect] = label
        return label


def step_truth(
    model: ObjectModel, aspect: str, action: str, rng: np.random.Generator, sensor: Sensor
) -> tuple[str, str]:
    """Sample where the action takes the hidden object, and the label the sensor reports (an
    action the object's model lacks leaves it in place, as in planner.predict)."""
    if action not in {a.name for a in model.actions}:
        return aspect, sensor.look(model, aspect)
    dist = outcome_distribution(model, aspect, action)
    names = list(dist)
    nxt = names[int(rng.choice(len(names), p=np.array([dist[n] for n in names])))]
    return nxt, sensor.look(model, nxt)


def sense(true_label: str, rng: np.random.Generator, labels: Sequence[str] = LABELS) -> str:
    if rng.random() < 1.0 - DELTA:
        return true_label
    others = [x for x in labels if x != true_label]
    return others[int(rng.integers(len(others)))]


@dataclass(frozen=True, slots=True)
class Episode:
    actions: int
    correct: bool
    decision_ms: tuple[float, ...]


def run(
    models: list[ObjectModel],
    truth: tuple[int, str],
    choose: Chooser,
    seed: int,
    world: str = "per-look",
) -> Episode:
    """One identification: the environment and the chooser have their own seeded generators."""
    rng = np.random.default_rng(seed)
    chooser_rng = np.random.default_rng(seed + 1)
    sensor = Sensor(world, rng)
    model, aspect = models[truth[0]], truth[1]
    history = [uniform_belief(models)]
    belief = update_appearance(history[0], models, sensor.look(model, aspect), DELTA)
    times_ms: list[float] = []
    n = 0
    while n < MAX_ACTIONS and not should_stop(belief, STOP_ENTROPY_BITS):
        decision = choose(belief, history, chooser_rng)
        times_ms.append(decision.decision_ms)
        aspect, label = step_truth(model, aspect, decision.action, rng, sensor)
        history.append(belief)
        belief = update_appearance(predict(belief, models, decision.action), models, label, DELTA)
        n += 1
    probs = model_probabilities(belief)
    return Episode(n, max(probs, key=probs.__getitem__) == model.name, tuple(times_ms))


def choosers(models: list[ObjectModel], pouct_sims: int) -> dict[str, Chooser]:
    budget = PouctBudget(num_sims=pouct_sims)
    return {
        "entropy": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, delta=DELTA, history=h
        ),
        "entropy_h1": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, horizon=1, delta=DELTA, history=h
        ),
        "entropy_per_look": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, delta=DELTA, sensor="per-look"
        ),
        "pouct": lambda b, h, rng: choose_action(
            b, models, Policy.POUCT, delta=DELTA, seed=rng, pouct=budget
        ),
        "random": lambda b, h, rng: choose_action(b, models, Policy.RANDOM, seed=rng),
    }


def library_models() -> list[ObjectModel]:
    """The library's demonstrated models with zero slide offsets (the offsets do not enter the
    identification: only aspects, labels and edges do)."""
    out = []
    for name in library_names():
        demo = load_demonstration(name)
        out.append(
            demonstrated_model(name, demo, {a: (0.0, 0.0, 0.0) for a in slide_actions(demo)})
        )
    return out


def library_timing(decisions: int, pouct_sims: int) -> dict[str, object]:
    """Median decision_ms at the library's size, along one entropy-policy run on each object."""
    models = library_models()
    labels = tuple(sorted({a.appearance for m in models for a in m.aspects}))
    rng = np.random.default_rng(SEED)
    budget = PouctBudget(num_sims=pouct_sims)
    times: dict[str, list[float]] = {"entropy": [], "entropy_per_look": [], "pouct": []}
    for model in models:
        sensor = Sensor("per-view", rng, labels)
        aspect = model.aspects[0].name
        history = [uniform_belief(models)]
        belief = update_appearance(history[0], models, sensor.look(model, aspect), DELTA)
        for _ in range(max(1, decisions // len(models))):
            # A belief object built afresh per decision, as the service does per request.
            hyps = tuple((m, a) for m, a in belief.hypotheses)
            fresh = Belief(hyps, belief.probabilities.copy())
            d = choose_action(fresh, models, Policy.ENTROPY, delta=DELTA, history=history)
            times["entropy"].append(d.decision_ms)
            look = choose_action(fresh, models, Policy.ENTROPY, delta=DELTA, sensor="per-look")
            times["entropy_per_look"].append(look.decision_ms)
            pouct = choose_action(fresh, models, Policy.POUCT, delta=DELTA, seed=rng, pouct=budget)
            times["pouct"].append(pouct.decision_ms)
            aspect, label = step_truth(model, aspect, d.action, rng, sensor)
            history.append(belief)
            belief = update_appearance(predict(belief, models, d.action), models, label, DELTA)
    j = joint(belief, models)
    out: dict[str, object] = {
        "library_models": len(models),
        "hypotheses": len(j.hypotheses),
        "actions": len(j.actions),
        "labels": len(j.labels),
        "decisions_per_policy": len(times["entropy"]),
        "horizon": DEFAULT_HORIZON,
        "pouct_sims_per_decision": pouct_sims,
    }
    for name, values in times.items():
        out[f"{name}_decision_ms_median"] = round(float(np.median(values)), 4)
    for name in ("entropy", "entropy_per_look"):
        ratio = np.median(times["pouct"]) / np.median(times[name])
        out[f"pouct_vs_{name}_decision_time_ratio"] = round(float(ratio), 1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=N_PROBLEMS, help="random problems")
    parser.add_argument("--pouct-sims", type=int, default=POUCT_SIMS, help="per decision")
    parser.add_argument("--world", choices=WORLDS, default="per-look", help="the env's sensor")
    parser.add_argument(
        "--library", action="store_true", help="time choose_action at the library's size"
    )
    args = parser.parse_args()
    if args.library:
        print(json.dumps(library_timing(LIBRARY_DECISIONS, args.pouct_sims)))
        return
    rng = np.random.default_rng(SEED)
    results: dict[str, list[Episode]] = {name: [] for name in POLICIES}
    for k in range(args.problems):
        models = make_problem(rng, k)
        truth = (int(rng.integers(N_MODELS)), f"x{int(rng.integers(N_ASPECTS))}")
        env_seed = int(rng.integers(2**31))
        for name, choose in choosers(models, args.pouct_sims).items():
            results[name].append(run(models, truth, choose, env_seed, args.world))

    def mean_actions(name: str) -> float:
        return float(np.mean([e.actions for e in results[name]]))

    def accuracy(name: str) -> float:
        return float(np.mean([e.correct for e in results[name]]))

    def decision_ms(name: str) -> float:
        times = [t for e in results[name] for t in e.decision_ms]
        return float(np.median(times)) if times else float("nan")

    out: dict[str, object] = {
        "problems": args.problems,
        "world": args.world,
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

"""Active identification of one object among N: the entropy policy vs pomdp_py's POUCT vs random.

Each problem draws N_MODELS seeded random models whose aspects share a few appearance labels
(so one look is ambiguous) and whose actions are shared by name. The hidden object is one model
at a random aspect; the robot starts with a uniform belief over all (model, aspect) pairs and
one look. Every policy runs the same filter (planner.predict / update_appearance), chooses with
planner.choose_action, and stops by the same test (planner.should_stop: model entropy below
STOP_ENTROPY_BITS) or after MAX_ACTIONS actions, then declares the argmax model. The
environment of each problem uses the same seed for every policy.

"entropy" is the expected-model-entropy policy at its default horizon (2) and sensor model
("per-look": every look a fresh label, as the filter counts it), "entropy_cost" the same
cost-aware (the most expected entropy removed per second), "entropy_h1" the default at horizon
1, "entropy_per_view" horizon 2 with the per-view sensor (a view already seen tells nothing new;
it gets the episode's beliefs after each look as history, as the service passes them: the
default before decision 0045); "pouct" is pomdp_py's POUCT over the same models and the
per-look sensor (planner.identification.pouct, POUCT_SIMS simulations per decision); "random"
draws uniformly.

Every action has a time cost: each problem draws one per action name from COSTS_S (its own
seeded generator, so the problems are those of earlier runs); an episode's seconds are the sum
over the actions that ran. As the worker does, an action with no edge out of the most likely
model's most likely aspect is not run (decision 0029). Policies propose only runnable actions
(planner.identification.runnable), and when the proposal cannot run none can: the episode ends
there, as the worker's identification does (`stuck`). --propose-all restores the worker and
policies of before decision 0045: any action may be proposed, and one that is not run still
counts as an action (nothing moves, the robot looks again): `not_run` counts those.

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
from planner.identification.runnable import most_likely_aspects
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
POLICIES = ("entropy", "entropy_cost", "entropy_h1", "entropy_per_view", "pouct", "random")
WORLDS = ("per-look", "per-view")
LIBRARY_DECISIONS = 30
#: Seconds an action may cost (a look, a slide, a funnel, a manipulation).
COSTS_S = (1.0, 2.0, 5.0, 10.0)

Chooser = Callable[[Belief, Sequence[Belief], np.random.Generator], Decision]


def make_problem(rng: np.random.Generator, index: int) -> list[ObjectModel]:
    return [
        random_model(rng, f"p{index}m{i}", N_ASPECTS, N_EDGES, N_ACTIONS, labels=LABELS)
        for i in range(N_MODELS)
    ]


def problem_costs_s(index: int) -> dict[str, float]:
    """Problem `index`'s seconds per action name, from a generator of its own."""
    draws = np.random.default_rng((SEED, index)).choice(COSTS_S, size=N_ACTIONS)
    return {f"a{i}": float(c) for i, c in enumerate(draws)}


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
    """actions: those counted (with --propose-all, not_run of them did not run); seconds: the
    run actions' costs summed; stuck: it ended on a proposal that could not run."""

    actions: int
    correct: bool
    decision_ms: tuple[float, ...]
    not_run: int = 0
    seconds: float = 0.0
    stuck: bool = False


def runs_from_belief(belief: Belief, models: list[ObjectModel], action: str) -> bool:
    """The worker's test: the most likely model has an edge by `action` out of its most likely
    aspect (sim_worker.trial.identify)."""
    where = most_likely_aspects(belief, models)
    top = max(where, key=lambda m: where[m][1])
    model = next(m for m in models if m.name == top)
    return any(e.action == action and e.source == where[top][0] for e in model.edges)


def run(
    models: list[ObjectModel],
    truth: tuple[int, str],
    choose: Chooser,
    seed: int,
    world: str = "per-look",
    costs_s: dict[str, float] | None = None,
    count_not_run: bool = False,
) -> Episode:
    """One identification: the environment and the chooser have their own seeded generators.
    history: the beliefs after each look so far (the service passes its update steps).
    count_not_run: an action that cannot run is counted and the robot looks again (the worker
    before decision 0045); otherwise the episode ends there."""
    rng = np.random.default_rng(seed)
    chooser_rng = np.random.default_rng(seed + 1)
    sensor = Sensor(world, rng)
    model, aspect = models[truth[0]], truth[1]
    belief = update_appearance(uniform_belief(models), models, sensor.look(model, aspect), DELTA)
    history = [belief]
    times_ms: list[float] = []
    n = not_run = 0
    seconds = 0.0
    stuck = False
    while n < MAX_ACTIONS and not should_stop(belief, STOP_ENTROPY_BITS):
        decision = choose(belief, history, chooser_rng)
        times_ms.append(decision.decision_ms)
        if runs_from_belief(belief, models, decision.action):
            aspect, label = step_truth(model, aspect, decision.action, rng, sensor)
            seconds += (costs_s or {}).get(decision.action, 1.0)
        elif count_not_run:
            label = sensor.look(model, aspect)
            not_run += 1
        else:
            stuck = True
            break
        n += 1
        belief = update_appearance(predict(belief, models, decision.action), models, label, DELTA)
        history.append(belief)
    probs = model_probabilities(belief)
    right = max(probs, key=probs.__getitem__) == model.name
    return Episode(n, right, tuple(times_ms), not_run, seconds, stuck)


def choosers(
    models: list[ObjectModel],
    pouct_sims: int,
    costs_s: dict[str, float] | None = None,
    only_runnable: bool = True,
) -> dict[str, Chooser]:
    budget = PouctBudget(num_sims=pouct_sims)
    run = only_runnable
    return {
        "entropy": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, delta=DELTA, only_runnable=run
        ),
        "entropy_cost": lambda b, h, rng: choose_action(
            b,
            models,
            Policy.ENTROPY,
            delta=DELTA,
            cost_aware=True,
            costs_s=costs_s,
            only_runnable=run,
        ),
        "entropy_h1": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, horizon=1, delta=DELTA, only_runnable=run
        ),
        "entropy_per_view": lambda b, h, rng: choose_action(
            b, models, Policy.ENTROPY, delta=DELTA, sensor="per-view", history=h, only_runnable=run
        ),
        "pouct": lambda b, h, rng: choose_action(
            b, models, Policy.POUCT, delta=DELTA, seed=rng, pouct=budget, only_runnable=run
        ),
        "random": lambda b, h, rng: choose_action(
            b, models, Policy.RANDOM, seed=rng, only_runnable=run
        ),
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
    names = ("entropy", "entropy_cost", "entropy_per_view", "pouct")
    times: dict[str, list[float]] = {name: [] for name in names}
    for model in models:
        sensor = Sensor("per-view", rng, labels)
        aspect = model.aspects[0].name
        belief = update_appearance(
            uniform_belief(models), models, sensor.look(model, aspect), DELTA
        )
        history = [belief]
        for _ in range(max(1, decisions // len(models))):
            # A belief object built afresh per decision, as the service does per request.
            hyps = tuple((m, a) for m, a in belief.hypotheses)
            fresh = Belief(hyps, belief.probabilities.copy())
            d = choose_action(fresh, models, Policy.ENTROPY, delta=DELTA)
            times["entropy"].append(d.decision_ms)
            cost = choose_action(fresh, models, Policy.ENTROPY, delta=DELTA, cost_aware=True)
            times["entropy_cost"].append(cost.decision_ms)
            view = choose_action(
                fresh, models, Policy.ENTROPY, delta=DELTA, sensor="per-view", history=history
            )
            times["entropy_per_view"].append(view.decision_ms)
            pouct = choose_action(fresh, models, Policy.POUCT, delta=DELTA, seed=rng, pouct=budget)
            times["pouct"].append(pouct.decision_ms)
            aspect, label = step_truth(model, aspect, d.action, rng, sensor)
            belief = update_appearance(predict(belief, models, d.action), models, label, DELTA)
            history.append(belief)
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
    for name in ("entropy", "entropy_cost", "entropy_per_view"):
        ratio = np.median(times["pouct"]) / np.median(times[name])
        out[f"pouct_vs_{name}_decision_time_ratio"] = round(float(ratio), 1)
    return out


def summary(results: dict[str, list[Episode]]) -> dict[str, object]:
    """Per policy: actions (mean, median), accuracy, seconds (mean), not-run decisions (total),
    median decision time; and the entropy policy's ratios to random and POUCT."""
    out: dict[str, object] = {}
    for name, episodes in results.items():
        actions = [e.actions for e in episodes]
        times = [t for e in episodes for t in e.decision_ms]
        out[f"{name}_actions_mean"] = round(float(np.mean(actions)), 3)
        out[f"{name}_actions_median"] = float(np.median(actions))
        out[f"{name}_accuracy"] = round(float(np.mean([e.correct for e in episodes])), 3)
        out[f"{name}_seconds_mean"] = round(float(np.mean([e.seconds for e in episodes])), 3)
        out[f"{name}_not_run"] = sum(e.not_run for e in episodes)
        out[f"{name}_stuck"] = sum(e.stuck for e in episodes)
        out[f"{name}_decision_ms_median"] = round(float(np.median(times)), 4) if times else None
    out["capped_at_max_actions"] = {
        k: sum(e.actions == MAX_ACTIONS for e in v) for k, v in results.items()
    }
    for other in ("random", "pouct"):
        if "entropy" in results and other in results:
            ratio = out["entropy_actions_mean"] / out[f"{other}_actions_mean"]  # type: ignore[operator]
            out[f"entropy_vs_{other}_actions_ratio"] = round(float(ratio), 3)
    return out


def table(results: dict[str, list[Episode]]) -> str:
    """The summary as a Markdown table, one row per policy."""
    rows = [
        "| policy | actions (mean) | actions (median) | accuracy | seconds (mean) | not run "
        "| stuck |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, episodes in results.items():
        actions = [e.actions for e in episodes]
        rows.append(
            f"| {name} | {np.mean(actions):.2f} | {np.median(actions):g} | "
            f"{np.mean([e.correct for e in episodes]):.3f} | "
            f"{np.mean([e.seconds for e in episodes]):.1f} | {sum(e.not_run for e in episodes)} "
            f"| {sum(e.stuck for e in episodes)} |"
        )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=N_PROBLEMS, help="random problems")
    parser.add_argument("--pouct-sims", type=int, default=POUCT_SIMS, help="per decision")
    parser.add_argument("--world", choices=WORLDS, default="per-look", help="the env's sensor")
    parser.add_argument(
        "--policies", nargs="+", choices=POLICIES, default=list(POLICIES), help="those to run"
    )
    parser.add_argument(
        "--propose-all",
        action="store_true",
        help="let policies propose actions that cannot run from the believed aspect",
    )
    parser.add_argument(
        "--library", action="store_true", help="time choose_action at the library's size"
    )
    args = parser.parse_args()
    if args.library:
        print(json.dumps(library_timing(LIBRARY_DECISIONS, args.pouct_sims)))
        return
    rng = np.random.default_rng(SEED)
    results: dict[str, list[Episode]] = {name: [] for name in args.policies}
    for k in range(args.problems):
        models = make_problem(rng, k)
        truth = (int(rng.integers(N_MODELS)), f"x{int(rng.integers(N_ASPECTS))}")
        env_seed = int(rng.integers(2**31))
        costs = problem_costs_s(k)
        every = choosers(models, args.pouct_sims, costs, not args.propose_all)
        for name in args.policies:
            episode = run(models, truth, every[name], env_seed, args.world, costs, args.propose_all)
            results[name].append(episode)
    out: dict[str, object] = {
        "problems": args.problems,
        "world": args.world,
        "propose_all": args.propose_all,
        "models": N_MODELS,
        "aspects_per_model": N_ASPECTS,
        "labels": len(LABELS),
        "stop_entropy_bits": STOP_ENTROPY_BITS,
        "max_actions": MAX_ACTIONS,
        "pouct_sims_per_decision": args.pouct_sims,
        "costs_s": list(COSTS_S),
        **summary(results),
    }
    print(table(results))
    print(json.dumps(out))


if __name__ == "__main__":
    main()

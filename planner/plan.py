"""Plans over an ATG: the most probable chain of slides from a start aspect to a goal.

The success probability of a chain is the product of its slides' outcome probabilities
P(target | source, a) (planner.transition). The search is one scipy Dijkstra on weights
-log P + STEP_TIE_BREAK, so among equally probable chains the one with fewer steps wins. The
compiled graph is cached per model. Certificates follow the paper (section 3, Convergence):

- funnel-slide-funnel: a funnel follows every slide; the slide is certified when its ε_u is
  within the target's region of attraction (edge.error_bound_m <= target.roa_radius_m).
- slide-slide: open loop, errors add up; certified when the sum of ε_u along the chain is
  within the goal's ε-region.

The gripper's edges (grasp, lift, inspect, place: decision 0043) have no region of attraction to
land in: such a step is certified by its learned outcome statistics, P(target | source, a) at
least MIN_CERTIFIED_P, and by its precondition, that the hand is where the step starts: the step
before it is certified (funnel-slide-funnel: the funnel into its source converged) or the
summed ε_u so far is within its source's ε-region (slide-slide). No funnel follows one. Every
step must be of a kind the model's robot executes (NotExecutable naming the action otherwise).

Starting from a belief instead of an aspect: the start is the aspect x of this model that
maximises b(x) * P_success(x -> goal), i.e. the hypothesis under which committing to one
open-loop chain most probably ends at the goal (one reverse Dijkstra from the goal gives
P_success from every aspect at once).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from planner.belief import Belief
from planner.cache import cached
from planner.errors import InvalidValue, NotExecutable, UnknownAspect, UnreachableGoal
from planner.model import ActionEdge, ActionKind, Aspect, ObjectModel, Structure, check_probability
from planner.transition import DEFAULT_ALPHA, outcome_probabilities

# Far below any probability ratio that matters (1e-9 in -log p is a ratio of 1 + 1e-9), far
# above float rounding of sums of a few hundred weights.
STEP_TIE_BREAK = 1e-9
DEFAULT_FUNNEL_ACTION = "servo"
#: The learned success probability a gripper step needs to be certified: its Dirichlet mean
#: (planner.transition) reaches it after 3 successes and no failure (MIN_OBSERVATIONS).
MIN_CERTIFIED_P = 0.9


@dataclass(frozen=True, slots=True)
class PlanStep:
    """One controller of a plan.

    kind: "slide" or "funnel", or a gripper kind (grasp, lift, inspect, place) for an edge of
        such an action. For a funnel, source == target == the aspect it converges to and
        error_bound_m is that aspect's ε-radius.
    error_bound_m: ε_u of the slide (metres).
    target_roa_radius_m: region of attraction of the target aspect (metres).
    certified: whether this step provably lands where the next one needs it.
    """

    index: int
    kind: str
    action: str
    source: str
    target: str
    error_bound_m: float
    target_roa_radius_m: float
    certified: bool


@dataclass(frozen=True, slots=True)
class BrokenStep:
    """A step whose certificate fails, with the numbers that make it fail."""

    index: int
    reason: str


@dataclass(frozen=True, slots=True)
class Plan:
    """A chain of controllers from start to goal.

    success_probability: product of the slides' P(target | source, a).
    guaranteed: no step is broken.
    """

    structure: str
    start: str
    goal: str
    steps: tuple[PlanStep, ...]
    success_probability: float
    guaranteed: bool
    broken: tuple[BrokenStep, ...]


@dataclass(frozen=True, slots=True)
class PlanGraph:
    """A model compiled for search: one best edge per ordered aspect pair.

    weights: (n, n) CSR, -log P(target | source, a) + STEP_TIE_BREAK.
    best_edge: (source row, target row) -> index into model.edges.
    edge_probability: (E,) P(target | source, a) of every edge.
    action_kinds: action name -> its kind.
    """

    model: ObjectModel
    index: Mapping[str, int]
    weights: sp.csr_matrix
    weights_reversed: sp.csr_matrix
    best_edge: Mapping[tuple[int, int], int]
    edge_probability: np.ndarray
    action_kinds: Mapping[str, ActionKind]


def _build_graph(model: ObjectModel) -> PlanGraph:
    names = model.aspect_names
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    probs = outcome_probabilities(model, DEFAULT_ALPHA)
    src = np.array([index[e.source] for e in model.edges], dtype=np.intp)
    dst = np.array([index[e.target] for e in model.edges], dtype=np.intp)
    bound = np.array([e.error_bound_m for e in model.edges])
    # A self-loop never moves the plan closer to anything.
    ks = np.flatnonzero(src != dst)
    # One edge per ordered pair: the most probable, then the tightest ε_u, then the first.
    order = ks[np.lexsort((ks, bound[ks], -probs[ks], src[ks] * n + dst[ks]))]
    pair = src[order] * n + dst[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = pair[1:] != pair[:-1]
    ks = order[first]
    w = -np.log(probs[ks]) + STEP_TIE_BREAK
    weights = sp.csr_matrix((w, (src[ks], dst[ks])), shape=(n, n))
    best = {(int(i), int(j)): int(k) for i, j, k in zip(src[ks], dst[ks], ks, strict=True)}
    return PlanGraph(
        model=model,
        index=index,
        weights=weights,
        weights_reversed=weights.T.tocsr(),
        best_edge=best,
        edge_probability=probs,
        action_kinds={a.name: a.kind for a in model.actions},
    )


def plan_graph(model: ObjectModel) -> PlanGraph:
    """The model's search graph, cached by the model's identity."""
    return cached("plan-graph", (model,), lambda: _build_graph(model))


def _structure(structure: Structure | str) -> Structure:
    try:
        return Structure(structure)
    except ValueError:
        raise InvalidValue(
            "structure", structure, "one of " + ", ".join(s.value for s in Structure)
        ) from None


def _belief_weights(model: ObjectModel, belief: Belief | Mapping[str, float]) -> np.ndarray:
    """(n,) belief mass on each aspect of this model."""
    index = {n: i for i, n in enumerate(model.aspect_names)}
    w = np.zeros(len(index))
    if isinstance(belief, Belief):
        for (m, a), p in zip(belief.hypotheses, belief.probabilities, strict=True):
            if m == model.name and a in index:
                w[index[a]] += p
    else:
        for a, p in belief.items():
            if a not in index:
                raise UnknownAspect(a, model.aspect_names, field="belief")
            w[index[a]] = check_probability(f"belief[{a}]", p)
    if not float(w.sum()) > 0.0:
        raise InvalidValue("belief", "no mass on this model", f"mass on an aspect of {model.name}")
    return w


def _choose_start(g: PlanGraph, goal_row: int, weights: np.ndarray) -> int:
    # Reverse search: distance from every aspect to the goal in one pass.
    dist = dijkstra(g.weights_reversed, directed=True, indices=goal_row)
    score = weights * np.exp(-dist)  # exp(-inf) = 0 for aspects that cannot reach the goal
    if not float(score.max()) > 0.0:
        return int(np.argmax(weights))  # unreachable from everywhere: report from the likeliest
    return int(np.argmax(score))


def _path(g: PlanGraph, start_row: int, goal_row: int) -> list[int] | None:
    """Indices into model.edges of the most probable chain, or None when there is none."""
    _, pred = dijkstra(g.weights, directed=True, indices=start_row, return_predecessors=True)
    if pred[goal_row] < 0:
        return None
    rows = [goal_row]
    while rows[-1] != start_row:
        rows.append(int(pred[rows[-1]]))
    rows.reverse()
    return [g.best_edge[(a, b)] for a, b in itertools.pairwise(rows)]


def _aspect(model: ObjectModel, name: str) -> Aspect:
    return model.aspects[plan_graph(model).index[name]]


def _funnel_action(model: ObjectModel) -> str:
    for a in model.actions:
        if a.kind is ActionKind.FUNNEL:
            return a.name
    return DEFAULT_FUNNEL_ACTION


def _gripper_step(
    g: PlanGraph, i: int, e: ActionEdge, p: float, reached: bool
) -> tuple[PlanStep, list[BrokenStep]]:
    """A grasp, lift, inspect or place step: certified by its learned statistics when the
    hand is where it starts (`reached`)."""
    target = _aspect(g.model, e.target)
    ok = p >= MIN_CERTIFIED_P and reached
    kind = g.action_kinds[e.action]
    step = PlanStep(
        i, kind.value, e.action, e.source, e.target, e.error_bound_m, target.roa_radius_m, ok
    )
    broken: list[BrokenStep] = []
    if p < MIN_CERTIFIED_P:
        broken.append(
            BrokenStep(
                i,
                f"{e.action}: {kind.value} has learned success probability {p:.3g}, below "
                f"{MIN_CERTIFIED_P:g} ({e.stats.successes} successes, {e.stats.failures} "
                "failures)",
            )
        )
    if not reached:
        broken.append(BrokenStep(i, f"{e.action}: the hand is not certified to be at {e.source}"))
    return step, broken


def _steps_funnel_slide_funnel(
    g: PlanGraph, edges: list[ActionEdge], probs: list[float]
) -> tuple[list[PlanStep], list[BrokenStep]]:
    model = g.model
    funnel = _funnel_action(model)
    steps: list[PlanStep] = []
    broken: list[BrokenStep] = []
    for e, p in zip(edges, probs, strict=True):
        i = len(steps)
        if g.action_kinds[e.action].needs_gripper:
            # Its precondition: the funnel (or gripper step) before it converged; the start
            # aspect is taken as reached, as for any plan.
            step, why = _gripper_step(g, i, e, p, reached=not steps or steps[-1].certified)
            steps.append(step)
            broken.extend(why)
            continue
        target = _aspect(model, e.target)
        ok = e.error_bound_m <= target.roa_radius_m
        steps.append(
            PlanStep(
                i, "slide", e.action, e.source, e.target, e.error_bound_m, target.roa_radius_m, ok
            )
        )
        if not ok:
            broken.append(
                BrokenStep(
                    i,
                    f"{e.action}: ε_u {e.error_bound_m:g} m exceeds the region of attraction "
                    f"of {e.target} ({target.roa_radius_m:g} m)",
                )
            )
        # The funnel converges into the ε-region only if the slide ended inside its RoA.
        steps.append(
            PlanStep(
                i + 1,
                "funnel",
                funnel,
                e.target,
                e.target,
                target.epsilon_radius_m,
                target.roa_radius_m,
                ok,
            )
        )
    return steps, broken


def _steps_slide_slide(
    g: PlanGraph, edges: list[ActionEdge], probs: list[float], goal: str
) -> tuple[list[PlanStep], list[BrokenStep]]:
    model = g.model
    eps_goal = _aspect(model, goal).epsilon_radius_m
    total = math.fsum(e.error_bound_m for e in edges)
    steps: list[PlanStep] = []
    gripper_broken: list[BrokenStep] = []
    first_bad: int | None = None
    running = 0.0
    for i, (e, p) in enumerate(zip(edges, probs, strict=True)):
        if g.action_kinds[e.action].needs_gripper:
            # Open loop: it starts where the summed errors so far leave the hand.
            reached = running <= _aspect(model, e.source).epsilon_radius_m
            step, why = _gripper_step(g, i, e, p, reached)
            steps.append(step)
            gripper_broken.extend(why)
            running += e.error_bound_m
            continue
        running += e.error_bound_m
        # Open loop: after step i the hand can be off by the sum so far; it must stay within
        # the goal's ε-region for the chain to be certified.
        ok = running <= eps_goal
        if not ok and first_bad is None:
            first_bad = i
        steps.append(
            PlanStep(
                i,
                "slide",
                e.action,
                e.source,
                e.target,
                e.error_bound_m,
                _aspect(model, e.target).roa_radius_m,
                ok,
            )
        )
    broken: list[BrokenStep] = []
    if first_bad is not None:
        terms = " + ".join(f"{e.error_bound_m:g}" for e in edges)
        broken.append(
            BrokenStep(
                first_bad,
                f"slide-slide: the summed ε_u {total:g} m ({terms}) exceeds the ε-region of "
                f"{goal} ({eps_goal:g} m)",
            )
        )
    broken.extend(gripper_broken)
    broken.sort(key=lambda b: b.index)
    return steps, broken


def _check_robot(model: ObjectModel, structure: Structure, steps: list[PlanStep]) -> None:
    """Every step is of a kind the model's robot executes (its actions are, by construction;
    the funnels that funnel-slide-funnel adds may not be)."""
    for step in steps:
        kind = ActionKind(step.kind)
        if not model.robot.can(kind):
            raise NotExecutable(
                "structure",
                f"{structure.value} needs {kind.value} {step.action} (step {step.index}): "
                + model.robot.refusal(kind),
            )


def plan(
    model: ObjectModel,
    goal: str,
    structure: Structure | str,
    start: str | None = None,
    belief: Belief | Mapping[str, float] | None = None,
) -> Plan:
    """The most probable chain of slides from `start` (or the belief's best start) to `goal`.

    Give exactly one of `start` (an aspect name) and `belief` (a Belief, whose hypotheses of
    this model count, or {aspect: p}). Raises UnknownAspect, UnreachableGoal, InvalidValue.
    """
    s = _structure(structure)
    g = plan_graph(model)
    if goal not in g.index:
        raise UnknownAspect(goal, model.aspect_names, field="goal")
    goal_row = g.index[goal]
    if start is not None and belief is not None:
        raise InvalidValue("start", start, "either a start aspect or a belief, not both")
    if start is not None:
        if start not in g.index:
            raise UnknownAspect(start, model.aspect_names, field="start")
        start_row = g.index[start]
    elif belief is not None:
        start_row = _choose_start(g, goal_row, _belief_weights(model, belief))
        start = model.aspect_names[start_row]
    else:
        raise InvalidValue("start", None, "a start aspect or a belief")
    if start_row == goal_row:
        return Plan(s.value, start, goal, (), 1.0, True, ())
    chain = _path(g, start_row, goal_row)
    if chain is None:
        raise UnreachableGoal(start, goal, s.value)
    edges = [model.edges[k] for k in chain]
    probs = [float(g.edge_probability[k]) for k in chain]
    p = math.prod(probs)
    if s is Structure.FUNNEL_SLIDE_FUNNEL:
        steps, broken = _steps_funnel_slide_funnel(g, edges, probs)
    else:
        steps, broken = _steps_slide_slide(g, edges, probs, goal)
    _check_robot(model, s, steps)
    return Plan(s.value, start, goal, tuple(steps), p, not broken, tuple(broken))

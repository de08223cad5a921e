"""Which actions can run from where the belief puts the robot.

An action runs from an aspect when the model has an edge by it out of that aspect; elsewhere the
belief predicts that it leaves the object where it is, and the worker does not run it (decision
0029), so proposing it spends a decision on nothing. An action is runnable when the most likely
model has an edge by it out of that model's most likely aspect: the worker's own test, so every
proposed action runs. With min_model_p, every other model holding at least that much of the
belief must have one out of its own most likely aspect too (stricter; measured in decision 0045
to cost actions, so not the default). When no action passes, the most likely model's test alone
decides; when even that passes none, every action is returned (nothing can run: the worker ends
the identification there).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.belief import Belief, Models, as_models, joint
from planner.errors import InvalidValue
from planner.model import ObjectModel


def most_likely_aspects(belief: Belief, models: Models) -> dict[str, tuple[str, float]]:
    """model name -> (its most likely aspect, the model's marginal), for every model of the
    belief; ties go to the first aspect in the belief's order, as the worker breaks them."""
    j = joint(belief, models)
    p = belief.probabilities
    out: dict[str, tuple[str, float]] = {}
    for i, name in enumerate(j.model_names):
        own = np.nonzero(j.model_of == i)[0]
        top = own[int(np.argmax(p[own]))]
        out[name] = (belief.hypotheses[top][1], float(p[own].sum()))
    return out


def _defined(model: ObjectModel, aspect: str) -> set[str]:
    return {e.action for e in model.edges if e.source == aspect}


def runnable_actions(
    belief: Belief, models: Models, min_model_p: float | None = None
) -> tuple[str, ...]:
    """The action names (sorted, as in the joint) that can run from the believed aspect.

    min_model_p: None asks only the most likely model (the worker's test); a probability also
    asks every model holding at least that much of the belief."""
    if min_model_p is not None and not (
        isinstance(min_model_p, int | float) and 0.0 <= min_model_p <= 1.0
    ):
        raise InvalidValue("min_model_p", min_model_p, "a probability in [0, 1], or None")
    by_name = {m.name: m for m in as_models(models)}
    actions: Sequence[str] = joint(belief, models).actions
    where = most_likely_aspects(belief, models)
    top = max(where, key=lambda m: where[m][1])  # the first model on a tie, as the worker
    own = _defined(by_name[top], where[top][0])
    every = set(own)
    for name, (aspect, mass) in where.items():
        if min_model_p is not None and mass >= min_model_p:
            every &= _defined(by_name[name], aspect)
    for chosen in (every, own):
        if chosen:
            return tuple(a for a in actions if a in chosen)
    return tuple(actions)

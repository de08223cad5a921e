"""Which actions can run from where the belief puts the robot.

An action runs from an aspect when the model has an edge by it out of that aspect; elsewhere the
belief predicts that it leaves the object where it is, and the worker does not run it (decision
0029), so proposing it spends a decision on nothing. An action is runnable when the most likely
model has an edge by it out of that model's most likely aspect: the worker's own test, so every
proposed action runs. When none is, every action is returned: nothing can run, and the worker
ends the identification there. Decision 0045 measured a stricter rule (every model with 5 % of
the belief must be able to run it) and found it costs actions.
"""

from __future__ import annotations

import numpy as np

from planner.active import root_runnable
from planner.belief import Belief, Models, joint


def most_likely_aspects(belief: Belief, models: Models) -> dict[str, tuple[str, float]]:
    """model name -> (its most likely aspect, the model's marginal), for every model of the
    belief; ties go to the first aspect in the belief's order, as the worker breaks them."""
    j = joint(belief, models)
    p = belief.probabilities
    out: dict[str, tuple[str, float]] = {}
    for i, name in enumerate(j.model_names):
        own = np.nonzero(j.model_of == i)[0]
        top = own[int(np.argmax(p[own]))]
        # Summed in hypothesis order, as the worker does (and planner.active.root_runnable).
        out[name] = (belief.hypotheses[top][1], float(np.cumsum(p[own])[-1]))
    return out


def runnable_actions(belief: Belief, models: Models) -> tuple[str, ...]:
    """The action names (sorted, as in the joint) that can run from the believed aspect: those
    the most likely model has an edge for out of its most likely aspect; every action when
    there is none (planner.active.root_runnable)."""
    actions = joint(belief, models).actions
    ok = root_runnable(belief, models)
    return tuple(a for a, runs in zip(actions, ok, strict=True) if runs)

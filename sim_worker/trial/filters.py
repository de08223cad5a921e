"""The Bayesian filter over aspects for a whole trial: in the service (the worker) or in process.

Each filter keeps ONE belief for the trial: every slide predicts it through the slide's action and
updates it with the observation's likelihoods, so a landing in an aspect the plan did not name is
seen, and the next slide starts from where the last one landed. It is never reset to a point.

Slides are predicted with planner.belief.SLIDE_SLIP: the transition model names only a slide's
planned target and a stay, and without the slip an observation could never move the belief to
a third aspect. A funnel is predicted without slip (it servos within its aspect) and its
observation confirms where it ended, so the next slide starts from a belief the funnel settled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import planner
from planner import Belief, ObjectModel
from planner.belief import SLIDE_SLIP
from planner.contract import BeliefOut, Hypothesis, Likelihood
from sim_worker.remote.client import ServiceClient


class AspectFilter(Protocol):
    """Predict through an executed step, update with the observation's likelihood under every
    aspect, and return the most likely aspect. `source` is where the plan had the step start:
    it places the belief only before its first step."""

    def after_slide(self, source: str, action: str, likelihoods: Mapping[str, float]) -> str: ...

    def after_funnel(self, aspect: str, action: str, likelihoods: Mapping[str, float]) -> str: ...


def _rows(model_id: int, likelihoods: Mapping[str, float]) -> list[Likelihood]:
    return [Likelihood(model_id=model_id, aspect=a, likelihood=p) for a, p in likelihoods.items()]


class ServiceFilter:
    """The trial's belief, kept by the service.

    With `trial` (the claimed trial body: its `id`, `belief_id` and `lease_token`), every step
    goes to the trial's own belief through POST /trials/{id}/belief/predict|update, under the
    lease (a lost lease raises LeaseLost). Without it, one belief is created at the first slide
    (at certainty on its source) and kept for the rest of the filter's life. `slip`: the
    predict's probability of an off-plan landing.
    """

    def __init__(
        self,
        client: ServiceClient,
        model_id: int,
        trial: Mapping[str, Any] | None = None,
        slip: float = SLIDE_SLIP,
    ) -> None:
        self.client = client
        self.model_id = model_id
        self.slip = slip
        self.trial_id: int | None = None
        self.lease_token: str | None = None
        self.belief_id: int | None = None
        if trial is not None and trial.get("belief_id") is not None and trial.get("lease_token"):
            self.trial_id = int(trial["id"])
            self.lease_token = str(trial["lease_token"])
            self.belief_id = int(trial["belief_id"])
        self.last: BeliefOut | None = None  # the belief after the last step

    def _ensure_belief(self, source: str) -> int:
        if self.belief_id is None:
            prior = [Hypothesis(model_id=self.model_id, aspect=source, p=1.0)]
            self.belief_id = self.client.create_belief([self.model_id], prior).id
        return self.belief_id

    def predict(self, action: str, source: str, slip: float | None = None) -> BeliefOut:
        """Predict the belief through `action` (`source` places a belief not yet created) with
        `slip` (default: the filter's)."""
        slip = self.slip if slip is None else slip
        if self.trial_id is not None and self.lease_token is not None:
            body = self.client.predict_trial_belief(
                self.trial_id, self.lease_token, action, slip=slip
            )
        else:
            body = self.client.predict(self._ensure_belief(source), action, slip=slip)
        self.last = body
        return body

    def update(self, rows: Sequence[Likelihood]) -> BeliefOut:
        """Update with a likelihood per hypothesis (any candidate model's aspects)."""
        if self.trial_id is not None and self.lease_token is not None:
            body = self.client.update_trial_belief(self.trial_id, self.lease_token, rows)
        else:
            assert self.belief_id is not None, "predict creates the belief before any update"
            body = self.client.update_likelihoods(self.belief_id, rows)
        self.last = body
        return body

    def after_slide(self, source: str, action: str, likelihoods: Mapping[str, float]) -> str:
        self.predict(action, source)
        return self._most_likely(self.update(_rows(self.model_id, likelihoods)))

    def after_funnel(self, aspect: str, action: str, likelihoods: Mapping[str, float]) -> str:
        self.predict(action, aspect, slip=0.0)
        return self._most_likely(self.update(_rows(self.model_id, likelihoods)))

    def _most_likely(self, belief: BeliefOut) -> str:
        """The most likely aspect of this filter's model (a trial's belief may hold others)."""
        own = [h for h in belief.distribution if h.model_id == self.model_id]
        if not own:
            return belief.most_likely.aspect
        return max(own, key=lambda h: h.p).aspect


class LocalFilter:
    """The same filter in process, with the planner library (for `atg-worker trial`): one
    belief, placed at certainty on the first slide's source."""

    def __init__(self, model: ObjectModel, slip: float = SLIDE_SLIP) -> None:
        self.model = model
        self.slip = slip
        self.belief: Belief | None = None

    def after_slide(self, source: str, action: str, likelihoods: Mapping[str, float]) -> str:
        return self._step(source, action, likelihoods, self.slip)

    def after_funnel(self, aspect: str, action: str, likelihoods: Mapping[str, float]) -> str:
        return self._step(aspect, action, likelihoods, 0.0)

    def _step(self, source: str, action: str, likelihoods: Mapping[str, float], slip: float) -> str:
        if self.belief is None:
            self.belief = planner.point_belief(self.model, source)
        belief = planner.predict(self.belief, [self.model], action, slip=slip)
        weights = {(self.model.name, a): p for a, p in likelihoods.items()}
        self.belief = planner.update_likelihood(belief, weights)
        return planner.most_likely(self.belief)[1]

"""The identification experiment's summary: pure functions over its cases (no I/O).

Per policy, over every case (a dead trial counts as not identified):
- accuracy = cases whose identified object is the scene object / cases;
- actions to identify: the identification actions each finished trial executed (mean, median,
  and the distribution {actions: trials});
- wall time per decision: the median of every action's `decision_ms` (the policy's own time);
- the confusion matrix: scene object (row) x identified object (column), in trials;
- the belief over time: per case, the probability of the true object after the initial
  observation and after each action.
The issue's targets (entropy vs random and POUCT) are each marked met, missed, or None when a
policy they compare with did not run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from planner.contract.summaries import (
    Confusion,
    IdentificationCase,
    IdentificationSummary,
    ManipulationPolicySummary,
    PolicySummary,
    Target,
)
from planner.enums import IdentifyStop, Policy

ACCURACY_MIN = 0.95
RANDOM_ACTIONS_RATIO_MAX = 0.7
POUCT_SPEEDUP_MIN = 10.0
MANIPULATION_SUCCESS_MIN = 0.9
MANIPULATION_ERROR_MAX_CM = 0.5
NOT_IDENTIFIED = "(none)"


class IdentifyFacts(NamedTuple):
    """One finished case of an identification experiment."""

    policy: str
    scene_object: str
    seed_index: int
    trial_id: int
    dead: bool
    identified_object: str | None
    correct: bool
    actions: int
    stop_reason: str | None
    decision_ms: tuple[float, ...]
    # P(true object) after the initial observation (index 0) and after each action.
    true_object_p: tuple[float, ...]
    outcome: str | None
    final_error_xy_cm: float | None
    manipulated: bool
    goal_converged: bool


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if values else None


def _ratio(num: float | None, den: float | None) -> float | None:
    if num is None or den is None or den == 0.0:
        return None
    return num / den


def policy_summary(
    cases: Sequence[IdentifyFacts], objects: Sequence[str], manipulate: bool
) -> PolicySummary:
    """One policy's figures (`objects`: the confusion matrix's columns)."""
    finished = [c for c in cases if not c.dead]
    actions = [c.actions for c in finished]
    decisions = [ms for c in finished for ms in c.decision_ms]
    distribution: dict[str, int] = {}
    for n in sorted(actions):
        distribution[str(n)] = distribution.get(str(n), 0) + 1
    correct = sum(1 for c in cases if c.correct)
    out = PolicySummary(
        cases=len(cases),
        finished=len(finished),
        dead=len(cases) - len(finished),
        correct=correct,
        accuracy=correct / len(cases) if cases else None,
        mean_actions=_mean(actions),
        median_actions=_median(actions),
        max_actions_seen=max(actions) if actions else None,
        actions_distribution=distribution,
        stopped_by_entropy=sum(1 for c in finished if c.stop_reason == IdentifyStop.ENTROPY),
        decisions=len(decisions),
        median_decision_ms=_median(decisions),
        mean_decision_ms=_mean(decisions),
        confusion=confusion(cases, objects),
    )
    if not manipulate:
        return out
    good = [
        c
        for c in cases
        if c.correct
        and c.goal_converged
        and c.final_error_xy_cm is not None
        and c.final_error_xy_cm <= MANIPULATION_ERROR_MAX_CM
    ]
    errors = [c.final_error_xy_cm for c in finished if c.final_error_xy_cm is not None]
    return ManipulationPolicySummary(
        **dict(out),
        manipulation_success=len(good),
        manipulation_success_rate=len(good) / len(cases) if cases else None,
        median_final_error_xy_cm=_median(errors),
    )


def confusion(cases: Sequence[IdentifyFacts], objects: Sequence[str]) -> Confusion:
    """{"rows": scene objects, "columns": objects (+ "(none)" when a case identified nothing),
    "counts": [[trials]]}."""
    rows = list(dict.fromkeys(c.scene_object for c in cases))
    columns = list(objects)
    if any(c.identified_object is None for c in cases):
        columns.append(NOT_IDENTIFIED)
    for c in cases:
        if c.identified_object is not None and c.identified_object not in columns:
            columns.append(c.identified_object)
    counts = [[0] * len(columns) for _ in rows]
    for c in cases:
        column = c.identified_object if c.identified_object is not None else NOT_IDENTIFIED
        counts[rows.index(c.scene_object)][columns.index(column)] += 1
    return Confusion(rows=rows, columns=columns, counts=counts)


def _target(text: str, value: float | None, met: bool | None, unit: str) -> Target:
    """unit: "fraction" (a rate) or "ratio" (one policy's figure over another's)."""
    return Target(target=text, value=value, met=met, unit=unit)


def targets(policies: Mapping[str, PolicySummary], manipulate: bool) -> list[Target]:
    """The issue's targets, each with its figure and met (None: a policy it needs did not run
    or nothing was measured)."""
    ent = policies.get(Policy.ENTROPY)
    rnd = policies.get(Policy.RANDOM)
    pou = policies.get(Policy.POUCT)
    out = []
    acc = None if ent is None else ent.accuracy
    out.append(
        _target(
            f"entropy accuracy >= {ACCURACY_MIN:.0%}",
            acc,
            None if acc is None else acc >= ACCURACY_MIN,
            "fraction",
        )
    )
    for other, name, bound in (
        (rnd, Policy.RANDOM, RANDOM_ACTIONS_RATIO_MAX),
        (pou, Policy.POUCT, 1.0),
    ):
        ratio = (
            None if ent is None or other is None else _ratio(ent.mean_actions, other.mean_actions)
        )
        at_least = (
            None
            if ent is None or other is None or ent.accuracy is None or other.accuracy is None
            else ent.accuracy >= other.accuracy
        )
        out.append(
            _target(
                f"entropy mean actions <= {bound:g}x {name}'s, at >= its accuracy",
                ratio,
                None if ratio is None or at_least is None else (ratio <= bound and at_least),
                "ratio",
            )
        )
    speedup = (
        None
        if ent is None or pou is None
        else _ratio(pou.median_decision_ms, ent.median_decision_ms)
    )
    out.append(
        _target(
            f"entropy decisions >= {POUCT_SPEEDUP_MIN:g}x faster than pouct's (median)",
            speedup,
            None if speedup is None else speedup >= POUCT_SPEEDUP_MIN,
            "ratio",
        )
    )
    if manipulate:
        rate = ent.manipulation_success_rate if isinstance(ent, ManipulationPolicySummary) else None
        out.append(
            _target(
                f"identify-then-manipulate (entropy): >= {MANIPULATION_SUCCESS_MIN:.0%} end "
                f"converged in the goal of the right object within {MANIPULATION_ERROR_MAX_CM} cm",
                rate,
                None if rate is None else rate >= MANIPULATION_SUCCESS_MIN,
                "fraction",
            )
        )
    return out


def ratios(policies: Mapping[str, PolicySummary]) -> dict[str, float | None]:
    """entropy / other of mean actions, and other / entropy of median decision time."""
    ent = policies.get(Policy.ENTROPY)
    out: dict[str, float | None] = {}
    for other in (Policy.RANDOM, Policy.POUCT):
        o = policies.get(other)
        if ent is None or o is None:
            continue
        out[f"actions_entropy_vs_{other}"] = _ratio(ent.mean_actions, o.mean_actions)
        out[f"decision_speedup_entropy_vs_{other}"] = _ratio(
            o.median_decision_ms, ent.median_decision_ms
        )
    return out


def identification_summary(
    cases: Sequence[IdentifyFacts],
    policies: Sequence[str],
    objects: Sequence[str],
    manipulate: bool,
) -> IdentificationSummary:
    """The stored summary: per policy, ratios, targets and every case's belief trajectory."""
    per_policy = {
        p: policy_summary([c for c in cases if c.policy == p], objects, manipulate)
        for p in policies
    }
    return IdentificationSummary(
        cases=len(cases),
        dead_cases=sum(1 for c in cases if c.dead),
        policies=per_policy,
        ratios=ratios(per_policy),
        targets=targets(per_policy, manipulate),
        objects=list(objects),
        cases_detail=[
            IdentificationCase(
                trial_id=c.trial_id,
                policy=c.policy,
                scene_object=c.scene_object,
                seed_index=c.seed_index,
                dead=c.dead,
                identified_object=c.identified_object,
                correct=c.correct,
                actions=c.actions,
                stop_reason=c.stop_reason,
                true_object_p=list(c.true_object_p),
            )
            for c in cases
        ],
    )

"""What each action costs in robot time, for the cost-aware entropy policy (decision 0045)."""

from __future__ import annotations

from planner.belief import Models, as_models


def action_costs_s(models: Models) -> dict[str, float]:
    """action name -> seconds: the largest cost any model gives it.

    A model's action says its own cost through `time_cost_s`: its own `cost_s`, or its kind's
    default (planner.model.DEFAULT_COST_S)."""
    out: dict[str, float] = {}
    for m in as_models(models):
        for a in m.actions:
            cost = float(a.time_cost_s)
            out[a.name] = max(out.get(a.name, cost), cost)
    return out

"""Which aspects serve a trial's goal: the goal aspect itself, and its variants where the object
has been moved so that the goal is out of reach (a toppled tin's pregrasp).

A variant is a funnel aspect (region of attraction > 0) named `<goal>-<suffix>`, e.g.
`pregrasp-toppled`; the name is the model's word that the aspect is that goal, for the object
as it lies, and the funnel is what makes it a place a manipulation can end converged in.
"""

from __future__ import annotations

from planner.model import ObjectModel

#: Joins a goal's name and a variant's suffix.
VARIANT_SEPARATOR = "-"


def names_goal(aspect: str, goal: str) -> bool:
    """Whether the aspect name is the goal's or one of its variants' (by name only)."""
    return aspect == goal or aspect.startswith(goal + VARIANT_SEPARATOR)


def goal_aspects(model: ObjectModel, goal: str) -> tuple[str, ...]:
    """The goal first, then its funnel variants in the model's order; () when the model has no
    aspect `goal` (a variant is of a goal the model has)."""
    if not any(a.name == goal for a in model.aspects):
        return ()
    variants = [
        a.name
        for a in model.aspects
        if a.name != goal and names_goal(a.name, goal) and a.roa_radius_m > 0.0
    ]
    return (goal, *variants)

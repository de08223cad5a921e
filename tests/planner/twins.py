"""Two models alike at rest: only "probe" shows their colour, "nudge" shows nothing (shared by the
action-choice tests)."""

from __future__ import annotations

from planner import Action, ActionEdge, ActionKind, Aspect, ObjectModel


def twins(action_order: tuple[str, str] = ("probe", "nudge")) -> list[ObjectModel]:
    """Models "A" (red when probed) and "B" (blue), their actions listed in action_order."""
    actions = tuple(Action(a, ActionKind.SLIDE) for a in action_order)
    models = []
    for name, colour in (("A", "red"), ("B", "blue")):
        aspects = (
            Aspect("rest", 0.001, 0.01, "grey"),
            Aspect("probed", 0.001, 0.01, colour),
            Aspect("nudged", 0.001, 0.01, "grey"),
        )
        edges = (
            ActionEdge("rest", "probed", "probe", 0.001),
            ActionEdge("rest", "nudged", "nudge", 0.001),
        )
        models.append(ObjectModel(name, aspects, actions, edges))
    return models

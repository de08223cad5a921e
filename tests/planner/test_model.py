"""Model construction refuses every kind of bad input, naming the field."""

from __future__ import annotations

import math

import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    DuplicateName,
    InvalidValue,
    ObjectModel,
    OutcomeStats,
    UnknownAction,
    UnknownAspect,
    screwdriver_model,
)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Aspect("a", math.nan, 0.01, "l"), "aspects[a].epsilon_radius_m"),
        (lambda: Aspect("a", 0.001, -0.01, "l"), "aspects[a].roa_radius_m"),
        (lambda: Aspect("a", 0.001, math.inf, "l"), "aspects[a].roa_radius_m"),
        (lambda: Aspect("", 0.001, 0.01, "l"), "aspect.name"),
        (lambda: Aspect("a", 0.001, 0.01, " "), "aspects[a].appearance"),
        (lambda: Action("u", "twist"), "actions[u].kind"),  # type: ignore[arg-type]
        (lambda: Action("u", ActionKind.SLIDE, parameters={"dx_m": math.nan}),
         "actions[u].parameters.dx_m"),
        (lambda: ActionEdge("a", "b", "u", -0.001), "edges[a->b:u].error_bound_m"),
        (lambda: ActionEdge("a", "b", "u", math.nan), "edges[a->b:u].error_bound_m"),
        (lambda: ActionEdge("a", "b", "u", math.inf), "edges[a->b:u].error_bound_m"),
        (lambda: ActionEdge("a", "b", "u", True), "edges[a->b:u].error_bound_m"),
        (lambda: ActionEdge(" ", "b", "u", 0.001), "edge.source"),
        (lambda: ActionEdge("a", "", "u", 0.001), "edge.target"),
        (lambda: ActionEdge("a", "b", 3, 0.001), "edge.action"),  # type: ignore[arg-type]
        (lambda: OutcomeStats(successes=-1), "stats.successes"),
        (lambda: OutcomeStats(failures=1.5), "stats.failures"),  # type: ignore[arg-type]
        (lambda: OutcomeStats(errors_m=(0.001, -0.002)), "stats.errors_m"),
    ],
)  # fmt: skip
def test_bad_values_name_their_field(build: object, field: str) -> None:
    with pytest.raises(InvalidValue) as e:
        build()  # type: ignore[operator]
    assert e.value.field == field
    assert field in str(e.value)


def test_an_edge_accepts_a_whole_number_bound_and_a_str_subclass_name() -> None:
    # Outside the constructor's fast path, the named checks still accept these.
    e = ActionEdge(ActionKind.SLIDE, "b", "u", 0)
    assert (e.source, e.error_bound_m) == ("slide", 0)


def test_duplicate_and_unknown_names_are_refused() -> None:
    sd = screwdriver_model()
    with pytest.raises(DuplicateName) as e:
        ObjectModel("m", (*sd.aspects, sd.aspects[0]), sd.actions, sd.edges)
    assert (e.value.field, e.value.name) == ("aspects", "tool-in-view")
    with pytest.raises(DuplicateName) as e2:
        ObjectModel("m", sd.aspects, sd.actions, (*sd.edges, sd.edges[0]))
    assert e2.value.field == "edges"
    with pytest.raises(UnknownAspect) as e3:
        ObjectModel("m", sd.aspects, sd.actions, (ActionEdge("tool-in-view", "x", "servo", 0.0),))
    assert e3.value.field == "edges[0].target" and "pregrasp" in str(e3.value)
    with pytest.raises(UnknownAction) as e4:
        ObjectModel("m", sd.aspects, sd.actions, (ActionEdge("pregrasp", "pregrasp", "z", 0.0),))
    assert e4.value.field == "edges[0].action"
    with pytest.raises(InvalidValue, match="at least one aspect"):
        ObjectModel("m", (), sd.actions, ())


def test_the_screwdriver_model_is_the_papers() -> None:
    sd = screwdriver_model()
    assert [(a.name, a.appearance, a.epsilon_radius_m, a.roa_radius_m) for a in sd.aspects] == [
        ("tool-in-view", "tool", 0.002, 0.0),
        ("hand-beside-tool", "hand-beside", 0.002, 0.015),
        ("pregrasp", "pregrasp", 0.002, 0.005),
    ]
    assert [(a.name, a.kind, a.controller) for a in sd.actions] == [
        ("slide-to-beside", ActionKind.SLIDE, "relative_to_cloud_centre"),
        ("slide-to-pregrasp", ActionKind.SLIDE, "relative_to_hand"),
        ("servo", ActionKind.FUNNEL, "visual_servo"),
    ]
    assert set(sd.actions[0].parameters) == {"dx_m", "dy_m", "dz_m"}
    assert [(e.key, e.error_bound_m) for e in sd.edges] == [
        ("tool-in-view->hand-beside-tool:slide-to-beside", 0.015),
        ("hand-beside-tool->pregrasp:slide-to-pregrasp", 0.003),
    ]

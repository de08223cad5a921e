"""Completeness and sufficiency."""

from __future__ import annotations

import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    ObjectModel,
    UnknownAspect,
    analyse,
    screwdriver_model,
)
from planner.analysis import start_aspects


def _ring(roa_m: float = 0.01, bound_m: float = 0.005) -> ObjectModel:
    aspects = tuple(Aspect(n, 0.001, roa_m, n) for n in "abc")
    edges = tuple(ActionEdge(s, t, "u", bound_m) for s, t in (("a", "b"), ("b", "c"), ("c", "a")))
    return ObjectModel("ring", aspects, (Action("u", ActionKind.SLIDE),), edges)


def test_the_screwdriver_is_sufficient_for_pregrasp_but_not_complete() -> None:
    a = analyse(screwdriver_model(), goals=["pregrasp"])
    assert a.sufficient and a.sufficient_reasons == ()
    assert not a.complete
    assert a.complete_reasons == (
        "aspect tool-in-view has no region of attraction (roa_radius_m 0)",
        "no path from hand-beside-tool to tool-in-view",
        "no path from pregrasp to tool-in-view",
        "no path from pregrasp to hand-beside-tool",
    )


def test_a_ring_with_funnels_everywhere_is_complete() -> None:
    a = analyse(_ring(), goals=["c"])
    assert a.complete and a.complete_reasons == ()
    assert a.sufficient
    assert start_aspects(_ring()) == ("a", "b", "c")


def test_a_slide_overshooting_a_funnel_makes_the_model_insufficient() -> None:
    a = analyse(_ring(roa_m=0.004, bound_m=0.005), goals=["b"])
    assert a.complete
    assert not a.sufficient
    # every aspect is a start in a ring; c reaches b through a: two broken slides
    assert a.sufficient_reasons == (
        "a -> b, step 0: u: ε_u 0.005 m exceeds the region of attraction of b (0.004 m)",
        "c -> b, step 0: u: ε_u 0.005 m exceeds the region of attraction of a (0.004 m)",
        "c -> b, step 2: u: ε_u 0.005 m exceeds the region of attraction of b (0.004 m)",
    )


def test_a_goal_a_start_cannot_reach_is_a_reason() -> None:
    sd = screwdriver_model()
    # A second entry point with no way on: the robot could start there and never reach pregrasp.
    stuck = ObjectModel(
        sd.name, (*sd.aspects, Aspect("tool-fallen", 0.002, 0.01, "fallen")), sd.actions, sd.edges
    )
    assert start_aspects(stuck) == ("tool-in-view", "tool-fallen")
    a = analyse(stuck, goals=["pregrasp"])
    assert not a.sufficient
    assert a.sufficient_reasons == ("goal pregrasp cannot be reached from tool-fallen",)
    # the start itself needs no plan
    assert analyse(sd, goals=["tool-in-view"]).sufficient


def test_analyse_rejects_unknown_goals() -> None:
    with pytest.raises(UnknownAspect) as e:
        analyse(screwdriver_model(), goals=["handle"])
    assert e.value.field == "goals"

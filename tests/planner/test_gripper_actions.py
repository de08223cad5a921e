"""The gripper's action kinds (grasp, lift, inspect, place), a model's robot and action costs:
how they are validated, planned, certified, learned and predicted (decision 0043)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner import (
    DEFAULT_COST_S,
    TORSO,
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    InvalidValue,
    NotExecutable,
    ObjectModel,
    OutcomeStats,
    Robot,
    Structure,
    analyse,
    model_from_body,
    model_to_body,
    outcome_distribution,
    plan,
    point_belief,
    predict,
    screwdriver_model,
)
from planner.learning import record_landing
from planner.plan import MIN_CERTIFIED_P

GRIPPER = Robot("fetch", tuple(ActionKind))
FSF = Structure.FUNNEL_SLIDE_FUNNEL
SS = Structure.SLIDE_SLIDE


def grasping_model(successes: int = 0, pregrasp_bound_m: float = 0.003) -> ObjectModel:
    """The paper's screwdriver past pregrasp on a robot with a gripper: grasp, lift, place."""
    base = screwdriver_model()
    aspects = (*base.aspects, *(Aspect(n, 0.002, 0.0, n) for n in ("grasped", "lifted", "placed")))
    actions = (
        *base.actions,
        Action("grasp-handle", ActionKind.GRASP),
        Action("lift-tool", ActionKind.LIFT, parameters={"height_m": 0.1}),
        Action("place-tool", ActionKind.PLACE, cost_s=6.0),
    )
    stats = OutcomeStats(successes, 0)
    edges = (
        base.edges[0],
        dataclasses.replace(base.edges[1], error_bound_m=pregrasp_bound_m),
        ActionEdge("pregrasp", "grasped", "grasp-handle", 0.002, stats),
        ActionEdge("grasped", "lifted", "lift-tool", 0.002, stats),
        ActionEdge("lifted", "placed", "place-tool", 0.002, stats),
    )
    return ObjectModel("screwdriver-grasp", aspects, actions, edges, GRIPPER)


# --- the robot and the model -------------------------------------------------------------------


def test_a_model_that_names_no_robot_was_built_for_the_torso() -> None:
    assert screwdriver_model().robot == TORSO
    assert TORSO.actions == (ActionKind.SLIDE, ActionKind.FUNNEL) and not TORSO.has_gripper


def test_a_gripper_action_on_the_torso_is_refused_naming_the_action() -> None:
    m = grasping_model()
    with pytest.raises(NotExecutable) as err:
        dataclasses.replace(m, robot=TORSO)
    assert str(err.value) == (
        "actions[grasp-handle].kind: grasp needs a gripper; robot torso can do slide, funnel"
    )
    assert err.value.field == "actions[grasp-handle].kind"


def test_a_robot_without_a_kind_refuses_that_kind_by_name() -> None:
    pusher = Robot("pusher", (ActionKind.SLIDE,))
    with pytest.raises(NotExecutable, match=r"actions\[servo\].kind: funnel is not among its "):
        dataclasses.replace(screwdriver_model(), robot=pusher)


@pytest.mark.parametrize(
    ("actions", "field"),
    [((), "robot.actions"), (("slide", "teleport"), "robot.actions[1]"), (("slide", "slide"), "")],
)
def test_a_robot_needs_known_distinct_kinds(actions: tuple[str, ...], field: str) -> None:
    with pytest.raises(Exception, match=r"robot\.actions") as err:
        Robot("r", actions)  # type: ignore[arg-type]
    assert field in str(err.value)


def test_a_robots_kinds_are_kept_in_the_enums_order() -> None:
    assert Robot("r", ("place", "slide")).actions == (ActionKind.SLIDE, ActionKind.PLACE)  # type: ignore[arg-type]


def test_the_body_round_trip_keeps_the_robot_and_the_costs() -> None:
    m = grasping_model(successes=2)
    body = model_to_body(m)
    assert body["robot"] == {"name": "fetch", "actions": [k.value for k in ActionKind]}
    assert "cost_s" not in body["actions"][0] and body["actions"][-1]["cost_s"] == 6.0
    back = model_from_body(body)
    assert back.robot == GRIPPER and back.actions == m.actions
    del body["robot"]
    with pytest.raises(NotExecutable):  # a body without one is the torso's, which cannot grasp
        model_from_body(body)


def test_every_action_has_a_time_cost_its_own_or_its_kinds() -> None:
    m = grasping_model()
    costs = {a.name: a.time_cost_s for a in m.actions}
    assert costs["grasp-handle"] == DEFAULT_COST_S[ActionKind.GRASP]
    assert costs["slide-to-beside"] == DEFAULT_COST_S[ActionKind.SLIDE]
    assert costs["place-tool"] == 6.0
    assert set(DEFAULT_COST_S) == set(ActionKind)
    with pytest.raises(InvalidValue, match=r"actions\[x\]\.cost_s"):
        Action("x", ActionKind.LIFT, cost_s=-1.0)


# --- plans and their certificates --------------------------------------------------------------


def test_a_plan_past_pregrasp_runs_the_gripper_steps_without_funnels_after_them() -> None:
    p = plan(grasping_model(successes=5), "placed", FSF, start="tool-in-view")
    assert [(s.kind, s.action) for s in p.steps] == [
        ("slide", "slide-to-beside"),
        ("funnel", "servo"),
        ("slide", "slide-to-pregrasp"),
        ("funnel", "servo"),
        ("grasp", "grasp-handle"),
        ("lift", "lift-tool"),
        ("place", "place-tool"),
    ]
    assert p.guaranteed and all(s.certified for s in p.steps) and p.broken == ()


def test_a_fresh_gripper_edge_is_not_certified_until_its_statistics_say_so() -> None:
    # A demonstrated edge counts as one success: its Dirichlet mean is (1 + 0.5) / 2 = 0.75.
    fresh = plan(grasping_model(successes=0), "grasped", FSF, start="tool-in-view")
    grasp = fresh.steps[-1]
    assert grasp.kind == "grasp" and not grasp.certified and not fresh.guaranteed
    (why,) = fresh.broken
    assert why.index == grasp.index
    assert why.reason == (
        "grasp-handle: grasp has learned success probability 0.75, below 0.9 "
        "(0 successes, 0 failures)"
    )
    # Three clean successes bring the mean to (4 + 0.5) / 5 = 0.9, the threshold.
    learned = plan(grasping_model(successes=3), "grasped", FSF, start="tool-in-view")
    assert learned.guaranteed and learned.steps[-1].certified
    assert pytest.approx(4.5 / 5.0) == MIN_CERTIFIED_P


def test_a_grasp_after_an_uncertified_funnel_is_not_certified() -> None:
    # slide-to-pregrasp's ε_u 1 cm exceeds pregrasp's 0.5 cm RoA: the funnel into pregrasp may
    # not converge, so the grasp's precondition fails even with good statistics.
    p = plan(
        grasping_model(successes=5, pregrasp_bound_m=0.01), "lifted", FSF, start="tool-in-view"
    )
    kinds = [s.kind for s in p.steps]
    grasp = p.steps[kinds.index("grasp")]
    lift = p.steps[kinds.index("lift")]
    assert not grasp.certified and not lift.certified
    reasons = [b.reason for b in p.broken]
    assert "grasp-handle: the hand is not certified to be at pregrasp" in reasons
    assert "lift-tool: the hand is not certified to be at grasped" in reasons


def test_slide_slide_grasps_only_when_the_summed_errors_leave_the_hand_in_pregrasp() -> None:
    # 1.5 cm + 0.3 cm open loop is far outside pregrasp's 2 mm ε-region.
    p = plan(grasping_model(successes=5), "grasped", SS, start="tool-in-view")
    assert [s.kind for s in p.steps] == ["slide", "slide", "grasp"]
    assert not p.steps[-1].certified
    assert [b.index for b in p.broken] == sorted(b.index for b in p.broken)
    assert any(b.reason.startswith("grasp-handle: the hand is not") for b in p.broken)
    # Starting at pregrasp (inside its ε-region by assumption), the grasp is certified.
    at = plan(grasping_model(successes=5), "grasped", SS, start="pregrasp")
    assert at.guaranteed and [s.kind for s in at.steps] == ["grasp"]


def test_a_plan_that_needs_a_funnel_the_robot_lacks_is_refused_naming_it() -> None:
    base = screwdriver_model()
    slides_only = ObjectModel(
        "no-funnel",
        base.aspects,
        base.actions[:2],
        base.edges,
        Robot("pusher", (ActionKind.SLIDE,)),
    )
    with pytest.raises(NotExecutable) as err:
        plan(slides_only, "pregrasp", FSF, start="tool-in-view")
    assert err.value.field == "structure"
    assert str(err.value) == (
        "structure: funnel-slide-funnel needs funnel servo (step 1): funnel is not among its "
        "actions; robot pusher can do slide"
    )
    assert plan(slides_only, "pregrasp", SS, start="tool-in-view").steps[0].kind == "slide"


def test_the_torso_models_plans_are_what_they_were() -> None:
    """The screwdriver's certificates by hand (the same floats as before the gripper kinds)."""
    p = plan(screwdriver_model(), "pregrasp", FSF, start="tool-in-view")
    assert [s.kind for s in p.steps] == ["slide", "funnel", "slide", "funnel"]
    assert p.success_probability == 0.75 * 0.75 and p.guaranteed
    ss = plan(screwdriver_model(), "pregrasp", SS, start="tool-in-view")
    assert [b.index for b in ss.broken] == [0] and ss.broken[0].reason.startswith("slide-slide:")


# --- analysis, transitions, learning, belief ---------------------------------------------------


def test_the_analysis_names_the_gripper_edge_that_is_not_yet_certified() -> None:
    fresh = analyse(grasping_model(successes=0), goals=("placed",))
    assert not fresh.sufficient
    assert any("grasp-handle: grasp has learned success" in r for r in fresh.sufficient_reasons)
    assert analyse(grasping_model(successes=3), goals=("placed",)).sufficient


def test_a_grasp_learns_from_its_outcomes_as_a_slide_does() -> None:
    m = grasping_model(successes=0)
    key = "pregrasp->grasped:grasp-handle"
    assert outcome_distribution(m, "pregrasp", "grasp-handle") == pytest.approx(
        {"grasped": 0.75, "pregrasp": 0.25}
    )
    for _ in range(3):
        m = record_landing(m, key, "grasped")
    assert plan(m, "grasped", FSF, start="pregrasp").guaranteed
    m = record_landing(m, key, "pregrasp")  # a grasp that closed on nothing: it stayed
    edge = next(e for e in m.edges if e.key == key)
    assert (edge.stats.successes, edge.stats.failures) == (3, 1)
    assert not plan(m, "grasped", FSF, start="pregrasp").guaranteed


def test_the_belief_predicts_through_a_grasp_like_any_action() -> None:
    m = grasping_model(successes=2)
    b = predict(point_belief(m, "pregrasp"), [m], "grasp-handle")
    got = dict(zip(b.hypotheses, b.probabilities, strict=True))
    p_grasped = (1 + 2 + 0.5) / (1 + 2 + 0.5 + 0.5)
    assert got[(m.name, "grasped")] == pytest.approx(p_grasped)
    assert got[(m.name, "pregrasp")] == pytest.approx(1 - p_grasped)
    assert float(np.sum(b.probabilities)) == pytest.approx(1.0)

"""The Fetch's model of an object, demonstrated by its grasp sequence (decision 0046): the six
aspects observed by the head camera, the slide and gripper edges with the demonstration's
outcome as their statistics, the robot from its spec; the inspect edge carries the signature
the robot's noisy sensor read (decision 0050)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner import ActionKind, Structure, plan
from planner import Robot as ModelRobot
from planner.enums import Controller
from planner.errors import NotExecutable
from planner.inspection import signature_from_parameters
from planner.objects import load_object
from sim_worker.robots import load_robot
from sim_worker.trial.fetch_demonstration import (
    FETCH_VIEWS,
    PREGRASP_ROA_M,
    SERVO,
    SLIDE_ERROR_BOUND_M,
    build_fetch_demonstration,
    fetch_model,
    view_appearances,
)

pytestmark = pytest.mark.sim


def test_the_screwdriver_s_fetch_model_is_its_grasp_sequence() -> None:
    demo = build_fetch_demonstration(load_object("screwdriver"), load_robot("fetch"))
    model = demo.model
    assert [a.name for a in demo.aspects] == [
        "tool-in-view", "pregrasp", "grasped", "lifted", "inspected", "placed",
        "tool-from-left", "tool-from-right", "tool-from-above",
    ]  # fmt: skip
    assert demo.view_names == ("tool-from-left", "tool-from-right", "tool-from-above")
    # built without a funnel profile: no funnel action, no region of attraction (today's model)
    assert model.robot.name == "fetch" and model.robot.can(ActionKind.FUNNEL)
    assert all(a.roa_radius_m == 0.0 for a in model.aspects) and not demo.calibrations
    assert [(a.name, a.kind) for a in model.actions] == [
        ("slide-to-pregrasp", "slide"), ("grasp", "grasp"), ("lift", "lift"), ("place", "place"),
        ("inspect", "inspect"), ("look-left", "slide"), ("look-right", "slide"),
        ("look-down", "slide"), ("look-ahead", "slide"),
    ]  # fmt: skip
    assert [(e.source, e.target) for e in model.edges][4:6] == [
        ("lifted", "inspected"), ("inspected", "placed"),
    ]  # fmt: skip
    # the views (decision 0051): a look into each from tool-in-view and the other views, and
    # look-ahead back; no look from any arm aspect, so the grasp's path is unchanged
    looks = {(e.source, e.target, e.action) for e in model.edges if e.action.startswith("look")}
    views = ("tool-from-left", "tool-from-right", "tool-from-above")
    assert looks == {
        (s, v, a)
        for v, a in zip(views, ("look-left", "look-right", "look-down"), strict=True)
        for s in ("tool-in-view", *views)
        if s != v
    } | {(v, "tool-in-view", "look-ahead") for v in views}
    assert model.action("look-left").parameters == {"pan_rad": 0.3, "tilt_rad": 0.7}
    assert model.action("look-ahead").parameters == {"pan_rad": 0.0, "tilt_rad": 0.7}
    # the stand tools share the side views' labels; no view tells anything apart from above
    assert [model.aspect(v).appearance for v in views] == list(views)
    # the inspected aspect shows the object itself; the others their names, as every object's
    assert model.aspect("inspected").appearance == "screwdriver"
    assert model.aspect("lifted").appearance == "lifted"
    # the screwdriver's 9 mm shaft reads 5-7 mm at the first turn (decision 0048)
    seen = signature_from_parameters(model.action("inspect").parameters)
    assert len(seen.views) == 3 and 0.004 < seen.views[0].width_m < 0.008
    assert all(
        (e.stats.successes, e.stats.failures) == (1, 0)
        for e in model.edges
        if not e.action.startswith("look")
    )
    # each aspect seen by the head camera: keypoints on the object (and the hand, once in view)
    assert all(len(a.observation.keypoints.xy_px) >= 20 for a in demo.aspects)
    assert demo.aspects[0].cloud_centre_m is not None
    # the lift rose the hand by about 10 cm (the robot's forward kinematics)
    rise_m = demo.aspects[3].hand_m[2] - demo.aspects[2].hand_m[2]
    assert 0.09 < rise_m < 0.11
    slide = model.action("slide-to-pregrasp").parameters
    assert np.linalg.norm([slide["dx_m"], slide["dy_m"], slide["dz_m"]]) < 0.15


def test_a_failed_demonstrated_place_starts_the_place_edge_with_a_failure() -> None:
    model = fetch_model(
        "hex-driver", load_robot("fetch"), np.zeros(3), load_object("hex-driver"), placed=False
    )
    stats = {e.action: (e.stats.successes, e.stats.failures) for e in model.edges}
    assert stats == {"slide-to-pregrasp": (1, 0), "grasp": (1, 0), "lift": (1, 0), "place": (0, 1)}


def test_a_fetch_model_that_funnels_plans_slide_funnel_grasp_lift_place() -> None:
    model = fetch_model(
        "screwdriver", load_robot("fetch"), np.zeros(3), load_object("screwdriver"), funnel=True
    )
    servo = model.action(SERVO)
    assert (servo.kind, servo.controller) == (ActionKind.FUNNEL, Controller.VISUAL_SERVO)
    assert model.aspect("pregrasp").roa_radius_m == PREGRASP_ROA_M
    p = plan(model, "placed", Structure.FUNNEL_SLIDE_FUNNEL, start="tool-in-view")
    assert [(s.kind, s.action) for s in p.steps] == [
        ("slide", "slide-to-pregrasp"), ("funnel", SERVO), ("grasp", "grasp"), ("lift", "lift"),
        ("place", "place"),
    ]  # fmt: skip
    # the slide's 5 mm error bound lies inside the funnel's region: both are guaranteed
    assert SLIDE_ERROR_BOUND_M <= PREGRASP_ROA_M and p.steps[0].certified and p.steps[1].certified
    # slide-slide still runs the sequence without the funnel
    plain = plan(model, "placed", Structure.SLIDE_SLIDE, start="tool-in-view")
    assert [s.kind for s in plain.steps] == ["slide", "grasp", "lift", "place"]


def test_a_plan_with_a_funnel_for_a_robot_that_cannot_funnel_is_refused() -> None:
    model = fetch_model(
        "screwdriver", load_robot("fetch"), np.zeros(3), load_object("screwdriver"), funnel=True
    )
    cannot = ModelRobot("fetch", (ActionKind.SLIDE, ActionKind.GRASP, ActionKind.LIFT,
                                  ActionKind.PLACE))  # fmt: skip
    actions = tuple(a for a in model.actions if a.kind != ActionKind.FUNNEL)
    model = dataclasses.replace(model, robot=cannot, actions=actions)
    with pytest.raises(NotExecutable, match=r"needs funnel servo .*funnel is not among"):
        plan(model, "placed", Structure.FUNNEL_SLIDE_FUNNEL, start="tool-in-view")


def test_the_fetch_s_views_are_labelled_per_object_only_where_measured_apart() -> None:
    # decision 0051's ratios: no view tells apart what the default view does not already, so
    # every library object shares every view's label
    for name in ("awl", "hex-driver", "tin-red"):
        assert view_appearances(load_object(name)) == {}
    model = fetch_model(
        "tin-red", load_robot("fetch"), np.zeros(3), load_object("tin-red"),
        view_appearances={},
    )  # fmt: skip
    assert [model.aspect(v.name).appearance for v in FETCH_VIEWS] == [
        "tool-from-left", "tool-from-right", "tool-from-above",
    ]  # fmt: skip
    # a label of its own, where one is measured, is the view's appearance
    own = fetch_model(
        "x", load_robot("fetch"), np.zeros(3), load_object("tin-red"),
        view_appearances={"tool-from-right": "tin-from-right"},
    )  # fmt: skip
    assert own.aspect("tool-from-right").appearance == "tin-from-right"
    # the grasp trial's plan is unchanged by the views; from a view it looks back first
    assert [s.action for s in plan(model, "placed", "slide-slide", "tool-in-view").steps] == [
        "slide-to-pregrasp", "grasp", "lift", "place",
    ]  # fmt: skip
    from_view = plan(model, "placed", "slide-slide", "tool-from-above").steps
    assert [s.action for s in from_view][:2] == ["look-ahead", "slide-to-pregrasp"]

"""Replanning after forced mislandings in the real scene: the trial funnels first into the aspect
its belief puts the hand in, plans from there, reaches the goal or stops after MAX_REPLANS; a
hand-relative slide after a stay is measured from where the hand is; every slide's landing is
reported and the service books it where it happened."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import planner
from planner import ServoMode, Structure
from sim_worker.remote.client import ServiceClient
from sim_worker.sim.scene import Scene
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.demonstration import Demonstration, post_demonstration
from sim_worker.trial.execute import MAX_REPLANS, TrialExecutor, execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import FunnelRecord, SlideRecord, TrialRecord, result_body
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan
from tests.conftest import LiveServer, start_server, stop_server

pytestmark = pytest.mark.sim

FSF = Structure.FUNNEL_SLIDE_FUNNEL
# slide-to-beside puts the hand 7 cm to the tool's right (-Y); +7 cm of noise sends it onto the
# handle instead: the pregrasp aspect, which its edge does not name.
INTO_PREGRASP = (0.0, 0.07)
# slide-to-pregrasp moves the hand 7 cm (+Y) from hand-beside-tool; these shorten that move.
LANDS_2_CM_ON = (0.0, -0.05)
DOES_NOT_MOVE = (0.0, -0.07)
NAMES = itertools.count()


@pytest.fixture(scope="module")
def assets(demo: Demonstration) -> ModelAssets:
    return demo.assets()


def _spec(
    model: planner.ObjectModel,
    slide_offsets_m: dict[str, tuple[float, float]],
    replan: bool = True,
) -> TrialSpec:
    return TrialSpec(
        start="tool-in-view",
        goal="pregrasp",
        structure=FSF,
        steps=steps_from_plan(planner.plan(model, "pregrasp", FSF, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN,
        seed=0,
        slide_offsets_m=slide_offsets_m,
        replan=replan,
    )


def _run(
    scene: Scene,
    assets: ModelAssets,
    slide_offsets_m: dict[str, tuple[float, float]],
    replan: bool = True,
) -> tuple[TrialRecord, list[str]]:
    model = assets.model
    replanned_from: list[str] = []

    def plan_from(start: str) -> tuple[PlannedStep, ...]:
        replanned_from.append(start)
        return steps_from_plan(planner.plan(model, "pregrasp", FSF, start=start))

    spec = _spec(model, slide_offsets_m, replan)
    return execute_plan(scene, assets, spec, LocalFilter(model), plan_from), replanned_from


def _kinds(trial: TrialRecord) -> list[tuple[str, str, str]]:
    return [
        ("slide", s.action, s.most_likely_aspect)
        if isinstance(s, SlideRecord)
        else ("funnel", s.action, s.aspect)
        for s in trial.steps
    ]


def _validate(body: dict[str, Any]) -> None:
    from planner.contract import TrialResultIn

    TrialResultIn.model_validate(body)  # raises when the service would refuse it


def test_a_slide_that_lands_in_an_aspect_off_its_edge_funnels_there_and_reaches_the_goal(
    sim_scene: Scene, assets: ModelAssets
) -> None:
    trial, replanned_from = _run(sim_scene, assets, {"slide-to-beside": INTO_PREGRASP})

    # The belief sees the third aspect (through the slip), the trial funnels into it, and the
    # plan from there is empty: the goal is reached with one replan.
    assert _kinds(trial) == [
        ("slide", "slide-to-beside", "pregrasp"),
        ("funnel", "servo", "pregrasp"),
    ]
    assert replanned_from == ["pregrasp"] and trial.replans == 1
    slide, funnel = trial.steps
    assert isinstance(slide, SlideRecord) and isinstance(funnel, FunnelRecord)
    assert slide.replanned and slide.planned_aspect == "hand-beside-tool"
    assert funnel.converged and trial.succeeded
    goal_roa_cm = 100.0 * assets.model.aspect("pregrasp").roa_radius_m
    assert trial.final_error_xy_cm is not None and trial.final_error_xy_cm < goal_roa_cm
    body = result_body(trial).model_dump(mode="json")
    _validate(body)
    (outcome,) = body["edge_outcomes"]
    assert outcome["action"] == "slide-to-beside" and outcome["target"] == "hand-beside-tool"
    assert outcome["landed_in"] == "pregrasp" and outcome["landed_in_roa"] is True
    assert body["replans"] == {"count": 1, "max": MAX_REPLANS}


def test_a_short_slide_funnels_back_and_its_retry_is_measured_from_where_the_hand_is(
    sim_scene: Scene, assets: ModelAssets
) -> None:
    # The hand stops 2 cm on, still in hand-beside-tool's view: a stay. The same injected offset
    # shortens every retry, so it keeps staying until the bound.
    trial, replanned_from = _run(sim_scene, assets, {"slide-to-pregrasp": LANDS_2_CM_ON})

    assert replanned_from == ["hand-beside-tool"] * MAX_REPLANS
    beside = ("funnel", "servo", "hand-beside-tool")
    stay = ("slide", "slide-to-pregrasp", "hand-beside-tool")
    assert _kinds(trial) == [
        ("slide", "slide-to-beside", "hand-beside-tool"),
        beside,
        *[stay, beside] * MAX_REPLANS,
        stay,
    ]
    slides = [s for s in trial.steps if isinstance(s, SlideRecord)][1:]
    funnels = [s for s in trial.steps if isinstance(s, FunnelRecord)][1:]
    # Each funnel back starts where the short slide left the hand, 2 cm on (ground truth) ...
    for funnel in funnels:
        assert funnel.converged
        assert funnel.start_error_xy_cm == pytest.approx(2.0, abs=0.1)
    # ... so every retry starts at hand-beside-tool and stops 5 cm short again: the offset is
    # added to where the hand is, not a second time on top of the 2 cm it had already moved
    # (which would leave it 3 cm, then 1 cm, short).
    for slide in slides:
        assert slide.error_xy_cm == pytest.approx(5.0, abs=0.1)
    assert not trial.succeeded
    assert trial.failures == (f"gave up after {MAX_REPLANS} replans (at hand-beside-tool)",)
    body = result_body(trial).model_dump(mode="json")
    _validate(body)
    assert body["replans"] == {"count": MAX_REPLANS, "max": MAX_REPLANS}
    # Every slide's landing is reported, the last one too (no funnel measured it).
    landed = [(o["action"], o["landed_in"], o["landed_in_roa"]) for o in body["edge_outcomes"]]
    assert landed == [("slide-to-beside", "hand-beside-tool", True)] + [
        ("slide-to-pregrasp", "hand-beside-tool", True)
    ] * MAX_REPLANS + [("slide-to-pregrasp", "hand-beside-tool", False)]
    assert body["edge_outcomes"][-1]["error_m"] is None
    for o in body["edge_outcomes"][1:-1]:
        assert o["error_m"] == pytest.approx(0.02, abs=1e-3)  # the funnel's correction, FK


def test_without_replanning_the_plans_funnel_runs_from_where_the_slide_left_the_hand(
    sim_scene: Scene, assets: ModelAssets
) -> None:
    # The short slide again: the filter believes the hand stayed in hand-beside-tool, but the
    # trial runs its plan's funnel into pregrasp from 5 cm short (a post-slide grid's cell).
    trial, replanned_from = _run(
        sim_scene, assets, {"slide-to-pregrasp": LANDS_2_CM_ON}, replan=False
    )

    assert replanned_from == [] and trial.replans == 0
    assert _kinds(trial) == [
        ("slide", "slide-to-beside", "hand-beside-tool"),
        ("funnel", "servo", "hand-beside-tool"),
        ("slide", "slide-to-pregrasp", "hand-beside-tool"),
        ("funnel", "servo", "pregrasp"),
    ]
    slide, funnel = trial.steps[2:]
    assert isinstance(slide, SlideRecord) and isinstance(funnel, FunnelRecord)
    assert not slide.replanned and slide.planned_aspect == "pregrasp"
    assert funnel.start_error_xy_cm == pytest.approx(5.0, abs=0.2)
    body = result_body(trial).model_dump(mode="json")
    _validate(body)
    # The slide is booked where the filter put it; the funnel into another aspect measures none.
    outcome = body["edge_outcomes"][-1]
    assert (outcome["action"], outcome["landed_in"]) == ("slide-to-pregrasp", "hand-beside-tool")
    assert outcome["error_m"] is None


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    tmp = tmp_path_factory.mktemp("replan")
    live = start_server(f"sqlite:///{tmp / 'atg.db'}", tmp / "server.log")
    yield live
    stop_server(live)


def _edge_counts(client: ServiceClient, model_id: int) -> dict[str, tuple[int, int]]:
    edges = client.get_model(model_id).edges
    return {f"{e.source}->{e.target}:{e.action}": (e.successes, e.failures) for e in edges}


def _run_in_service(
    client: ServiceClient, scene: Scene, demo: Demonstration, tmp: Path, noise: dict[str, Any]
) -> tuple[int, dict[str, Any]]:
    # A model of its own per trial (names are unique), of the same demonstration and object.
    named = dataclasses.replace(demo.model, name=f"screwdriver-{next(NAMES)}")
    model_id = post_demonstration(client, dataclasses.replace(demo, model=named))
    client.create_trial(
        {
            "model_id": model_id,
            "start": "tool-in-view",
            "goal": "pregrasp",
            "structure": "funnel-slide-funnel",
            "noise": {"slide_offsets_m": noise},
            "max_iterations": 150,
        }
    )
    claimed = client.claim("replan-test", lease_s=120)
    assert claimed is not None
    trial = claimed.trial.model_dump(mode="json")
    body = TrialExecutor(client, output_dir=tmp, scene=scene).run(trial)
    client.post_result(claimed.trial.id, claimed.lease_token, body)
    return model_id, client.get_trial(claimed.trial.id).model_dump(mode="json")


def test_the_service_books_each_landing_where_it_happened(
    server: LiveServer, sim_scene: Scene, demo: Demonstration, tmp_path: Path
) -> None:
    with ServiceClient(server.url) as client:
        model_id, trial = _run_in_service(
            client, sim_scene, demo, tmp_path, {"slide-to-beside": list(INTO_PREGRASP)}
        )
        assert trial["status"] == "done" and trial["result"]["outcome"] == "succeeded"
        # The trial's one belief saw the slide and the funnel (each a predict and an update) and
        # nothing reset it.
        steps = [(s["kind"], s["action"]) for s in trial["belief_history"]]
        assert steps == [
            ("create", None),
            ("predict", "slide-to-beside"),
            ("update", None),
            ("predict", "servo"),
            ("update", None),
        ]
        funnel = trial["result"]["steps"][-1]
        assert funnel["kind"] == "funnel" and funnel["most_likely_aspect"] == "pregrasp"
        counts = _edge_counts(client, model_id)
        # The off-plan landing created its edge; the planned edge counts nothing.
        assert counts["tool-in-view->pregrasp:slide-to-beside"] == (0, 0)
        assert counts["tool-in-view->hand-beside-tool:slide-to-beside"] == (0, 0)
        # The next plan sees the new edge.
        outcome = planner.outcome_distribution(
            planner.model_from_body(client.get_model(model_id)), "tool-in-view", "slide-to-beside"
        )
        assert outcome["pregrasp"] > 0.0

        model_id, trial = _run_in_service(
            client, sim_scene, demo, tmp_path, {"slide-to-pregrasp": list(DOES_NOT_MOVE)}
        )
        assert trial["result"]["outcome"] == "failed"
        assert trial["result"]["replans"] == {"count": MAX_REPLANS, "max": MAX_REPLANS}
        counts = _edge_counts(client, model_id)
        # Every slide-to-pregrasp stayed: MAX_REPLANS + 1 failures of its edge (the funnels
        # back into hand-beside-tool converged, and are not the slide's); slide-to-beside landed.
        assert counts["hand-beside-tool->pregrasp:slide-to-pregrasp"] == (0, MAX_REPLANS + 1)
        assert counts["tool-in-view->hand-beside-tool:slide-to-beside"] == (1, 0)

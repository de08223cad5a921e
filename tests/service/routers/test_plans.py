"""POST /models/{id}/plan and GET /models/{id}/analysis."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from tests.service.factories import chain_model, screwdriver


@pytest.fixture
def mid(client: TestClient) -> int:
    return int(client.post("/models", json=screwdriver()).json()["id"])


def test_the_screwdriver_plan_alternates_slides_and_funnels(client: TestClient, mid: int) -> None:
    body = {"goal": "pregrasp", "structure": "funnel-slide-funnel", "start": "tool-in-view"}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 200
    p = r.json()
    assert [(s["kind"], s["action"]) for s in p["steps"]] == [
        ("slide", "slide-to-beside"),
        ("funnel", "servo"),
        ("slide", "slide-to-pregrasp"),
        ("funnel", "servo"),
    ]
    assert p["guaranteed"] is True and p["broken"] == []
    # Two slides with no outcomes yet, each P(target | source, a) = 0.75 (planner.transition).
    assert p["success_probability"] == pytest.approx(0.75**2)


def test_slide_slide_plans_have_no_funnels(client: TestClient, mid: int) -> None:
    body = {"goal": "pregrasp", "structure": "slide-slide", "start": "tool-in-view"}
    p = client.post(f"/models/{mid}/plan", json=body).json()
    assert {s["kind"] for s in p["steps"]} == {"slide"}


def test_a_plan_from_a_belief_picks_a_start(client: TestClient, mid: int) -> None:
    body = {"goal": "pregrasp", "structure": "funnel-slide-funnel", "belief": {"tool-in-view": 1.0}}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 200 and r.json()["start"] == "tool-in-view"


def test_an_unreachable_goal_is_422(client: TestClient, mid: int) -> None:
    body = {"goal": "tool-in-view", "structure": "slide-slide", "start": "pregrasp"}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 422
    assert r.json()["field"] == "goal"
    assert "cannot be reached from 'pregrasp'" in r.json()["detail"]


def test_an_unknown_goal_is_422_with_the_choices(client: TestClient, mid: int) -> None:
    body = {"goal": "moon", "structure": "slide-slide", "start": "pregrasp"}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 422
    assert r.json()["field"] == "goal"
    assert r.json()["choices"] == ["hand-beside-tool", "pregrasp", "tool-in-view"]


def test_an_unknown_structure_is_422(client: TestClient, mid: int) -> None:
    body = {"goal": "pregrasp", "structure": "teleport", "start": "tool-in-view"}
    assert client.post(f"/models/{mid}/plan", json=body).status_code == 422


def test_a_belief_probability_above_one_is_422(client: TestClient, mid: int) -> None:
    body = {"goal": "pregrasp", "structure": "slide-slide", "belief": {"tool-in-view": 1.5}}
    assert client.post(f"/models/{mid}/plan", json=body).status_code == 422


def test_a_changed_model_is_planned_afresh(client: TestClient) -> None:
    """The compiled-model cache is keyed by revision: an added edge must show up."""
    mid = int(client.post("/models", json=chain_model("chain", 3)).json()["id"])
    body = {"goal": "a0", "structure": "slide-slide", "start": "a2"}
    assert client.post(f"/models/{mid}/plan", json=body).status_code == 422
    edge = {"source": "a2", "target": "a0", "action": "slide", "error_bound_m": 0.001}
    assert client.post(f"/models/{mid}/edges", json=edge).status_code == 201
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 200 and len(r.json()["steps"]) == 1


def test_analysis_reports_completeness_and_sufficiency(client: TestClient, mid: int) -> None:
    r = client.get(f"/models/{mid}/analysis", params=[("goals", "pregrasp")])
    assert r.status_code == 200
    a = r.json()
    assert a["sufficient"] is True and a["complete"] is False
    assert any("tool-in-view" in reason for reason in a["complete_reasons"])


def test_analysis_of_an_unknown_goal_is_422(client: TestClient, mid: int) -> None:
    assert client.get(f"/models/{mid}/analysis", params={"goals": "moon"}).status_code == 422


def test_plan_of_an_unknown_model_is_404(client: TestClient) -> None:
    body = {"goal": "a", "structure": "slide-slide", "start": "b"}
    assert client.post("/models/5/plan", json=body).status_code == 404

"""A model's robot, the gripper's action kinds and grasp trials through the real app: what is
stored and shown, and the 422s that name the action, the models and their robots (decision
0043). Every refusal stores nothing."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner import DEFAULT_COST_S, ActionKind
from service.operations.trials import (
    GRASP_FORBIDDEN,
    GRASP_NEEDS_GRIPPER,
    GRASP_PLAN_NEEDED,
    GRASP_REQUIRED,
)
from tests.service.factories import (
    GRIPPER_ROBOT,
    grasp_result,
    grasping,
    result,
    screwdriver,
    table_dump,
    trial,
)

TORSO = {"name": "torso", "actions": ["slide", "funnel"]}
PUSHER = {"name": "pusher", "actions": ["slide"]}


def _post_model(client: TestClient, body: dict[str, Any]) -> int:
    r = client.post("/models", json=body)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _slides_only(name: str = "no-funnel") -> dict[str, Any]:
    """The screwdriver on a robot that can only slide (no funnel action)."""
    body = screwdriver(name)
    body["robot"] = copy.deepcopy(PUSHER)
    body["actions"] = [a for a in body["actions"] if a["kind"] == "slide"]
    return body


def _claim(client: TestClient) -> tuple[dict[str, Any], str]:
    r = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30})
    assert r.status_code == 200, r.text
    return r.json()["trial"], str(r.json()["lease_token"])


# --- a model records its robot -----------------------------------------------------------------


def test_a_model_without_a_robot_is_the_torsos_and_shows_it(client: TestClient) -> None:
    mid = _post_model(client, screwdriver())
    got = client.get(f"/models/{mid}").json()
    assert got["robot"] == TORSO
    assert {a["time_cost_s"] for a in got["actions"]} == {
        DEFAULT_COST_S[ActionKind.SLIDE],
        DEFAULT_COST_S[ActionKind.FUNNEL],
    }
    assert all(a["cost_s"] is None for a in got["actions"])


def test_a_model_stores_its_robot_and_its_actions_costs(client: TestClient) -> None:
    r = client.post("/models", json=grasping())
    assert r.status_code == 201, r.text
    got = client.get(f"/models/{r.json()['id']}").json()
    assert got == r.json()
    assert got["robot"] == GRIPPER_ROBOT
    actions = {a["name"]: a for a in got["actions"]}
    assert (actions["lift-tool"]["cost_s"], actions["lift-tool"]["time_cost_s"]) == (6.5, 6.5)
    assert actions["grasp-handle"]["kind"] == "grasp"
    assert actions["grasp-handle"]["time_cost_s"] == DEFAULT_COST_S[ActionKind.GRASP]


def test_the_openapi_document_says_a_missing_robot_is_the_torso(client: TestClient) -> None:
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    model_in = schemas.get("ModelIn") or schemas["ModelIn-Input"]
    assert "Absent: the torso" in model_in["properties"]["robot"]["description"]


def test_a_gripper_action_on_the_torso_is_a_422_naming_it_and_stores_nothing(
    client: TestClient, db_url: str
) -> None:
    body = grasping()
    del body["robot"]  # the torso's
    before = table_dump(db_url)
    r = client.post("/models", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "actions[grasp-handle].kind"
    assert r.json()["detail"] == (
        "actions[grasp-handle].kind: grasp needs a gripper; robot torso can do slide, funnel"
    )
    assert table_dump(db_url) == before


@pytest.mark.parametrize(
    ("robot", "field"),
    [
        ({"name": "r", "actions": []}, "robot.actions"),
        ({"name": "r", "actions": ["slide", "teleport"]}, "robot.actions.1"),
        ({"name": "r", "actions": ["slide", "slide"]}, "robot.actions"),
        ({"name": "r"}, "robot.actions"),
        ({"name": "a/b", "actions": ["slide"]}, "robot.name"),
        ({"name": "r", "actions": ["slide"], "gripper": True}, "robot.gripper"),
    ],
)
def test_a_bad_robot_is_a_422_naming_its_field(
    client: TestClient, db_url: str, robot: dict[str, Any], field: str
) -> None:
    before = table_dump(db_url)
    r = client.post("/models", json={**screwdriver(), "robot": robot})
    assert r.status_code == 422, r.text
    assert field in json.dumps(r.json())
    assert table_dump(db_url) == before


def test_an_edge_added_to_a_gripper_model_keeps_its_robot(client: TestClient) -> None:
    mid = _post_model(client, grasping())
    edge = {"source": "placed", "target": "grasped", "action": "grasp-handle", "error_bound_m": 0.0}
    r = client.post(f"/models/{mid}/edges", json=edge)
    assert r.status_code == 201, r.text
    assert client.get(f"/models/{mid}").json()["robot"] == GRIPPER_ROBOT


# --- plans -------------------------------------------------------------------------------------


def test_a_plan_past_pregrasp_has_the_gripper_steps(client: TestClient) -> None:
    mid = _post_model(client, grasping(successes=3))
    body = {"goal": "placed", "structure": "funnel-slide-funnel", "start": "tool-in-view"}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 200, r.text
    assert [s["kind"] for s in r.json()["steps"]] == [
        "slide", "funnel", "slide", "funnel", "grasp", "lift", "place",
    ]  # fmt: skip
    assert r.json()["guaranteed"] is True


def test_a_plan_that_needs_a_kind_the_robot_lacks_is_a_422_naming_the_action(
    client: TestClient,
) -> None:
    mid = _post_model(client, _slides_only())
    body = {"goal": "pregrasp", "structure": "funnel-slide-funnel", "start": "tool-in-view"}
    r = client.post(f"/models/{mid}/plan", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "structure"
    assert r.json()["detail"] == (
        "structure: funnel-slide-funnel needs funnel servo (step 1): funnel is not among its "
        "actions; robot pusher can do slide"
    )
    ok = client.post(f"/models/{mid}/plan", json={**body, "structure": "slide-slide"})
    assert ok.status_code == 200


def test_a_trial_whose_plan_needs_a_kind_the_robot_lacks_is_a_422_and_queues_nothing(
    client: TestClient, db_url: str
) -> None:
    mid = _post_model(client, _slides_only())
    before = table_dump(db_url)
    r = client.post("/trials", json=trial(mid, noise={}))
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "structure" and "funnel servo" in r.json()["detail"]
    assert table_dump(db_url) == before


# --- candidates of one robot -------------------------------------------------------------------


def _two_robots(client: TestClient) -> tuple[int, int]:
    torso = _post_model(client, screwdriver("screwdriver"))
    fetch = _post_model(client, grasping("screwdriver-fetch"))
    return torso, fetch


DIFFERENT = (
    "the models were built for different robots: model {a} (screwdriver) robot torso [slide, "
    "funnel], model {b} (screwdriver-fetch) robot fetch [slide, funnel, grasp, lift, inspect, "
    "place]; the candidate models of a belief (and of an identify trial) share one robot"
)


def test_an_identify_trial_over_models_of_different_robots_is_a_422_naming_them(
    client: TestClient, db_url: str
) -> None:
    a, b = _two_robots(client)
    before = table_dump(db_url)
    body = trial(a, kind="identify", models=[a, b], noise={})
    r = client.post("/trials", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "models"
    assert r.json()["detail"] == "models: " + DIFFERENT.format(a=a, b=b)
    assert table_dump(db_url) == before


def test_a_belief_over_models_of_different_robots_is_a_422_naming_them(
    client: TestClient, db_url: str
) -> None:
    a, b = _two_robots(client)
    before = table_dump(db_url)
    r = client.post("/beliefs", json={"models": [a, b]})
    assert r.status_code == 422, r.text
    assert (r.json()["field"], r.json()["detail"]) == (
        "models",
        "models: " + DIFFERENT.format(a=a, b=b),
    )
    assert table_dump(db_url) == before
    same = _post_model(client, grasping("awl-fetch"))
    assert client.post("/beliefs", json={"models": [b, same]}).status_code == 201


# --- grasp trials and the result's grasp -------------------------------------------------------


def _grasp_trial(mid: int, **overrides: Any) -> dict[str, Any]:
    return trial(mid, **{"kind": "grasp", "goal": "placed", "noise": {}, **overrides})


def test_a_grasp_trial_is_queued_claimed_and_its_grasp_stored_and_shown(
    client: TestClient,
) -> None:
    mid = _post_model(client, grasping())
    created = client.post("/trials", json=_grasp_trial(mid))
    assert created.status_code == 201, created.text
    assert created.json()["kind"] == "grasp"
    assert "grasp" in [s["kind"] for s in created.json()["plan"]["steps"]]
    claimed, token = _claim(client)
    assert (claimed["id"], claimed["kind"]) == (created.json()["id"], "grasp")
    body = {**result(), "edge_outcomes": [], "grasp": grasp_result()}
    r = client.post(f"/trials/{claimed['id']}/result", json={"lease_token": token, "result": body})
    assert r.status_code == 200, r.text
    assert client.get(f"/trials/{claimed['id']}").json()["result"]["grasp"] == grasp_result()
    page = client.get(f"/ui/trials/{claimed['id']}")
    assert page.status_code == 200
    assert "max_grip_force_n" in page.text and "fingers stopped 4 mm short" in page.text


def test_a_grasp_trial_on_the_torso_is_a_422_and_queues_nothing(
    client: TestClient, db_url: str
) -> None:
    mid = _post_model(client, screwdriver())
    before = table_dump(db_url)
    r = client.post("/trials", json=_grasp_trial(mid, goal="pregrasp"))
    assert r.status_code == 422, r.text
    refusal = "grasp needs a gripper; robot torso can do slide, funnel"
    expected = GRASP_NEEDS_GRIPPER.format(model_id=mid, name="screwdriver", refusal=refusal)
    assert (r.json()["field"], r.json()["detail"]) == ("kind", f"kind: {expected}")
    assert table_dump(db_url) == before


def test_a_grasp_trial_whose_plan_stops_short_of_the_grasp_is_a_422(client: TestClient) -> None:
    mid = _post_model(client, grasping())
    r = client.post("/trials", json=_grasp_trial(mid, goal="pregrasp"))
    assert r.status_code == 422, r.text
    message = GRASP_PLAN_NEEDED.format(
        start="tool-in-view", goal="pregrasp", steps="slide, funnel, slide, funnel"
    )
    assert (r.json()["field"], r.json()["detail"]) == ("goal", f"goal: {message}")


def test_a_grasp_on_a_trial_that_does_not_grasp_is_a_422(client: TestClient) -> None:
    mid = _post_model(client, screwdriver())
    client.post("/trials", json=trial(mid))
    claimed, token = _claim(client)
    body = {**result(), "grasp": grasp_result()}
    r = client.post(f"/trials/{claimed['id']}/result", json={"lease_token": token, "result": body})
    assert r.status_code == 422, r.text
    message = GRASP_FORBIDDEN.format(trial_id=claimed["id"], kind="manipulate")
    assert (r.json()["field"], r.json()["detail"]) == ("result.grasp", f"result.grasp: {message}")
    assert client.get(f"/trials/{claimed['id']}").json()["status"] == "leased"


def test_a_succeeded_grasp_trial_needs_its_grasp_a_failed_one_may_have_none(
    client: TestClient,
) -> None:
    mid = _post_model(client, grasping())
    client.post("/trials", json=_grasp_trial(mid))
    claimed, token = _claim(client)
    url = f"/trials/{claimed['id']}/result"
    body = {**result(), "edge_outcomes": []}
    r = client.post(url, json={"lease_token": token, "result": body})
    assert (r.status_code, r.json()["detail"]) == (422, f"result.grasp: {GRASP_REQUIRED}")
    failed = {**body, "outcome": "failed", "reason": "the pregrasp funnel did not converge"}
    assert client.post(url, json={"lease_token": token, "result": failed}).status_code == 200
    assert client.get(f"/trials/{claimed['id']}").json()["result"]["grasp"] is None


BAD_GRASPS: dict[str, tuple[str, Any]] = {
    "negative lift": ("lift_height_cm", -1.0),
    "tilt over 180": ("place_tilt_deg", 181.0),
    "negative force": ("max_grip_force_n", -0.1),
    "string slip": ("slip_cm", "0.1"),
    "missing dropped": ("dropped", None),
    "unknown key": ("knocked_out", True),
}


@pytest.mark.parametrize("case", list(BAD_GRASPS), ids=list(BAD_GRASPS))
def test_a_bad_grasp_is_a_422_naming_its_field_and_stores_nothing(
    client: TestClient, db_url: str, case: str
) -> None:
    mid = _post_model(client, grasping())
    client.post("/trials", json=_grasp_trial(mid))
    claimed, token = _claim(client)
    key, value = BAD_GRASPS[case]
    grasp = grasp_result()
    if value is None:
        del grasp[key]
    else:
        grasp[key] = value
    before = table_dump(db_url)
    body = {**result(), "edge_outcomes": [], "grasp": grasp}
    r = client.post(f"/trials/{claimed['id']}/result", json={"lease_token": token, "result": body})
    assert r.status_code == 422, r.text
    assert f"result.grasp.{key}" in r.json()["field"]
    assert table_dump(db_url) == before


def test_a_grasp_number_that_is_not_finite_is_a_422(client: TestClient) -> None:
    mid = _post_model(client, grasping())
    client.post("/trials", json=_grasp_trial(mid))
    claimed, token = _claim(client)
    body = {**result(), "edge_outcomes": [], "grasp": grasp_result()}
    text = json.dumps({"lease_token": token, "result": body}).replace(
        '"slip_cm": 0.02', '"slip_cm": NaN'
    )
    r = client.post(
        f"/trials/{claimed['id']}/result",
        content=text,
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422, r.text
    assert "slip_cm" in r.text

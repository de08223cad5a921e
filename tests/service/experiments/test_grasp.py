"""The grasp experiment over the REST API on a real SQLite file (decision 0046): its fan-out into
grasp trials, their completion through the worker protocol with hand-made grasp results (test
fixtures, not measurements), the summary with its Wilson intervals, and the 422s."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.experiments.grasp import wilson_95
from tests.service.factories import grasp_result, grasping, screwdriver


def _post_model(client: TestClient, body: dict[str, Any]) -> int:
    r = client.post("/models", json=body)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _complete(client: TestClient, result: dict[str, Any]) -> dict[str, Any]:
    claimed = client.post("/workers/claim", json={"worker_id": "w1", "lease_s": 30}).json()
    trial, token = claimed["trial"], claimed["lease_token"]
    r = client.post(f"/trials/{trial['id']}/result", json={"lease_token": token, "result": result})
    assert r.status_code == 200, r.text
    return dict(trial)


def _dropped() -> dict[str, Any]:
    grasp = grasp_result()
    grasp.update(placed=False, dropped=True)
    grasp["robot_verdict"].update(placed=False, reason="the wrist load fell")
    return grasp


def test_a_grasp_experiment_fans_out_completes_and_summarises(client: TestClient) -> None:
    mid = _post_model(client, grasping("screwdriver"))
    _post_model(client, screwdriver("awl"))  # the torso's: no default of a grasp experiment
    r = client.post(
        "/experiments", json={"kind": "grasp", "params": {"trials_per_model": 3}, "seed": 5}
    )
    assert r.status_code == 201, r.text
    e = r.json()
    assert e["model_id"] == mid and e["progress"]["total"] == 3
    assert e["params"]["models"] == [mid] and e["params"]["model_objects"] == {
        str(mid): "screwdriver"
    }
    results = [
        {"outcome": "succeeded", "grasp": grasp_result(), "tool_out_of_stand": False},
        {"outcome": "failed", "reason": "hold: dropped", "grasp": _dropped(),
         "tool_out_of_stand": True},
        {"outcome": "failed", "reason": "grasp: closed on nothing", "tool_out_of_stand": True},
    ]  # fmt: skip
    seeds = []
    for result in results:
        trial = _complete(client, result)
        assert trial["kind"] == "grasp" and trial["goal"] == "placed"
        assert trial["structure"] == "slide-slide" and trial["noise"]["profile"] == "realistic"
        seeds.append(trial["seed"])
    assert seeds == [5, 6, 7]
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done" and done["plots"] == []
    s = done["summary"]
    row = s["objects"][0]
    assert (row["object"], row["model_id"], row["trials"], row["dead"]) == (
        "screwdriver",
        mid,
        3,
        0,
    )
    assert row["no_grasp_result"] == 1
    counts = {k: row[k]["count"] for k in ("grasp_lift_hold", "placed", "dropped", "knocked_out")}
    # the drop is no grasp-lift-hold; the trial with no grasp was out of its stand, unlifted
    assert counts == {"grasp_lift_hold": 1, "placed": 1, "dropped": 1, "knocked_out": 1}
    assert row["verdict_agreement"] == wilson_95(2, 2).model_dump()
    assert row["grasp_lift_hold"] == wilson_95(1, 3).model_dump()
    assert s["total"]["trials"] == 3 and s["cases"] == 3


def test_a_robot_verdict_that_differs_from_ground_truth_is_no_agreement(
    client: TestClient,
) -> None:
    _post_model(client, grasping("screwdriver"))
    e = client.post("/experiments", json={"kind": "grasp", "params": {"trials_per_model": 1}})
    grasp = grasp_result()
    grasp["placed"] = False  # ground truth: off its socket; the robot believed it placed
    _complete(client, {"outcome": "succeeded", "grasp": grasp, "tool_out_of_stand": True})
    row = client.get(f"/experiments/{e.json()['id']}").json()["summary"]["objects"][0]
    assert row["verdict_agreement"]["count"] == 0 and row["placed"]["count"] == 0
    assert row["knocked_out"]["count"] == 0  # lifted, so not knocked out


def test_wilson_intervals() -> None:
    assert wilson_95(0, 0).rate is None and wilson_95(0, 0).low is None
    full = wilson_95(100, 100)
    assert full.rate == 1.0 and full.high == 1.0
    assert full.low == pytest.approx(0.963, abs=5e-4)  # decision 0042's [96.3, 100]
    half = wilson_95(5, 10)
    assert half.low == pytest.approx(1.0 - half.high, abs=1e-12) and half.low < 0.5


@pytest.mark.parametrize(
    ("params", "field", "words"),
    [
        ({"trials_per_model": 0}, "params.trials_per_model", "greater than or equal to 1"),
        ({"models": "torso"}, "params.models[0]", "cannot grasp"),
        ({"models": "twice"}, "params.models", "more than once"),
        ({"trials_per_model": 1000, "models": "three"}, "params.trials_per_model", "at most 2000"),
    ],
)
def test_bad_grasp_params_are_422s_naming_the_field(
    client: TestClient, params: dict[str, Any], field: str, words: str
) -> None:
    grasp_ids = [_post_model(client, grasping(n)) for n in ("screwdriver", "awl", "hex-driver")]
    torso = _post_model(client, screwdriver("chisel"))
    chosen = {"torso": [torso], "twice": grasp_ids[:1] * 2, "three": grasp_ids}
    body = copy.deepcopy(params)
    if "models" in body:
        body["models"] = chosen[body["models"]]
    r = client.post("/experiments", json={"kind": "grasp", "params": body})
    assert r.status_code == 422, r.text
    detail = str(r.json())
    assert field in detail and words in detail


def test_no_grasping_model_is_a_422_that_says_how_to_build_one(client: TestClient) -> None:
    _post_model(client, screwdriver("screwdriver"))
    r = client.post("/experiments", json={"kind": "grasp"})
    assert r.status_code == 422
    assert "params.models" in str(r.json()) and "demo-build --robot fetch" in str(r.json())

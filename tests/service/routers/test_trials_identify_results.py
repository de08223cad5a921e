"""An identify trial's result: the worker reports its actions and identified model, the service
checks them against the trial's belief and adds whether it was right."""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient

from tests.service.factories import result, screwdriver, table_dump, trial

SLIDE = "slide-to-beside"


def _models(client: TestClient) -> tuple[int, int]:
    ids = []
    for name in ("screwdriver", "awl"):  # library names: the models are of those objects
        r = client.post("/models", json=screwdriver(name))
        assert r.status_code == 201, r.text
        ids.append(int(r.json()["id"]))
    return ids[0], ids[1]


def _identify_trial(client: TestClient, models: list[int], **overrides: Any) -> int:
    body = {**trial(0, kind="identify", models=models), **overrides}
    del body["model_id"]
    r = client.post("/trials", json=body)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _claim(client: TestClient) -> str:
    r = client.post("/workers/claim", json={"worker_id": "w1", "lease_s": 30})
    assert r.status_code == 200, r.text
    return str(r.json()["lease_token"])


def _observe(client: TestClient, tid: int, token: str, favoured: int, other: int) -> None:
    """One observation whose likelihoods favour `favoured`'s tool-in-view 4:1."""
    rows = [
        {"model_id": favoured, "aspect": "tool-in-view", "likelihood": 0.8},
        {"model_id": other, "aspect": "tool-in-view", "likelihood": 0.2},
    ]
    r = client.post(
        f"/trials/{tid}/belief/update", json={"lease_token": token, "likelihoods": rows}
    )
    assert r.status_code == 200, r.text


def _predict(client: TestClient, tid: int, token: str, action: str) -> None:
    r = client.post(f"/trials/{tid}/belief/predict", json={"lease_token": token, "action": action})
    assert r.status_code == 200, r.text


def _identification(identified: int, actions: tuple[str, ...] = (SLIDE,)) -> dict[str, Any]:
    return {
        "actions": [
            {
                "action": a,
                "model_entropy_bits": 0.15,
                "decision_ms": 2.5,
                "expected_entropy_bits": 0.3,
                "request_ms": 4.0,
            }
            for a in actions
        ],
        "identified_model_id": identified,
        "stop_reason": "entropy",
    }


def _identify_result(identified: int, **overrides: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "outcome": "succeeded",
        "reason": None,
        "steps": [],
        "edge_outcomes": [],
        "identification": _identification(identified),
    }
    return {**body, **overrides}


def _run(client: TestClient, scene_object: str) -> tuple[int, str, int, int]:
    """An identify trial over (screwdriver, awl) stepped with evidence for the awl."""
    sd, awl = _models(client)
    tid = _identify_trial(client, [sd, awl], scene_object=scene_object)
    token = _claim(client)
    _observe(client, tid, token, awl, sd)
    _predict(client, tid, token, SLIDE)
    _observe(client, tid, token, awl, sd)
    return tid, token, sd, awl


def _post(client: TestClient, tid: int, token: str, body: dict[str, Any]) -> Any:
    return client.post(f"/trials/{tid}/result", json={"lease_token": token, "result": body})


def test_a_right_identification_is_stored_with_the_services_evaluation(
    client: TestClient,
) -> None:
    tid, token, _sd, awl = _run(client, "awl")
    r = _post(client, tid, token, _identify_result(awl))
    assert r.status_code == 200, r.text
    ident = client.get(f"/trials/{tid}").json()["result"]["identification"]
    assert (ident["identified_object"], ident["true_object"], ident["correct"]) == (
        "awl",
        "awl",
        True,
    )
    assert ident["identified_model_id"] == awl and ident["stop_reason"] == "entropy"
    assert ident["actions"] == _identification(awl)["actions"]


def test_a_wrong_identification_is_marked_wrong(client: TestClient) -> None:
    tid, token, _sd, awl = _run(client, "screwdriver")
    assert _post(client, tid, token, _identify_result(awl)).status_code == 200
    ident = client.get(f"/trials/{tid}").json()["result"]["identification"]
    assert (ident["identified_object"], ident["true_object"], ident["correct"]) == (
        "awl",
        "screwdriver",
        False,
    )


def test_without_a_scene_object_the_truth_is_the_trial_models_object(
    client: TestClient,
) -> None:
    sd, awl = _models(client)
    tid = _identify_trial(client, [sd, awl])  # the trial's model: the first candidate
    token = _claim(client)
    _observe(client, tid, token, sd, awl)
    body = _identify_result(sd, identification=_identification(sd, actions=()))
    assert _post(client, tid, token, body).status_code == 200, "no action: stopped at once"
    ident = client.get(f"/trials/{tid}").json()["result"]["identification"]
    assert (ident["true_object"], ident["correct"], ident["actions"]) == ("screwdriver", True, [])


def test_identify_then_manipulate_identifies_where_the_actions_end(client: TestClient) -> None:
    """The manipulation predicts and updates on; identification is judged before it."""
    sd, awl = _models(client)
    body = {**trial(0, kind="identify-then-manipulate", models=[sd, awl]), "scene_object": "awl"}
    del body["model_id"]
    tid = int(client.post("/trials", json=body).json()["id"])
    token = _claim(client)
    _observe(client, tid, token, awl, sd)
    _predict(client, tid, token, SLIDE)
    _observe(client, tid, token, awl, sd)
    for _ in range(3):  # the manipulation's evidence turns the belief to the screwdriver
        _predict(client, tid, token, "servo")
        _observe(client, tid, token, sd, awl)
    wrong = {**result(), "identification": _identification(sd)}
    r = _post(client, tid, token, wrong)
    assert (r.status_code, r.json()["field"]) == (422, "result.identification.identified_model_id")
    manipulated = result()
    for eo in manipulated["edge_outcomes"]:
        eo["model_id"] = awl
    manipulated["identification"] = _identification(awl)
    r = _post(client, tid, token, manipulated)
    assert r.status_code == 200, r.text
    stored = client.get(f"/trials/{tid}").json()["result"]
    assert stored["identification"]["correct"] is True
    assert stored["final_error_xy_cm"] == manipulated["final_error_xy_cm"]
    assert len(stored["steps"]) == len(manipulated["steps"])


def test_bad_identify_results_are_refused_naming_the_field_and_store_nothing(
    client: TestClient, db_url: str
) -> None:
    tid, token, sd, awl = _run(client, "awl")
    ident = _identification(awl)
    too_many = _identification(awl, actions=(SLIDE,) * 21)
    unpredicted = _identification(awl, actions=("servo",))
    cases: list[tuple[dict[str, Any], str]] = [
        ({**_identify_result(awl), "identification": None}, "result.identification"),
        (_identify_result(999), "result.identification.identified_model_id"),
        (_identify_result(sd), "result.identification.identified_model_id"),
        (_identify_result(awl, identification=too_many), "result.identification.actions"),
        (
            _identify_result(awl, identification=unpredicted),
            "result.identification.actions[0].action",
        ),
        (_identify_result(awl, outcome="failed"), "result.outcome"),
        (
            _identify_result(awl, identification={**ident, "correct": True}),
            "body.result.identification.correct",
        ),
        (
            _identify_result(awl, identification={**ident, "stop_reason": "bored"}),
            "body.result.identification.stop_reason",
        ),
    ]
    before = table_dump(db_url)
    for body, field in cases:
        r = _post(client, tid, token, body)
        assert (r.status_code, r.json().get("field")) == (422, field), (body, r.text)
    assert table_dump(db_url) == before
    assert client.get(f"/trials/{tid}").json()["status"] == "leased"


def test_an_identify_trial_that_failed_before_identifying_may_omit_the_identification(
    client: TestClient,
) -> None:
    tid, token, _sd, _awl = _run(client, "awl")
    failed = {**_identify_result(0), "outcome": "failed", "reason": "the scene blew up"}
    del failed["identification"]
    r = _post(client, tid, token, failed)
    assert r.status_code == 200, r.text
    stored = client.get(f"/trials/{tid}").json()
    assert stored["status"] == "done" and stored["result"]["outcome"] == "failed"
    assert stored["result"]["reason"] == "the scene blew up"
    assert stored["result"]["identification"] is None


def test_a_manipulate_result_may_not_carry_an_identification(client: TestClient) -> None:
    sd, _awl = _models(client)
    tid = int(client.post("/trials", json=trial(sd)).json()["id"])
    token = _claim(client)
    body = {**result(), "identification": _identification(sd, actions=())}
    r = _post(client, tid, token, body)
    assert (r.status_code, r.json()["field"]) == (422, "result.identification")
    r = _post(client, tid, token, result())
    assert r.status_code == 200, r.text
    assert client.get(f"/trials/{tid}").json()["result"]["identification"] is None

"""Trials and the worker protocol, driven with an injected server clock."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from db.repo import DEAD_REASON, LEASE_LOST, RESULT_CONFLICT
from service.errors import UNKNOWN_EDGE
from tests.conftest import FakeClock
from tests.service.factories import png_bytes, result, screwdriver, table_dump, trial


def _model(client: TestClient) -> int:
    r = client.post("/models", json=screwdriver())
    assert r.status_code == 201
    return int(r.json()["id"])


def _claim(client: TestClient, worker: str = "w1", lease_s: float = 30) -> dict[str, Any]:
    r = client.post("/workers/claim", json={"worker_id": worker, "lease_s": lease_s})
    assert r.status_code == 200, r.text
    return dict(r.json())


def test_a_trial_is_created_queued_with_its_plan(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/trials", json=trial(mid))
    assert r.status_code == 201
    t = r.json()
    assert (t["status"], t["attempts"], t["result"], t["dead_reason"]) == ("queued", 0, None, None)
    assert [s["kind"] for s in t["plan"]["steps"]] == ["slide", "funnel", "slide", "funnel"]
    assert client.get(f"/trials/{t['id']}").json() == t
    listed = client.get("/trials", params={"status": "queued"}).json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == t["id"]


def test_a_trial_defaults_to_probe_gn_and_1000_iterations(client: TestClient) -> None:
    mid = _model(client)
    body = trial(mid)
    del body["servo_mode"]
    t = client.post("/trials", json=body).json()
    assert (t["servo_mode"], t["max_iterations"]) == ("probe-gn", 1000)


def test_max_iterations_is_stored_and_handed_to_the_worker_beside_noise(
    client: TestClient,
) -> None:
    mid = _model(client)
    t = client.post("/trials", json=trial(mid, max_iterations=321)).json()
    assert t["max_iterations"] == 321 and "max_iterations" not in t["noise"]
    assert client.get(f"/trials/{t['id']}").json()["max_iterations"] == 321
    claimed = _claim(client)["trial"]
    assert claimed["id"] == t["id"] and claimed["max_iterations"] == 321
    assert "max_iterations" not in claimed["noise"]


def test_replan_defaults_to_true_and_false_is_stored_and_handed_to_the_worker(
    client: TestClient,
) -> None:
    mid = _model(client)
    assert client.post("/trials", json=trial(mid)).json()["replan"] is True
    t = client.post("/trials", json=trial(mid, replan=False)).json()
    assert t["replan"] is False
    assert client.get(f"/trials/{t['id']}").json()["replan"] is False
    claimed = [_claim(client)["trial"], _claim(client)["trial"]]
    assert [c["replan"] for c in claimed] == [True, False]


@pytest.mark.parametrize("value", ["no", 0, None, [False]])
def test_a_replan_that_is_not_a_boolean_is_422_and_nothing_is_stored(
    client: TestClient, value: object
) -> None:
    mid = _model(client)
    r = client.post("/trials", json=trial(mid, replan=value))
    assert r.status_code == 422
    assert "body.replan" in r.text
    assert client.get("/trials").json()["total"] == 0


def test_max_iterations_out_of_bounds_or_inside_noise_is_422_naming_the_field(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    before = table_dump(db_url)
    for body, field in (
        (trial(mid, max_iterations=0), "body.max_iterations"),
        (trial(mid, max_iterations=100_001), "body.max_iterations"),
        (trial(mid, max_iterations=10.5), "body.max_iterations"),
        (trial(mid, noise={"max_iterations": 300}), "noise.max_iterations"),
    ):
        r = client.post("/trials", json=body)
        assert r.status_code == 422, body
        assert r.json()["field"] == field
    assert table_dump(db_url) == before


def test_an_unreachable_goal_is_422_at_submission(client: TestClient, db_url: str) -> None:
    mid = _model(client)
    before = table_dump(db_url)
    r = client.post("/trials", json=trial(mid, start="pregrasp", goal="tool-in-view"))
    assert r.status_code == 422
    assert "cannot be reached" in r.json()["detail"]
    assert table_dump(db_url) == before


def test_a_trial_without_a_profile_is_stored_with_the_ideal_one(client: TestClient) -> None:
    mid = _model(client)
    t = client.post("/trials", json=trial(mid)).json()
    assert t["noise"] == {
        "slide_offsets_m": {"slide-to-beside": [0.001, -0.002]},
        "object_offset_m": [0.0, 0.0],
        "start_offset_m": [0.0, 0.0],
        "profile": "ideal",
    }


def test_a_profile_and_its_overrides_are_stored_as_given_and_handed_to_the_worker(
    client: TestClient,
) -> None:
    mid = _model(client)
    noise = {"profile": "realistic", "depth_sigma_scale": 0.5, "depth_edge_width_px": 2}
    t = client.post("/trials", json=trial(mid, noise=noise)).json()
    assert t["noise"] == {
        "slide_offsets_m": {},
        "object_offset_m": [0.0, 0.0],
        "start_offset_m": [0.0, 0.0],
        **noise,
    }
    claimed = _claim(client)["trial"]
    assert claimed["noise"] == t["noise"]


BAD_NOISE = {
    "unknown profile": ({"profile": "noisy"}, "noise.profile", ["ideal", "realistic"]),
    "negative sigma": ({"depth_sigma_scale": -1.0}, "noise.depth_sigma_scale", None),
    "not a number": ({"rgb_sigma_levels": "2"}, "noise.rgb_sigma_levels", None),
    "fractional whole number": ({"depth_edge_width_px": 1.5}, "noise.depth_edge_width_px", None),
    "unknown key": ({"wind_m_s": 3.0}, "noise.wind_m_s", None),
    "negative load-cell sigma": ({"wrist_force_sigma_n": -0.5}, "noise.wrist_force_sigma_n", None),
    "an integer too large for a float": (
        {"rgb_sigma_levels": 10**400},
        "noise.rgb_sigma_levels",
        None,
    ),
}


def test_bad_noise_is_422_naming_the_field_and_nothing_is_stored(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    before = table_dump(db_url)
    for case, (noise, field, choices) in BAD_NOISE.items():
        r = client.post("/trials", json=trial(mid, noise=noise))
        assert r.status_code == 422, case
        body = r.json()
        assert body["field"] == field, case
        assert body["detail"].startswith(field + ":"), case
        if choices is not None:
            assert body["choices"] == choices
    r = client.post("/trials", json=trial(mid, noise={"wind_m_s": 3.0}))
    known = r.json()["choices"]
    assert {"profile", "depth_sigma_scale", "slide_offsets_m", "start_offset_m"} <= set(known)
    assert table_dump(db_url) == before


def test_noise_for_an_unknown_action_is_422(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/trials", json=trial(mid, noise={"slide_offsets_m": {"jump": [0, 0]}}))
    assert r.status_code == 422
    assert r.json()["field"] == "noise.slide_offsets_m.jump"


def test_claim_with_nothing_queued_is_204(client: TestClient) -> None:
    assert client.post("/workers/claim", json={"worker_id": "w1"}).status_code == 204


def test_claim_leases_the_oldest_trial_with_a_fresh_token(client: TestClient) -> None:
    mid = _model(client)
    first = client.post("/trials", json=trial(mid)).json()["id"]
    client.post("/trials", json=trial(mid))
    a = _claim(client)
    b = _claim(client, "w2")
    assert a["trial"]["id"] == first
    assert a["trial"]["status"] == "leased" and a["trial"]["attempts"] == 1
    assert a["lease_token"] != b["lease_token"]
    assert a["lease_expires_at"] == "2026-01-01T00:00:30Z"
    assert client.post("/workers/claim", json={"worker_id": "w3"}).status_code == 204


def test_heartbeat_extends_the_lease_and_a_wrong_token_has_lost_it(
    client: TestClient, clock: FakeClock
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client, lease_s=10)
    clock.advance(8)
    r = client.post(f"/trials/{tid}/heartbeat", json={"lease_token": c["lease_token"]})
    assert r.status_code == 200
    assert r.json()["lease_expires_at"] == "2026-01-01T00:00:18Z"
    r = client.post(f"/trials/{tid}/heartbeat", json={"lease_token": "not-it"})
    assert r.status_code == 409
    assert r.json()["detail"] == LEASE_LOST.format(trial_id=tid, status="leased")


def test_an_expired_lease_is_claimable_again_and_the_old_token_is_lost(
    client: TestClient, clock: FakeClock
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    old = _claim(client, lease_s=10)
    clock.advance(11)
    r = client.post(f"/trials/{tid}/heartbeat", json={"lease_token": old["lease_token"]})
    assert r.status_code == 409
    new = _claim(client, "w2")
    assert new["trial"]["id"] == tid and new["trial"]["attempts"] == 2
    r = client.post(
        f"/trials/{tid}/result", json={"lease_token": old["lease_token"], "result": result()}
    )
    assert r.status_code == 409
    r = client.post(
        f"/trials/{tid}/result", json={"lease_token": new["lease_token"], "result": result()}
    )
    assert r.status_code == 200 and r.json()["status"] == "done"


def test_a_trial_whose_leases_all_expire_is_dead_with_the_reason(
    client: TestClient, clock: FakeClock
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid, max_attempts=2)).json()["id"]
    for _ in range(2):
        _claim(client, lease_s=5)
        clock.advance(6)
    assert client.post("/workers/claim", json={"worker_id": "w"}).status_code == 204
    t = client.get(f"/trials/{tid}").json()
    assert t["status"] == "dead"
    assert t["dead_reason"] == DEAD_REASON.format(attempts=2, max_attempts=2)
    assert client.get("/trials", params={"status": "dead"}).json()["total"] == 1


def test_release_puts_the_trial_back_without_counting_the_attempt(client: TestClient) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    r = client.post(f"/trials/{tid}/release", json={"lease_token": c["lease_token"]})
    assert r.status_code == 200
    assert (r.json()["status"], r.json()["attempts"]) == ("queued", 0)
    r = client.post(f"/trials/{tid}/release", json={"lease_token": c["lease_token"]})
    assert r.status_code == 409


def test_a_result_is_stored_once_and_repeating_it_is_a_no_op(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    body = {"lease_token": c["lease_token"], "result": result()}
    first = client.post(f"/trials/{tid}/result", json=body)
    assert first.status_code == 200, first.text
    assert first.json()["status"] == "done"
    assert first.json()["result"]["images"] == ["final"]
    after_first = table_dump(db_url)
    again = client.post(f"/trials/{tid}/result", json=body)
    assert again.status_code == 200
    assert again.json() == first.json()
    assert table_dump(db_url) == after_first
    different = {"lease_token": c["lease_token"], "result": result(outcome="failed")}
    r = client.post(f"/trials/{tid}/result", json=different)
    assert r.status_code == 409
    assert r.json()["detail"] == RESULT_CONFLICT.format(trial_id=tid)
    assert table_dump(db_url) == after_first


def test_accepting_a_result_applies_record_outcome_and_stores_jacobians(
    client: TestClient,
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    r = client.post(
        f"/trials/{tid}/result",
        json={"lease_token": c["lease_token"], "result": result(error_m=0.004)},
    )
    assert r.status_code == 200
    edges = {e["action"]: e for e in client.get(f"/models/{mid}/edges").json()}
    beside = edges["slide-to-beside"]
    assert (beside["successes"], beside["failures"], beside["errors_m"]) == (1, 0, [0.004])
    assert edges["slide-to-pregrasp"]["errors_m"] == []
    j = client.get(f"/models/{mid}/aspects/hand-beside-tool/jacobian").json()
    assert j == {"rows": 2, "cols": 3, "values": [[1, 0, 0], [0, 1, 0]], "runs": 1}
    png = client.get(f"/trials/{tid}/images/final.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content == png_bytes(4, 4)
    assert client.get(f"/trials/{tid}/images/other.png").status_code == 404


def test_a_result_naming_an_unknown_edge_is_422_and_stores_nothing(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    bad = result()
    bad["edge_outcomes"].append(
        {
            "source": "pregrasp",
            "target": "tool-in-view",
            "action": "servo",
            "landed_in_roa": False,
            "error_m": 0.01,
        }
    )
    before = table_dump(db_url)
    r = client.post(f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": bad})
    assert r.status_code == 422
    assert r.json()["field"] == "result.edge_outcomes[1]"
    assert r.json()["detail"].startswith("result.edge_outcomes[1]: " + UNKNOWN_EDGE.split("{")[0])
    assert table_dump(db_url) == before


def test_a_result_image_that_is_not_a_png_is_422(client: TestClient) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    bad = result()
    bad["images"] = {"final": "aGVsbG8="}
    r = client.post(f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": bad})
    assert r.status_code == 422
    assert r.json()["field"] == "result.images.final"
    assert client.get(f"/trials/{tid}").json()["status"] == "leased"


def test_unknown_trial_ids_are_404(client: TestClient) -> None:
    assert client.get("/trials/77").status_code == 404
    assert client.post("/trials/77/heartbeat", json={"lease_token": "x"}).status_code == 404
    assert client.post("/trials/77/release", json={"lease_token": "x"}).status_code == 404
    r = client.post("/trials/77/result", json={"lease_token": "x", "result": result()})
    assert r.status_code == 404
    assert client.post("/trials", json=trial(77)).status_code == 404


def _uncertain_result() -> dict[str, Any]:
    body = result()
    slide, funnel = body["steps"]
    slide.update(
        max_contact_force_n=0.0,
        tool_displacement_cm=0.05,
        error_cm=0.45,
        guard_stopped=True,
        guard_retries=1,
    )
    funnel.update(
        max_contact_force_n=3.5,
        tool_displacement_cm=0.1,
        error_cm=0.2,
        start_error_cm=0.5,
        start_error_xy_cm=0.4,
        max_excursion_cm=0.7,
        diverged=False,
    )
    body.update(noise_profile="realistic", tool_out_of_stand=False)
    return body


def test_a_result_with_the_ground_truth_fields_is_stored_with_them(client: TestClient) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    body = _uncertain_result()
    r = client.post(f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": body})
    assert r.status_code == 200, r.text
    stored = client.get(f"/trials/{tid}").json()["result"]
    assert (stored["noise_profile"], stored["tool_out_of_stand"]) == ("realistic", False)
    assert stored["steps"][1]["max_excursion_cm"] == 0.7
    assert stored["steps"][1]["diverged"] is False
    assert stored["steps"][0]["error_cm"] == 0.45
    assert (stored["steps"][0]["guard_stopped"], stored["steps"][0]["guard_retries"]) == (True, 1)
    assert stored["steps"][0]["start_error_cm"] is None  # a slide has no funnel start


def test_an_old_result_without_them_is_still_valid_and_reads_them_as_null(
    client: TestClient,
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    r = client.post(
        f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": result()}
    )
    assert r.status_code == 200
    stored = r.json()["result"]
    assert stored["noise_profile"] is None and stored["tool_out_of_stand"] is None
    assert stored["steps"][1]["error_cm"] is None


BAD_RESULT_FIELDS = {
    "negative force": (1, "max_contact_force_n", -0.1),
    "negative excursion": (1, "max_excursion_cm", -1.0),
    "negative 3-D error": (0, "error_cm", -0.01),
    "diverged as a string": (1, "diverged", "no"),
    "negative retries": (0, "guard_retries", -1),
    "retries as a fraction": (0, "guard_retries", 0.5),
}


def test_bad_ground_truth_fields_are_422_naming_the_field(client: TestClient, db_url: str) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    before = table_dump(db_url)
    for case, (index, key, value) in BAD_RESULT_FIELDS.items():
        body = _uncertain_result()
        body["steps"][index][key] = value
        r = client.post(
            f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": body}
        )
        assert r.status_code == 422, case
        assert r.json()["field"] == f"body.result.steps.{index}.{key}", case
    body = _uncertain_result()
    body["noise_profile"] = "noisy"
    r = client.post(f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": body})
    assert r.status_code == 422 and r.json()["field"] == "body.result.noise_profile"
    assert "'ideal' or 'realistic'" in r.json()["detail"][0]["msg"]
    assert table_dump(db_url) == before


def test_the_profiles_are_the_profile_name_enum_and_the_result_refuses_others() -> None:
    import planner
    from planner.contract import TrialResultIn
    from planner.enums import ProfileName

    assert tuple(planner.PROFILES) == tuple(ProfileName)
    with pytest.raises(ValidationError, match="'ideal' or 'realistic'"):
        TrialResultIn.model_validate({"outcome": "failed", "noise_profile": "noisy"})


# --- one belief per trial, identification trials (issue 14) -----------------------------------


def _hypotheses(belief_step: dict[str, Any]) -> dict[tuple[int, str], float]:
    return {(h["model_id"], h["aspect"]): h["p"] for h in belief_step["distribution"]}


def test_a_manipulate_trial_gets_one_belief_at_certainty_on_its_start(
    client: TestClient,
) -> None:
    mid = _model(client)
    t = client.post("/trials", json=trial(mid)).json()
    assert (t["kind"], t["models"], t["policy"], t["max_actions"]) == (
        "manipulate",
        None,
        None,
        None,
    )
    assert t["belief_id"] is not None
    (created,) = t["belief_history"]
    assert created["kind"] == "create"
    probs = _hypotheses(created)
    assert probs[(mid, "tool-in-view")] == 1.0
    assert sum(probs.values()) == 1.0 and created["entropy_bits"] == 0.0
    listed = client.get("/trials").json()["items"][0]
    assert listed["belief_id"] == t["belief_id"] and "belief_history" not in listed


def test_an_identify_trial_is_uniform_over_its_candidates_at_the_start_with_default_settings(
    client: TestClient,
) -> None:
    m1 = _model(client)
    m2 = int(client.post("/models", json=screwdriver("look-alike")).json()["id"])
    r = client.post("/trials", json=_identify([m2, m1], scene_object="screwdriver"))
    assert r.status_code == 201, r.text
    t = r.json()
    assert (t["kind"], t["model_id"], t["models"], t["scene_object"]) == (
        "identify",
        m2,
        [m2, m1],
        "screwdriver",
    )
    settings = (t["policy"], t["max_actions"], t["stop_entropy_bits"], t["horizon"])
    assert settings == ("entropy", 20, 0.2, 2)
    (created,) = t["belief_history"]
    probs = _hypotheses(created)
    # The robot knows where its own arm and head are: only which object it faces is unknown.
    assert len(probs) == 6
    assert {h: p for h, p in probs.items() if p > 0.0} == {
        (m2, "tool-in-view"): 0.5,
        (m1, "tool-in-view"): 0.5,
    }
    assert abs(created["model_entropy_bits"] - 1.0) < 1e-12
    assert abs(created["entropy_bits"] - 1.0) < 1e-12
    claimed = _claim(client)["trial"]
    assert claimed["models"] == [m2, m1] and claimed["policy"] == "entropy"


def _identify(models: list[int], **overrides: Any) -> dict[str, Any]:
    body = trial(0, kind="identify", models=models)
    del body["model_id"]
    return {**body, **overrides}


def test_bad_identify_trials_are_refused_naming_the_field_and_queue_nothing(
    client: TestClient, db_url: str
) -> None:
    m1 = _model(client)
    m2 = int(client.post("/models", json=screwdriver("look-alike")).json()["id"])
    before = table_dump(db_url)
    cases: list[tuple[dict[str, Any], int, str]] = [
        (_identify([m1, 999]), 404, "model"),
        (_identify([m1]), 422, "body.models"),
        (_identify([m1, m1]), 422, "models"),
        (_identify([m1, m2], policy="greedy"), 422, "body.policy"),
        (_identify([m1, m2], max_actions=0), 422, "body.max_actions"),
        (_identify([m1, m2], scene_object="no-such-object"), 422, "scene_object"),
        (_identify([m1, m2], model_id=999), 422, "model_id"),
        (_identify([m1, m2], goal="nowhere"), 422, "goal"),
        ({**_identify([m1, m2]), "kind": "manipulate"}, 422, "models"),
        (trial(m1, policy="entropy"), 422, "policy"),
        (trial(m1, kind="guess"), 422, "body.kind"),
    ]
    for body, code, field in cases:
        r = client.post("/trials", json=body)
        assert (r.status_code, r.json().get("field")) == (code, field), (body, r.text)
    r = client.post("/trials", json=_identify([m1, m2], scene_object="no-such-object"))
    assert "screwdriver" in r.json()["choices"]
    assert "entropy" in str(client.post("/trials", json=_identify([m1, m2], policy="x")).json())
    assert table_dump(db_url) == before


def test_the_worker_predicts_and_updates_the_trials_belief_under_its_lease(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    token = c["lease_token"]
    assert c["trial"]["lease_token"] == token
    r = client.post(
        f"/trials/{tid}/belief/predict", json={"lease_token": token, "action": "slide-to-beside"}
    )
    assert r.status_code == 200, r.text
    predicted = {(h["model_id"], h["aspect"]): h["p"] for h in r.json()["distribution"]}
    assert 0.0 < predicted[(mid, "hand-beside-tool")] < 1.0
    likelihoods = [
        {"model_id": mid, "aspect": "tool-in-view", "likelihood": 0.01},
        {"model_id": mid, "aspect": "hand-beside-tool", "likelihood": 0.9},
        {"model_id": mid, "aspect": "pregrasp", "likelihood": 0.09},
    ]
    r = client.post(
        f"/trials/{tid}/belief/update", json={"lease_token": token, "likelihoods": likelihoods}
    )
    assert r.status_code == 200, r.text
    assert r.json()["most_likely"]["aspect"] == "hand-beside-tool"
    steps = client.get(f"/trials/{tid}").json()["belief_history"]
    assert [s["kind"] for s in steps] == ["create", "predict", "update"]
    assert _hypotheses(steps[2]) == {
        (h["model_id"], h["aspect"]): h["p"] for h in r.json()["distribution"]
    }
    # The same belief is predicted again: the next slide starts where this one landed.
    r = client.post(
        f"/trials/{tid}/belief/predict", json={"lease_token": token, "action": "slide-to-pregrasp"}
    )
    assert _hypotheses(r.json())[(mid, "pregrasp")] > 0.5
    # Once the lease is lost (released, then claimed by another worker), updates are 409.
    client.post(f"/trials/{tid}/release", json={"lease_token": token})
    _claim(client, "w2")
    before = table_dump(db_url)
    for what, extra in (("predict", {"action": "servo"}), ("update", {"likelihoods": likelihoods})):
        r = client.post(f"/trials/{tid}/belief/{what}", json={"lease_token": token, **extra})
        assert (r.status_code, r.json()["field"]) == (409, "lease_token"), r.text
    assert table_dump(db_url) == before


def _landing(landed_in: str | None, landed_in_roa: bool = True) -> dict[str, Any]:
    body = result()
    body["edge_outcomes"][0]["landed_in"] = landed_in
    body["edge_outcomes"][0]["landed_in_roa"] = landed_in_roa
    return body


def _post_result(client: TestClient, mid: int, body: dict[str, Any]) -> Any:
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    return client.post(
        f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": body}
    )


def _edges(client: TestClient, mid: int) -> dict[str, dict[str, Any]]:
    return {
        f"{e['source']}->{e['target']}:{e['action']}": e
        for e in client.get(f"/models/{mid}/edges").json()
    }


BESIDE = "tool-in-view->hand-beside-tool:slide-to-beside"


def test_a_slide_is_booked_where_it_landed_not_by_the_funnel_after_it(
    client: TestClient,
) -> None:
    mid = _model(client)
    # The funnel after it failed, but the belief put the slide in its target: a success.
    assert _post_result(client, mid, _landing("hand-beside-tool", False)).status_code == 200
    e = _edges(client, mid)[BESIDE]
    assert (e["successes"], e["failures"]) == (1, 0)
    # It stayed at its source: the stay category.
    assert _post_result(client, mid, _landing("tool-in-view", False)).status_code == 200
    e = _edges(client, mid)[BESIDE]
    assert (e["successes"], e["failures"]) == (1, 1)
    # An older worker's failed funnel (no landed_in) books nothing.
    assert _post_result(client, mid, _landing(None, False)).status_code == 200
    e = _edges(client, mid)[BESIDE]
    assert (e["successes"], e["failures"]) == (1, 1)


def test_an_off_plan_landing_creates_the_edge_and_the_next_plan_sees_it(
    client: TestClient,
) -> None:
    mid = _model(client)
    revision = client.get(f"/models/{mid}").json()
    plan_body = {"goal": "pregrasp", "structure": "slide-slide", "start": "tool-in-view"}
    first = client.post(f"/models/{mid}/plan", json=plan_body).json()
    assert [s["action"] for s in first["steps"]] == ["slide-to-beside", "slide-to-pregrasp"]
    r = _post_result(client, mid, _landing("pregrasp"))
    assert r.status_code == 200, r.text
    edges = _edges(client, mid)
    created = edges["tool-in-view->pregrasp:slide-to-beside"]
    assert (created["successes"], created["failures"], created["errors_m"]) == (0, 0, [0.004])
    assert created["error_bound_m"] == edges[BESIDE]["error_bound_m"]
    assert (edges[BESIDE]["successes"], edges[BESIDE]["failures"]) == (0, 0)
    assert client.get(f"/models/{mid}").json() != revision
    again = client.post(f"/models/{mid}/plan", json=plan_body).json()
    assert [s["action"] for s in again["steps"]] == ["slide-to-beside"]


def test_a_landing_in_an_unknown_aspect_is_422_and_stores_nothing(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    before = table_dump(db_url)
    r = client.post(
        f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": _landing("x")}
    )
    assert (r.status_code, r.json()["field"]) == (422, "result.edge_outcomes[0].landed_in")
    assert table_dump(db_url) == before


def test_a_new_attempt_starts_from_a_fresh_belief_with_the_trials_prior(
    client: TestClient,
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    first = _claim(client)
    first_belief = first["trial"]["belief_id"]
    # An attempt that was not stepped keeps its belief.
    client.post(f"/trials/{tid}/release", json={"lease_token": first["lease_token"]})
    c = _claim(client)
    assert c["trial"]["belief_id"] == first_belief
    body = {"lease_token": c["lease_token"], "action": "slide-to-beside"}
    assert client.post(f"/trials/{tid}/belief/predict", json=body).status_code == 200
    client.post(f"/trials/{tid}/release", json={"lease_token": c["lease_token"]})
    again = _claim(client)
    assert again["trial"]["belief_id"] != first_belief
    (created,) = client.get(f"/trials/{tid}").json()["belief_history"]
    assert _hypotheses(created)[(mid, "tool-in-view")] == 1.0
    old = client.get(f"/beliefs/{first_belief}/history").json()["steps"]
    assert [s["kind"] for s in old] == ["create", "predict"]


def _step_belief(client: TestClient, tid: int, token: str, mid: int, sees: str) -> None:
    body = {"lease_token": token, "action": "slide-to-beside"}
    assert client.post(f"/trials/{tid}/belief/predict", json=body).status_code == 200
    likelihoods = [
        {"model_id": mid, "aspect": a, "likelihood": 0.9 if a == sees else 0.05}
        for a in ("tool-in-view", "hand-beside-tool", "pregrasp")
    ]
    body2 = {"lease_token": token, "likelihoods": likelihoods}
    assert client.post(f"/trials/{tid}/belief/update", json=body2).status_code == 200


@pytest.mark.parametrize(
    ("sees", "funnel_converged", "booked"),
    [
        ("tool-in-view", True, (0, 1, [])),  # stayed, though the funnel after it converged
        ("hand-beside-tool", False, (1, 0, [0.004])),  # landed, though the funnel failed
    ],
)
def test_without_landed_in_the_trials_belief_says_where_the_slide_landed(
    client: TestClient, sees: str, funnel_converged: bool, booked: tuple[int, int, list[float]]
) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    _step_belief(client, tid, c["lease_token"], mid, sees)
    body = _landing(None, funnel_converged)
    del body["edge_outcomes"][0]["landed_in"]
    r = client.post(f"/trials/{tid}/result", json={"lease_token": c["lease_token"], "result": body})
    assert r.status_code == 200, r.text
    e = _edges(client, mid)[BESIDE]
    assert (e["successes"], e["failures"], e["errors_m"]) == booked


def test_an_identify_trial_chooses_its_next_action_by_its_own_settings_under_its_lease(
    client: TestClient,
) -> None:
    m1 = _model(client)
    m2 = int(client.post("/models", json=screwdriver("look-alike")).json()["id"])
    body = _identify([m1, m2], policy="random", stop_entropy_bits=0.5, horizon=1)
    tid = client.post("/trials", json=body).json()["id"]
    c = _claim(client)
    r = client.post(f"/trials/{tid}/next-action", json={"lease_token": c["lease_token"]})
    assert r.status_code == 200, r.text
    choice = r.json()
    assert choice["policy"] == "random" and choice["stop_entropy_bits"] == 0.5
    assert choice["action"] in {"slide-to-beside", "slide-to-pregrasp", "servo"}
    assert choice["stop"] is False  # two candidates, uniform: 1 bit of model entropy
    # The same decision again (no step in between) is the same: the seed is the trial's.
    again = client.post(f"/trials/{tid}/next-action", json={"lease_token": c["lease_token"]})
    assert again.json()["action"] == choice["action"]
    client.post(f"/trials/{tid}/release", json={"lease_token": c["lease_token"]})
    r = client.post(f"/trials/{tid}/next-action", json={"lease_token": c["lease_token"]})
    assert (r.status_code, r.json()["field"]) == (409, "lease_token")


def test_a_manipulate_trial_has_no_next_action(client: TestClient) -> None:
    mid = _model(client)
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    c = _claim(client)
    r = client.post(f"/trials/{tid}/next-action", json={"lease_token": c["lease_token"]})
    assert (r.status_code, r.json()["field"]) == (422, "kind")


def test_the_generic_belief_routes_refuse_a_trials_belief(client: TestClient) -> None:
    mid = _model(client)
    t = client.post("/trials", json=trial(mid)).json()
    bid = t["belief_id"]
    likelihoods = [{"model_id": mid, "aspect": "pregrasp", "likelihood": 1.0}]
    for path, body in (
        ("update", {"likelihoods": likelihoods}),
        ("predict", {"action": "slide-to-beside"}),
    ):
        r = client.post(f"/beliefs/{bid}/{path}", json=body)
        assert r.status_code == 409, r.text
        assert r.json()["field"] == "belief_id"
        assert f"POST /trials/{t['id']}/belief/predict or /update" in r.json()["detail"]
    # Nothing was written: the history is still the creation alone.
    assert [s["kind"] for s in client.get(f"/trials/{t['id']}").json()["belief_history"]] == [
        "create"
    ]
    # A free-standing belief is stepped as before.
    free = client.post(
        "/beliefs",
        json={"models": [mid], "prior": [{"model_id": mid, "aspect": "pregrasp", "p": 1.0}]},
    )
    assert free.status_code in (200, 201), free.text
    r = client.post(f"/beliefs/{free.json()['id']}/update", json={"likelihoods": likelihoods})
    assert r.status_code == 200, r.text

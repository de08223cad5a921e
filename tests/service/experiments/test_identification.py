"""The identification experiment over the REST API on a real SQLite file: its fan-out into
identify trials, their completion through the worker protocol with hand-made identify results
(test fixtures, not measurements), the summary, the plots and the 422s for bad params."""

from __future__ import annotations

import math
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.experiments.identification_summary import (
    NOT_IDENTIFIED,
    IdentifyFacts,
    identification_summary,
)
from tests.conftest import FakeClock
from tests.service.factories import screwdriver, table_dump

OBJECTS = ("awl", "chisel", "screwdriver")  # library names: models named so are of them
ASPECTS = ("tool-in-view", "hand-beside-tool", "pregrasp")
FAVOURED, OTHER = 0.9, 0.05
# What each policy's hand-made trials do: actions executed and decision time per action, ms.
PLAN = {"entropy": (1, 10.0), "random": (3, 0.1), "pouct": (2, 50.0)}
WRONG = ("random", "awl", 0)  # (policy, scene object, seed index) identified as the chisel
ACTIONS = ("slide-to-beside", "slide-to-pregrasp", "servo")


def _models(client: TestClient) -> dict[str, int]:
    ids = {}
    for name in (*OBJECTS, "not-a-library-object"):
        r = client.post("/models", json=screwdriver(name))
        assert r.status_code == 201, r.text
        ids[name] = int(r.json()["id"])
    return ids


def _experiment(**params: Any) -> dict[str, Any]:
    return {"kind": "identification", "params": {"seeds_per_object": 2, **params}, "seed": 11}


def _observe(client: TestClient, tid: int, token: str, favoured: int, models: list[int]) -> float:
    rows = [
        {"model_id": m, "aspect": a, "likelihood": FAVOURED if m == favoured else OTHER}
        for m in models
        for a in ASPECTS
    ]
    r = client.post(
        f"/trials/{tid}/belief/update", json={"lease_token": token, "likelihoods": rows}
    )
    assert r.status_code == 200, r.text
    return float(r.json()["model_entropy_bits"])


def _run_trial(client: TestClient, ids: dict[str, int]) -> dict[str, Any]:
    """Claim the oldest trial and complete it as its policy's plan says."""
    claimed = client.post("/workers/claim", json={"worker_id": "w1", "lease_s": 30}).json()
    trial, token = claimed["trial"], claimed["lease_token"]
    tid, policy, truth = trial["id"], trial["policy"], trial["scene_object"]
    seed_index = trial["seed"] - 11
    n, ms = PLAN[policy]
    wrong = (policy, truth, seed_index) == WRONG
    favoured = ids["chisel" if wrong else truth]
    _observe(client, tid, token, favoured, trial["models"])
    actions = []
    for k in range(n):
        action = ACTIONS[k % len(ACTIONS)]
        r = client.post(
            f"/trials/{tid}/belief/predict", json={"lease_token": token, "action": action}
        )
        assert r.status_code == 200, r.text
        entropy = _observe(client, tid, token, favoured, trial["models"])
        actions.append(
            {
                "action": action,
                "model_entropy_bits": entropy,
                "decision_ms": ms,
                "expected_entropy_bits": 0.1 if policy == "entropy" else None,
            }
        )
    stop = "max_actions" if wrong else "entropy"
    body = {
        "outcome": "succeeded" if stop == "entropy" else "failed",
        "noise_profile": "realistic",
        "identification": {
            "actions": actions,
            "identified_model_id": favoured,
            "stop_reason": stop,
        },
    }
    r = client.post(f"/trials/{tid}/result", json={"lease_token": token, "result": body})
    assert r.status_code == 200, r.text
    return dict(trial)


def _p_true(updates: int, right: bool) -> float:
    """P(true object) after `updates` updates favouring one of three models."""
    hit, miss = FAVOURED**updates, OTHER**updates
    return (hit if right else miss) / (hit + 2 * miss)


def test_an_identification_experiment_runs_every_object_seed_and_policy_and_summarises(
    client: TestClient,
) -> None:
    ids = _models(client)
    r = client.post("/experiments", json=_experiment(max_actions=3))
    assert r.status_code == 201, r.text
    e = r.json()
    p = e["params"]
    candidates = [ids[o] for o in OBJECTS]  # library order; the other model is no library's
    assert (p["models"], p["scene_objects"], p["policies"]) == (
        candidates,
        list(OBJECTS),
        ["entropy", "random", "pouct"],
    )
    assert e["model_id"] == candidates[0] and e["progress"]["total"] == 3 * 2 * 3
    cases = client.get(f"/experiments/{e['id']}/cases").json()["items"]
    trials = [client.get(f"/trials/{c['trial_id']}").json() for c in cases]
    assert {t["kind"] for t in trials} == {"identify"}
    assert all(t["models"] == candidates and t["max_actions"] == 3 for t in trials)
    assert all(t["noise"]["profile"] == "realistic" for t in trials)
    # Paired: every policy runs each (object, seed) on the same trial seed.
    seeds = {(c["params"]["scene_object"], c["params"]["seed_index"]) for c in cases}
    for obj, j in seeds:
        key = {"scene_object": obj, "seed_index": j}
        paired = [
            t for c, t in zip(cases, trials, strict=True) if {k: c["params"][k] for k in key} == key
        ]
        assert {t["policy"] for t in paired} == {"entropy", "random", "pouct"}
        assert {t["seed"] for t in paired} == {11 + j}
        assert {t["scene_object"] for t in paired} == {obj}

    for _ in range(len(cases)):
        _run_trial(client, ids)
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done", done["progress"]
    s = done["summary"]
    ent, rnd, pou = (s["policies"][k] for k in ("entropy", "random", "pouct"))
    assert (ent["accuracy"], pou["accuracy"]) == (1.0, 1.0)
    assert math.isclose(rnd["accuracy"], 5 / 6) and rnd["correct"] == 5
    assert (ent["mean_actions"], rnd["mean_actions"], pou["mean_actions"]) == (1.0, 3.0, 2.0)
    assert rnd["actions_distribution"] == {"3": 6} and rnd["stopped_by_entropy"] == 5
    assert (ent["median_decision_ms"], pou["median_decision_ms"]) == (10.0, 50.0)
    assert math.isclose(s["ratios"]["actions_entropy_vs_random"], 1 / 3)
    assert math.isclose(s["ratios"]["actions_entropy_vs_pouct"], 0.5)
    assert math.isclose(s["ratios"]["decision_speedup_entropy_vs_pouct"], 5.0)
    met = [t["met"] for t in s["targets"]]
    # accuracy, vs random's actions, vs POUCT's actions: met; 5x faster than POUCT: missed.
    assert met == [True, True, True, False]
    c = rnd["confusion"]
    assert (c["rows"], c["columns"]) == (list(OBJECTS), list(OBJECTS))
    assert c["counts"] == [[1, 1, 0], [0, 2, 0], [0, 0, 2]]
    assert ent["confusion"]["counts"] == [[2, 0, 0], [0, 2, 0], [0, 0, 2]]
    # The belief over time, from each trial's belief history.
    for detail in s["cases_detail"]:
        wrong = (detail["policy"], detail["scene_object"], detail["seed_index"]) == WRONG
        n = PLAN[detail["policy"]][0]
        expected = [_p_true(k + 1, not wrong) for k in range(n + 1)]
        assert len(detail["true_object_p"]) == n + 1
        assert all(
            math.isclose(a, b, rel_tol=1e-9)
            for a, b in zip(detail["true_object_p"], expected, strict=True)
        )
    assert sorted(done["plots"]) == ["belief", "confusion"]
    for name in done["plots"]:
        r = client.get(f"/experiments/{e['id']}/plots/{name}.png")
        assert r.status_code == 200 and r.content.startswith(b"\x89PNG"), name
        assert len(r.content) > 10_000  # a drawn figure, not an empty canvas


def test_explicit_candidates_scene_objects_and_policies(client: TestClient) -> None:
    ids = _models(client)
    body = _experiment(
        models=[ids["awl"], ids["screwdriver"]],
        scene_objects=["awl"],
        policies=["random", "random"],
        seeds_per_object=3,
        trial_kind="identify-then-manipulate",
    )
    r = client.post("/experiments", json=body)
    assert r.status_code == 201, r.text
    e = r.json()
    assert e["params"]["policies"] == ["random"] and e["progress"]["total"] == 3
    assert e["params"]["candidate_objects"] == {
        str(ids["awl"]): "awl",
        str(ids["screwdriver"]): "screwdriver",
    }
    cases = client.get(f"/experiments/{e['id']}/cases").json()["items"]
    t = client.get(f"/trials/{cases[0]['trial_id']}").json()
    assert (t["kind"], t["scene_object"], t["policy"]) == (
        "identify-then-manipulate",
        "awl",
        "random",
    )


def test_a_case_the_worker_never_finished_counts_as_not_identified(
    client: TestClient, clock: FakeClock
) -> None:
    ids = _models(client)
    body = {**_experiment(models=[ids["awl"], ids["chisel"]], scene_objects=["awl"],
                          policies=["entropy"], seeds_per_object=1), "max_attempts": 1}  # fmt: skip
    e = client.post("/experiments", json=body).json()
    claimed = client.post("/workers/claim", json={"worker_id": "w1", "lease_s": 5})
    assert claimed.status_code == 200, claimed.text
    clock.advance(6)  # the lease expires with the trial's only attempt
    assert client.post("/workers/claim", json={"worker_id": "w1"}).status_code == 204
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done", done
    s = done["summary"]["policies"]["entropy"]
    assert (s["dead"], s["accuracy"], s["mean_actions"]) == (1, 0.0, None)
    assert s["confusion"]["columns"] == ["awl", "chisel", NOT_IDENTIFIED]
    assert s["confusion"]["counts"] == [[0, 0, 1]]
    for name in done["plots"]:
        assert client.get(f"/experiments/{e['id']}/plots/{name}.png").status_code == 200


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"policies": ["entropy", "greedy"]}, "params.policies.1"),
        ({"policies": []}, "params.policies"),
        ({"seeds_per_object": 0}, "params.seeds_per_object"),
        ({"seeds_per_object": 223}, "params.seeds_per_object"),  # 3 x 223 x 3 > 2000 trials
        ({"models": "one"}, "params.models"),
        ({"scene_objects": ["teapot"]}, "params.scene_objects[0]"),
        ({"scene_objects": ["tin-red"]}, "params.scene_objects[0]"),  # no candidate's object
        ({"max_actions": 0}, "params.max_actions"),
        ({"horizon": 4}, "params.horizon"),
        ({"start": "elbow"}, "params.start"),
        ({"trial_kind": "manipulate"}, "params.trial_kind"),
        ({"noise_profile": "windy"}, "params.noise_profile"),
        ({"colour": 1}, "params.colour"),
    ],
)
def test_bad_identification_params_are_422_naming_the_field_and_queue_nothing(
    client: TestClient, db_url: str, params: dict[str, Any], field: str
) -> None:
    _models(client)
    before = table_dump(db_url)
    r = client.post("/experiments", json=_experiment(**params))
    assert (r.status_code, r.json().get("field")) == (422, field), r.text
    assert table_dump(db_url) == before


def test_fewer_than_two_candidates_or_a_missing_one_queue_nothing(
    client: TestClient, db_url: str
) -> None:
    r = client.post("/experiments", json=_experiment())
    assert (r.status_code, r.json()["field"]) == (422, "params.models")  # nothing posted
    ids = _models(client)
    before = table_dump(db_url)
    for models, code, field in (
        ([ids["awl"]], 422, "params.models"),
        ([ids["awl"], ids["awl"]], 422, "params.models"),
        ([ids["awl"], 999], 404, "model"),
    ):
        r = client.post("/experiments", json=_experiment(models=models))
        assert (r.status_code, r.json().get("field")) == (code, field), r.text
    r = client.post("/experiments", json={**_experiment(), "model_id": ids["not-a-library-object"]})
    assert (r.status_code, r.json()["field"]) == (422, "model_id")
    assert table_dump(db_url) == before
    roa = {"aspect": "hand-beside-tool", "noise": "relative"}
    for kind, params in (("roa", roa), ("convergence", {})):
        r = client.post("/experiments", json={"kind": kind, "params": params})
        assert (r.status_code, r.json()["field"]) == (422, "model_id")


def _facts(policy: str, correct: bool, **kw: Any) -> IdentifyFacts:
    base: dict[str, Any] = {
        "policy": policy,
        "scene_object": "awl",
        "seed_index": 0,
        "trial_id": 1,
        "dead": False,
        "identified_object": "awl" if correct else "chisel",
        "correct": correct,
        "actions": 2,
        "stop_reason": "entropy",
        "decision_ms": (1.0, 3.0),
        "true_object_p": (0.5, 0.7, 0.9),
        "outcome": "succeeded",
        "final_error_xy_cm": 0.3,
        "manipulated": True,
        "goal_converged": True,
    }
    return IdentifyFacts(**{**base, **kw})


def test_targets_without_the_policies_they_compare_with_are_not_measured() -> None:
    s = identification_summary([_facts("entropy", True)], ["entropy"], ["awl", "chisel"], False)
    assert [t.met for t in s.targets] == [True, None, None, None]
    assert s.ratios == {} and s.policies["entropy"].median_decision_ms == 2.0


def test_identify_then_manipulate_counts_only_the_right_object_converged_within_half_a_cm() -> None:
    cases = [
        _facts("entropy", True),
        _facts("entropy", False),  # the wrong object, however well it was grasped
        _facts("entropy", True, goal_converged=False),
        _facts("entropy", True, final_error_xy_cm=0.6),
        _facts("entropy", True, final_error_xy_cm=0.5),
    ]
    s = identification_summary(cases, ["entropy"], ["awl", "chisel"], True)
    e = s.policies["entropy"]
    assert (e.manipulation_success, e.manipulation_success_rate) == (2, 0.4)
    assert s.targets[-1].met is False and s.targets[-1].unit == "fraction"
    # Only an identify-then-manipulate summary has the manipulation figures, in its JSON too.
    assert "manipulation_success" in s.model_dump(mode="json")["policies"]["entropy"]
    without = identification_summary(cases, ["entropy"], ["awl", "chisel"], False)
    assert "manipulation_success" not in without.model_dump(mode="json")["policies"]["entropy"]

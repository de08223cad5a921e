"""Beliefs over (model, aspect) hypotheses."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import planner
from planner.wire import model_from_body
from service.errors import MODEL_NOT_IN_BELIEF
from tests.service.factories import screwdriver, table_dump


@pytest.fixture
def mid(client: TestClient) -> int:
    return int(client.post("/models", json=screwdriver()).json()["id"])


def test_a_new_belief_is_uniform(client: TestClient, mid: int) -> None:
    r = client.post("/beliefs", json={"models": [mid]})
    assert r.status_code == 201
    b = r.json()
    assert [h["p"] for h in b["distribution"]] == pytest.approx([1 / 3] * 3)
    assert b["entropy_bits"] == pytest.approx(math.log2(3))
    assert b["model_entropy_bits"] == pytest.approx(0.0)
    assert client.get(f"/beliefs/{b['id']}").json() == b


def test_a_prior_is_normalised(client: TestClient, mid: int) -> None:
    prior = [{"model_id": mid, "aspect": "pregrasp", "p": 0.2}]
    b = client.post("/beliefs", json={"models": [mid], "prior": prior}).json()
    assert b["most_likely"] == {"model_id": mid, "aspect": "pregrasp", "p": 1.0}


def test_predict_moves_mass_along_the_action(client: TestClient, mid: int) -> None:
    prior = [{"model_id": mid, "aspect": "tool-in-view", "p": 1.0}]
    bid = client.post("/beliefs", json={"models": [mid], "prior": prior}).json()["id"]
    r = client.post(f"/beliefs/{bid}/predict", json={"action": "slide-to-beside"})
    assert r.status_code == 200
    dist = {h["aspect"]: h["p"] for h in r.json()["distribution"]}
    assert dist["hand-beside-tool"] > dist["tool-in-view"]
    assert client.get(f"/beliefs/{bid}").json() == r.json()


def test_update_with_an_appearance_and_with_likelihoods(client: TestClient, mid: int) -> None:
    bid = client.post("/beliefs", json={"models": [mid]}).json()["id"]
    r = client.post(f"/beliefs/{bid}/update", json={"appearance": "pregrasp", "delta": 0.1})
    assert r.status_code == 200 and r.json()["most_likely"]["aspect"] == "pregrasp"
    lik = [{"model_id": mid, "aspect": "tool-in-view", "likelihood": 1.0}]
    r = client.post(f"/beliefs/{bid}/update", json={"likelihoods": lik})
    assert r.status_code == 200 and r.json()["most_likely"]["aspect"] == "tool-in-view"


def test_an_observation_nothing_explains_is_422_and_keeps_the_belief(
    client: TestClient, mid: int, db_url: str
) -> None:
    bid = client.post("/beliefs", json={"models": [mid]}).json()["id"]
    before = table_dump(db_url)
    lik = [{"model_id": mid, "aspect": a, "likelihood": 0.0} for a in ("tool-in-view", "pregrasp")]
    r = client.post(f"/beliefs/{bid}/update", json={"likelihoods": lik})
    assert r.status_code == 422
    assert table_dump(db_url) == before


def test_bad_belief_requests(client: TestClient, mid: int) -> None:
    assert client.post("/beliefs", json={"models": [999]}).status_code == 404
    assert client.post("/beliefs", json={"models": [mid, mid]}).status_code == 422
    prior = [{"model_id": mid, "aspect": "pregrasp", "p": 1.5}]
    assert client.post("/beliefs", json={"models": [mid], "prior": prior}).status_code == 422
    other = [{"model_id": mid + 1, "aspect": "pregrasp", "p": 0.5}]
    r = client.post("/beliefs", json={"models": [mid], "prior": other})
    assert r.status_code == 422
    assert r.json()["detail"].endswith(MODEL_NOT_IN_BELIEF.format(model_id=mid + 1, known=[mid]))
    bid = client.post("/beliefs", json={"models": [mid]}).json()["id"]
    assert client.post(f"/beliefs/{bid}/predict", json={"action": "fly"}).status_code == 422
    r = client.post(f"/beliefs/{bid}/update", json={"appearance": "x", "likelihoods": []})
    assert r.status_code == 422
    assert client.get("/beliefs/999").status_code == 404


def test_next_action_between_two_models_prefers_an_informative_action(
    client: TestClient, mid: int
) -> None:
    other = screwdriver("lookalike")
    other["edges"][0]["target"] = "pregrasp"
    oid = client.post("/models", json=other).json()["id"]
    bid = client.post("/beliefs", json={"models": [mid, oid]}).json()["id"]
    r = client.post(f"/beliefs/{bid}/next-action", json={"horizon": 1})
    assert r.status_code == 200
    choice = r.json()
    assert choice["action"] in choice["candidates"]
    assert choice["expected_entropy_bits"] == min(choice["candidates"].values())


def _twins_at_rest(client: TestClient, mid: int) -> int:
    """A belief over the screwdriver and a look-alike whose slide-to-beside lands at pregrasp,
    both at tool-in-view: only slide-to-beside tells them apart."""
    other = screwdriver("lookalike")
    other["edges"][0]["target"] = "pregrasp"
    oid = client.post("/models", json=other).json()["id"]
    prior = [{"model_id": m, "aspect": "tool-in-view", "p": 0.5} for m in (mid, oid)]
    return int(client.post("/beliefs", json={"models": [mid, oid], "prior": prior}).json()["id"])


@pytest.mark.parametrize("horizon", [1, 2])
def test_the_entropy_policy_picks_the_action_that_tells_the_look_alikes_apart(
    client: TestClient, mid: int, horizon: int
) -> None:
    bid = _twins_at_rest(client, mid)
    body = {"horizon": horizon, "only_runnable": False}  # score the two that cannot run too
    r = client.post(f"/beliefs/{bid}/next-action", json=body)
    assert r.status_code == 200
    c = r.json()
    assert c["policy"] == "entropy" and c["score"] == "expected_model_entropy_bits"
    assert c["action"] == "slide-to-beside"
    assert set(c["candidates"]) == {"servo", "slide-to-beside", "slide-to-pregrasp"}
    if horizon == 1:
        # The other two leave both models where they are: the full bit stays.
        assert c["candidates"]["servo"] == pytest.approx(1.0)
        assert c["candidates"]["slide-to-pregrasp"] == pytest.approx(1.0)
    else:
        # Two steps ahead they can still be followed by slide-to-beside, one step later.
        assert c["candidates"]["servo"] > c["candidates"]["slide-to-beside"]
        assert c["candidates"]["slide-to-pregrasp"] > c["candidates"]["slide-to-beside"]
    assert c["expected_entropy_bits"] == c["candidates"]["slide-to-beside"] < 1.0
    assert c["model_entropy_bits"] == pytest.approx(1.0)
    assert c["stop"] is False and c["stop_entropy_bits"] == 0.2
    assert c["decision_ms"] > 0.0 and c["simulations"] == 0


def test_the_default_horizon_is_two(client: TestClient, mid: int) -> None:
    bid = _twins_at_rest(client, mid)
    default = client.post(f"/beliefs/{bid}/next-action", json={}).json()
    two = client.post(f"/beliefs/{bid}/next-action", json={"horizon": 2}).json()
    one = client.post(f"/beliefs/{bid}/next-action", json={"horizon": 1}).json()
    assert default["candidates"] == two["candidates"]
    assert two["expected_entropy_bits"] < one["expected_entropy_bits"]


def test_random_and_pouct_are_seeded(client: TestClient, mid: int) -> None:
    bid = _twins_at_rest(client, mid)
    url = f"/beliefs/{bid}/next-action"
    anywhere = {"policy": "random", "only_runnable": False}
    draws = [client.post(url, json={**anywhere, "seed": s}).json() for s in range(12)]
    assert {d["action"] for d in draws} == {"servo", "slide-to-beside", "slide-to-pregrasp"}
    assert draws[3] == {
        **client.post(url, json={**anywhere, "seed": 3}).json(),
        "decision_ms": draws[3]["decision_ms"],
    }
    assert draws[0]["score"] == "probability" and draws[0]["expected_entropy_bits"] is None
    assert list(draws[0]["candidates"].values()) == pytest.approx([1 / 3] * 3)
    body = {"policy": "pouct", "seed": 5, "pouct_sims": 300}
    a, b = client.post(url, json=body).json(), client.post(url, json=body).json()
    assert a["candidates"] == b["candidates"] and a["action"] == b["action"]
    assert a["score"] == "q_value" and a["simulations"] == 300


def test_only_actions_that_can_run_from_the_believed_aspect_are_proposed(
    client: TestClient, mid: int
) -> None:
    """At tool-in-view only slide-to-beside has an edge: the servo and slide-to-pregrasp would
    be "not run", so no policy proposes them."""
    bid = _twins_at_rest(client, mid)
    url = f"/beliefs/{bid}/next-action"
    for body in ({}, {"policy": "random", "seed": 1}, {"policy": "pouct", "pouct_sims": 50}):
        c = client.post(url, json=body).json()
        assert c["action"] == "slide-to-beside"
        assert set(c["candidates"]) == {"slide-to-beside"}
    every = client.post(url, json={"only_runnable": False}).json()
    assert set(every["candidates"]) == {"servo", "slide-to-beside", "slide-to-pregrasp"}


def test_a_cost_aware_decision_scores_entropy_per_second(client: TestClient, mid: int) -> None:
    """The models' actions carry no costs of their own here: each costs its kind's default
    (time_cost_s), and each score is its gain over its path's seconds."""
    bid = _twins_at_rest(client, mid)
    cost_s = {a["name"]: a["time_cost_s"] for a in client.get(f"/models/{mid}").json()["actions"]}
    url = f"/beliefs/{bid}/next-action"
    body = {"horizon": 1, "only_runnable": False}
    blind = client.post(url, json=body).json()
    aware = client.post(url, json={**body, "cost_aware": True}).json()
    assert aware["score"] == "entropy_gain_bits_per_s" and blind["expected_cost_s"] is None
    gain = {a: (1.0 - bits) / cost_s[a] for a, bits in blind["candidates"].items()}
    assert aware["candidates"] == pytest.approx(gain, abs=1e-9)
    assert gain[aware["action"]] == pytest.approx(max(gain.values()), abs=1e-12)
    assert aware["expected_cost_s"] == pytest.approx(cost_s[aware["action"]])


def test_pouct_stops_at_the_decision_time_bound(client: TestClient, mid: int) -> None:
    bid = _twins_at_rest(client, mid)
    body = {"policy": "pouct", "seed": 0, "pouct_sims": 100_000, "max_decision_ms": 30.0}
    c = client.post(f"/beliefs/{bid}/next-action", json=body).json()
    assert 0 < c["simulations"] < 100_000


def test_the_stop_test_says_stop_once_the_model_is_known(client: TestClient, mid: int) -> None:
    bid = _twins_at_rest(client, mid)
    url = f"/beliefs/{bid}/next-action"
    client.post(f"/beliefs/{bid}/predict", json={"action": "slide-to-beside"})
    for _ in range(3):
        client.post(f"/beliefs/{bid}/update", json={"appearance": "hand-beside", "delta": 0.1})
    c = client.post(url, json={}).json()
    assert c["model_entropy_bits"] < 0.2 and c["stop"] is True
    assert client.post(url, json={"stop_entropy_bits": 0.0}).json()["stop"] is False


def test_bad_next_action_requests(client: TestClient, mid: int, db_url: str) -> None:
    bid = _twins_at_rest(client, mid)
    before = table_dump(db_url)
    r = client.post(f"/beliefs/{bid}/next-action", json={"policy": "greedy"})
    assert r.status_code == 422
    assert r.json()["field"] == "body.policy"
    msg = r.json()["detail"][0]["msg"]
    assert all(p in msg for p in ("'entropy'", "'random'", "'pouct'"))
    for bad in ({"horizon": 0}, {"pouct_sims": 0}, {"max_decision_ms": 0}, {"seed": -1}):
        assert client.post(f"/beliefs/{bid}/next-action", json=bad).status_code == 422
    for name, bad, says in (
        ("sensor", "per-frame", ("'per-view'", "'per-look'")),
        ("cost_aware", "yes", ("boolean",)),
        ("only_runnable", 2, ("boolean",)),
    ):
        r = client.post(f"/beliefs/{bid}/next-action", json={name: bad})
        assert r.status_code == 422
        assert r.json()["field"] == f"body.{name}"
        assert all(word in r.json()["detail"][0]["msg"] for word in says)
    assert client.post("/beliefs/999/next-action", json={}).status_code == 404
    assert table_dump(db_url) == before


def test_every_step_of_a_belief_is_in_its_history(client: TestClient, mid: int) -> None:
    created = client.post("/beliefs", json={"models": [mid]}).json()
    bid = created["id"]
    predicted = client.post(f"/beliefs/{bid}/predict", json={"action": "slide-to-beside"}).json()
    seen = client.post(f"/beliefs/{bid}/update", json={"appearance": "hand-beside"}).json()
    lik = [{"model_id": mid, "aspect": "pregrasp", "likelihood": 0.5}]
    lik.append({"model_id": mid, "aspect": "hand-beside-tool", "likelihood": 0.1})
    updated = client.post(f"/beliefs/{bid}/update", json={"likelihoods": lik}).json()
    r = client.get(f"/beliefs/{bid}/history")
    assert r.status_code == 200
    h = r.json()
    assert h["belief_id"] == bid
    steps = h["steps"]
    assert [(s["index"], s["kind"], s["action"], s["observation"]) for s in steps] == [
        (0, "create", None, None),
        (1, "predict", "slide-to-beside", None),
        (2, "update", None, "appearance:hand-beside"),
        (3, "update", None, "likelihoods"),
    ]
    for step, belief in zip(steps, (created, predicted, seen, updated), strict=True):
        assert step["distribution"] == belief["distribution"]
        assert step["entropy_bits"] == pytest.approx(belief["entropy_bits"])
        assert step["model_entropy_bits"] == pytest.approx(belief["model_entropy_bits"])
    times = [s["at"] for s in steps]
    assert times == sorted(times)
    # A refused update adds no step.
    zero = [{"model_id": mid, "aspect": a, "likelihood": 0.0} for a in ("pregrasp",)]
    nothing = [*zero, {"model_id": mid, "aspect": "hand-beside-tool", "likelihood": 0.0}]
    nothing.append({"model_id": mid, "aspect": "tool-in-view", "likelihood": 0.0})
    assert client.post(f"/beliefs/{bid}/update", json={"likelihoods": nothing}).status_code == 422
    assert len(client.get(f"/beliefs/{bid}/history").json()["steps"]) == 4
    assert client.get("/beliefs/999/history").status_code == 404


def test_the_history_of_a_two_model_belief_shows_the_model_entropy_fall(
    client: TestClient, mid: int
) -> None:
    bid = _twins_at_rest(client, mid)
    client.post(f"/beliefs/{bid}/predict", json={"action": "slide-to-beside"})
    client.post(f"/beliefs/{bid}/update", json={"appearance": "pregrasp"})
    bits = [s["model_entropy_bits"] for s in client.get(f"/beliefs/{bid}/history").json()["steps"]]
    assert bits[0] == pytest.approx(1.0) and bits[1] == pytest.approx(1.0)
    assert bits[2] < 0.5


def _viewer(name: str, colour: str) -> dict[str, Any]:
    """A head that looks at view-a (this model's colour) or view-b (grey) and back home."""
    aspect = {"epsilon_radius_m": 0.002, "roa_radius_m": 0.0}
    look = {"kind": "slide", "controller": "head_viewpoint"}
    edges = [("rest", "view-a", "look-a"), ("rest", "view-b", "look-b")]
    edges += [("view-a", "rest", "home"), ("view-b", "rest", "home")]
    return {
        "name": name,
        "aspects": [
            {**aspect, "name": "rest", "appearance": "grey"},
            {**aspect, "name": "view-a", "appearance": colour},
            {**aspect, "name": "view-b", "appearance": "grey"},
        ],
        "actions": [{**look, "name": a} for a in ("look-a", "look-b", "home")],
        "edges": [
            {"source": a, "target": b, "action": act, "error_bound_m": 0.01} for a, b, act in edges
        ],
    }


def test_next_action_counts_the_views_the_beliefs_history_has_seen(client: TestClient) -> None:
    """An ambiguous look at view-a, then home: the entropy policy's per-view sensor (asked for:
    per-look is the default) knows view-a was seen, because the service passes the belief's
    updates as its history."""
    ids = [
        client.post("/models", json=_viewer(n, c)).json()["id"]
        for n, c in (("A", "red"), ("B", "blue"))
    ]
    prior = [{"model_id": m, "aspect": "rest", "p": 0.5} for m in ids]
    bid = client.post("/beliefs", json={"models": ids, "prior": prior}).json()["id"]
    flat = [
        {"model_id": m, "aspect": a, "likelihood": 1.0}
        for m in ids
        for a in ("rest", "view-a", "view-b")
    ]
    for action in ("look-a", "home"):
        assert client.post(f"/beliefs/{bid}/predict", json={"action": action}).status_code == 200
        assert client.post(f"/beliefs/{bid}/update", json={"likelihoods": flat}).status_code == 200
    asked = {"horizon": 1, "sensor": "per-view"}
    got = client.post(f"/beliefs/{bid}/next-action", json=asked).json()

    bodies = {m: client.get(f"/models/{m}").json() for m in ids}
    names = {m: body["name"] for m, body in bodies.items()}
    models = [model_from_body(body) for body in bodies.values()]
    steps = client.get(f"/beliefs/{bid}/history").json()["steps"]

    def belief(step: dict[str, Any]) -> planner.Belief:
        hyps = tuple((names[d["model_id"]], d["aspect"]) for d in step["distribution"])
        return planner.Belief(hyps, np.array([d["p"] for d in step["distribution"]]))

    updates = tuple(belief(st) for st in steps if st["kind"] == "update")
    assert len(updates) == 2
    with_history = planner.choose_action(
        updates[-1], models, horizon=1, sensor="per-view", history=updates
    )
    without = planner.choose_action(updates[-1], models, horizon=1, sensor="per-view")
    assert got["candidates"] == pytest.approx(dict(with_history.candidates), abs=1e-12)
    # Without the history look-a would promise to tell red from blue; with it, it is a repeat.
    assert without.action == "look-a"
    assert with_history.candidates["look-a"] > without.candidates["look-a"] + 0.1

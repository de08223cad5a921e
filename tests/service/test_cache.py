"""The per-version caches (GET /models/{id} bodies, compiled planner models) are never stale.

Each test warms the caches, changes the model through the API (or through a second service
over the same database file, as a second uvicorn worker would) and compares the next read with
a reference built straight from the database rows.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient

from db import repo
from service import operations as ops
from tests.conftest import FakeClock
from tests.service.factories import chain_model, observation, result, screwdriver, trial


def reference(client: TestClient, model_id: int) -> dict[str, Any]:
    """The model body built from the rows, bypassing every cache."""
    with client.app.state.sessions.read.begin() as session:  # type: ignore[attr-defined]
        body = ops.model_out(session, repo.get_model(session, model_id)).model_dump_json()
    out: dict[str, Any] = json.loads(body)
    return out


def read(client: TestClient, model_id: int) -> dict[str, Any]:
    r = client.get(f"/models/{model_id}")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/json"
    out: dict[str, Any] = r.json()
    return out


@pytest.fixture
def mid(client: TestClient) -> int:
    return int(client.post("/models", json=screwdriver()).json()["id"])


def test_a_cached_model_read_is_the_same_body_as_the_first(client: TestClient, mid: int) -> None:
    first = client.get(f"/models/{mid}")
    second = client.get(f"/models/{mid}")
    assert first.content == second.content
    assert first.json() == reference(client, mid)


def _add_aspect(c: TestClient, mid: int) -> None:
    body = {"name": "extra", "epsilon_radius_m": 0.002, "roa_radius_m": 0.01, "appearance": "x"}
    assert c.post(f"/models/{mid}/aspects", json=body).status_code == 201


def _patch_aspect(c: TestClient, mid: int) -> None:
    r = c.patch(f"/models/{mid}/aspects/pregrasp", json={"roa_radius_m": 0.007})
    assert r.status_code == 200, r.text


def _add_edge(c: TestClient, mid: int) -> None:
    edge = {
        "source": "pregrasp",
        "target": "tool-in-view",
        "action": "slide-to-beside",
        "error_bound_m": 0.01,
    }
    assert c.post(f"/models/{mid}/edges", json=edge).status_code == 201


def _first_edge(c: TestClient, mid: int) -> int:
    return int(c.get(f"/models/{mid}/edges").json()[0]["id"])


def _patch_edge(c: TestClient, mid: int) -> None:
    r = c.patch(f"/models/{mid}/edges/{_first_edge(c, mid)}", json={"error_bound_m": 0.012})
    assert r.status_code == 200, r.text


def _delete_edge(c: TestClient, mid: int) -> None:
    assert c.delete(f"/models/{mid}/edges/{_first_edge(c, mid)}").status_code == 204


def _put_observation(c: TestClient, mid: int) -> None:
    r = c.put(f"/models/{mid}/aspects/pregrasp/observation", json=observation())
    assert r.status_code == 200, r.text


def _accept_result(c: TestClient, mid: int) -> None:
    tid = c.post("/trials", json=trial(mid)).json()["id"]
    claim = c.post("/workers/claim", json={"worker_id": "w1"}).json()
    body = {"lease_token": claim["lease_token"], "result": result(error_m=0.004)}
    assert c.post(f"/trials/{tid}/result", json=body).status_code == 200


CHANGES: dict[str, Callable[[TestClient, int], None]] = {
    "add an aspect": _add_aspect,
    "patch an aspect": _patch_aspect,
    "add an edge": _add_edge,
    "patch an edge": _patch_edge,
    "delete an edge": _delete_edge,
    "put an observation": _put_observation,
    "accept a trial result (edge statistics)": _accept_result,
}


@pytest.mark.parametrize("change", list(CHANGES))
def test_a_model_read_after_a_change_shows_the_change(
    client: TestClient, mid: int, change: str
) -> None:
    before = read(client, mid)
    read(client, mid)  # now surely cached
    CHANGES[change](client, mid)
    after = read(client, mid)
    assert after != before
    assert after == reference(client, mid)


@pytest.mark.parametrize("change", list(CHANGES))
def test_a_second_service_over_the_same_database_never_serves_a_stale_model(
    make_client: Callable[..., TestClient], change: str
) -> None:
    """Caches are per process: a change written by another process must still show."""
    a, b = make_client(), make_client()
    mid = int(a.post("/models", json=screwdriver()).json()["id"])
    before = read(a, mid)
    assert read(b, mid) == before
    CHANGES[change](b, mid)
    assert read(a, mid) == reference(a, mid) != before


def test_put_observation_marks_the_aspect_in_a_cached_model(client: TestClient, mid: int) -> None:
    assert not any(a["has_observation"] for a in read(client, mid)["aspects"])
    _put_observation(client, mid)
    observed = {a["name"]: a["has_observation"] for a in read(client, mid)["aspects"]}
    assert observed == {"tool-in-view": False, "hand-beside-tool": False, "pregrasp": True}


def test_a_deleted_model_is_404_and_a_new_model_with_its_id_is_read_fresh(
    make_client: Callable[..., TestClient], clock: FakeClock
) -> None:
    a, b = make_client(), make_client()
    mid = int(a.post("/models", json=screwdriver("first")).json()["id"])
    assert read(a, mid)["name"] == "first"
    assert read(b, mid)["name"] == "first"
    assert a.delete(f"/models/{mid}").status_code == 204
    assert a.get(f"/models/{mid}").status_code == 404
    clock.advance(1.0)
    again = int(a.post("/models", json=chain_model("second", 3)).json()["id"])
    # SQLite hands out the deleted highest id again; either way the read must be the new model.
    assert read(a, again)["name"] == "second"
    assert read(b, again) == reference(b, again)
    assert b.get(f"/models/{mid}").status_code == (404 if again != mid else 200)


def test_a_belief_update_after_an_edge_is_added_uses_the_new_edge(client: TestClient) -> None:
    """Belief writes take the compiled model from the cache: it must follow the revision."""
    mid = int(client.post("/models", json=chain_model("chain", 3)).json()["id"])
    prior = [{"model_id": mid, "aspect": "a2", "p": 1.0}]
    bid = client.post("/beliefs", json={"models": [mid], "prior": prior}).json()["id"]
    plan = {"goal": "a2", "structure": "slide-slide", "start": "a0"}
    assert client.post(f"/models/{mid}/plan", json=plan).status_code == 200  # cache the model
    stay = client.post(f"/beliefs/{bid}/predict", json={"action": "slide"}).json()
    assert stay["most_likely"]["aspect"] == "a2"  # no slide out of a2 yet
    edge = {"source": "a2", "target": "a0", "action": "slide", "error_bound_m": 0.001}
    assert client.post(f"/models/{mid}/edges", json=edge).status_code == 201
    moved = client.post(f"/beliefs/{bid}/predict", json={"action": "slide"}).json()
    p = {h["aspect"]: h["p"] for h in moved["distribution"]}
    assert p["a0"] > 0.5, moved


def test_a_compiled_model_the_cache_lets_go_of_leaves_the_planner_cache_too() -> None:
    # Otherwise every replaced version's plan graph stays alive in planner.cache.
    import planner
    from planner.cache import cached
    from service.cache import ModelCache

    models = ModelCache(size=1)
    old, new, other = (planner.screwdriver_model() for _ in range(3))
    for m in (old, new, other):
        cached("t-released", (m,), lambda: "built")
    models.put(1, "v1", old)
    models.put(1, "v2", new)  # replaces old
    models.put(2, "v1", other)  # evicts new
    assert cached("t-released", (old,), lambda: "rebuilt") == "rebuilt"
    assert cached("t-released", (new,), lambda: "rebuilt") == "rebuilt"
    assert cached("t-released", (other,), lambda: "rebuilt") == "built"
    models.drop(2)
    assert cached("t-released", (other,), lambda: "rebuilt") == "rebuilt"

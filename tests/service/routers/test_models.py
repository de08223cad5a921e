"""POST/GET/DELETE /models, and the bad inputs every write must refuse without side effects."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

from db.repo import DUPLICATE_MODEL, MODEL_BUSY
from planner.objects import load_object, object_to_wire
from service.errors import BODY_TOO_LARGE, UNKNOWN_QUERY
from tests.service.factories import chain_model, screwdriver, table_dump, trial


def test_create_then_get_returns_the_model_with_ids_and_no_observations(
    client: TestClient,
) -> None:
    r = client.post("/models", json=screwdriver())
    assert r.status_code == 201, r.text
    model = r.json()
    assert [a["name"] for a in model["aspects"]] == ["tool-in-view", "hand-beside-tool", "pregrasp"]
    assert all(a["has_observation"] is False for a in model["aspects"])
    assert {e["action"] for e in model["edges"]} == {"slide-to-beside", "slide-to-pregrasp"}
    assert all(isinstance(e["id"], int) for e in model["edges"])
    got = client.get(f"/models/{model['id']}").json()
    assert got == model


def test_list_models_pages_and_counts(client: TestClient) -> None:
    for i in range(3):
        assert client.post("/models", json=chain_model(f"m{i}", 4)).status_code == 201
    page = client.get("/models", params={"limit": 2, "offset": 1}).json()
    assert page["total"] == 3
    assert [m["name"] for m in page["items"]] == ["m1", "m2"]
    assert page["items"][0] == {"id": 2, "name": "m1", "aspects": 4, "edges": 3}


def test_a_duplicate_model_name_is_a_conflict(client: TestClient) -> None:
    client.post("/models", json=screwdriver())
    r = client.post("/models", json=screwdriver())
    assert r.status_code == 409
    assert r.json()["detail"] == DUPLICATE_MODEL.format(name="screwdriver")


def test_a_duplicate_aspect_name_inside_one_model_is_a_conflict(client: TestClient) -> None:
    body = screwdriver()
    body["aspects"].append(dict(body["aspects"][0]))
    r = client.post("/models", json=body)
    assert r.status_code == 409
    assert "duplicate name 'tool-in-view'" in r.json()["detail"]


def test_unknown_model_id_is_404(client: TestClient) -> None:
    assert client.get("/models/999").status_code == 404
    assert client.delete("/models/999").status_code == 404


def _with(body: dict[str, Any], path: list[Any], value: Any) -> dict[str, Any]:
    target: Any = body
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return body


BAD_BODIES: dict[str, tuple[list[Any], Any, str]] = {
    "negative roa radius": (["aspects", 0, "roa_radius_m"], -0.1, "roa_radius_m"),
    "negative epsilon": (["aspects", 1, "epsilon_radius_m"], -1.0, "epsilon_radius_m"),
    "string radius": (["aspects", 1, "epsilon_radius_m"], "0.1", "epsilon_radius_m"),
    "unknown kind": (["actions", 0, "kind"], "teleport", "kind"),
    "edge to unknown aspect": (["edges", 0, "target"], "nowhere", "edges[0].target"),
    "edge with unknown action": (["edges", 1, "action"], "fly", "edges[1].action"),
    "negative successes": (["edges", 0, "successes"], -1, "successes"),
    "name with a slash": (["name"], "a/b", "name"),
    "empty aspects": (["aspects"], [], "aspects"),
}


@pytest.mark.parametrize("case", list(BAD_BODIES), ids=list(BAD_BODIES))
def test_invalid_model_bodies_are_422_naming_the_field_and_change_nothing(
    client: TestClient, db_url: str, case: str
) -> None:
    path, value, field = BAD_BODIES[case]
    before = table_dump(db_url)
    r = client.post("/models", json=_with(screwdriver(), path, value))
    assert r.status_code == 422, r.text
    assert field in json.dumps(r.json())
    assert table_dump(db_url) == before


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_422(client: TestClient, db_url: str, literal: str) -> None:
    before = table_dump(db_url)
    text = json.dumps(screwdriver()).replace(
        '"error_bound_m": 0.015', f'"error_bound_m": {literal}'
    )
    r = client.post("/models", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["field"] == "body.edges.0.error_bound_m"
    assert table_dump(db_url) == before


def test_malformed_json_is_422_with_the_position(client: TestClient) -> None:
    r = client.post("/models", content=b'{"name": ', headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"][0]["type"] == "json_invalid"


def test_a_body_over_the_limit_is_413(make_client: Any, db_url: str) -> None:
    client = make_client(max_body_bytes=1000)
    body = screwdriver()
    body["description"] = "x" * 2000
    before = table_dump(db_url)
    r = client.post("/models", json=body)
    assert r.status_code == 413
    assert r.json()["detail"] == BODY_TOO_LARGE.format(limit=1000)
    assert table_dump(db_url) == before


def test_a_chunked_body_over_the_limit_is_413(make_client: Any) -> None:
    client = make_client(max_body_bytes=1000)

    def chunks() -> Any:
        for _ in range(5):
            yield b" " * 400

    r = client.post("/models", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


def test_deleting_a_model_with_queued_trials_is_409_and_keeps_it(
    client: TestClient, db_url: str
) -> None:
    mid = client.post("/models", json=screwdriver()).json()["id"]
    assert client.post("/trials", json=trial(mid)).status_code == 201
    before = table_dump(db_url)
    r = client.delete(f"/models/{mid}")
    assert r.status_code == 409
    assert r.json()["detail"] == MODEL_BUSY.format(model_id=mid, n=1)
    assert table_dump(db_url) == before


def test_deleting_a_candidate_of_a_queued_identify_trial_is_409_and_keeps_it(
    client: TestClient, db_url: str
) -> None:
    first = client.post("/models", json=screwdriver()).json()["id"]
    other = client.post("/models", json=screwdriver("look-alike")).json()["id"]
    body = {**trial(first), "kind": "identify", "models": [first, other]}
    del body["model_id"]
    assert client.post("/trials", json=body).status_code == 201, body
    before = table_dump(db_url)
    r = client.delete(f"/models/{other}")
    assert r.status_code == 409
    assert r.json()["detail"] == MODEL_BUSY.format(model_id=other, n=1)
    assert table_dump(db_url) == before


def test_deleting_a_model_removes_its_rows(client: TestClient, db_url: str) -> None:
    before = table_dump(db_url)
    mid = client.post("/models", json=screwdriver()).json()["id"]
    assert client.delete(f"/models/{mid}").status_code == 204
    assert client.get(f"/models/{mid}").status_code == 404
    assert table_dump(db_url) == before


def test_an_unknown_query_parameter_is_422(client: TestClient) -> None:
    r = client.get("/models", params={"limt": 5})
    assert r.status_code == 422
    assert r.json()["detail"] == "query: " + UNKNOWN_QUERY.format(
        names=["limt"], known="limit, offset"
    )


def test_a_wrong_method_lists_every_allowed_one(client: TestClient) -> None:
    r = client.put("/models/1")
    assert r.status_code == 405
    assert r.headers["allow"] == "DELETE, GET"


def test_settings_default_to_a_sqlite_file_in_the_working_directory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from service.settings import Settings

    monkeypatch.delenv("ATG_DATABASE_URL", raising=False)
    assert Settings().database_url == "sqlite:///./atg.db"
    monkeypatch.setenv("ATG_DATABASE_URL", "sqlite:////tmp/x.db")
    monkeypatch.setenv("ATG_MAX_BODY_BYTES", "123")
    assert Settings().database_url == "sqlite:////tmp/x.db"
    assert Settings().max_body_bytes == 123


# --- the model remembers its object (issue 13) -------------------------------------------------


def _spec_wire() -> dict[str, Any]:
    return object_to_wire(load_object("screwdriver"))


def test_a_model_stores_its_object_spec_and_returns_it_unchanged(client: TestClient) -> None:
    wire = _spec_wire()
    r = client.post("/models", json={**screwdriver(), "object": wire})
    assert r.status_code == 201, r.text
    assert r.json()["object"] == wire
    got = client.get(f"/models/{r.json()['id']}").json()
    assert got["object"] == wire and got == r.json()
    # A model posted without one (older clients, models built before) reads null.
    plain = client.post("/models", json=screwdriver("plain")).json()
    assert plain["object"] is None
    assert client.get(f"/models/{plain['id']}").json()["object"] is None


def _bad_objects() -> list[tuple[dict[str, Any], str]]:
    unknown_key = {**_spec_wire(), "colour": "red"}
    zero_size = _spec_wire()
    zero_size["parts"][0]["size_m"][0] = 0.0
    text_mass = {**_spec_wire(), "mass_kg": "0.1"}
    no_mesh = _spec_wire()
    no_mesh["parts"][0] = {"name": "handle", "type": "mesh"}
    return [
        (unknown_key, "object.colour"),
        (zero_size, "object.parts.0.size_m.0"),
        (text_mass, "object.mass_kg"),
        (no_mesh, "object.parts.0"),
    ]


@pytest.mark.parametrize("case", range(4))
def test_a_bad_object_spec_is_422_naming_its_field_and_stores_nothing(
    client: TestClient, db_url: str, case: int
) -> None:
    bad, field = _bad_objects()[case]
    before = table_dump(db_url)
    r = client.post("/models", json={**screwdriver(), "object": bad})
    assert (r.status_code, r.json()["field"]) == (422, field), r.text
    assert r.json()["detail"].startswith(field)
    assert table_dump(db_url) == before

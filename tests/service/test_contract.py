"""The service speaks planner.contract and nothing else: every route's body and answer are the
contract's models, the answers it sends are exactly what those models dump, and a result with
every field set survives the round trip. A field added to, removed from or renamed in a model
without the other side fails here."""

from __future__ import annotations

import base64
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import BaseModel

from planner import contract
from tests.service import factories as f

# Routes that answer with bytes (PNG images, WebM videos), or a page of HTML (the browser view).
NOT_JSON = (".png", "/video", "/ui", "/docs", "/redoc", "/openapi")


def _contract_model(name: str) -> type[BaseModel] | None:
    model = getattr(contract, name.removesuffix("-Input").removesuffix("-Output"), None)
    if isinstance(model, type) and issubclass(model, BaseModel):
        return model
    return None


def _json_schema(content: dict[str, Any]) -> dict[str, Any] | None:
    return content.get("application/json", {}).get("schema")


def test_every_json_route_takes_and_answers_contract_models(client: TestClient) -> None:
    """Every request body and every success answer of the OpenAPI document is a contract
    model (or a list of one), never a free-form object."""
    document = client.get("/openapi.json").json()
    checked = 0
    for path, methods in document["paths"].items():
        if any(part in path for part in NOT_JSON):
            continue
        for method, op in methods.items():
            schemas = []
            if "requestBody" in op:
                schemas.append(_json_schema(op["requestBody"]["content"]))
            for status, answer in op["responses"].items():
                if status.startswith("2") and status != "204":
                    schemas.append(_json_schema(answer.get("content", {})))
            for schema in schemas:
                assert schema is not None, (method, path)
                refs = _schema_refs(schema)
                assert refs and all(_contract_model(r) for r in refs), (method, path, schema)
            checked += 1
    assert checked >= 30  # every resource's routes, not a handful


def _schema_refs(node: Any) -> set[str]:
    if isinstance(node, dict):
        found = {node["$ref"].rsplit("/", 1)[-1]} if "$ref" in node else set()
        return found.union(*(_schema_refs(v) for v in node.values()))
    if isinstance(node, list):
        return set().union(*(_schema_refs(v) for v in node))
    return set()


def test_the_openapi_components_are_the_contract_models(client: TestClient) -> None:
    """Each schema the OpenAPI document names is a contract model whose fields it lists; the
    stored result is typed all the way down (no free-form list of objects for its steps)."""
    document = client.get("/openapi.json").json()
    components: dict[str, Any] = document["components"]["schemas"]
    for name, schema in components.items():
        model = _contract_model(name)
        if model is None:
            continue  # FastAPI's own (HTTPValidationError) or an enum
        by_alias = {f.alias or n for n, f in model.model_fields.items()}
        assert set(schema.get("properties", {})) == by_alias, name
    result = components.get("TrialResultOut") or components["TrialResultOut-Output"]
    assert "StepResultOut" in _schema_refs(result["properties"]["steps"])
    assert "IdentificationOut" in _schema_refs(result["properties"]["identification"])


# Every field of a trial result, each set to a value other than its default, written out here
# (not built through the model) so that the model and this body are two independent statements.
FULL_FUNNEL_STEP: dict[str, Any] = {
    "index": 1,
    "kind": "funnel",
    "action": "servo",
    "aspect": "hand-beside-tool",
    "converged": True,
    "iterations": 12,
    "error_xy_cm": 0.1,
    "most_likely_aspect": "hand-beside-tool",
    "records": [[1.5, 40.0, 0.01], [None, 0.0, 0.0]],
    "max_contact_force_n": 0.5,
    "tool_displacement_cm": 0.01,
    "error_cm": 0.2,
    "start_error_cm": 1.2,
    "start_error_xy_cm": 1.1,
    "max_excursion_cm": 0.4,
    "diverged": False,
    "guard_stopped": False,
    "guard_retries": 1,
    "stop": "converged",
}


def _full_result() -> dict[str, Any]:
    body = f.result()
    body["steps"] = [{**body["steps"][0], "guard_retries": 2}, FULL_FUNNEL_STEP]
    body.update(
        noise_profile="realistic",
        tool_out_of_stand=False,
        replans={"count": 0, "max": 3},
        start_unreachable=False,
        reason="a reason",
        final_error_xy_cm=0.1,
        video=f.b64(f.webm_bytes()),
    )
    return body


def test_a_result_with_every_field_set_comes_back_as_posted(
    client: TestClient, claim: Callable[..., dict[str, Any]]
) -> None:
    posted = _full_result()
    # The body names every field of the result and of a step: a field the model gains is missing
    # here, a field it loses is refused (the request models forbid unknown keys).
    # (identification and grasp need other trial kinds: their own tests below and elsewhere.)
    not_here = {"identification", "images", "grasp"}
    assert set(posted) >= set(contract.TrialResultIn.model_fields) - not_here
    assert set(FULL_FUNNEL_STEP) == set(contract.StepResult.model_fields)
    trial, token = claim()
    answer = client.post(f"/trials/{trial}/result", json={"lease_token": token, "result": posted})
    assert answer.status_code == 200, answer.text
    stored = client.get(f"/trials/{trial}").json()["result"]
    for key, value in posted.items():
        if key in ("steps", "edge_outcomes"):
            for sent, got in zip(value, stored[key], strict=True):
                assert {k: got[k] for k in sent} == sent, key
        elif key == "images":
            assert stored[key] == sorted(value)  # names: the bytes are GET .../images/{name}.png
        elif key == "video":
            assert stored[key] == "video/webm"  # its type: the bytes are GET .../video
            assert client.get(f"/trials/{trial}/video").content == base64.b64decode(value)
        else:
            assert stored[key] == value, key


def test_a_grasp_trials_result_with_every_grasp_field_set_comes_back_as_posted(
    client: TestClient,
) -> None:
    grasp = f.grasp_result()
    assert set(grasp) == set(contract.GraspResult.model_fields)
    assert set(grasp["robot_verdict"]) == set(contract.RobotVerdict.model_fields)
    model = client.post("/models", json=f.grasping())
    assert model.status_code == 201, model.text
    body = f.trial(model.json()["id"], kind="grasp", goal="placed", noise={})
    assert client.post("/trials", json=body).status_code == 201
    claimed = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    trial, token = claimed["trial"]["id"], claimed["lease_token"]
    posted = {**_full_result(), "edge_outcomes": [], "grasp": grasp}
    answer = client.post(f"/trials/{trial}/result", json={"lease_token": token, "result": posted})
    assert answer.status_code == 200, answer.text
    got = client.get(f"/trials/{trial}").json()
    assert got["result"]["grasp"] == grasp
    assert contract.TrialOut.model_validate(got).model_dump(mode="json") == got
    shown = client.get(f"/models/{model.json()['id']}").json()
    assert contract.ModelOut.model_validate(shown).model_dump(mode="json") == shown


def test_a_result_field_the_model_does_not_know_is_a_422_naming_it(
    client: TestClient, claim: Callable[..., dict[str, Any]]
) -> None:
    trial, token = claim()
    body = _full_result()
    body["steps"][1] = {**FULL_FUNNEL_STEP, "converged_at": 3}
    answer = client.post(f"/trials/{trial}/result", json={"lease_token": token, "result": body})
    assert answer.status_code == 422
    assert "result.steps.1.converged_at" in answer.text


@pytest.fixture
def claim(client: TestClient) -> Callable[..., tuple[int, str]]:
    def make() -> tuple[int, str]:
        model = client.post("/models", json=f.screwdriver())
        assert model.status_code == 201, model.text
        created = client.post("/trials", json=f.trial(model.json()["id"]))
        assert created.status_code == 201, created.text
        claimed = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30})
        assert claimed.status_code == 200, claimed.text
        return int(claimed.json()["trial"]["id"]), str(claimed.json()["lease_token"])

    return make


@pytest.mark.parametrize(
    ("path", "model"),
    [
        ("/models/{model}", contract.ModelOut),
        ("/models", contract.ModelList),
        ("/models/{model}/aspects", None),
        ("/trials/{trial}", contract.TrialOut),
        ("/trials", contract.TrialList),
        ("/healthz", contract.Health),
    ],
)
def test_each_answer_is_exactly_what_its_model_dumps(
    client: TestClient,
    claim: Callable[..., tuple[int, str]],
    path: str,
    model: type[BaseModel] | None,
) -> None:
    """Hot routes serialise their answers themselves (routers.json_response): what they send
    must be what the documented model sends, key for key."""
    trial, token = claim()
    client.post(f"/trials/{trial}/result", json={"lease_token": token, "result": _full_result()})
    model_id = client.get(f"/trials/{trial}").json()["model_id"]
    body = client.get(path.format(model=model_id, trial=trial)).json()
    if model is None:
        for item in body:
            assert contract.AspectOut.model_validate(item).model_dump(mode="json") == item
        return
    assert model.model_validate(body).model_dump(mode="json") == body

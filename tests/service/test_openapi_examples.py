"""Every example in the OpenAPI document is a body its own schema accepts."""

from __future__ import annotations

import json
from typing import Any

from fastapi.testclient import TestClient
from pydantic import BaseModel

from planner import contract as schemas
from planner.contract import experiments as experiment_schemas
from planner.examples import screwdriver_model
from planner.wire import model_from_body


def _schema_class(name: str) -> type[BaseModel]:
    for module in (schemas, experiment_schemas):
        cls = getattr(module, name, None)
        if isinstance(cls, type) and issubclass(cls, BaseModel):
            return cls
    raise AssertionError(f"no schema class named {name}")


def test_every_component_example_validates_against_its_schema(client: TestClient) -> None:
    components: dict[str, Any] = client.get("/openapi.json").json()["components"]["schemas"]
    checked = []
    for name, component in components.items():
        for example in component.get("examples", []):
            _schema_class(name).model_validate_json(json.dumps(example))
            checked.append(name)
    # The request bodies with a documented example, each checked above.
    assert {"AspectIn", "EdgeIn", "ModelIn", "PlanIn", "TrialIn", "ExperimentIn"} <= set(checked)


def test_the_model_example_is_the_papers_model_and_posts(client: TestClient) -> None:
    example = client.get("/openapi.json").json()["components"]["schemas"]["ModelIn"]["examples"][0]
    assert model_from_body(example) == screwdriver_model()
    assert client.post("/models", json=example).status_code == 201

"""A Fetch model's inspection signature on the wire (decision 0050): its inspect action's
parameters, stored with the model in one transaction and read back as posted; a bad one is a
422 that names the parameter, and stores nothing."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner.inspection import BandView, Signature, signature_from_parameters, signature_parameters
from tests.service.factories import grasping, table_dump

SIGNATURE = Signature(
    (-math.pi / 2.0, -math.pi / 3.0),
    (BandView(0.0061, (0.4, 0.35, 0.25), 120), BandView(0.0, None, 3)),
)


def inspecting(parameters: dict[str, Any]) -> dict[str, Any]:
    """The grasping screwdriver with an inspect edge lifted -> inspected carrying parameters."""
    body = grasping("screwdriver-inspect")
    body["aspects"].append(
        {"name": "inspected", "epsilon_radius_m": 0.002, "roa_radius_m": 0.0,
         "appearance": "screwdriver"}
    )  # fmt: skip
    body["actions"].append({"name": "inspect", "kind": "inspect", "parameters": parameters})
    body["edges"].append(
        {"source": "lifted", "target": "inspected", "action": "inspect", "error_bound_m": 0.0}
    )
    return body


def test_a_fetch_model_carries_its_signature_through_post_and_get(client: TestClient) -> None:
    r = client.post("/models", json=inspecting(signature_parameters(SIGNATURE)))
    assert r.status_code == 201, r.text
    got = client.get(f"/models/{r.json()['id']}").json()
    inspect = next(a for a in got["actions"] if a["kind"] == "inspect")
    assert signature_from_parameters(inspect["parameters"]) == SIGNATURE
    assert inspect["time_cost_s"] == 4.0


def _bad(key: str, value: float | None) -> dict[str, float]:
    params = signature_parameters(SIGNATURE)
    if value is None:
        del params[key]
    else:
        params[key] = value
    return params


BAD = {
    "negative width": (_bad("width_0_m", -0.001), "width_0_m"),
    "width beyond the band": (_bad("width_1_m", 0.5), "width_1_m"),
    "missing width": (_bad("width_1_m", None), "width_1_m"),
    "chroma not summing to 1": (_bad("chroma_0_r", 0.9), "chroma_0_r"),
    "one chroma channel missing": (_bad("chroma_0_b", None), "chroma_0_b"),
    "fractional points": (_bad("points_0", 2.5), "points_0"),
    "unknown key": ({**signature_parameters(SIGNATURE), "colour_0": 1.0}, "colour_0"),
    "turn out of range": (_bad("turn_0_rad", 7.0), "turn_0_rad"),
    "no signature": ({}, "parameters"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_a_bad_signature_is_422_naming_the_parameter_and_stores_nothing(
    client: TestClient, db_url: str, case: str
) -> None:
    params, field = BAD[case]
    before = table_dump(db_url)
    r = client.post("/models", json=inspecting(params))
    assert r.status_code == 422, r.text
    text = json.dumps(r.json())
    assert f"parameters.{field}" in text and '"actions"' in text, text
    assert table_dump(db_url) == before

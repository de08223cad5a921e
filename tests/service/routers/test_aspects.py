"""Aspects, edges, observations and Jacobians of a model.

An aspect's calibration (probe-gn J_v, static keypoints, thresholds): stored, read, shown in
the model, deleted by a new observation, and bad bodies refused without a write.
"""

from __future__ import annotations

import base64
import copy
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from db.repo import ASPECT_IN_USE, DUPLICATE_ASPECT
from service.errors import BAD_BASE64, DEPTH_SIZE, JACOBIAN_SHAPE, STATIC_DUPLICATE, STATIC_KEYPOINT
from tests.service.factories import (
    b64,
    calibration,
    observation,
    png_bytes,
    screwdriver,
    table_dump,
)


@pytest.fixture
def mid(client: TestClient) -> int:
    return int(client.post("/models", json=screwdriver()).json()["id"])


NEW_ASPECT = {"name": "grasp", "epsilon_radius_m": 0.001, "roa_radius_m": 0.004, "appearance": "g"}


def test_aspects_can_be_added_read_patched_and_deleted(client: TestClient, mid: int) -> None:
    r = client.post(f"/models/{mid}/aspects", json=NEW_ASPECT)
    assert r.status_code == 201
    assert r.json() == {**NEW_ASPECT, "has_observation": False, "has_calibration": False}
    names = [a["name"] for a in client.get(f"/models/{mid}/aspects").json()]
    assert names == ["tool-in-view", "hand-beside-tool", "pregrasp", "grasp"]
    r = client.patch(f"/models/{mid}/aspects/grasp", json={"roa_radius_m": 0.006})
    assert r.status_code == 200 and r.json()["roa_radius_m"] == 0.006
    assert client.delete(f"/models/{mid}/aspects/grasp").status_code == 204
    assert client.get(f"/models/{mid}/aspects/grasp").status_code == 404


def test_a_duplicate_aspect_is_409(client: TestClient, mid: int) -> None:
    r = client.post(f"/models/{mid}/aspects", json={**NEW_ASPECT, "name": "pregrasp"})
    assert r.status_code == 409
    assert r.json()["detail"] == DUPLICATE_ASPECT.format(model_id=mid, name="pregrasp")


def test_an_aspect_used_by_edges_cannot_be_deleted(
    client: TestClient, mid: int, db_url: str
) -> None:
    before = table_dump(db_url)
    r = client.delete(f"/models/{mid}/aspects/pregrasp")
    assert r.status_code == 409
    assert r.json()["detail"] == ASPECT_IN_USE.format(name="pregrasp", edges=[2])
    assert table_dump(db_url) == before


def test_patching_an_aspect_with_a_negative_radius_is_422(client: TestClient, mid: int) -> None:
    r = client.patch(f"/models/{mid}/aspects/pregrasp", json={"roa_radius_m": -1})
    assert r.status_code == 422


def test_edges_can_be_added_read_patched_and_deleted(client: TestClient, mid: int) -> None:
    body = {
        "source": "pregrasp",
        "target": "tool-in-view",
        "action": "slide-to-beside",
        "error_bound_m": 0.02,
    }
    r = client.post(f"/models/{mid}/edges", json=body)
    assert r.status_code == 201, r.text
    edge = r.json()
    assert edge["source"] == "pregrasp" and edge["successes"] == 0
    assert client.get(f"/models/{mid}/edges/{edge['id']}").json() == edge
    r = client.patch(f"/models/{mid}/edges/{edge['id']}", json={"successes": 4})
    assert r.json()["successes"] == 4
    assert len(client.get(f"/models/{mid}/edges").json()) == 3
    assert client.delete(f"/models/{mid}/edges/{edge['id']}").status_code == 204
    assert client.get(f"/models/{mid}/edges/{edge['id']}").status_code == 404


def test_an_edge_to_an_unknown_aspect_is_422_with_the_known_ones(
    client: TestClient, mid: int, db_url: str
) -> None:
    before = table_dump(db_url)
    body = {"source": "pregrasp", "target": "moon", "action": "servo", "error_bound_m": 0.01}
    r = client.post(f"/models/{mid}/edges", json=body)
    assert r.status_code == 422
    assert r.json()["choices"] == ["hand-beside-tool", "pregrasp", "tool-in-view"]
    assert table_dump(db_url) == before


def test_an_edge_to_another_models_aspect_is_422(client: TestClient, mid: int) -> None:
    other = screwdriver("other")
    other["aspects"][0]["name"] = "only-in-other"
    other["edges"] = []
    assert client.post("/models", json=other).status_code == 201
    body = {"source": "pregrasp", "target": "only-in-other", "action": "servo", "error_bound_m": 0}
    assert client.post(f"/models/{mid}/edges", json=body).status_code == 422


def test_a_duplicate_edge_is_409(client: TestClient, mid: int) -> None:
    body = {
        "source": "tool-in-view",
        "target": "hand-beside-tool",
        "action": "slide-to-beside",
        "error_bound_m": 0.01,
    }
    assert client.post(f"/models/{mid}/edges", json=body).status_code == 409


def test_an_observation_round_trips_and_marks_the_aspect(client: TestClient, mid: int) -> None:
    obs = observation()
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=obs)
    assert r.status_code == 200, r.text
    got = client.get(f"/models/{mid}/aspects/pregrasp/observation").json()
    assert got == r.json()
    assert got["rgb_png_b64"] == obs["rgb_png_b64"] and got["depth_b64"] == obs["depth_b64"]
    assert client.get(f"/models/{mid}/aspects/pregrasp").json()["has_observation"] is True
    png = client.get(f"/models/{mid}/aspects/pregrasp/image.png")
    assert png.headers["content-type"] == "image/png" and png.content == png_bytes(8, 6)
    # a second PUT replaces the first
    obs2 = observation(n_keypoints=5)
    assert client.put(f"/models/{mid}/aspects/pregrasp/observation", json=obs2).status_code == 200
    assert len(client.get(f"/models/{mid}/aspects/pregrasp/observation").json()["keypoints"]) == 5


def test_a_missing_observation_is_404(client: TestClient, mid: int) -> None:
    assert client.get(f"/models/{mid}/aspects/pregrasp/observation").status_code == 404
    assert client.get(f"/models/{mid}/aspects/pregrasp/image.png").status_code == 404
    assert (
        client.put(f"/models/{mid}/aspects/nope/observation", json=observation()).status_code == 404
    )


def _bad(field: str, value: Any) -> dict[str, Any]:
    obs = observation()
    obs[field] = value
    return obs


JPEG_LIKE = b64(b"\xff\xd8\xff\xe0" + b"\x00" * 40)
TRUNCATED_PNG = b64(png_bytes(8, 6)[:40])
WRONG_SIZE_PNG = b64(png_bytes(9, 6))
BAD_OBSERVATIONS = {
    "not a png": ("rgb_png_b64", JPEG_LIKE, "rgb_png_b64"),
    "truncated png": ("rgb_png_b64", TRUNCATED_PNG, "rgb_png_b64"),
    "png of the wrong size": ("rgb_png_b64", WRONG_SIZE_PNG, "rgb_png_b64"),
    "not base64": ("rgb_png_b64", "@@@", "rgb_png_b64"),
    "depth of the wrong size": ("depth_b64", b64(b"\x00" * 12), "depth_b64"),
    "nan depth": ("depth_b64", b64(np.full((6, 8), np.nan, "<f4").tobytes()), "depth_b64"),
    "descriptors of the wrong size": ("descriptors_b64", b64(b"\x01" * 31), "descriptors_b64"),
    "six joints": ("joint_positions", [0.0] * 6, "joint_positions"),
    "unknown descriptor kind": ("descriptor_kind", "surf", "descriptor_kind"),
    "zero width": ("width", 0, "width"),
}


@pytest.mark.parametrize("case", list(BAD_OBSERVATIONS), ids=list(BAD_OBSERVATIONS))
def test_bad_observations_are_422_naming_the_field(
    client: TestClient, mid: int, db_url: str, case: str
) -> None:
    field, value, name = BAD_OBSERVATIONS[case]
    before = table_dump(db_url)
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=_bad(field, value))
    assert r.status_code == 422, r.text
    assert name in str(r.json()["field"])
    assert table_dump(db_url) == before


def test_messages_name_what_is_wrong(client: TestClient, mid: int) -> None:
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=_bad("depth_b64", "AAAA"))
    assert r.json()["detail"] == "depth_b64: " + DEPTH_SIZE.format(got=3, want=8 * 6 * 4)
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=_bad("depth_b64", "%%"))
    assert r.json()["detail"] == "depth_b64: " + BAD_BASE64


def test_a_jacobian_round_trips_and_a_ragged_one_is_422(client: TestClient, mid: int) -> None:
    assert client.get(f"/models/{mid}/aspects/pregrasp/jacobian").status_code == 404
    j = {"rows": 2, "cols": 2, "values": [[1.0, 0.5], [0.0, 1.0]], "runs": 3}
    assert client.put(f"/models/{mid}/aspects/pregrasp/jacobian", json=j).status_code == 200
    assert client.get(f"/models/{mid}/aspects/pregrasp/jacobian").json() == j
    ragged = {"rows": 2, "cols": 2, "values": [[1.0], [0.0, 1.0]]}
    r = client.put(f"/models/{mid}/aspects/pregrasp/jacobian", json=ragged)
    assert r.status_code == 422
    assert r.json()["detail"] == "values: " + JACOBIAN_SHAPE.format(rows=2, cols=2)


def test_descriptor_bytes_are_stored_verbatim(client: TestClient, mid: int) -> None:
    obs = observation()
    client.put(f"/models/{mid}/aspects/pregrasp/observation", json=obs)
    got = client.get(f"/models/{mid}/aspects/pregrasp/observation").json()
    assert base64.b64decode(got["descriptors_b64"]) == base64.b64decode(obs["descriptors_b64"])


URL = "/models/{mid}/aspects/{aspect}/calibration"


def _flags(client: TestClient, mid: int) -> dict[str, bool]:
    return {a["name"]: a["has_calibration"] for a in client.get(f"/models/{mid}").json()["aspects"]}


def test_a_calibration_round_trips_and_marks_the_aspect_in_the_model(
    client: TestClient, mid: int
) -> None:
    body = calibration()
    assert _flags(client, mid)["pregrasp"] is False  # read (and cache) the model first
    r = client.put(URL.format(mid=mid, aspect="pregrasp"), json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    assert got.pop("aspect") == "pregrasp"
    assert got.pop("updated_at").startswith("20")
    assert got == body
    assert client.get(URL.format(mid=mid, aspect="pregrasp")).json() == r.json()
    assert _flags(client, mid) == {
        "tool-in-view": False,
        "hand-beside-tool": False,
        "pregrasp": True,
    }
    assert client.get(f"/models/{mid}/aspects/pregrasp").json()["has_calibration"] is True


def test_a_second_put_replaces_the_calibration(client: TestClient, mid: int) -> None:
    client.put(URL.format(mid=mid, aspect="pregrasp"), json=calibration())
    second = calibration(n_keypoints=5, static=(0, 4))
    assert client.put(URL.format(mid=mid, aspect="pregrasp"), json=second).status_code == 200
    got = client.get(URL.format(mid=mid, aspect="pregrasp")).json()
    assert got["jacobian"] == second["jacobian"] and got["static_keypoints"] == [0, 4]


def test_a_missing_calibration_is_404_naming_the_aspect(client: TestClient, mid: int) -> None:
    r = client.get(URL.format(mid=mid, aspect="pregrasp"))
    assert r.status_code == 404
    assert r.json()["field"] == "aspect" and "'pregrasp'" in r.json()["detail"]


def test_an_unknown_aspect_is_404_naming_it_and_the_known_ones(
    client: TestClient, mid: int, db_url: str
) -> None:
    before = table_dump(db_url)
    for r in (
        client.get(URL.format(mid=mid, aspect="grasp")),
        client.put(URL.format(mid=mid, aspect="grasp"), json=calibration()),
    ):
        assert r.status_code == 404
        body = r.json()
        assert body["field"] == "aspect"
        assert body["detail"] == (
            "aspect 'grasp' not found; known: hand-beside-tool, pregrasp, tool-in-view"
        )
        assert body["choices"] == ["hand-beside-tool", "pregrasp", "tool-in-view"]
    assert table_dump(db_url) == before


def test_a_new_observation_deletes_the_aspects_calibration_only(
    client: TestClient, mid: int
) -> None:
    for aspect in ("pregrasp", "hand-beside-tool"):
        client.put(URL.format(mid=mid, aspect=aspect), json=calibration())
    assert _flags(client, mid)["pregrasp"] is True
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=observation())
    assert r.status_code == 200
    assert client.get(URL.format(mid=mid, aspect="pregrasp")).status_code == 404
    assert client.get(URL.format(mid=mid, aspect="hand-beside-tool")).status_code == 200
    assert _flags(client, mid) == {
        "tool-in-view": False,
        "hand-beside-tool": True,
        "pregrasp": False,
    }


def test_deleting_an_aspect_deletes_its_calibration(
    client: TestClient, mid: int, db_url: str
) -> None:
    aspect = {"name": "grasp", "epsilon_radius_m": 0.001, "roa_radius_m": 0.0, "appearance": "g"}
    assert client.post(f"/models/{mid}/aspects", json=aspect).status_code == 201
    client.put(URL.format(mid=mid, aspect="grasp"), json=calibration())
    assert len(table_dump(db_url)["calibrations"]) == 1
    assert client.delete(f"/models/{mid}/aspects/grasp").status_code == 204
    assert table_dump(db_url)["calibrations"] == []


def _with(path: str, value: Any) -> dict[str, Any]:
    body = calibration()
    *parents, last = path.split(".")
    node: Any = body
    for key in parents:
        node = node[key]
    if value is _DROP:
        del node[last]
    else:
        node[last] = value
    return body


_DROP = object()
ROWS_OF_5 = [[0.0] * 7] * 5
BAD_CALIBRATIONS: dict[str, tuple[str, Any, str]] = {
    "six columns": ("jacobian.cols", 6, "jacobian.cols"),
    "rows not a multiple of 4": ("jacobian.rows", 10, "jacobian.rows"),
    "zero rows": ("jacobian.rows", 0, "jacobian.rows"),
    "fewer value rows than rows": ("jacobian.values", [[0.0] * 7] * 8, "jacobian.values"),
    "a short value row": ("jacobian.values", [[0.0] * 6] + [[0.0] * 7] * 11, "jacobian.values"),
    "a string entry": ("jacobian.values", [["1"] * 7] * 12, "jacobian.values"),
    "static index = T": ("static_keypoints", [3], "static_keypoints"),
    "negative static index": ("static_keypoints", [-1], "static_keypoints"),
    "duplicate static index": ("static_keypoints", [1, 1], "static_keypoints"),
    "zero residual epsilon": ("epsilon_residual_px", 0.0, "epsilon_residual_px"),
    "negative potential epsilon": ("epsilon_potential", -0.1, "epsilon_potential"),
    "missing potential epsilon": ("epsilon_potential", _DROP, "epsilon_potential"),
    "an unknown key": ("runs", 3, "runs"),
}


@pytest.mark.parametrize("case", list(BAD_CALIBRATIONS), ids=list(BAD_CALIBRATIONS))
def test_bad_calibrations_are_422_naming_the_field_and_write_nothing(
    client: TestClient, mid: int, db_url: str, case: str
) -> None:
    client.put(URL.format(mid=mid, aspect="pregrasp"), json=calibration(n_keypoints=2))
    path, value, field = BAD_CALIBRATIONS[case]
    before = table_dump(db_url)
    r = client.put(URL.format(mid=mid, aspect="pregrasp"), json=_with(path, value))
    assert r.status_code == 422, r.text
    assert field in r.json()["field"], r.json()
    assert table_dump(db_url) == before


def test_non_finite_entries_are_422(client: TestClient, mid: int, db_url: str) -> None:
    before = table_dump(db_url)
    body = calibration()
    raw = _json_with_literal(body, "jacobian.values", "NaN")
    r = client.put(
        URL.format(mid=mid, aspect="pregrasp"),
        content=raw,
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422
    assert "jacobian.values" in r.json()["field"]
    raw = _json_with_literal(body, "epsilon_potential", "Infinity")
    r = client.put(
        URL.format(mid=mid, aspect="pregrasp"),
        content=raw,
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422 and r.json()["field"].endswith("epsilon_potential")
    assert table_dump(db_url) == before


def _json_with_literal(body: dict[str, Any], path: str, literal: str) -> str:
    import json

    marked = copy.deepcopy(body)
    if path == "jacobian.values":
        marked["jacobian"]["values"][0][0] = "__X__"
    else:
        marked[path] = "__X__"
    return json.dumps(marked).replace('"__X__"', literal)


def test_static_index_messages_give_the_valid_range(client: TestClient, mid: int) -> None:
    r = client.put(URL.format(mid=mid, aspect="pregrasp"), json=_with("static_keypoints", [3]))
    assert r.json()["detail"] == "static_keypoints: " + STATIC_KEYPOINT.format(
        index=3, size=3, rows=12
    )
    r = client.put(URL.format(mid=mid, aspect="pregrasp"), json=_with("static_keypoints", [2, 2]))
    assert r.json()["detail"] == "static_keypoints: " + STATIC_DUPLICATE.format(index=2)

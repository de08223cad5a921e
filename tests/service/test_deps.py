"""ATG_API_TOKEN: writes and worker calls need the bearer token; reads only if protected."""

from __future__ import annotations

from collections.abc import Callable

from fastapi.testclient import TestClient

from service.errors import TOKEN_MISSING, TOKEN_WRONG
from tests.service.factories import screwdriver

GOOD = {"Authorization": "Bearer s3cret"}
WRONG = {"Authorization": "Bearer nope"}


def test_writes_need_the_token(make_client: Callable[..., TestClient]) -> None:
    client = make_client(api_token="s3cret")
    r = client.post("/models", json=screwdriver())
    assert r.status_code == 401 and r.json()["detail"] == TOKEN_MISSING
    assert r.headers["www-authenticate"] == "Bearer"
    r = client.post("/models", json=screwdriver(), headers=WRONG)
    assert r.status_code == 403 and r.json()["detail"] == TOKEN_WRONG
    assert client.post("/models", json=screwdriver(), headers=GOOD).status_code == 201


def test_worker_calls_need_the_token(make_client: Callable[..., TestClient]) -> None:
    client = make_client(api_token="s3cret")
    assert client.post("/workers/claim", json={"worker_id": "w"}).status_code == 401
    assert client.post("/workers/claim", json={"worker_id": "w"}, headers=GOOD).status_code == 204
    assert client.post("/trials/1/heartbeat", json={"lease_token": "x"}).status_code == 401


def test_reads_need_the_token_unless_the_operator_opens_them(
    make_client: Callable[..., TestClient],
) -> None:
    protected = make_client(api_token="s3cret")
    assert protected.get("/models").status_code == 401
    assert protected.get("/models", headers=WRONG).status_code == 403
    assert protected.get("/models", headers=GOOD).status_code == 200
    opened = make_client(api_token="s3cret", open_reads=True)
    assert opened.get("/models").status_code == 200
    assert opened.post("/models", json=screwdriver()).status_code == 401  # writes stay closed


def test_health_and_the_docs_stay_open_for_probes(make_client: Callable[..., TestClient]) -> None:
    protected = make_client(api_token="s3cret")
    assert protected.get("/healthz").status_code == 200
    assert protected.get("/openapi.json").status_code == 200


def test_without_a_token_everything_is_open(client: TestClient) -> None:
    assert client.post("/models", json=screwdriver()).status_code == 201

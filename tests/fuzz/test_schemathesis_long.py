"""The whole API under schemathesis with many more examples than the default run (slow):
>= 10,000 generated requests (positive and negative), no 5xx, responses match the schema.

Same set-up as tests/service/test_schemathesis.py (a seeded SQLite file, the token set and reads
protected); the number of requests actually sent is counted and checked by the last test.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.core.parameters import ParameterLocation

from service.app import create_app
from service.settings import Settings
from tests.service.factories import screwdriver, trial

EXAMPLES_PER_OPERATION = 300
TARGET_REQUESTS = 10_000
_DIR = Path(tempfile.mkdtemp(prefix="atg-schemathesis-long-"))
_TOKEN = "schemathesis-long-token"
_AUTH = {"Authorization": f"Bearer {_TOKEN}"}
_APP = create_app(Settings(database_url=f"sqlite:///{_DIR / 'atg.db'}", api_token=_TOKEN))
with TestClient(_APP, headers=_AUTH) as _client:
    _mid = _client.post("/models", json=screwdriver()).json()["id"]
    _client.post("/trials", json=trial(_mid))
    _client.post("/beliefs", json={"models": [_mid]})

schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)
SENT: dict[str, int] = {}


@pytest.mark.slow
@pytest.mark.timeout(3600)
@schema.parametrize()
@settings(
    max_examples=EXAMPLES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_many_examples_give_no_server_error(case: schemathesis.Case) -> None:
    negative_headers = case.meta is not None and case.meta.is_negative_at(ParameterLocation.HEADER)
    key = case.operation.label
    SENT[key] = SENT.get(key, 0) + 1
    case.call_and_validate(
        headers=None if negative_headers else _AUTH,
        excluded_checks=[schemathesis.checks.positive_data_acceptance],
    )


@pytest.mark.slow
def test_at_least_ten_thousand_requests_were_sent() -> None:
    """Runs after the fuzzing above (same module, definition order)."""
    total = sum(SENT.values())
    print(f"schemathesis: {total} requests over {len(SENT)} operations")
    if not SENT:
        pytest.skip("the fuzzing test was deselected")
    assert total >= TARGET_REQUESTS, SENT

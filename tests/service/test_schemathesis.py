"""Property-based tests of the whole OpenAPI schema: no 5xx, responses match the schema.

The app runs over a real SQLite file (made at import, in a temporary directory) seeded with the
screwdriver (model 1), a trial (1) and a belief (1), so generated ids hit real rows as well as
missing ones. The token is set and reads are protected, as the schema's security scheme says.
(schemathesis.pytest.from_fixture does not work with this pytest version, so the
schema is loaded at import.)
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.core.parameters import ParameterLocation

from service.app import create_app
from service.settings import Settings
from tests.service.factories import screwdriver, trial

_DIR = Path(tempfile.mkdtemp(prefix="atg-schemathesis-"))
_TOKEN = "schemathesis-token"
_AUTH = {"Authorization": f"Bearer {_TOKEN}"}
_APP = create_app(Settings(database_url=f"sqlite:///{_DIR / 'atg.db'}", api_token=_TOKEN))
with TestClient(_APP, headers=_AUTH) as _client:
    _mid = _client.post("/models", json=screwdriver()).json()["id"]
    _client.post("/trials", json=trial(_mid))
    _client.post("/beliefs", json={"models": [_mid]})

atexit.register(shutil.rmtree, _DIR, True)
atexit.register(_APP.state.sessions.dispose)

schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)


@schema.parametrize()
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    derandomize=True,
)
def test_no_server_errors_and_responses_match_the_schema(case: schemathesis.Case) -> None:
    # positive_data_acceptance is left out: a schema-valid body can still name an unknown aspect
    # or a duplicate (422 / 409 by design); every other check, negative data included, runs.
    # A case whose headers were generated to be invalid (e.g. no Authorization) goes as made.
    negative_headers = case.meta is not None and case.meta.is_negative_at(ParameterLocation.HEADER)
    case.call_and_validate(
        headers=None if negative_headers else _AUTH,
        excluded_checks=[schemathesis.checks.positive_data_acceptance],
    )

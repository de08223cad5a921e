"""The same service on PostgreSQL (`postgresql+psycopg://`): migrations, the claim with
FOR UPDATE SKIP LOCKED under concurrent processes, and real workers over HTTP.

Needs a server: .ci/run starts one on loopback and exports ATG_TEST_POSTGRES_URL
(`source .ci/postgres.sh; atg_postgres_start` does the same by hand). Skipped when it is unset.
"""

from __future__ import annotations

import os
import re
import subprocess
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, event, text
from sqlalchemy.dialects import postgresql, sqlite

from db import Sessions, make_engine, repo, upgrade
from db.tables import Base
from tests.db.repo.test_trials import _seed
from tests.reliability.harness import (
    BIN,
    EXECUTING,
    FINISHED,
    QUICK,
    Service,
    Worker,
    clean_env,
    count,
    post_trials,
    start_worker,
)
from tests.service.factories import result, screwdriver, trial

POSTGRES_URL = os.environ.get("ATG_TEST_POSTGRES_URL")
NO_SERVER = "ATG_TEST_POSTGRES_URL is unset: no PostgreSQL server (.ci/run starts one)"


def needs_postgres(test: Any) -> Any:
    return pytest.mark.postgres(pytest.mark.skipif(not POSTGRES_URL, reason=NO_SERVER)(test))


NOW = datetime(2026, 1, 1)


def reset_schema(url: str) -> None:
    """An empty database: drop everything the previous test made, then migrate to head."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE"))
        conn.execute(text("CREATE SCHEMA public"))
    engine.dispose()
    upgrade(url)


@pytest.fixture
def pg_url() -> Iterator[str]:
    assert POSTGRES_URL is not None
    reset_schema(POSTGRES_URL)
    yield POSTGRES_URL


# --- the claim statement, compiled (no server needed) ------------------------------------------


def _claim_sql(dialect: Any) -> str:
    statement = repo.claim_statement("w", 30.0, NOW, "token")  # what repo.claim executes
    return " ".join(str(statement.compile(dialect=dialect)).split())


def test_the_claim_compiles_to_one_update_with_skip_locked_on_postgres() -> None:
    sql = _claim_sql(postgresql.dialect())
    assert sql.startswith("UPDATE trials SET")
    assert "WHERE trials.id = (SELECT trials.id FROM trials WHERE" in sql
    assert re.search(r"ORDER BY trials.id LIMIT \S+ FOR UPDATE SKIP LOCKED\) RETURNING", sql)
    assert sql.endswith("RETURNING trials.id")


def test_sqlite_gets_the_same_claim_without_the_locking_clause() -> None:
    sql = _claim_sql(sqlite.dialect())
    assert "FOR UPDATE" not in sql and sql.endswith("RETURNING id")


# --- a real PostgreSQL server ----------------------------------------------------------------


@needs_postgres
def test_the_migrations_build_the_orm_schema_on_postgres(pg_url: str) -> None:
    engine = make_engine(pg_url)
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    engine.dispose()


@needs_postgres
def test_the_claim_sent_to_postgres_carries_for_update_skip_locked(pg_url: str) -> None:
    _seed(pg_url, 2)
    engine = make_engine(pg_url)
    sent: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def capture(_conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        sent.append(" ".join(statement.split()))

    with Sessions(engine).write.begin() as s:
        got = repo.claim(s, "w", 30.0, NOW)
    engine.dispose()
    assert got is not None and got[0].id == 1
    claims = [q for q in sent if q.startswith("UPDATE trials") and "RETURNING" in q]
    assert len(claims) == 1 and "FOR UPDATE SKIP LOCKED" in claims[0]


@needs_postgres
@pytest.mark.timeout(120)
def test_the_worker_protocol_over_http_on_postgres(pg_url: str, tmp_path: Path) -> None:
    service = Service(pg_url, tmp_path / "service.log")
    service.start()
    try:
        with service.client() as http:
            health = http.get("/healthz").json()
            mid = http.post("/models", json=screwdriver()).json()["id"]
            tid = http.post("/trials", json=trial(mid)).json()["id"]
            a = http.post("/workers/claim", json={"worker_id": "a", "lease_s": 60}).json()
            assert http.post("/workers/claim", json={"worker_id": "b"}).status_code == 204
            body = {"lease_token": a["lease_token"], "result": result()}
            assert http.post(f"/trials/{tid}/result", json=body).status_code == 200
            assert http.post(f"/trials/{tid}/result", json=body).status_code == 200  # no-op
            stale = {"lease_token": "stale", "result": result()}
            assert http.post(f"/trials/{tid}/result", json=stale).status_code == 409
            edge = http.get(f"/models/{mid}").json()["edges"][0]
    finally:
        service.stop()
    assert health == {"status": "ok", "database": "ok"}
    assert edge["successes"] == 1  # record_outcome applied once, not twice


@needs_postgres
@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_four_real_workers_on_a_postgres_service_run_each_trial_once(
    pg_url: str, tmp_path: Path
) -> None:
    service = Service(pg_url, tmp_path / "service.log")
    service.start()
    workers: list[Worker] = []
    try:
        built = subprocess.run(
            [
                str(BIN / "atg-worker"),
                "demo-build",
                "--service",
                service.url,
                "--out",
                str(tmp_path),
                "--noise-profile",
                "ideal",
            ],
            capture_output=True,
            text=True,
            timeout=180,
            env=clean_env(),
            check=False,
        )
        assert built.returncode == 0, built.stderr
        model_id = int(built.stdout.split()[-1])
        with service.client() as http:
            ids = post_trials(http, model_id, [{**QUICK, "seed": s} for s in range(8)])
            workers = [start_worker(service.url, tmp_path, f"pg{i}", lease_s=120) for i in range(4)]
            for w in workers:
                assert w.wait(240) == 0, w.text()
            trials = [http.get(f"/trials/{t}").json() for t in ids]
    finally:
        for w in workers:
            w.kill()
        service.stop()
    logs = [w.text() for w in workers]
    assert all(t["status"] == "done" and t["attempts"] == 1 for t in trials)
    assert all(count(EXECUTING, logs)[t] == 1 and count(FINISHED, logs)[t] == 1 for t in ids)
    assert "Traceback" not in service.text()

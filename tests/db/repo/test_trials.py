"""The claim is one UPDATE ... WHERE id = (SELECT ... LIMIT 1) RETURNING statement.

The claim statement under several processes on one database: no duplicates, no lock errors.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from datetime import datetime
from typing import Any

from sqlalchemy import event
from sqlalchemy.exc import OperationalError

from db import Sessions, make_engine, repo
from db.tables import ModelRow, TrialRow

NOW = datetime(2026, 1, 1)


def test_the_claim_is_a_single_update_returning(db_url: str) -> None:
    _seed(db_url, 2)
    engine = make_engine(db_url)
    statements: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def capture(_conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        statements.append(" ".join(statement.split()))

    sessions = Sessions(engine)
    with sessions.write.begin() as s:
        got = repo.claim(s, "w", 30.0, NOW)
    assert got is not None and got[0].id == 1
    updates = [q for q in statements if q.startswith("UPDATE trials")]
    claim = [q for q in updates if "RETURNING" in q]
    assert len(claim) == 1
    assert "WHERE trials.id = (SELECT trials.id FROM trials WHERE" in claim[0]
    assert "LIMIT" in claim[0]
    if db_url.startswith("sqlite"):
        assert statements[0] == "BEGIN IMMEDIATE"
        assert "FOR UPDATE" not in claim[0]
    else:  # PostgreSQL: concurrent claimers skip each other's locked rows instead of waiting
        assert "FOR UPDATE SKIP LOCKED" in claim[0]
    engine.dispose()


def _sql(statement: Any, dialect: Any) -> str:
    return " ".join(str(statement.compile(dialect=dialect)).split())


def test_the_repository_executes_exactly_the_claim_statement(db_url: str) -> None:
    _seed(db_url, 1)
    engine = make_engine(db_url)
    statements: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def capture(_conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        statements.append(" ".join(statement.split()))

    sessions = Sessions(engine)
    with sessions.write.begin() as s:
        assert repo.claim(s, "w", 30.0, NOW) is not None
    expected = _sql(repo.claim_statement("w", 30.0, NOW, "token"), engine.dialect)
    assert [q for q in statements if "RETURNING" in q] == [expected]
    engine.dispose()


def test_the_claim_statement_skips_locked_rows_on_postgres_and_drops_the_lock_on_sqlite() -> None:
    from sqlalchemy.dialects import postgresql, sqlite

    statement = repo.claim_statement("w", 30.0, NOW, "token")
    assert "FOR UPDATE SKIP LOCKED" in _sql(statement, postgresql.dialect())
    assert "FOR UPDATE" not in _sql(statement, sqlite.dialect())


def test_the_database_refuses_an_edge_between_two_models_aspects(db_url: str) -> None:
    """The composite foreign keys (model_id, aspect id) hold even if the service had a bug."""
    import pytest
    from sqlalchemy.exc import IntegrityError

    from db.tables import ActionRow, AspectRow, EdgeRow, ModelRow

    sessions = Sessions(make_engine(db_url))
    with sessions.write.begin() as s:
        rows = []
        for name in ("one", "two"):
            m = ModelRow(name=name, description="", revision=1, created_at=NOW, updated_at=NOW)
            m.aspects = [AspectRow(name="a", epsilon_radius_m=0, roa_radius_m=0, appearance="a")]
            m.actions = [ActionRow(name="go", kind="slide", parameters={}, motor_resources=[])]
            s.add(m)
            rows.append(m)
        s.flush()
        one, two = rows
        ids = (one.id, one.aspects[0].id, two.aspects[0].id, one.actions[0].id)
    with pytest.raises(IntegrityError), sessions.write.begin() as s:
        s.add(
            EdgeRow(
                model_id=ids[0],
                source_id=ids[1],
                target_id=ids[2],
                action_id=ids[3],
                error_bound_m=0.0,
                successes=0,
                failures=0,
                errors_m=[],
            )
        )
    sessions.dispose()


NOW = datetime(2026, 1, 1)
N_TRIALS = 200
N_PROCS = 4
PAUSE_S = 0.005


def _seed(url: str, n: int) -> None:
    sessions = Sessions(make_engine(url))
    with sessions.write.begin() as s:
        model = ModelRow(name="m", description="", revision=1, created_at=NOW, updated_at=NOW)
        s.add(model)
        s.flush()
        for i in range(n):
            s.add(
                TrialRow(
                    model_id=model.id,
                    start="a",
                    goal="b",
                    structure="slide-slide",
                    servo_mode="paper",
                    noise={},
                    seed=i,
                    status="queued",
                    attempts=0,
                    max_attempts=3,
                    lease_s=30.0,
                    plan={},
                    created_at=NOW,
                    updated_at=NOW,
                )
            )
    sessions.dispose()


def _claimer(url: str, worker: str, start: Any, out: mp.Queue) -> None:  # type: ignore[type-arg]
    sessions = Sessions(make_engine(url))
    claimed: list[tuple[int, str]] = []
    lock_errors = 0
    start.wait(timeout=120)  # every claimer is running before the first claim
    while True:
        try:
            with sessions.write.begin() as s:
                got = repo.claim(s, worker, 30.0, NOW)
                if got is None:
                    break
                claimed.append((got[0].id, got[1]))
        except OperationalError:
            lock_errors += 1
        # A pause between claims: one claimer alone would need N_TRIALS x PAUSE_S = 1 s, so the
        # others get their turn even on a loaded machine.
        time.sleep(PAUSE_S)
    sessions.dispose()
    out.put((claimed, lock_errors))


def test_four_processes_claim_every_trial_exactly_once(db_url: str) -> None:
    _seed(db_url, N_TRIALS)
    ctx = mp.get_context("fork")
    out = ctx.Queue()
    start = ctx.Barrier(N_PROCS)
    procs = [
        ctx.Process(target=_claimer, args=(db_url, f"w{i}", start, out)) for i in range(N_PROCS)
    ]
    for p in procs:
        p.start()
    results = [out.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=30)
        assert p.exitcode == 0
    ids = [tid for claimed, _ in results for tid, _ in claimed]
    assert sum(errors for _, errors in results) == 0
    assert len(ids) == len(set(ids)) == N_TRIALS
    assert sum(1 for claimed, _ in results if claimed) >= 2, "the claims were not concurrent"

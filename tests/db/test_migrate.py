"""The Alembic migration builds exactly the ORM's schema, and connections get their pragmas."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from fastapi.testclient import TestClient
from sqlalchemy import Connection, create_engine, inspect, text

from db import make_engine, upgrade
from db.migrate import downgrade
from db.tables import Base
from service.app import create_app
from service.settings import Settings
from tests.conftest import NO_POSTGRES, POSTGRES_URL
from tests.service.factories import grasping


def test_upgrade_builds_the_orm_schema(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    upgrade(url)
    engine = make_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == []
        version = conn.execute(text("SELECT version_num FROM alembic_version")).scalar_one()
        assert version == "0009"
    engine.dispose()


def test_upgrade_is_idempotent_and_downgrade_drops_everything(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    upgrade(url)
    upgrade(url)
    downgrade(url, "base")
    engine = make_engine(url)
    assert set(inspect(engine).get_table_names()) == {"alembic_version"}
    engine.dispose()


def test_sqlite_connections_get_wal_foreign_keys_and_a_busy_timeout(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'atg.db'}")
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000
    engine.dispose()


def _insert_0002_trial(conn: Connection, trial_id: int, noise: dict[str, object]) -> None:
    conn.execute(
        text(
            "INSERT INTO trials (id, model_id, start, goal, structure, servo_mode, noise, seed,"
            " status, attempts, max_attempts, lease_s, plan, created_at, updated_at) VALUES"
            " (:id, 1, 'a', 'a', 'funnel-slide-funnel', 'probe-gn', :noise, 0, 'queued', 0, 3,"
            " 30.0, :plan, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
        ),
        {"id": trial_id, "noise": json.dumps(noise), "plan": json.dumps(PLAN)},
    )


PLAN = {
    "structure": "funnel-slide-funnel",
    "start": "a",
    "goal": "a",
    "steps": [],
    "success_probability": 1.0,
    "guaranteed": True,
    "broken": [],
}
NOISE: dict[str, object] = {
    "slide_offsets_m": {},
    "object_offset_m": [0.0, 0.0],
    "start_offset_m": [0.01, 0.0],
}


def test_0003_moves_a_0002_trials_iteration_cap_out_of_noise_into_its_column(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0002")
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO models (id, name, description, revision, created_at, updated_at)"
                " VALUES (1, 'm', '', 0, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            )
        )
        _insert_0002_trial(conn, 1, NOISE)  # a plain trial: no cap, the worker used 1000
        _insert_0002_trial(conn, 2, {**NOISE, "max_iterations": 300})  # an experiment's trial
    engine.dispose()

    upgrade(url)

    settings = Settings(database_url=url, migrate_on_start=False)
    with TestClient(create_app(settings)) as client:
        plain, capped = (client.get(f"/trials/{i}").json() for i in (1, 2))
    assert plain["max_iterations"] == 1000 and plain["noise"] == NOISE
    assert capped["max_iterations"] == 300 and capped["noise"] == NOISE


def test_downgrading_0003_puts_the_cap_back_into_noise(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0002")
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO models (id, name, description, revision, created_at, updated_at)"
                " VALUES (1, 'm', '', 0, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            )
        )
        _insert_0002_trial(conn, 1, {**NOISE, "max_iterations": 300})
    engine.dispose()
    upgrade(url)
    downgrade(url, "0002")
    engine = make_engine(url)
    with engine.connect() as conn:
        noise = conn.execute(text("SELECT noise FROM trials WHERE id = 1")).scalar_one()
        columns = {c["name"] for c in inspect(conn).get_columns("trials")}
    engine.dispose()
    assert json.loads(noise) == {**NOISE, "max_iterations": 300}
    assert "max_iterations" not in columns


def _insert_0003_model_with_an_aspect(url: str) -> None:
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO models (id, name, description, revision, created_at, updated_at)"
                " VALUES (1, 'm', '', 1, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            )
        )
        conn.execute(
            text(
                "INSERT INTO aspects (id, model_id, name, epsilon_radius_m, roa_radius_m,"
                " appearance) VALUES (1, 1, 'pregrasp', 0.001, 0.005, 'p')"
            )
        )
    engine.dispose()


CALIBRATION = {
    "jacobian": {"rows": 4, "cols": 7, "values": [[0.5, 0, 0, 0, 0, 0, 1.0]] * 4},
    "static_keypoints": [0],
    "epsilon_residual_px": 2.0,
    "epsilon_potential": 0.05,
}


def test_0004_gives_a_0003_models_aspects_no_calibration_and_stores_new_ones(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0003")
    _insert_0003_model_with_an_aspect(url)

    upgrade(url)

    settings = Settings(database_url=url, migrate_on_start=False)
    with TestClient(create_app(settings)) as client:
        (aspect,) = client.get("/models/1").json()["aspects"]
        assert aspect["has_calibration"] is False
        assert client.get("/models/1/aspects/pregrasp/calibration").status_code == 404
        put = client.put("/models/1/aspects/pregrasp/calibration", json=CALIBRATION)
        assert put.status_code == 200, put.text
        got = client.get("/models/1/aspects/pregrasp/calibration").json()
        assert {k: got[k] for k in CALIBRATION} == CALIBRATION
        assert client.get("/models/1").json()["aspects"][0]["has_calibration"] is True


def test_downgrading_0004_drops_the_calibrations_and_keeps_the_aspects(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0003")
    _insert_0003_model_with_an_aspect(url)
    upgrade(url)
    settings = Settings(database_url=url, migrate_on_start=False)
    with TestClient(create_app(settings)) as client:
        put = client.put("/models/1/aspects/pregrasp/calibration", json=CALIBRATION)
        assert put.status_code == 200
    downgrade(url, "0003")
    engine = make_engine(url)
    with engine.connect() as conn:
        tables = set(inspect(conn).get_table_names())
        names = conn.execute(text("SELECT name FROM aspects")).scalars().all()
    engine.dispose()
    assert "calibrations" not in tables and names == ["pregrasp"]


def _insert_0004_trial_with_children(url: str) -> None:
    """A model with an aspect, a trial with an image, and an experiment case naming the trial."""
    _insert_0003_model_with_an_aspect(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        _insert_0002_trial(conn, 1, NOISE)
        conn.execute(
            text("INSERT INTO trial_images (id, trial_id, name, png) VALUES (1, 1, 'f', x'89')")
        )
        conn.execute(
            text(
                "INSERT INTO experiments (id, model_id, kind, servo_mode, seed, params, status,"
                " cases_total, created_at, updated_at) VALUES (1, 1, 'roa', 'probe-gn', 0, '{}',"
                " 'running', 1, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            )
        )
        conn.execute(
            text(
                "INSERT INTO experiment_cases (id, experiment_id, case_index, trial_id, params)"
                " VALUES (1, 1, 0, 1, '{}')"
            )
        )
    engine.dispose()


def _row_counts(url: str) -> dict[str, object]:
    engine = make_engine(url)
    tables = ("models", "aspects", "trials", "trial_images", "experiments", "experiment_cases")
    with engine.connect() as conn:
        counts = {t: conn.execute(text(f"SELECT count(*) FROM {t}")).scalar_one() for t in tables}
    engine.dispose()
    return counts


ALL_ONE: dict[str, object] = {
    "models": 1,
    "aspects": 1,
    "trials": 1,
    "trial_images": 1,
    "experiments": 1,
    "experiment_cases": 1,
}


def test_0005_keeps_a_0004_trials_children_and_makes_it_a_manipulate_trial(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0004")
    _insert_0004_trial_with_children(url)

    upgrade(url)

    assert _row_counts(url) == ALL_ONE
    engine = make_engine(url)
    with engine.connect() as conn:
        row = conn.execute(
            text(
                "SELECT kind, belief_id, candidate_model_ids, scene_object, policy, max_actions,"
                " stop_entropy_bits, horizon FROM trials WHERE id = 1"
            )
        ).one()
        model_object = conn.execute(text("SELECT object FROM models WHERE id = 1")).scalar_one()
        fks = inspect(conn).get_foreign_keys("trials")
    engine.dispose()
    assert tuple(row) == ("manipulate", None, None, None, None, None, None, None)
    assert model_object is None
    (belief_fk,) = [fk for fk in fks if fk["referred_table"] == "beliefs"]
    assert belief_fk["constrained_columns"] == ["belief_id"]
    assert belief_fk["options"] == {"ondelete": "SET NULL"}


def test_0005_trial_belief_link_is_set_null_when_the_belief_goes(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0004")
    _insert_0004_trial_with_children(url)
    upgrade(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO beliefs (id, model_ids, hypotheses, probabilities, created_at,"
                " updated_at) VALUES (7, '[1]', '[[1, \"pregrasp\"]]', '[1.0]',"
                " '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            )
        )
        conn.execute(text("UPDATE trials SET belief_id = 7 WHERE id = 1"))
    with engine.begin() as conn:
        conn.execute(text("DELETE FROM beliefs WHERE id = 7"))
    with engine.connect() as conn:
        belief_id = conn.execute(text("SELECT belief_id FROM trials WHERE id = 1")).scalar_one()
    engine.dispose()
    assert belief_id is None


def test_downgrading_0005_drops_its_columns_and_keeps_every_row(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0004")
    _insert_0004_trial_with_children(url)
    upgrade(url)

    downgrade(url, "0004")

    assert _row_counts(url) == ALL_ONE
    engine = make_engine(url)
    with engine.connect() as conn:
        trial_columns = {c["name"] for c in inspect(conn).get_columns("trials")}
        model_columns = {c["name"] for c in inspect(conn).get_columns("models")}
        fks = inspect(conn).get_foreign_keys("trials")
        indexes = {i["name"] for i in inspect(conn).get_indexes("trials")}
    engine.dispose()
    added = {"kind", "belief_id", "candidate_model_ids", "scene_object", "policy"}
    added |= {"max_actions", "stop_entropy_bits", "horizon"}
    assert not trial_columns & added
    assert "object" not in model_columns
    assert [fk["referred_table"] for fk in fks] == ["models"]
    assert "ix_trials_belief_id" not in indexes


def _insert_0007_model_with_an_action(url: str) -> None:
    """A 0007 model (no robot column yet) with an aspect and a slide action."""
    _insert_0003_model_with_an_aspect(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO actions (id, model_id, name, kind, controller, parameters,"
                " motor_resources) VALUES (1, 1, 'slide-in', 'slide', '', '{}', '[]')"
            )
        )
        if conn.dialect.name == "postgresql":  # explicit ids do not move the id sequences
            for table in ("models", "aspects", "actions"):
                conn.execute(text(f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), 1)"))
    engine.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def empty_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database: a new SQLite file, or the PostgreSQL test database emptied (and left
    migrated to head again afterwards, as the session's other tests expect it)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'old.db'}"
        return
    if not POSTGRES_URL:
        pytest.skip(NO_POSTGRES)
    _drop_everything(POSTGRES_URL)
    yield POSTGRES_URL
    _drop_everything(POSTGRES_URL)
    upgrade(POSTGRES_URL)


def _drop_everything(url: str) -> None:
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE"))
        conn.execute(text("CREATE SCHEMA public"))
    engine.dispose()


def test_0008_makes_a_0007_model_the_torsos_with_its_actions_costs_by_kind(
    empty_url: str,
) -> None:
    url = empty_url
    upgrade(url, "0007")
    _insert_0007_model_with_an_action(url)

    upgrade(url)

    engine = make_engine(url)
    with engine.connect() as conn:
        robot = conn.execute(text("SELECT robot FROM models WHERE id = 1")).scalar_one()
        cost = conn.execute(text("SELECT cost_s FROM actions WHERE id = 1")).scalar_one()
    engine.dispose()
    # SQLite hands JSON back as text, PostgreSQL's driver parses it.
    robot = robot if isinstance(robot, dict) else json.loads(robot)
    assert robot == {"name": "torso", "actions": ["slide", "funnel"]}
    assert cost is None
    settings = Settings(database_url=url, migrate_on_start=False)
    with TestClient(create_app(settings)) as client:
        model = client.get("/models/1").json()
        assert model["robot"] == {"name": "torso", "actions": ["slide", "funnel"]}
        (action,) = model["actions"]
        assert (action["cost_s"], action["time_cost_s"]) == (None, 2.0)
        # A new model records its robot beside the migrated one.
        r = client.post("/models", json=grasping())
        assert r.status_code == 201 and r.json()["robot"]["name"] == "fetch", r.text
        edge = {"source": "pregrasp", "target": "pregrasp", "action": "slide-in"}
        assert (
            client.post("/models/1/edges", json={**edge, "error_bound_m": 0.0}).status_code == 201
        )


def test_downgrading_0008_drops_the_robot_and_the_costs_and_keeps_the_rows(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0007")
    _insert_0007_model_with_an_action(url)
    upgrade(url)

    downgrade(url, "0007")

    engine = make_engine(url)
    with engine.connect() as conn:
        model_columns = {c["name"] for c in inspect(conn).get_columns("models")}
        action_columns = {c["name"] for c in inspect(conn).get_columns("actions")}
        counts = [conn.execute(text(f"SELECT count(*) FROM {t}")).scalar_one() for t in TABLES]
    engine.dispose()
    assert "robot" not in model_columns and "cost_s" not in action_columns
    assert counts == [1, 1, 1]


TABLES = ("models", "aspects", "actions")

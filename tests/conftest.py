"""Shared fixtures: a real SQLite file per test, the app over it, a controllable clock, and a
real `atg-service serve` process on a free loopback port."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parent.parent
# TestClient sends Host: testserver; the service answers loopback names only by default.
os.environ.setdefault("ATG_TRUSTED_HOSTS", '["localhost", "127.0.0.1", "[::1]", "testserver"]')


@dataclass
class FakeClock:
    """An injectable server clock (aware UTC) that tests move by hand."""

    now: datetime = field(default_factory=lambda: datetime(2026, 1, 1, tzinfo=UTC))

    def __call__(self) -> datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += timedelta(seconds=seconds)


# Screenshots for the docs go into the checkout only when asked (`make screenshots` sets
# ATG_TEST_SCREENSHOTS=docs/images): otherwise into tmp, so that `make test` leaves git clean.
SCREENSHOTS_ENV = "ATG_TEST_SCREENSHOTS"


@pytest.fixture(scope="session")
def screenshots_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder that screenshots are written under: $ATG_TEST_SCREENSHOTS or a tmp folder."""
    chosen = os.environ.get(SCREENSHOTS_ENV)
    return Path(chosen).resolve() if chosen else tmp_path_factory.mktemp("screenshots")


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{path}"


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One migrated database file; each test gets a copy (migrating per test is slow)."""
    from db.migrate import upgrade

    path = tmp_path_factory.mktemp("template") / "template.db"
    upgrade(sqlite_url(path))
    # Fold the WAL into the main file so a plain copy holds everything.
    import sqlite3

    con = sqlite3.connect(path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return path


# The service and db suites run on SQLite and, when ATG_TEST_POSTGRES_URL names a server (.ci/run
# starts one on loopback), a second time on PostgreSQL: every test that takes `db_url` (or the
# clients and servers built on it) is parametrized over both.
POSTGRES_URL = os.environ.get("ATG_TEST_POSTGRES_URL")
NO_POSTGRES = "ATG_TEST_POSTGRES_URL is unset: no PostgreSQL server to run on (.ci/run starts one)"


def worker_postgres_url(url: str, worker: str) -> str:
    """The database of one pytest-xdist worker (`make test` runs two): `<name>_<worker>` on
    the same server, created when missing, so each worker empties and migrates its own."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    base = make_url(url)
    name = f"{base.database}_{worker}"
    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            found = conn.execute(text("SELECT 1 FROM pg_database WHERE datname = :n"), {"n": name})
            if found.first() is None:
                conn.execute(text(f'CREATE DATABASE "{name}"'))
    finally:
        engine.dispose()
    return base.set(database=name).render_as_string(hide_password=False)


def pytest_configure(config: pytest.Config) -> None:
    global POSTGRES_URL
    worker = getattr(config, "workerinput", {}).get("workerid")
    if POSTGRES_URL and worker:  # an xdist worker (a plain pytest it starts has no workerinput)
        POSTGRES_URL = worker_postgres_url(POSTGRES_URL, worker)
        # the modules that read the variable, and the services tests start, see this worker's
        os.environ["ATG_TEST_POSTGRES_URL"] = POSTGRES_URL


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def backend(request: pytest.FixtureRequest) -> str:
    if request.param == "postgres" and not POSTGRES_URL:
        pytest.skip(NO_POSTGRES)
    return str(request.param)


@pytest.fixture(scope="session")
def migrated_postgres() -> str:
    """The PostgreSQL test database, emptied and migrated once per session."""
    from sqlalchemy import create_engine, text

    from db.migrate import upgrade

    assert POSTGRES_URL is not None
    engine = create_engine(POSTGRES_URL)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE"))
        conn.execute(text("CREATE SCHEMA public"))
    engine.dispose()
    upgrade(POSTGRES_URL)
    return POSTGRES_URL


def empty_postgres(url: str) -> None:
    """Every table emptied and every id sequence restarted: each test starts from nothing."""
    from sqlalchemy import create_engine, text

    from db.tables import Base

    engine = create_engine(url)
    names = ", ".join(t.name for t in Base.metadata.sorted_tables)
    with engine.begin() as conn:
        conn.execute(text(f"TRUNCATE {names} RESTART IDENTITY CASCADE"))
    engine.dispose()


@pytest.fixture
def db_path(tmp_path: Path, migrated_template: Path) -> Path:
    """A migrated SQLite file of the test's own (the sqlite backend's database)."""
    path = tmp_path / "atg.db"
    shutil.copyfile(migrated_template, path)
    return path


@pytest.fixture
def db_url(request: pytest.FixtureRequest, backend: str) -> str:
    if backend == "postgres":
        url: str = request.getfixturevalue("migrated_postgres")
        empty_postgres(url)
        return url
    path: Path = request.getfixturevalue("db_path")
    return sqlite_url(path)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def make_client(db_url: str, clock: FakeClock) -> Iterator[Callable[..., TestClient]]:
    """make_client(**settings) -> TestClient over the test's database file."""
    from service.app import create_app
    from service.settings import Settings

    made: list[TestClient] = []

    def make(**overrides: object) -> TestClient:
        settings = Settings(database_url=db_url, migrate_on_start=False, **overrides)
        client = TestClient(create_app(settings, clock=clock))
        made.append(client)
        return client

    yield make
    for c in made:
        c.app.state.sessions.dispose()
        c.close()


@pytest.fixture
def client(make_client: Callable[..., TestClient]) -> TestClient:
    return make_client()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class LiveServer:
    url: str
    process: subprocess.Popen[bytes]
    log: Path


def start_server(db_url: str, log: Path, env: dict[str, str] | None = None) -> LiveServer:
    """Start `atg-service serve` on a free loopback port and wait for /healthz."""
    port = free_port()
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    full_env.update(env or {})
    exe = Path(sys.executable).with_name("atg-service")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "service.cli"]
    with log.open("wb") as out:  # the child keeps its own copy of the descriptor
        proc = subprocess.Popen(
            [*cmd, "serve", "--host", "127.0.0.1", "--port", str(port), "--database-url", db_url],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=full_env,
            cwd=ROOT,
        )
    url = f"http://127.0.0.1:{port}"
    # Generous: on a loaded 2-core machine a cold start (imports) has taken over 30 s.
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"atg-service exited with {proc.returncode}: {log.read_text()}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return LiveServer(url, proc, log)
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"atg-service did not answer on {url}: {log.read_text()}")


def stop_server(server: LiveServer) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait()


@pytest.fixture
def live_server(tmp_path: Path, db_url: str) -> Iterator[LiveServer]:
    server = start_server(db_url, tmp_path / "server.log")
    yield server
    stop_server(server)


# Under CI=true (.ci/run installs Chromium and starts PostgreSQL) a component that is missing
# must not pass as a skip: a skipped test that needs it fails the run instead. Skips for other
# reasons (a SQLite-only check on the PostgreSQL backend, a deselected fuzzing run) stay skips.
def chromium_binary() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


COMPONENT_PRESENT: dict[str, Callable[[], bool]] = {
    "postgres": lambda: bool(os.environ.get("ATG_TEST_POSTGRES_URL")),
    "chromium": lambda: chromium_binary() is not None,
}


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    report = yield
    if os.environ.get("CI") != "true" or not report.skipped or hasattr(report, "wasxfail"):
        return report
    missing = [
        name
        for name, present in COMPONENT_PRESENT.items()
        if item.get_closest_marker(name) is not None and not present()
    ]
    if missing:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = (
            f"CI=true and this test needs {' and '.join(missing)}, which is not here: it would "
            f"only skip ({reason}). .ci/run installs Chromium and starts PostgreSQL."
        )
    return report

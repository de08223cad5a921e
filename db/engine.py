"""Engine and session factories.

SQLite gets per-connection pragmas and explicit transaction control: the stdlib driver's own
transaction handling is switched off (``isolation_level = None``) and ``BEGIN`` or
``BEGIN IMMEDIATE`` is emitted in the ``begin`` event. Write sessions use ``BEGIN IMMEDIATE`` so
that a read-then-write transaction waits for the write lock (busy_timeout) instead of failing with
"database is locked" when another writer committed in between. Other databases use their defaults.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Engine, create_engine, event, make_url
from sqlalchemy.engine import Connection
from sqlalchemy.orm import Session, sessionmaker

#: Execution option that makes the SQLite ``begin`` event emit ``BEGIN IMMEDIATE``.
IMMEDIATE = "atg_begin_immediate"
BUSY_TIMEOUT_MS = 30_000


def is_sqlite(url: str) -> bool:
    return url.startswith("sqlite")


def make_engine(url: str, *, echo: bool = False, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> Engine:
    """An engine for ``url``; SQLite gets WAL, busy_timeout, foreign keys, synchronous=NORMAL."""
    kwargs: dict[str, Any] = {"echo": echo}
    if is_sqlite(url):
        # The service runs sync routes in a thread pool: connections move between threads.
        kwargs["connect_args"] = {"check_same_thread": False, "timeout": busy_timeout_ms / 1000}
        if make_url(url).database not in (None, "", ":memory:"):
            # More connections than the thread pool has threads (40): a thread waiting for a
            # pooled connection must never be what keeps another request from returning one.
            kwargs["pool_size"] = 20
            kwargs["max_overflow"] = 80
    else:
        kwargs["pool_pre_ping"] = True
    engine = create_engine(url, **kwargs)
    if is_sqlite(url):
        _install_sqlite_events(engine, busy_timeout_ms)
    return engine


def _install_sqlite_events(engine: Engine, busy_timeout_ms: int) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")
            cursor.execute("PRAGMA journal_mode = WAL")
            cursor.execute("PRAGMA foreign_keys = ON")
            cursor.execute("PRAGMA synchronous = NORMAL")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        if conn.get_execution_options().get(IMMEDIATE):
            conn.exec_driver_sql("BEGIN IMMEDIATE")
        else:
            conn.exec_driver_sql("BEGIN")


class Sessions:
    """Two session factories over one engine: ``read`` (plain BEGIN) and ``write`` (IMMEDIATE)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.read: sessionmaker[Session] = sessionmaker(engine, expire_on_commit=False)
        self.write: sessionmaker[Session] = sessionmaker(
            engine.execution_options(**{IMMEDIATE: True}), expire_on_commit=False
        )

    def dispose(self) -> None:
        self.engine.dispose()

"""Persistence of ATG models, beliefs and trials (SQLAlchemy 2; SQLite by default)."""

from db import experiment_tables as experiment_tables  # registers its rows on the shared Base
from db.engine import Sessions, make_engine
from db.errors import Conflict, DbError, LeaseLost, NotFound
from db.migrate import upgrade

__all__ = ["Conflict", "DbError", "LeaseLost", "NotFound", "Sessions", "make_engine", "upgrade"]

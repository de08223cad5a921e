"""Persistence of ATG models, beliefs, trials and experiments (SQLAlchemy 2; SQLite by default)."""

from db import tables as tables  # registers every row on the shared Base
from db.engine import Sessions, make_engine
from db.errors import Conflict, DbError, LeaseLost, NotFound
from db.migrate import upgrade

__all__ = [
    "Conflict",
    "DbError",
    "LeaseLost",
    "NotFound",
    "Sessions",
    "make_engine",
    "upgrade",
]

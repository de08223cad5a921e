"""Per-model caches keyed by the model's version, so hot requests do not reload the graph.

A model's version is (revision, created_at): the revision grows with every change of its aspects,
actions, edges and observations, and created_at tells a model apart from a later one that got
the same id after a delete. Callers read the version and the cached value's source in one read
transaction, so a value never outlives the version it was built from.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, TypeVar

import planner
from planner.cache import forget

V = TypeVar("V")


class VersionCache(Generic[V]):
    """A small thread-safe LRU of one value per model id, valid for one version of the model."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._items: OrderedDict[int, tuple[Hashable, V]] = OrderedDict()

    def get(self, model_id: int, version: Hashable) -> V | None:
        with self._lock:
            item = self._items.get(model_id)
            if item is None or item[0] != version:
                return None
            self._items.move_to_end(model_id)
            return item[1]

    def put(self, model_id: int, version: Hashable, value: V) -> None:
        with self._lock:
            old = self._items.get(model_id)
            self._items[model_id] = (version, value)
            self._items.move_to_end(model_id)
            released = [old[1]] if old is not None and old[1] is not value else []
            while len(self._items) > self.size:
                released.append(self._items.popitem(last=False)[1][1])
        for v in released:
            self.released(v)

    def drop(self, model_id: int) -> None:
        with self._lock:
            old = self._items.pop(model_id, None)
        if old is not None:
            self.released(old[1])

    def released(self, value: V) -> None:
        """Called (outside the lock) for a value this cache no longer holds."""


class ModelCache(VersionCache[planner.ObjectModel]):
    """Compiled planner models (plans, beliefs and analysis use them)."""

    def released(self, value: planner.ObjectModel) -> None:
        # Its plan graph and transitions would otherwise outlive it in planner.cache.
        forget(value)


class ModelJsonCache(VersionCache[bytes]):
    """The serialised `GET /models/{id}` body (a ModelOut as JSON)."""

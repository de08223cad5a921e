"""Compiled planner models per (model id, revision), so a plan request does not reload the graph."""

from __future__ import annotations

import threading
from collections import OrderedDict

import planner


class ModelCache:
    """A small thread-safe LRU of planner ObjectModels keyed by model id and revision."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._items: OrderedDict[int, tuple[int, planner.ObjectModel]] = OrderedDict()

    def get(self, model_id: int, revision: int) -> planner.ObjectModel | None:
        with self._lock:
            item = self._items.get(model_id)
            if item is None or item[0] != revision:
                return None
            self._items.move_to_end(model_id)
            return item[1]

    def put(self, model_id: int, revision: int, model: planner.ObjectModel) -> None:
        with self._lock:
            self._items[model_id] = (revision, model)
            self._items.move_to_end(model_id)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def drop(self, model_id: int) -> None:
        with self._lock:
            self._items.pop(model_id, None)

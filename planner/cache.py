"""A small identity-keyed cache for structures compiled from frozen models.

Models hold `MappingProxyType` fields, so they cannot be hashed; hashing a 10,000-edge model on
every call would also cost more than the work it saves. The cache is therefore keyed by the
`id()` of the key objects, and each entry keeps a strong reference to them, so an id cannot be
reused by a new object while its entry lives. Each kind of structure has its own bounded
least-recently-used table, so short-lived keys (beliefs rebuilt per request) cannot evict the
expensive ones (compiled models).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import TypeVar

V = TypeVar("V")

MAX_ENTRIES_PER_KIND = 32
_lock = threading.Lock()
_tables: dict[str, OrderedDict[tuple[int, ...], tuple[tuple[object, ...], object]]] = {}


def cached(kind: str, keys: tuple[object, ...], build: Callable[[], V]) -> V:
    """Return `build()` for these key objects, computing it once while they stay cached.

    kind: names the table; structures of different kinds never share entries.
    """
    cache_key = tuple(id(k) for k in keys)
    with _lock:
        table = _tables.setdefault(kind, OrderedDict())
        hit = table.get(cache_key)
        if hit is not None and all(a is b for a, b in zip(hit[0], keys, strict=True)):
            table.move_to_end(cache_key)
            return hit[1]  # type: ignore[return-value]
    # Built outside the lock: two threads may both build; either result is correct.
    value = build()
    with _lock:
        table[cache_key] = (keys, value)
        table.move_to_end(cache_key)
        while len(table) > MAX_ENTRIES_PER_KIND:
            table.popitem(last=False)
    return value


def forget(obj: object) -> None:
    """Drop every structure compiled with `obj` among its keys, so a model the caller has
    replaced (a new version) does not stay alive here, with its compiled graphs, until 32
    newer entries of each kind push it out."""
    with _lock:
        for table in _tables.values():
            dead = [k for k, (keys, _) in table.items() if any(o is obj for o in keys)]
            for k in dead:
                del table[k]


def clear() -> None:
    """Forget every compiled structure (benchmarks use it to measure cold calls)."""
    with _lock:
        _tables.clear()

"""A small identity-keyed cache for structures compiled from frozen models.

Models hold `MappingProxyType` fields, so they cannot be hashed; hashing a 10,000-edge model on
every call would also cost more than the work it saves. The cache is therefore keyed by the
`id()` of the key objects, and each entry keeps a strong reference to them, so an id cannot be
reused by a new object while its entry lives. The size is bounded (least recently used goes).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import TypeVar

V = TypeVar("V")

_MAX_ENTRIES = 64
_lock = threading.Lock()
_entries: OrderedDict[tuple[str, tuple[int, ...]], tuple[tuple[object, ...], object]] = (
    OrderedDict()
)


def cached(kind: str, keys: tuple[object, ...], build: Callable[[], V]) -> V:
    """Return `build()` for these key objects, computing it once while they stay cached.

    kind: separates caches of different structures that share key objects.
    """
    cache_key = (kind, tuple(id(k) for k in keys))
    with _lock:
        hit = _entries.get(cache_key)
        if hit is not None and all(a is b for a, b in zip(hit[0], keys, strict=True)):
            _entries.move_to_end(cache_key)
            return hit[1]  # type: ignore[return-value]
    value = build()
    with _lock:
        _entries[cache_key] = (keys, value)
        _entries.move_to_end(cache_key)
        while len(_entries) > _MAX_ENTRIES:
            _entries.popitem(last=False)
    return value


def clear() -> None:
    """Forget every compiled structure (benchmarks use it to measure cold calls)."""
    with _lock:
        _entries.clear()

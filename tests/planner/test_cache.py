"""The identity cache: hits for the same objects, misses for equal copies, bounded size."""

from __future__ import annotations

from planner import cache


def test_the_cache_builds_once_per_object_and_kind() -> None:
    key = object()
    calls: list[int] = []

    def build() -> int:
        calls.append(1)
        return len(calls)

    assert cache.cached("t-a", (key,), build) == 1
    assert cache.cached("t-a", (key,), build) == 1
    assert cache.cached("t-b", (key,), build) == 2
    assert cache.cached("t-a", (object(),), build) == 3


def test_each_kind_is_bounded_and_keeps_its_recent_entries() -> None:
    keys = [object() for _ in range(cache.MAX_ENTRIES_PER_KIND + 5)]
    for i, k in enumerate(keys):
        cache.cached("t-bound", (k,), lambda i=i: i)
    # the oldest were evicted and are rebuilt; the newest still hit
    assert cache.cached("t-bound", (keys[0],), lambda: -1) == -1
    assert cache.cached("t-bound", (keys[-1],), lambda: -1) == len(keys) - 1


def test_forget_drops_every_structure_built_from_an_object_and_only_those() -> None:
    kept, gone = object(), object()
    cache.cached("t-forget-a", (gone,), lambda: "a")
    cache.cached("t-forget-b", (kept, gone), lambda: "b")
    cache.cached("t-forget-a", (kept,), lambda: "k")
    cache.forget(gone)
    assert cache.cached("t-forget-a", (gone,), lambda: "rebuilt") == "rebuilt"
    assert cache.cached("t-forget-b", (kept, gone), lambda: "rebuilt") == "rebuilt"
    assert cache.cached("t-forget-a", (kept,), lambda: "rebuilt") == "k"

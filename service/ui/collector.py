"""Pausing Python's cyclic garbage collector while a page builds a large acyclic structure.

A 10,000-edge model page allocates ~100,000 container objects (rows, planner edges, layout
tuples), an experiment page tens of thousands of lists parsing 289 results; reference counting
frees them all, none is in a cycle. With the collector running, each build promotes them and
sets off full collections over every live object of the process (measured: 150-450 ms of a
400 ms first view). Reference counting still frees everything while the collector is paused;
it runs again as soon as the last build ends.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_builds = 0
_was_enabled = False


@contextmanager
def collector_paused() -> Iterator[None]:
    """Nestable and thread-safe: the first build to start pauses, the last to end resumes
    (only if the collector was on when the first started)."""
    global _builds, _was_enabled
    with _lock:
        if _builds == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _builds += 1
    try:
        yield
    finally:
        with _lock:
            _builds -= 1
            if _builds == 0 and _was_enabled:
                gc.enable()

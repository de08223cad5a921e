"""Server-side state of the view's logins: the live sessions (so logout revokes one) and the
throttle on wrong tokens. Both are in memory, bounded, and per process (the service runs one):
a restart logs everybody out and forgets the failures.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable

#: The most logged-in sessions held; past it the oldest is logged out.
MAX_LIVE_SESSIONS = 10_000
#: Wrong tokens allowed from one client address within LOGIN_WINDOW_S before it must wait.
MAX_FAILED_LOGINS = 5
LOGIN_WINDOW_S = 60.0
#: Client addresses whose failures are remembered; past it the oldest is forgotten.
MAX_TRACKED_ADDRESSES = 10_000


class LiveSessions:
    """The ids of logged-in sessions and when each was issued (s since the epoch)."""

    def __init__(self, max_age_s: float, size: int = MAX_LIVE_SESSIONS) -> None:
        self.max_age_s = max_age_s
        self.size = size
        self._lock = threading.Lock()
        self._issued_s: OrderedDict[str, float] = OrderedDict()

    def add(self, session_id: str, issued_s: float) -> None:
        with self._lock:
            self._issued_s[session_id] = issued_s
            while len(self._issued_s) > self.size:
                self._issued_s.popitem(last=False)

    def alive(self, session_id: str, now_s: float) -> bool:
        with self._lock:
            issued = self._issued_s.get(session_id)
            if issued is None:
                return False
            if now_s - issued > self.max_age_s:
                del self._issued_s[session_id]
                return False
            return True

    def revoke(self, session_id: str) -> None:
        with self._lock:
            self._issued_s.pop(session_id, None)


class LoginThrottle:
    """Wrong logins per client address in a sliding window: `retry_after_s` says how long an
    address must wait (0 when it may try)."""

    def __init__(
        self,
        max_failures: int = MAX_FAILED_LOGINS,
        window_s: float = LOGIN_WINDOW_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_failures = max_failures
        self.window_s = window_s
        self.clock = clock
        self._lock = threading.Lock()
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()

    def _recent(self, address: str, now_s: float) -> deque[float]:
        times = self._failures.get(address, deque())
        while times and now_s - times[0] >= self.window_s:
            times.popleft()
        return times

    def retry_after_s(self, address: str) -> float:
        with self._lock:
            now_s = self.clock()
            times = self._recent(address, now_s)
            if len(times) < self.max_failures:
                return 0.0
            return self.window_s - (now_s - times[0])

    def failed(self, address: str) -> None:
        with self._lock:
            now_s = self.clock()
            times = self._recent(address, now_s)
            times.append(now_s)
            self._failures[address] = times
            self._failures.move_to_end(address)
            while len(self._failures) > MAX_TRACKED_ADDRESSES:
                self._failures.popitem(last=False)

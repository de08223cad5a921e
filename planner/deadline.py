"""A wall-clock deadline that long planner searches check between batches (no threads).

The caller (the service) makes one per request; the planner only reads the clock it is given,
so a search stops at a batch boundary, never in the middle of one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from planner.errors import InvalidValue, PlannerError

Clock = Callable[[], float]


@dataclass(frozen=True, slots=True)
class Deadline:
    """Work stops once clock() >= at_s. clock: seconds (time.monotonic by default)."""

    at_s: float
    limit_s: float
    clock: Clock = time.monotonic

    @classmethod
    def after(cls, seconds: float, clock: Clock = time.monotonic) -> Deadline:
        """The deadline `seconds` from now on `clock`."""
        if not (math.isfinite(seconds) and seconds > 0.0):
            raise InvalidValue("deadline_s", seconds, "a time > 0 s")
        return cls(clock() + seconds, seconds, clock)

    def passed(self) -> bool:
        return self.clock() >= self.at_s


class DeadlineExceeded(PlannerError):
    """A search found nothing to return before its deadline (limit_s seconds)."""

    def __init__(self, what: str, limit_s: float) -> None:
        self.what = what
        self.limit_s = limit_s
        super().__init__(f"{what} found no answer within its deadline of {limit_s:g} s")

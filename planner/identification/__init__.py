"""Active identification: the next action to tell candidate models apart, and when to stop.

POUCT's module imports pomdp_py (most of a second), so it is loaded only when that policy runs.
"""

from planner.identification.budget import PouctBudget
from planner.identification.choose import (
    DEFAULT_HORIZON,
    POLICIES,
    SCORES,
    STOP_ENTROPY_BITS,
    Decision,
    Policy,
    check_policy,
    choose_action,
    should_stop,
)

__all__ = [
    "DEFAULT_HORIZON",
    "POLICIES",
    "SCORES",
    "STOP_ENTROPY_BITS",
    "Decision",
    "Policy",
    "PouctBudget",
    "check_policy",
    "choose_action",
    "should_stop",
]

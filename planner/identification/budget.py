"""POUCT's search budget (kept apart from planner.identification.pouct, which imports pomdp_py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidValue


@dataclass(frozen=True, slots=True)
class PouctBudget:
    """POUCT's search settings.

    num_sims: simulations per decision (the search stops at num_sims or once max_time_s has
        passed, whichever comes first; the time is checked every CHUNK_SIMS simulations).
    max_time_s: wall-time bound of one search, seconds; None for no bound.
    max_depth: depth of the search tree and of its random rollouts, in actions.
    """

    num_sims: int = 1000
    max_time_s: float | None = None
    max_depth: int = 6
    discount: float = 0.95
    declare_reward: float = 20.0

    def __post_init__(self) -> None:
        if isinstance(self.num_sims, bool) or not isinstance(self.num_sims, int):
            raise InvalidValue("pouct.num_sims", self.num_sims, "a whole number from 1")
        if self.num_sims < 1:
            raise InvalidValue("pouct.num_sims", self.num_sims, "a whole number from 1")
        if self.max_time_s is not None and not (
            np.isfinite(self.max_time_s) and self.max_time_s > 0.0
        ):
            raise InvalidValue("pouct.max_time_s", self.max_time_s, "a time > 0 s, or None")
        if isinstance(self.max_depth, bool) or not isinstance(self.max_depth, int):
            raise InvalidValue("pouct.max_depth", self.max_depth, "a whole number from 1")
        if self.max_depth < 1:
            raise InvalidValue("pouct.max_depth", self.max_depth, "a whole number from 1")
        if not 0.0 < self.discount <= 1.0:
            raise InvalidValue("pouct.discount", self.discount, "a number in (0, 1]")
        if not (np.isfinite(self.declare_reward) and self.declare_reward > 0.0):
            raise InvalidValue("pouct.declare_reward", self.declare_reward, "a number > 0")

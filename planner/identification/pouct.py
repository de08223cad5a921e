"""pomdp_py's POUCT over the same joint models and δ sensor model as the entropy policy.

The POMDP's state is a hypothesis (model, aspect) of the belief, plus a terminal state. Its
actions are the models' shared actions (reward -1 each; one undefined at an aspect leaves it in
place, as in planner.belief.predict) and "declare model m" (+declare_reward if m is the true
model, -declare_reward if not, then terminal). Observations are appearance labels under the δ
model of planner.active. The belief is handed over as a pomdp_py Histogram before every
decision, and a fresh tree is searched from it. The stop test, not POUCT, decides when to stop,
so the chosen action is the shared action with the highest Q-value at the root.
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pomdp_py
import scipy.sparse as sp

from planner.active import SensorTables, sensor_tables
from planner.belief import Belief, Joint
from planner.cache import cached
from planner.deadline import Deadline
from planner.identification.budget import PouctBudget

TERMINAL = -1
# Simulations per pomdp_py search call; the time bound is checked between calls.
CHUNK_SIMS = 50


class State(pomdp_py.State):
    """A hypothesis index of the joint belief, or TERMINAL after a declaration."""

    def __init__(self, index: int) -> None:
        self.index = index

    def __hash__(self) -> int:
        return self.index

    def __eq__(self, other: object) -> bool:
        return isinstance(other, State) and self.index == other.index


class Act(pomdp_py.Action):
    """A shared action by name, or the declaration of model `declare` (an index, or -1)."""

    def __init__(self, name: str, declare: int = -1) -> None:
        self.name = name
        self.declare = declare

    def __hash__(self) -> int:
        return hash(self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Act) and self.name == other.name


class Obs(pomdp_py.Observation):
    """A label index, or -1 (seen only in the terminal state)."""

    def __init__(self, label: int) -> None:
        self.label = label

    def __hash__(self) -> int:
        return self.label

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Obs) and self.label == other.label


@dataclass(frozen=True, slots=True)
class _Outcomes:
    """Per action, T^T in CSC form: column x lists where hypothesis x goes (indices) and with
    what probability (data). The per-column cumulative sums are taken when a column is sampled:
    materialising them for every (action, hypothesis) held A*N small arrays (gigabytes on a
    model at the size limits)."""

    columns: Mapping[str, sp.csc_matrix]


def _outcomes(j: Joint) -> _Outcomes:
    return _Outcomes({a: sp.csc_matrix(t_t) for a, t_t in j.transitions_t.items()})


class _Transition(pomdp_py.TransitionModel):
    def __init__(self, outcomes: _Outcomes, rng: random.Random) -> None:
        self.outcomes = outcomes
        self.rng = rng

    def sample(self, state: State, action: Act) -> State:
        if state.index == TERMINAL or action.declare >= 0:
            return State(TERMINAL)
        csc = self.outcomes.columns[action.name]
        lo, hi = csc.indptr[state.index], csc.indptr[state.index + 1]
        targets = csc.indices[lo:hi]
        cum = np.cumsum(csc.data[lo:hi])
        k = int(np.searchsorted(cum, self.rng.random() * cum[-1], side="right"))
        return State(int(targets[min(k, len(targets) - 1)]))


class _Observe(pomdp_py.ObservationModel):
    def __init__(self, tables: SensorTables, rng: random.Random) -> None:
        self.t = tables
        self.rng = rng

    def sample(self, next_state: State, action: Act) -> Obs:
        if next_state.index == TERMINAL:
            return Obs(-1)
        true = int(self.t.label_of[next_state.index])
        if self.t.n_labels == 1 or self.rng.random() < self.t.hit:
            return Obs(true)
        other = self.rng.randrange(self.t.n_labels - 1)
        return Obs(other + (other >= true))

    def probability(self, observation: Obs, next_state: State, action: Act) -> float:
        if next_state.index == TERMINAL:
            return 1.0 if observation.label == -1 else 0.0
        same = observation.label == int(self.t.label_of[next_state.index])
        return self.t.hit if same else self.t.other


class _Reward(pomdp_py.RewardModel):
    def __init__(self, model_of: np.ndarray, declare_reward: float) -> None:
        self.model_of = model_of
        self.declare_reward = declare_reward

    def sample(self, state: State, action: Act, next_state: State) -> float:
        if state.index == TERMINAL:
            return 0.0
        if action.declare >= 0:
            right = action.declare == int(self.model_of[state.index])
            return self.declare_reward if right else -self.declare_reward
        return -1.0


class _UniformRollout(pomdp_py.RolloutPolicy):
    def __init__(self, actions: list[Act], rng: random.Random) -> None:
        self.actions = actions
        self.rng = rng

    def sample(self, state: State) -> Act:
        return self.rng.choice(self.actions)

    def rollout(self, state: State, history: object = None) -> Act:
        return self.rng.choice(self.actions)

    def get_all_actions(self, state: object = None, history: object = None) -> list[Act]:
        return self.actions


# pomdp_py samples the root belief with the global `random`: one search at a time holds it, so
# two threads' searches cannot interleave their draws (and each stays repeatable for its seed).
_global_random = threading.Lock()


@contextmanager
def _seeded_global_random(seed: int) -> Iterator[None]:
    """Seed the global `random` for one search, then restore its state."""
    with _global_random:
        saved = random.getstate()
        random.seed(seed)
        try:
            yield
        finally:
            random.setstate(saved)


def pouct_scores(
    belief: Belief,
    j: Joint,
    delta: float,
    budget: PouctBudget,
    seed: int,
    deadline: Deadline | None = None,
) -> tuple[dict[str, float], int, bool]:
    """Root Q-values of the shared actions after one seeded POUCT search, its simulations, and
    whether the deadline cut it short of budget.num_sims (checked every CHUNK_SIMS simulations).

    j: the joint of the belief over the models (planner.belief.joint).
    """
    rng = random.Random(seed)
    shared = [Act(a) for a in j.actions]
    declares = [Act(f"declare:{m}", i) for i, m in enumerate(j.model_names)]
    rollout = _UniformRollout(shared + declares, rng)
    histogram = pomdp_py.Histogram(
        {State(i): float(p) for i, p in enumerate(belief.probabilities) if p > 0.0}
    )
    agent = pomdp_py.Agent(
        histogram,
        rollout,
        _Transition(cached("pouct-outcomes", (j,), lambda: _outcomes(j)), rng),
        _Observe(sensor_tables(j, delta), rng),
        _Reward(j.model_of, budget.declare_reward),
    )
    done = 0
    cut = False
    started = time.perf_counter()
    with _seeded_global_random(seed):
        # pomdp_py ignores planning_time when num_sims is set; searching in chunks on the same
        # tree (plan() continues from agent.tree) honours both, overshooting by < one chunk.
        while done < budget.num_sims:
            sims = min(CHUNK_SIMS, budget.num_sims - done)
            pomdp_py.POUCT(
                max_depth=budget.max_depth,
                discount_factor=budget.discount,
                num_sims=sims,
                exploration_const=budget.declare_reward,
                rollout_policy=rollout,
            ).plan(agent)
            done += sims
            if budget.max_time_s is not None and time.perf_counter() - started >= budget.max_time_s:
                break
            if deadline is not None and done < budget.num_sims and deadline.passed():
                cut = True
                break
    root = agent.tree
    scores = {a.name: float(root[a].value) for a in shared if root[a] is not None}
    return scores, done, cut

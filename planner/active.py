"""Active identification: choose the action whose outcome best tells the models apart.

The value of a belief b is the entropy of its marginal over model identity, H_M(b). One step
ahead, action a is scored by E_z[H_M(b_{a,z})], where b_a = predict(b, a) and z is the appearance
label seen afterwards under the δ sensor model (planner.belief). With horizon k the score is
the expectimax (here expectimin) over k actions and k observations, enumerated exactly:
V_0(b) = H_M(b), V_k(b) = min_a E_z[V_{k-1}(b_{a,z})]. Beliefs of one depth are processed as
one (B, N) batch, so the cost is numpy work, not Python loops over hypotheses.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from planner.belief import Belief, Joint, Models, joint
from planner.errors import InvalidValue
from planner.model import check_probability

MAX_HORIZON = 4
# Largest (beliefs x hypotheses) batch one depth of the enumeration may hold (160 MB of floats).
MAX_BATCH_VALUES = 20_000_000
# Scores closer than this count as equal; the first action in name order wins the tie.
TIE_BITS = 1e-12


@dataclass(frozen=True, slots=True)
class ActionChoice:
    """The chosen action, its expected model entropy (bits), and every action's score (bits)."""

    action: str
    expected_entropy_bits: float
    candidates: Mapping[str, float]


def _xlog2x(q: np.ndarray) -> np.ndarray:
    out = np.zeros_like(q)
    np.log2(q, out=out, where=q > 0.0)
    return q * out


@dataclass(frozen=True, slots=True)
class SensorTables:
    """The δ sensor model in factored form (never an (N, K) matrix: K can be as large as N).

    hit: P(stored label | hypothesis); other: P(each other label | hypothesis).
    label_of: (N,) label index of each hypothesis; n_labels: K.
    label_model_t: (K*M, N) CSR, 1 where hypothesis n has (label, model) = row.
    model_onehot: (N, M) one-hot of the model per hypothesis.
    """

    hit: float
    other: float
    label_of: np.ndarray
    n_labels: int
    n_models: int
    label_model_t: sp.csr_matrix
    model_onehot: np.ndarray


def sensor_tables(j: Joint, delta: float) -> SensorTables:
    k, m, n = len(j.labels), len(j.model_names), len(j.hypotheses)
    # With a single label there is nothing else to mistake it for: it is always seen.
    hit, other = (1.0 - delta, delta / (k - 1)) if k > 1 else (1.0, 0.0)
    rows = np.arange(n)
    label_model_t = sp.csr_matrix(
        (np.ones(n), (j.label_of * m + j.model_of, rows)), shape=(k * m, n)
    )
    onehot = np.zeros((n, m))
    onehot[rows, j.model_of] = 1.0
    return SensorTables(hit, other, j.label_of, k, m, label_model_t, onehot)


def _scores(beliefs: np.ndarray, j: Joint, t: SensorTables, depth: int) -> np.ndarray:
    """(A, B) expected model entropy (bits) after taking each action first, then acting well.

    beliefs: (B, N) rows that sum to 1 (or all-zero rows, which score 0 and carry weight 0).
    """
    b, n = beliefs.shape
    out = np.empty((len(j.actions), b))
    for ai, action in enumerate(j.actions):
        predicted = np.asarray((j.transitions_t[action] @ beliefs.T).T)  # (B, N)
        # q[b, z, m] = P(z, model m): `other` everywhere plus (hit - other) on the stored label.
        same = np.asarray((t.label_model_t @ predicted.T).T).reshape(b, t.n_labels, t.n_models)
        mass = predicted @ t.model_onehot  # (B, M)
        q = t.other * mass[:, None, :] + (t.hit - t.other) * same  # (B, K, M)
        p_z = q.sum(axis=2)  # (B, K)
        if depth == 1:
            # sum_z p(z) H(q_z / p(z)) = sum_z [p(z) log p(z) - sum_m q log q], no division.
            out[ai] = _xlog2x(p_z).sum(axis=1) - _xlog2x(q).sum(axis=(1, 2))
            continue
        posterior = np.repeat(t.other * predicted[:, None, :], t.n_labels, axis=1)  # (B, K, N)
        cols = np.arange(n)
        posterior[:, t.label_of, cols] += (t.hit - t.other) * predicted
        posterior /= np.where(p_z > 0.0, p_z, 1.0)[:, :, None]
        values = _scores(posterior.reshape(-1, n), j, t, depth - 1).min(axis=0)  # (B*K,)
        out[ai] = np.sum(p_z * values.reshape(p_z.shape), axis=1)
    return np.maximum(out, 0.0)


def next_action(
    belief: Belief, models: Models, horizon: int = 1, delta: float = 0.1
) -> ActionChoice:
    """The action minimising the expected entropy over model identity `horizon` steps ahead.

    Actions are shared by name across models; one undefined at an aspect leaves it in place.
    The enumeration holds K^(horizon-1) beliefs of N hypotheses at once (K labels), so a
    horizon that would need more than MAX_BATCH_VALUES numbers is refused.
    """
    if isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= MAX_HORIZON:
        raise InvalidValue("horizon", horizon, f"a whole number from 1 to {MAX_HORIZON}")
    delta = check_probability("delta", delta)
    j = joint(belief, models)
    if not j.actions:
        raise InvalidValue("models", "no actions", "models with at least one action")
    n, k = len(j.hypotheses), len(j.labels)
    if k ** (horizon - 1) * n > MAX_BATCH_VALUES:
        feasible = 1
        while k**feasible * n <= MAX_BATCH_VALUES:
            feasible += 1
        raise InvalidValue(
            "horizon", horizon, f"at most {feasible} for {n} hypotheses and {k} labels"
        )
    scores = _scores(belief.probabilities[None, :], j, sensor_tables(j, delta), horizon)[:, 0]
    best = int(np.argmax(scores <= scores.min() + TIE_BITS))
    return ActionChoice(
        action=j.actions[best],
        expected_entropy_bits=float(scores[best]),
        candidates=MappingProxyType({a: float(s) for a, s in zip(j.actions, scores, strict=True)}),
    )


def random_action(belief: Belief, models: Models, rng: np.random.Generator) -> str:
    """A uniformly random action name of the models (the baseline next_action must beat)."""
    j = joint(belief, models)
    if not j.actions:
        raise InvalidValue("models", "no actions", "models with at least one action")
    return j.actions[int(rng.integers(len(j.actions)))]

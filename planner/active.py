"""Active identification: choose the action whose outcome best tells the models apart.

The value of a belief b is the entropy of its marginal over model identity, H_M(b). One step
ahead, action a is scored by E_z[H_M(b_{a,z})], where b_a = predict(b, a) and z is the appearance
label seen afterwards. With horizon k the score is the expectimin over k actions and k
observations, enumerated exactly: V_0(b) = H_M(b), V_k(b) = min_a E_z[V_{k-1}(b_{a,z})].

Two sensor models (SENSORS):
- "per-look" (the default): every look draws a fresh label under the δ model (1 - δ the stored
  label, δ/(K-1) each other), so looking again at the same aspect is new evidence. It is the
  predictive of the filter the project runs (planner.update_appearance, and the service's
  likelihood updates, count every look), so its expected entropies are the filter's.
- "per-view" (opt-in, decision 0028): the label is a function of the view, and its error
  belongs to the view, so a view already observed tells nothing new. An outcome that leaves
  the aspect where it was, or that lands in an aspect already seen, yields one more
  observation, "repeat", which every such hypothesis shows with probability 1; only a new view
  yields a δ-model label. "Already seen" is a probability per hypothesis: the largest
  P(aspect | model) of the belief, of the `history` given and of the look-ahead's own beliefs.
  When several actions expect the same entropy, the one most likely to show a new view is
  taken. Decision 0045 says why it is no longer the default: no sensor reports "repeat" (a
  repeated view shows a label), so when the chance of a repeat differs between models the
  "repeat" tells them apart in the look-ahead and in no real outcome.

Every action of one depth is scored in one batch, and the labels that no new view's mass
carries all give the same posterior, so they are expanded once (weighted by their count).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
import scipy.sparse as sp

from planner.belief import Belief, Joint, Models, as_models, joint
from planner.cache import cached
from planner.deadline import Deadline, DeadlineExceeded
from planner.errors import InvalidValue
from planner.model import check_probability

MAX_HORIZON = 4
# Largest (beliefs x hypotheses) batch one depth of the enumeration may hold (160 MB of floats).
MAX_BATCH_VALUES = 20_000_000
# Numbers one batch of the enumeration materialises at most; larger batches run in row chunks.
CHUNK_VALUES = 4_000_000
# Scores closer than this count as equal; the first action in name order wins the tie.
TIE_BITS = 1e-12
# Seconds an action costs when the costs given do not name it.
UNPRICED_COST_S = 1.0

# Why a deadline-bound search stopped short of its horizon: out of time, or the next depth's
# children would not fit in MAX_BATCH_VALUES numbers.
CUT_DEADLINE = "deadline"
CUT_SIZE = "size"

Sensor = Literal["per-view", "per-look"]
SENSORS: tuple[Sensor, ...] = ("per-view", "per-look")
DEFAULT_SENSOR: Sensor = "per-look"


@dataclass(frozen=True, slots=True)
class ActionChoice:
    """The chosen action, its expected model entropy (bits), and every action's score (bits).

    horizon: the look-ahead the scores are for; truncated: why it is less than the horizon
    asked for (CUT_DEADLINE or CUT_SIZE), None when the search went the whole way.
    gain_rates_bits_per_s: cost-aware only, each action's expected entropy removed per second
    of its look-ahead path (the score it was chosen by); expected_cost_s: the chosen path's
    expected seconds. Both None when cost-blind.
    """

    action: str
    expected_entropy_bits: float
    candidates: Mapping[str, float]
    horizon: int = 1
    truncated: str | None = None
    gain_rates_bits_per_s: Mapping[str, float] | None = None
    expected_cost_s: float | None = None


class _Cut(Exception):
    """A deadline-bound search stops: out of time or too large (reason: CUT_*)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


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


def check_sensor(sensor: object) -> Sensor:
    if sensor not in SENSORS:
        raise InvalidValue("sensor", sensor, "one of " + ", ".join(SENSORS))
    return sensor


@dataclass(frozen=True, slots=True)
class _Structure:
    """What the look-ahead needs of a joint, independent of δ (built once per joint).

    stacked_t: (A*N, N) CSR; rows a*N .. (a+1)*N - 1 are action a's T^T.
    stay: (A, N) probability that action a leaves hypothesis n where it is (T's diagonal).
    A cell is one (label, model) pair that some hypothesis has: cells_t (C, N) CSR sums a row's
    mass per cell, cell_model (C,) is each cell's model. labels_t (K, N) CSR sums it per label.
    """

    n_actions: int
    n_labels: int
    label_of: np.ndarray
    model_of: np.ndarray
    stacked_t: sp.csr_matrix
    stay: np.ndarray
    cells_t: sp.csr_matrix
    cell_model: np.ndarray
    labels_t: sp.csr_matrix
    model_onehot: np.ndarray


def _structure(j: Joint) -> _Structure:
    mats = [j.transitions_t[a] for a in j.actions]
    n, k, m = len(j.hypotheses), len(j.labels), len(j.model_names)
    rows, ones = np.arange(n), np.ones(n)
    onehot = np.zeros((n, m))
    onehot[rows, j.model_of] = 1.0
    cells, cell_of = np.unique(j.label_of * m + j.model_of, return_inverse=True)
    return _Structure(
        n_actions=len(mats),
        n_labels=k,
        label_of=np.asarray(j.label_of),
        model_of=np.asarray(j.model_of),
        stacked_t=sp.csr_matrix(sp.vstack(mats, format="csr")),
        stay=np.stack([np.asarray(t.diagonal(), dtype=float) for t in mats]),
        cells_t=sp.csr_matrix((ones, (cell_of, rows)), shape=(len(cells), n)),
        cell_model=cells % m,
        labels_t=sp.csr_matrix((ones, (j.label_of, rows)), shape=(k, n)),
        model_onehot=onehot,
    )


@dataclass(frozen=True, slots=True)
class _Search:
    """deadline: None searches to the end whatever it costs (the planner's own callers)."""

    s: _Structure
    hit: float
    other: float
    deadline: Deadline | None = None
    cost_s: np.ndarray | None = None  # (A,) seconds per action: the search is cost-aware
    defined: np.ndarray | None = None  # (A, N) bool: only runnable actions (runnable_rows)


def _check_deadline(s: _Search) -> None:
    if s.deadline is not None and s.deadline.passed():
        raise _Cut(CUT_DEADLINE)


def _seen_after(rows: np.ndarray, seen: np.ndarray, st: _Structure) -> np.ndarray:
    """seen, raised to each row's P(aspect | model) (the row's robot is at that aspect)."""
    mass = (rows @ st.model_onehot)[:, st.model_of]
    given = np.divide(rows, mass, out=np.zeros_like(rows), where=mass > 0.0)
    return np.maximum(seen, given)


Scored = tuple[np.ndarray, np.ndarray | None]


def model_entropies_bits(rows: np.ndarray, model_onehot: np.ndarray) -> np.ndarray:
    """(B,) entropy of each row's model marginal, bits; rows (B, N), model_onehot (N, M)."""
    return np.maximum(-_xlog2x(rows @ model_onehot).sum(axis=1), 0.0)


def gain_rates(entropy_bits: np.ndarray, values: np.ndarray, cost_s: np.ndarray) -> np.ndarray:
    """Expected entropy removed per second, bits/s: (entropy_bits - values) / cost_s, the gain
    clipped at 0 (a posterior's expected entropy never exceeds its prior's, up to rounding)."""
    return np.maximum(entropy_bits - values, 0.0) / cost_s


def defined_actions(j: Joint, models: Models) -> np.ndarray:
    """(A, N) bool: hypothesis n's model has an edge by action a out of n's aspect."""
    col = {a: i for i, a in enumerate(j.actions)}
    pos = {h: i for i, h in enumerate(j.hypotheses)}
    out = np.zeros((len(j.actions), len(j.hypotheses)), dtype=bool)
    for m in as_models(models):
        for e in m.edges:
            i = pos.get((m.name, e.source))
            if i is not None and e.action in col:
                out[col[e.action], i] = True
    return out


def runnable_rows(rows: np.ndarray, defined: np.ndarray, model_onehot: np.ndarray) -> np.ndarray:
    """(B, A) bool: the actions the worker would run from each row (B, N) of beliefs, those the
    most likely model has an edge for out of its most likely aspect (ties: the first).
    defined: (A, N) from defined_actions; model_onehot: (N, M)."""
    top = (rows @ model_onehot).argmax(axis=1)
    own = np.where(model_onehot[:, top].T > 0.0, rows, -1.0)
    return defined[:, own.argmax(axis=1)].T


def _best(beliefs: np.ndarray, scored: Scored, s: _Search) -> Scored:
    """(B,) value of each row under its best action, and (B,) that action's expected path cost.

    Cost-blind: the least expected entropy. Cost-aware: the largest gain per second, where the
    gain and the seconds are those of the whole look-ahead path (decision 0045). With s.defined
    only runnable actions compete, and a row where none can run ends the identification: its
    value is its own entropy, at no further cost."""
    values, costs = scored
    ok = None if s.defined is None else runnable_rows(beliefs, s.defined, s.s.model_onehot).T
    if costs is None and ok is None:
        return values.min(axis=0), None
    h = model_entropies_bits(beliefs, s.s.model_onehot)
    if costs is None:
        assert ok is not None
        return np.where(ok.any(axis=0), np.where(ok, values, np.inf).min(axis=0), h), None
    rates = gain_rates(h[None, :], values, costs)
    if ok is not None:
        rates = np.where(ok, rates, -np.inf)
    pick = rates.argmax(axis=0)[None, :]
    value, cost = np.take_along_axis(values, pick, 0)[0], np.take_along_axis(costs, pick, 0)[0]
    if ok is None:
        return value, cost
    stuck = ~ok.any(axis=0)
    return np.where(stuck, h, value), np.where(stuck, 0.0, cost)


def _values(beliefs: np.ndarray, seen: np.ndarray | None, s: _Search, depth: int) -> Scored:
    """(B,) V_depth of each row and (B,) its expected path cost in seconds (None when the search
    is cost-blind), in chunks of rows that keep each batch under CHUNK_VALUES."""
    b, n = beliefs.shape
    st = s.s
    # A batch holds (A, B, N) masses and, below depth 1, up to A*(K+2) children per row.
    width = st.n_actions * n * (st.n_labels + 2 if depth > 1 else 1)
    step = max(1, CHUNK_VALUES // width)
    if b <= step:
        return _best(beliefs, _scores(beliefs, seen, s, depth), s)
    out = np.empty(b)
    cost = None if s.cost_s is None else np.empty(b)
    for lo in range(0, b, step):
        _check_deadline(s)
        part = None if seen is None else seen[lo : lo + step]
        rows = beliefs[lo : lo + step]
        value, path = _best(rows, _scores(rows, part, s, depth), s)
        out[lo : lo + step] = value
        if cost is not None and path is not None:
            cost[lo : lo + step] = path
    return out, cost


def _per_row(m_t: sp.csr_matrix, rows: np.ndarray) -> np.ndarray:
    """(R, G) each row's mass summed per group, for a (G, N) 0/1 matrix m_t."""
    return np.asarray(m_t @ rows.T).T


def _scores(beliefs: np.ndarray, seen: np.ndarray | None, s: _Search, depth: int) -> Scored:
    """(A, B) expected model entropy (bits) after taking each action first, then acting well,
    and (A, B) the expected seconds of that path (None when the search is cost-blind).

    beliefs: (B, N) rows that sum to 1; seen: (B, N) P(each hypothesis' view was observed), or
    None for the per-look sensor (every look fresh).
    Label z's joint with model m is q[z, m] = base[m] + c * same[z, m] (c = hit - other): base is
    the mass every label gets, same the fresh mass whose stored label is z. Only the (label,
    model) cells some hypothesis has can differ from base, so sums over q run over the cells.
    """
    _check_deadline(s)
    st = s.s
    b, n = beliefs.shape
    a_n, k = st.n_actions, st.n_labels
    r_n = a_n * b
    predicted = np.asarray(st.stacked_t @ beliefs.T).reshape(a_n, n, b).transpose(0, 2, 1)
    fresh, repeat = _split(predicted, beliefs, seen, st)
    c = s.hit - s.other
    base = s.other * fresh  # (R, N) every label's share of the fresh mass
    by_label = _per_row(st.labels_t, fresh)  # (R, K)
    p_base = base.sum(axis=1)  # (R,) P(z) of a label no fresh mass carries
    p_label = p_base[:, None] + c * by_label  # (R, K)
    if depth == 1:
        # sum_z p(z) H(q_z / p(z)) = sum_z p(z) log p(z) - sum_{z,m} q log q; every label has the
        # base terms, the cells add their corrections (0 where they hold no fresh mass), and
        # the repeat is one more observation.
        base_m = base @ st.model_onehot  # (R, M)
        base_cell = base_m[:, st.cell_model]  # (R, C)
        q_cell = base_cell + c * _per_row(st.cells_t, fresh)
        sum_q = k * _xlog2x(base_m).sum(axis=1) + (_xlog2x(q_cell) - _xlog2x(base_cell)).sum(1)
        sum_p = k * _xlog2x(p_base) + (_xlog2x(p_label) - _xlog2x(p_base[:, None])).sum(axis=1)
        if repeat is not None:
            sum_q += _xlog2x(repeat @ st.model_onehot).sum(axis=1)
            sum_p += _xlog2x(repeat.sum(axis=1))
        first = None if s.cost_s is None else np.repeat(s.cost_s[:, None], b, axis=1)
        return np.maximum(sum_p - sum_q, 0.0).reshape(a_n, b), first
    carried = by_label > 0.0
    lr, lz = np.nonzero(carried & (p_label > 0.0))
    # Every label no fresh mass carries gives the same posterior: expanded once, weighted by count.
    n_rest = k - carried.sum(axis=1)
    rest = np.nonzero((n_rest > 0) & (p_base > 0.0))[0]
    p_repeat = None if repeat is None else repeat.sum(axis=1)
    again = None if p_repeat is None else np.nonzero(p_repeat > 0.0)[0]
    n_children = len(lr) + len(rest) + (0 if again is None else len(again))
    if s.deadline is not None and n_children * n > MAX_BATCH_VALUES:
        raise _Cut(CUT_SIZE)
    p_lab = p_label[lr, lz]
    labelled = base[lr] + c * fresh[lr] * (st.label_of[None, :] == lz[:, None])
    rows = [labelled / p_lab[:, None], base[rest] / p_base[rest][:, None]]
    owners = [lr, rest]
    weights = [p_lab, n_rest[rest] * p_base[rest]]
    if repeat is not None and p_repeat is not None and again is not None:
        rows.append(repeat[again] / p_repeat[again][:, None])
        owners.append(again)
        weights.append(p_repeat[again])
    children, owner = np.concatenate(rows), np.concatenate(owners)
    child_seen = None if seen is None else _seen_after(children, seen[owner % b], st)
    values, paths = _values(children, child_seen, s, depth - 1)
    w = np.concatenate(weights)
    out = np.bincount(owner, weights=w * values, minlength=r_n)
    if s.cost_s is None or paths is None:
        return np.maximum(out.reshape(a_n, b), 0.0), None
    then = np.bincount(owner, weights=w * paths, minlength=r_n).reshape(a_n, b)
    return np.maximum(out.reshape(a_n, b), 0.0), s.cost_s[:, None] + then


def _split(
    predicted: np.ndarray, beliefs: np.ndarray, seen: np.ndarray | None, st: _Structure
) -> tuple[np.ndarray, np.ndarray | None]:
    """(R, N) predicted mass that shows a new view, and (R, N) mass that repeats one (None for
    the per-look sensor, where every look is new). Rows are (action, belief) pairs."""
    a_n, b, n = predicted.shape
    if seen is None:
        return predicted.reshape(a_n * b, n), None
    moved = np.maximum(predicted - st.stay[:, None, :] * beliefs[None], 0.0)
    fresh = moved * (1.0 - seen)[None]
    return fresh.reshape(a_n * b, n), (predicted - fresh).reshape(a_n * b, n)


def check_history(belief: Belief, history: Sequence[Belief]) -> tuple[Belief, ...]:
    """The history as a tuple; every entry must be a belief over the belief's own hypotheses."""
    for i, earlier in enumerate(history):
        if not isinstance(earlier, Belief) or earlier.hypotheses != belief.hypotheses:
            raise InvalidValue(
                f"history[{i}]", "other hypotheses", "beliefs over the belief's own hypotheses"
            )
    return tuple(history)


def _seen_from(belief: Belief, history: Sequence[Belief], st: _Structure) -> np.ndarray:
    rows = [belief.probabilities, *(b.probabilities for b in check_history(belief, history))]
    stacked = np.stack(rows)
    return _seen_after(stacked, np.zeros_like(stacked), st).max(axis=0)


@dataclass(frozen=True, slots=True)
class RootScores:
    """Every action's scores at the root, in joint action order.

    values: (A,) expected model entropy `horizon` steps ahead, bits; new_view: (A,) probability
    that the outcome shows a new view (1 under the per-look sensor); cost_s: (A,) expected
    seconds of the look-ahead path that starts with the action (None when cost-blind).
    """

    values: np.ndarray
    new_view: np.ndarray
    cost_s: np.ndarray | None = None


def search_scores(
    belief: Belief,
    models: Models,
    horizon: int,
    delta: float,
    sensor: Sensor = DEFAULT_SENSOR,
    history: Sequence[Belief] = (),
    deadline: Deadline | None = None,
    cost_s: np.ndarray | None = None,
    only_runnable: bool = False,
) -> RootScores:
    """Every action's expected model entropy `horizon` steps ahead (and, given (A,) cost_s in
    joint action order, seconds: every depth then picks by gain per second).

    With a deadline, raises _Cut between batches once it has passed, or before a batch of
    children larger than MAX_BATCH_VALUES numbers (next_action then keeps a shallower horizon).
    """
    j = joint(belief, models)
    st = cached("lookahead", (j,), lambda: _structure(j))
    k = st.n_labels
    hit, other = (1.0 - delta, delta / (k - 1)) if k > 1 else (1.0, 0.0)
    defined = cached("defined", (j,), lambda: defined_actions(j, models)) if only_runnable else None
    s = _Search(st, hit, other, deadline, cost_s, defined)
    root = belief.probabilities[None, :]
    seen = _seen_from(belief, history, st)[None, :] if sensor == "per-view" else None
    predicted = np.asarray(st.stacked_t @ root.T).reshape(st.n_actions, -1, 1).transpose(0, 2, 1)
    # The (A, N) root arrays are dropped before the search makes its own (peak memory).
    new_view = _split(predicted, root, seen, st)[0].sum(axis=1)
    del predicted
    values, paths = _scores(root, seen, s, horizon)
    return RootScores(values[:, 0], new_view, None if paths is None else paths[:, 0])


def _deepening(
    belief: Belief,
    models: Models,
    horizon: int,
    delta: float,
    sensor: Sensor,
    history: Sequence[Belief],
    deadline: Deadline,
    cost_s: np.ndarray | None,
    only_runnable: bool,
) -> tuple[RootScores, int, str | None]:
    """Scores of the deepest horizon up to `horizon` that finishes before the deadline (and
    fits), searched 1, 2, ... deep: (scores, horizon reached, why it stopped short).
    Each depth's scores are exactly those search_scores gives without a deadline."""
    best: RootScores | None = None
    for h in range(1, horizon + 1):
        try:
            best = search_scores(
                belief, models, h, delta, sensor, history, deadline, cost_s, only_runnable
            )
        except _Cut as cut:
            if best is None:
                raise DeadlineExceeded("the entropy look-ahead", deadline.limit_s) from None
            return best, h - 1, cut.reason
    assert best is not None  # horizon >= 1
    return best, horizon, None


def check_costs_s(costs_s: Mapping[str, float], actions: Sequence[str]) -> np.ndarray:
    """(A,) seconds per action in `actions` order: costs_s's, UNPRICED_COST_S for one it lacks.
    Every cost must be a finite number of seconds > 0 (a free action would have an infinite
    gain per second), and every name an action of the models."""
    if not isinstance(costs_s, Mapping):
        raise InvalidValue("costs_s", type(costs_s).__name__, "a mapping of action name to seconds")
    for name, cost in costs_s.items():
        if name not in actions:
            raise InvalidValue(f"costs_s[{name}]", name, "one of " + ", ".join(actions))
        ok = isinstance(cost, int | float) and not isinstance(cost, bool)
        if not (ok and math.isfinite(cost) and cost > 0.0):
            raise InvalidValue(f"costs_s[{name}]", cost, "a finite number of seconds > 0")
    return np.array([float(costs_s.get(a, UNPRICED_COST_S)) for a in actions])


def _pick(scores: RootScores, entropy_bits: float, allowed: np.ndarray) -> tuple[int, np.ndarray]:
    """The chosen action's index and (A,) the scores it was chosen by: the expected entropy
    (least wins) or, cost-aware, the gain per second (largest wins); only `allowed` compete.
    Among equals, the likeliest new view; then the first in name order."""
    if scores.cost_s is None:
        ranked = np.where(allowed, scores.values, np.inf)
        tied = ranked <= ranked.min() + TIE_BITS
        by = scores.values
    else:
        by = gain_rates(np.array(entropy_bits), scores.values, scores.cost_s)
        ranked = np.where(allowed, by, -np.inf)
        tied = ranked >= ranked.max() - TIE_BITS
    new_view = scores.new_view
    return int(np.argmax(tied & (new_view >= new_view[tied].max() - TIE_BITS))), by


def next_action(
    belief: Belief,
    models: Models,
    horizon: int = 1,
    delta: float = 0.1,
    sensor: Sensor = DEFAULT_SENSOR,
    history: Sequence[Belief] = (),
    deadline: Deadline | None = None,
    costs_s: Mapping[str, float] | None = None,
    only_runnable: bool = False,
) -> ActionChoice:
    """The action minimising the expected entropy over model identity `horizon` steps ahead or,
    given costs_s, removing the most expected entropy per second over the look-ahead's path.

    Actions are shared by name across models; one undefined at an aspect leaves it in place.
    sensor: "per-look" (every look a fresh δ-model label, the default) or "per-view" (a view
        already observed tells nothing new); see the module's docstring.
    history: earlier beliefs over the same hypotheses (e.g. after each update so far); with the
        per-view sensor they say which views were probably observed already.
    deadline: None searches the whole horizon. With one, horizons 1, 2, ... are searched in
        turn and the deepest that finished in time (and whose children fit in MAX_BATCH_VALUES
        numbers) is used, marked in `truncated`; DeadlineExceeded when not even horizon 1 did.
    costs_s: action name -> seconds (UNPRICED_COST_S for one it lacks); None is cost-blind.
        Cost-aware, every depth of the look-ahead takes the action of largest
        (H_M(b) - E[H_M after the path]) / E[seconds of the path] (decision 0045).
    only_runnable: every depth, the root included, weighs only the actions the worker would run
        (runnable_rows), and a belief from which none runs ends the identification (its value
        is its entropy); candidates hold only the root's (all actions when none runs there).
        False: every action everywhere, one undefined at an aspect leaving it in place.
    A horizon whose K^(horizon-1) beliefs of N hypotheses (K labels) would need more than
    MAX_BATCH_VALUES numbers is refused.
    """
    if isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= MAX_HORIZON:
        raise InvalidValue("horizon", horizon, f"a whole number from 1 to {MAX_HORIZON}")
    delta = check_probability("delta", delta)
    sensor = check_sensor(sensor)
    history = check_history(belief, history)
    j = joint(belief, models)
    if not j.actions:
        raise InvalidValue("models", "no actions", "models with at least one action")
    cost = None if costs_s is None else check_costs_s(costs_s, j.actions)
    n, k = len(j.hypotheses), len(j.labels)
    if k ** (horizon - 1) * n > MAX_BATCH_VALUES:
        feasible = 1
        while k**feasible * n <= MAX_BATCH_VALUES:
            feasible += 1
        raise InvalidValue(
            "horizon", horizon, f"at most {feasible} for {n} hypotheses and {k} labels"
        )
    reached, truncated = horizon, None
    if deadline is None:
        scores = search_scores(
            belief, models, horizon, delta, sensor, history, None, cost, only_runnable
        )
    else:
        scores, reached, truncated = _deepening(
            belief, models, horizon, delta, sensor, history, deadline, cost, only_runnable
        )
    allowed = root_runnable(belief, models) if only_runnable else np.ones(len(j.actions), bool)
    entropy_bits = float(model_entropies_bits(belief.probabilities[None, :], _onehot(j))[0])
    best, by = _pick(scores, entropy_bits, allowed)
    kept = [i for i in range(len(j.actions)) if allowed[i]]
    return ActionChoice(
        action=j.actions[best],
        expected_entropy_bits=float(scores.values[best]),
        candidates=MappingProxyType({j.actions[i]: float(scores.values[i]) for i in kept}),
        horizon=reached,
        truncated=truncated,
        gain_rates_bits_per_s=None
        if scores.cost_s is None
        else MappingProxyType({j.actions[i]: float(by[i]) for i in kept}),
        expected_cost_s=None if scores.cost_s is None else float(scores.cost_s[best]),
    )


def root_runnable(belief: Belief, models: Models) -> np.ndarray:
    """(A,) bool in joint action order: the actions the worker would run from the belief, or
    every action when it would run none (then nothing can run, and the worker says so)."""
    j = joint(belief, models)
    defined = cached("defined", (j,), lambda: defined_actions(j, models))
    p = belief.probabilities
    owns = [np.nonzero(j.model_of == i)[0] for i in range(len(j.model_names))]
    # Summed in hypothesis order, as the worker sums the belief it is sent: the same float, so
    # the same most likely model even where two models tie.
    masses = [float(np.cumsum(p[own])[-1]) for own in owns]
    own = owns[masses.index(max(masses))]
    ok = defined[:, own[int(np.argmax(p[own]))]]
    return ok if ok.any() else np.ones(len(j.actions), dtype=bool)


def _onehot(j: Joint) -> np.ndarray:
    out = np.zeros((len(j.hypotheses), len(j.model_names)))
    out[np.arange(len(j.hypotheses)), j.model_of] = 1.0
    return out


def random_action(belief: Belief, models: Models, rng: np.random.Generator) -> str:
    """A uniformly random action name of the models (the baseline next_action must beat)."""
    j = joint(belief, models)
    if not j.actions:
        raise InvalidValue("models", "no actions", "models with at least one action")
    return j.actions[int(rng.integers(len(j.actions)))]

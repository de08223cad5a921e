"""Keypoint visual servoing maths (the paper, section 4), pure numpy.

Conventions
- A keypoint set is given as aligned arrays: row k of the current observation is matched to
  row k of the target aspect. Positions `xy_px` (K, 2) in image pixels (x right, y down),
  orientations `angle_rad` (K,), radians in the image frame (OpenCV's keypoint angle converted).
- Pairs are the unordered pairs i < j of `np.triu_indices(K, 1)`; N_D = K (K - 1) / 2.
- The visuomotor Jacobian J_v is indexed by TARGET keypoint so the matched subset may change from
  one observation to the next: rows (r t, ..., r t + r - 1) belong to target keypoint t, with
  r = 3 rows (x_px, y_px, angle_rad) in the paper's layout and r = 4 (plus depth in pixel-
  equivalent units, `fx * depth_m / depth_ref_m`) in the `probe-gn` layout. Columns are joints.

The `paper` functions follow the formulas literally: the signature potential, the potential-motor
Jacobian J = dphi/dtau estimated from the potential predicted through dV = J_v dtau, the step
dtau = -c J# phi and the Broyden update. The `gn` functions are the separate Gauss-Newton step on
keypoint residuals relative to the static (object) keypoints used by the `probe-gn` mode.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from sim_worker.errors import InvalidArgument

PAPER_ROWS_PER_KEYPOINT = 3
GN_ROWS_PER_KEYPOINT = 4


def wrap_angle_rad(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]. Shape preserved."""
    return np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=np.float64), 2.0 * np.pi)


@lru_cache(maxsize=8)
def pair_indices(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The unordered pairs i < j of k keypoints: two (k (k - 1) / 2,) index arrays, read-only
    (cached: the matched count repeats from frame to frame)."""
    i, j = np.triu_indices(k, 1)
    i.flags.writeable = False
    j.flags.writeable = False
    return i, j


def distance_signature_px(xy_px: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """s^D_ij = ||p_i - p_j|| for the pairs (i, j). xy_px (K, 2) -> (P,) pixels."""
    d = xy_px[j] - xy_px[i]
    return np.asarray(np.hypot(d[:, 0], d[:, 1]))


def angle_signature_rad(
    xy_px: np.ndarray, angle_rad: np.ndarray, i: np.ndarray, j: np.ndarray
) -> np.ndarray:
    """s^A_ij = omega_ij - theta_i, wrapped to (-pi, pi].

    omega_ij is the orientation of the ray from keypoint i to keypoint j, theta_i the
    orientation of keypoint i. xy_px (K, 2), angle_rad (K,) -> (P,) radians.
    """
    d = xy_px[j] - xy_px[i]
    omega = np.arctan2(d[:, 1], d[:, 0])
    return wrap_angle_rad(omega - angle_rad[i])


def controllable_pairs(
    controllable: np.ndarray | None, i: np.ndarray, j: np.ndarray
) -> np.ndarray | None:
    """Pair mask keeping pairs with at least one controllable keypoint.

    Pairs of two uncontrollable (static: table, stand, tool) keypoints never change, so they only
    dilute the potential; pairs of a controllable (hand) keypoint with a static (object) one are
    what carries the signal, so object keypoints stay in the potential through them.
    controllable (K,) bool or None (all pairs) -> (P,) bool or None.
    """
    if controllable is None:
        return None
    return np.asarray(controllable[i] | controllable[j])


def _pair_differences(
    xy_px: np.ndarray, i: np.ndarray, j: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(x_j - x_i, y_j - y_i) (P,) each for the pairs (i, j) of xy_px (K, 2)."""
    x = np.ascontiguousarray(xy_px[:, 0], np.float64)
    y = np.ascontiguousarray(xy_px[:, 1], np.float64)
    return np.take(x, j) - np.take(x, i), np.take(y, j) - np.take(y, i)


def potential(
    current_xy_px: np.ndarray,
    current_angle_rad: np.ndarray,
    target_xy_px: np.ndarray,
    target_angle_rad: np.ndarray,
    controllable: np.ndarray | None = None,
) -> float:
    """The paper's potential phi over the matched set K (section 4, "Potential Function").

    phi = (1 / N_D) sum (s^D - s~^D)^2 + sum w^A_ij (s^A - s~^A)^2,
    w^A_ij = s~^D_ij / sum s~^D (the target aspect's pair distances), angle differences wrapped.
    With `controllable` (K,) bool only pairs with at least one controllable keypoint are summed
    (N_D and the weights then run over those pairs). Inputs (K, 2), (K,), (K, 2), (K,);
    returns phi in px^2 + rad^2 (0.0 when fewer than two keypoints or pairs).
    """
    k = current_xy_px.shape[0]
    if k < 2:
        return 0.0
    i, j = pair_indices(k)
    mask = controllable_pairs(controllable, i, j)
    if mask is not None:
        i, j = i[mask], j[mask]
    if i.size == 0:
        return 0.0
    # one pair difference per image and axis, shared by both signatures (the hot loop's main
    # cost); gathered from contiguous coordinate columns, which is twice as fast as from rows
    dcx, dcy = _pair_differences(current_xy_px, i, j)
    dtx, dty = _pair_differences(target_xy_px, i, j)
    s_d = np.hypot(dcx, dcy)
    t_d = np.hypot(dtx, dty)
    # (omega - theta_i) - (omega~ - theta~_i), wrapped once: same as wrapping each signature first
    e_a = np.arctan2(dcy, dcx)
    e_a -= np.arctan2(dty, dtx)
    e_a -= np.take(current_angle_rad - target_angle_rad, i)
    e_a = wrap_angle_rad(e_a)
    total_d = float(t_d.sum())
    distance_term = float(np.mean((s_d - t_d) ** 2))
    squared = e_a * e_a
    angle_term = float(t_d @ squared) / total_d if total_d > 0.0 else float(np.mean(squared))
    return distance_term + angle_term


def potential_gradient(
    current_xy_px: np.ndarray,
    current_angle_rad: np.ndarray,
    target_xy_px: np.ndarray,
    target_angle_rad: np.ndarray,
    controllable: np.ndarray | None = None,
) -> np.ndarray:
    """Analytic dphi/dV of `potential`, V = (x_k, y_k, theta_k) per keypoint: (3 K,).

    Used to check the paper's finite-difference estimate and by the diagnostics; the paper mode
    itself uses `potential_motor_jacobian`.
    """
    k = current_xy_px.shape[0]
    grad = np.zeros((k, 3))
    if k < 2:
        return grad.reshape(-1)
    i, j = pair_indices(k)
    mask = controllable_pairs(controllable, i, j)
    if mask is not None:
        i, j = i[mask], j[mask]
    if i.size == 0:
        return grad.reshape(-1)
    d = current_xy_px[j] - current_xy_px[i]
    s_d = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    t_d = distance_signature_px(target_xy_px, i, j)
    total_d = float(t_d.sum())
    weights = t_d / total_d if total_d > 0.0 else np.full(i.size, 1.0 / i.size)
    e_a = wrap_angle_rad(
        angle_signature_rad(current_xy_px, current_angle_rad, i, j)
        - angle_signature_rad(target_xy_px, target_angle_rad, i, j)
    )
    # distance term: d/dp_j of (s_d - t_d)^2 / N = 2 (s_d - t_d) / N * d / s_d
    g_dist = (2.0 / i.size) * ((s_d - t_d) / s_d)[:, None] * d
    # angle term: d omega / d p_j = (-dy, dx) / s_d^2; d/d theta_i = -1
    g_omega = (2.0 * weights * e_a / s_d**2)[:, None] * np.stack([-d[:, 1], d[:, 0]], axis=1)
    g_pos = g_dist + g_omega
    for axis in range(2):
        grad[:, axis] += np.bincount(j, weights=g_pos[:, axis], minlength=k)
        grad[:, axis] -= np.bincount(i, weights=g_pos[:, axis], minlength=k)
    grad[:, 2] -= np.bincount(i, weights=2.0 * weights * e_a, minlength=k)
    return grad.reshape(-1)


def keypoint_rows(target_index: np.ndarray, rows_per_keypoint: int) -> np.ndarray:
    """Rows of J_v that belong to the target keypoints `target_index` (R,): (R * r,) ints."""
    base = np.asarray(target_index, dtype=np.int64)[:, None] * rows_per_keypoint
    return np.asarray((base + np.arange(rows_per_keypoint)[None, :]).reshape(-1))


def random_jacobian(
    n_target: int, n_joints: int, rng: np.random.Generator, scale: float = 1.0
) -> np.ndarray:
    """The paper's random initial J_v, (3 n_target, n_joints), N(0, scale^2) entries."""
    return rng.normal(0.0, scale, size=(PAPER_ROWS_PER_KEYPOINT * n_target, n_joints))


def broyden_update(
    jacobian: np.ndarray,
    delta_v: np.ndarray,
    delta_tau: np.ndarray,
    rows: np.ndarray | None = None,
    mu: float = 0.1,
) -> np.ndarray:
    """J <- J + mu (dV - J dtau) dtau^T / (dtau^T dtau), on `rows` only (a new array).

    jacobian (M, n), delta_tau (n,) joint change, delta_v (len(rows),) (or (M,) when rows is
    None) observed change of those rows (angle rows already wrapped by the caller).
    Rows not given (keypoints not matched in both observations) are left untouched.
    """
    if not 0.0 < mu <= 1.0:
        raise InvalidArgument("mu", mu, "a number in (0, 1]")
    out = np.array(jacobian, dtype=np.float64, copy=True)
    norm2 = float(delta_tau @ delta_tau)
    if norm2 <= 0.0:
        return out
    idx = np.arange(out.shape[0]) if rows is None else np.asarray(rows)
    if idx.size == 0:
        return out
    block = out[idx]
    correction = np.asarray(delta_v, dtype=np.float64) - block @ delta_tau
    out[idx] = block + mu * np.outer(correction, delta_tau) / norm2
    return out


def predicted_v(v: np.ndarray, jacobian_rows: np.ndarray, delta_tau: np.ndarray) -> np.ndarray:
    """V + J_v dtau for the matched keypoints: v (K, 3), jacobian_rows (3 K, n) -> (K, 3)."""
    return np.asarray(v + (jacobian_rows @ delta_tau).reshape(v.shape))


def potentials(
    current_xy_px: np.ndarray,
    current_angle_rad: np.ndarray,
    target_xy_px: np.ndarray,
    target_angle_rad: np.ndarray,
    controllable: np.ndarray | None = None,
) -> np.ndarray:
    """`potential` for B candidate observations of the same matched set at once.

    current_xy_px (B, K, 2), current_angle_rad (B, K), target (K, 2), (K,) -> (B,).
    """
    b, k = current_angle_rad.shape
    if k < 2:
        return np.zeros(b)
    i, j = pair_indices(k)
    mask = controllable_pairs(controllable, i, j)
    if mask is not None:
        i, j = i[mask], j[mask]
    if i.size == 0:
        return np.zeros(b)
    dc = current_xy_px[:, j] - current_xy_px[:, i]  # (B, P, 2)
    dt = target_xy_px[j] - target_xy_px[i]  # (P, 2)
    s_d = np.hypot(dc[..., 0], dc[..., 1])
    t_d = np.hypot(dt[:, 0], dt[:, 1])
    e_a = wrap_angle_rad(
        np.arctan2(dc[..., 1], dc[..., 0])
        - np.arctan2(dt[:, 1], dt[:, 0])[None, :]
        - (current_angle_rad - target_angle_rad[None, :])[:, i]
    )
    total_d = float(t_d.sum())
    distance_term = np.mean((s_d - t_d[None, :]) ** 2, axis=1)
    squared = e_a * e_a
    angle_term = squared @ t_d / total_d if total_d > 0.0 else np.mean(squared, axis=1)
    return np.asarray(distance_term + angle_term)


def potential_motor_jacobian(
    current_v: np.ndarray,
    target_v: np.ndarray,
    jacobian_rows: np.ndarray,
    controllable: np.ndarray | None = None,
    delta_rad: float = 1e-3,
) -> tuple[float, np.ndarray]:
    """phi and J = dphi/dtau (n,), estimated as the paper does.

    For each joint q the keypoints are predicted through dV = J_v dtau with dtau = delta e_q, the
    potential of the prediction is computed, and J_q = (phi(V + dV) - phi(V)) / delta (all n + 1
    potentials in one batched evaluation).
    current_v, target_v (K, 3) = (x_px, y_px, angle_rad); jacobian_rows (3 K, n).
    """
    n = jacobian_rows.shape[1]
    k = current_v.shape[0]
    # (n + 1, K, 3): the observation itself, then one prediction per joint perturbation
    dv = (jacobian_rows * delta_rad).T.reshape(n, k, 3)
    batch = np.concatenate([current_v[None], current_v[None] + dv], axis=0)
    phis = potentials(batch[..., :2], batch[..., 2], target_v[:, :2], target_v[:, 2], controllable)
    return float(phis[0]), np.asarray((phis[1:] - phis[0]) / delta_rad)


def paper_step(phi: float, grad: np.ndarray, step_size: float, max_step_rad: float) -> np.ndarray:
    """dtau = -c J# phi with J = grad (1, n), J# its Moore-Penrose pseudo-inverse: (n,) rad.

    For a single row J# = J^T / (J J^T), so this is a Newton step towards phi = 0 along the
    gradient. Its norm is clipped to `max_step_rad` (a safety limit, not in the paper: J# phi is
    unbounded where the estimated gradient vanishes).
    """
    j_row = np.asarray(grad, dtype=np.float64)[None, :]
    step = -step_size * (np.linalg.pinv(j_row) @ np.array([phi]))
    return clip_norm(step, max_step_rad)


def clip_norm(step: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale `step` down so that ||step|| <= max_norm."""
    norm = float(np.linalg.norm(step))
    if norm > max_norm > 0.0:
        return np.asarray(step * (max_norm / norm))
    return np.asarray(step)


def controllable_keypoints(
    jacobian: np.ndarray, target_index: np.ndarray, rows_per_keypoint: int, min_px_per_rad: float
) -> np.ndarray:
    """Keypoints that J_v shows to be controllable: (R,) bool.

    The norm of a keypoint's (x, y) rows (px per rad over all joints) must reach
    `min_px_per_rad`; smaller ones are background to the controller (they do not move when the arm
    moves).
    """
    base = np.asarray(target_index, dtype=np.int64) * rows_per_keypoint
    xy = jacobian[np.concatenate([base, base + 1])]
    norms = np.sqrt(np.sum(xy.reshape(2, -1, jacobian.shape[1]) ** 2, axis=(0, 2)))
    return np.asarray(norms >= min_px_per_rad)


def distal_keypoints(
    jacobian: np.ndarray,
    target_index: np.ndarray,
    rows_per_keypoint: int,
    distal_joints: tuple[int, ...],
    min_px_per_rad: float,
) -> np.ndarray:
    """Keypoints that the distal joints (the wrist) move, per J_v: (R,) bool.

    The (x, y) rows restricted to the `distal_joints` columns must reach `min_px_per_rad`: those
    keypoints are on the hand; controllable ones that fail it are on the forearm.
    """
    base = np.asarray(target_index, dtype=np.int64) * rows_per_keypoint
    cols = np.asarray(distal_joints, dtype=np.int64)
    xy = jacobian[np.concatenate([base, base + 1])][:, cols]
    norms = np.sqrt(np.sum(xy.reshape(2, -1, cols.size) ** 2, axis=(0, 2)))
    return np.asarray(norms >= min_px_per_rad)


class GNStep(NamedTuple):
    """A Gauss-Newton step and what it was computed from."""

    delta_tau_rad: np.ndarray  # (n,)
    residual_rms_px: float  # RMS of the used residuals, px
    used_keypoints: int  # controllable keypoints in the residual after outlier trimming


def relative_residuals(
    current_v: np.ndarray,
    target_v: np.ndarray,
    controllable: np.ndarray,
    static: np.ndarray | None = None,
) -> np.ndarray:
    """Residuals of controllable keypoints relative to the static (object) keypoints' shift.

    e_k = V_k - V~_k per matched keypoint (angles wrapped), b = median of e over the static
    keypoints (0 when fewer than 3), r_k = e_k - b for the controllable k. This is the residual
    of all hand-object pair difference vectors folded into one vector per hand keypoint, so a
    moved object moves the goal with it. current_v, target_v (K, c); controllable (K,) bool;
    static (K,) bool, the keypoints known not to move with the arm (None: every keypoint that is
    not controllable; a J_v row that is zero because the keypoint was never matched while it was
    measured is not evidence of a static keypoint) -> (C, c).
    """
    e = np.asarray(current_v - target_v, dtype=np.float64)
    if e.shape[1] > 2:
        e[:, 2] = wrap_angle_rad(e[:, 2])
    fixed = ~controllable if static is None else np.asarray(static, bool) & ~controllable
    bias = np.median(e[fixed], axis=0) if np.count_nonzero(fixed) >= 3 else np.zeros(e.shape[1])
    return np.asarray(e[controllable] - bias)


def inlier_mask(norms: np.ndarray, trim_factor: float = 3.0, floor_px: float = 4.0) -> np.ndarray:
    """Residual norms (C,) -> (C,) bool, False for norms above trim_factor x max(median, floor).

    The floor keeps the informative large residuals when most keypoints already fit (a forearm
    in place while the hand is still off); only gross mismatches are dropped.
    """
    if norms.size == 0:
        return np.zeros(0, dtype=bool)
    return np.asarray(norms <= trim_factor * max(float(np.median(norms)), floor_px))


def gn_step(
    residual: np.ndarray,
    jacobian_rows: np.ndarray,
    channel_weights: np.ndarray,
    step_size: float,
    damping: float,
    max_step_rad: float,
    keypoint_weights: np.ndarray | None = None,
    trim_factor: float = 3.0,
    floor_px: float = 4.0,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
) -> GNStep:
    """Levenberg-Marquardt step dtau = -c (A + lambda diag(A))^-1 J^T W r, A = J^T W J.

    residual (C, c) per controllable keypoint and channel, jacobian_rows (C c, n) their J_v rows,
    channel_weights (c,) (the angle channel, in rad, is usually weighted 0: keypoint orientation is
    noisy), keypoint_weights (C,) or None. Marquardt's diagonal scaling damps each joint relative
    to its own sensitivity, so weak wrist joints are not frozen by the strong shoulder ones.
    Gross mismatches are dropped (`inlier_mask`). The step norm is clipped to max_step_rad.
    prior: (rows (m, n), residual (m,)), already weighted, appended to the least-squares system
    (e.g. the hand's orientation held by proprioception); None: the image residual alone.
    """
    n = jacobian_rows.shape[1]
    c = residual.shape[1]
    if residual.shape[0] == 0:
        return GNStep(np.zeros(n), 0.0, 0)
    w = np.asarray(channel_weights, dtype=np.float64)
    norms = np.sqrt(np.sum(w * residual**2, axis=1))
    keep = inlier_mask(norms, trim_factor, floor_px)
    kw = np.ones(residual.shape[0]) if keypoint_weights is None else np.asarray(keypoint_weights)
    sw = np.sqrt(w)[None, :] * np.sqrt(kw[keep])[:, None]  # (C', c)
    r = (residual[keep] * sw).reshape(-1)
    jac = (jacobian_rows.reshape(-1, c, n)[keep] * sw[:, :, None]).reshape(-1, n)
    a = jac.T @ jac
    g = jac.T @ r
    # Marquardt's scaling from the image rows alone: a stiff prior would otherwise damp every joint
    diag = np.diag(a)
    if prior is not None:
        p_rows = np.asarray(prior[0], np.float64)
        a = a + p_rows.T @ p_rows
        g = g + p_rows.T @ np.asarray(prior[1], np.float64)
    lhs = a + damping * np.diag(diag) + 1e-9 * max(float(diag.max(initial=0.0)), 1e-12) * np.eye(n)
    step = -step_size * np.linalg.solve(lhs, g)
    used = int(np.count_nonzero(keep))
    rms = float(np.sqrt(np.mean(norms[keep] ** 2))) if used else 0.0
    return GNStep(clip_norm(step, max_step_rad), rms, used)

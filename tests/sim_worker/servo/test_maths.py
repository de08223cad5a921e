"""The servo maths (sim_worker/servo/maths.py) against the paper and brute-force versions."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim_worker.errors import InvalidArgument
from sim_worker.servo import maths as servo
from sim_worker.servo.observer import Frame


def slow_potential(xy: np.ndarray, ang: np.ndarray, txy: np.ndarray, tang: np.ndarray) -> float:
    """The paper's formula written out pair by pair."""
    k = xy.shape[0]
    pairs = list(itertools.combinations(range(k), 2))
    n_d = k * (k - 1) / 2
    t_dist = {p: math.dist(txy[p[0]], txy[p[1]]) for p in pairs}
    total = sum(t_dist.values())
    phi = 0.0
    for i, j in pairs:
        s_d = math.dist(xy[i], xy[j])
        phi += (s_d - t_dist[(i, j)]) ** 2 / n_d
        s_a = math.atan2(xy[j][1] - xy[i][1], xy[j][0] - xy[i][0]) - ang[i]
        t_a = math.atan2(txy[j][1] - txy[i][1], txy[j][0] - txy[i][0]) - tang[i]
        diff = math.remainder(s_a - t_a, 2 * math.pi)
        phi += t_dist[(i, j)] / total * diff**2
    return phi


def keypoints(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(0, 300, size=(k, 2)), rng.uniform(-np.pi, np.pi, size=k)


def test_wrap_angle_maps_into_half_open_interval() -> None:
    angles = np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, 2 * np.pi, 1.0, -1.0, 7.5])
    wrapped = servo.wrap_angle_rad(angles)
    np.testing.assert_allclose(wrapped[:6], [np.pi, np.pi, np.pi, np.pi, 0.0, 0.0], atol=1e-12)
    assert np.all(wrapped > -np.pi) and np.all(wrapped <= np.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)


def test_angle_signature_wraps_across_pi() -> None:
    # ray from 0 to 1 points along -x (omega = pi); keypoint 0 oriented at -pi + 0.1
    xy = np.array([[10.0, 10.0], [0.0, 10.0]])
    ang = np.array([-np.pi + 0.1, 0.0])
    i, j = servo.pair_indices(2)
    s_a = servo.angle_signature_rad(xy, ang, i, j)
    np.testing.assert_allclose(s_a, [-0.1], atol=1e-12)


def test_potential_matches_the_paper_formula_pair_by_pair() -> None:
    rng = np.random.default_rng(1)
    for k in (2, 3, 7, 25):
        txy, tang = keypoints(rng, k)
        xy = txy + rng.normal(0, 5, size=txy.shape)
        ang = tang + rng.normal(0, 0.5, size=k)
        fast = servo.potential(xy, ang, txy, tang)
        assert fast == pytest.approx(slow_potential(xy, ang, txy, tang), rel=1e-10)


def test_potential_is_zero_at_the_target_and_grows_with_offset() -> None:
    rng = np.random.default_rng(2)
    txy, tang = keypoints(rng, 40)
    hand = np.arange(40) < 15  # 15 "hand" keypoints move, the rest is the object
    assert servo.potential(txy, tang, txy, tang) == 0.0
    previous = 0.0
    for offset_px in (0.5, 1.0, 2.0, 4.0, 8.0, 16.0):
        xy = txy.copy()
        xy[hand] += np.array([offset_px, 0.6 * offset_px])
        phi = servo.potential(xy, tang, txy, tang)
        assert phi > previous
        previous = phi


def test_a_global_translation_leaves_the_potential_at_zero() -> None:
    rng = np.random.default_rng(3)
    txy, tang = keypoints(rng, 30)
    assert servo.potential(txy + 12.0, tang, txy, tang) == pytest.approx(0.0, abs=1e-18)


def test_controllable_mask_drops_static_pairs_only() -> None:
    rng = np.random.default_rng(4)
    txy, tang = keypoints(rng, 12)
    controllable = np.zeros(12, dtype=bool)
    controllable[:4] = True
    xy = txy.copy()
    xy[:4] += 3.0
    i, j = servo.pair_indices(12)
    mask = servo.controllable_pairs(controllable, i, j)
    assert mask is not None
    assert np.count_nonzero(mask) == 66 - 28  # all pairs minus the 8 * 7 / 2 static ones
    full = servo.potential(xy, tang, txy, tang)
    masked = servo.potential(xy, tang, txy, tang, controllable)
    # same error sum over fewer pairs: the masked potential is larger (less dilution)
    assert masked > full > 0.0


def test_analytic_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(5)
    txy, tang = keypoints(rng, 9)
    xy = txy + rng.normal(0, 3, size=txy.shape)
    ang = tang + rng.normal(0, 0.2, size=9)
    controllable = rng.uniform(size=9) < 0.5
    grad = servo.potential_gradient(xy, ang, txy, tang, controllable)
    v = np.column_stack([xy, ang]).reshape(-1)
    numeric = np.zeros_like(v)
    h = 1e-6
    for n in range(v.size):
        up, down = v.copy(), v.copy()
        up[n] += h
        down[n] -= h
        u, d = up.reshape(-1, 3), down.reshape(-1, 3)
        numeric[n] = (
            servo.potential(u[:, :2], u[:, 2], txy, tang, controllable)
            - servo.potential(d[:, :2], d[:, 2], txy, tang, controllable)
        ) / (2 * h)
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7)


def test_potential_motor_jacobian_is_the_gradient_through_jv() -> None:
    rng = np.random.default_rng(6)
    txy, tang = keypoints(rng, 20)
    xy = txy + rng.normal(0, 4, size=txy.shape)
    ang = tang.copy()
    jv = rng.normal(0, 30, size=(60, 7))
    cur = np.column_stack([xy, ang])
    tgt = np.column_stack([txy, tang])
    phi, grad = servo.potential_motor_jacobian(cur, tgt, jv, delta_rad=1e-7)
    assert phi == pytest.approx(servo.potential(xy, ang, txy, tang))
    expected = servo.potential_gradient(xy, ang, txy, tang) @ jv
    np.testing.assert_allclose(grad, expected, rtol=1e-3, atol=1e-3)


def test_broyden_recovers_a_linear_jacobian_after_m_orthogonal_moves() -> None:
    rng = np.random.default_rng(7)
    true_j = rng.normal(0, 20, size=(3 * 50, 7))
    jac = servo.random_jacobian(50, 7, rng)
    basis, _ = np.linalg.qr(rng.normal(size=(7, 7)))  # 7 orthogonal moves
    for m in range(7):
        assert not np.allclose(jac, true_j)
        dtau = 0.01 * basis[:, m]
        jac = servo.broyden_update(jac, true_j @ dtau, dtau, mu=1.0)
    np.testing.assert_allclose(jac, true_j, atol=1e-9)


def test_broyden_touches_only_the_given_rows_and_mu_slows_it() -> None:
    rng = np.random.default_rng(8)
    true_j = rng.normal(size=(12, 7))
    jac = np.zeros((12, 7))
    rows = servo.keypoint_rows(np.array([1, 3]), 3)
    np.testing.assert_array_equal(rows, [3, 4, 5, 9, 10, 11])
    dtau = np.eye(7)[2] * 0.1
    out = servo.broyden_update(jac, true_j[rows] @ dtau, dtau, rows=rows, mu=0.1)
    np.testing.assert_array_equal(out[[0, 1, 2, 6, 7, 8]], 0.0)
    np.testing.assert_allclose(out[rows, 2], 0.1 * true_j[rows, 2])
    np.testing.assert_array_equal(jac, 0.0)  # input not modified
    with pytest.raises(InvalidArgument, match="mu"):
        servo.broyden_update(jac, true_j @ dtau, dtau, mu=0.0)


def test_paper_step_descends_and_is_clipped() -> None:
    grad = np.array([2.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    step = servo.paper_step(5.0, grad, step_size=0.1, max_step_rad=10.0)
    np.testing.assert_allclose(step, -0.1 * 5.0 * grad / (grad @ grad))
    assert float(grad @ step) < 0.0
    clipped = servo.paper_step(5.0, grad * 1e-6, step_size=0.1, max_step_rad=0.02)
    assert np.linalg.norm(clipped) == pytest.approx(0.02)


def test_controllable_keypoints_by_row_norm() -> None:
    jac = np.zeros((3 * 4, 7))
    jac[3 * 1, 0] = 50.0  # keypoint 1 moves in x with joint 0
    jac[3 * 3 + 1, 4] = 5.0  # keypoint 3 moves a little in y
    jac[3 * 2 + 2, 1] = 100.0  # keypoint 2 only rotates: not a position change
    mask = servo.controllable_keypoints(jac, np.array([0, 1, 2, 3]), 3, min_px_per_rad=10.0)
    np.testing.assert_array_equal(mask, [False, True, False, False])


def test_gn_step_solves_a_linear_relative_problem() -> None:
    rng = np.random.default_rng(9)
    n_hand, n_static = 30, 40
    jac_hand = rng.normal(0, 40, size=(n_hand * 4, 7))
    true_offset = rng.normal(0, 0.01, size=7)
    target = rng.uniform(0, 300, size=(n_hand + n_static, 4))
    current = target.copy()
    current[:n_hand] += (jac_hand @ true_offset).reshape(n_hand, 4)
    current[:, :2] += 5.0  # the object moved too: only the relative part counts
    current[n_hand:, :2] += 0.0
    controllable = np.arange(n_hand + n_static) < n_hand
    residual = servo.relative_residuals(current, target, controllable)
    # hand keypoints relative to the shifted object: the 5 px shift cancels
    np.testing.assert_allclose(residual, (jac_hand @ true_offset).reshape(n_hand, 4), atol=1e-9)
    step = servo.gn_step(residual, jac_hand, np.ones(4), 1.0, 1e-9, 1.0)
    np.testing.assert_allclose(step.delta_tau_rad, -true_offset, atol=1e-8)
    assert step.used_keypoints == n_hand


def test_batched_potentials_match_one_at_a_time() -> None:
    rng = np.random.default_rng(10)
    txy, tang = keypoints(rng, 30)
    xy = txy[None] + rng.normal(0, 3, size=(5, 30, 2))
    ang = tang[None] + rng.normal(0, 0.3, size=(5, 30))
    controllable = rng.uniform(size=30) < 0.4
    batch = servo.potentials(xy, ang, txy, tang, controllable)
    one = [servo.potential(xy[b], ang[b], txy, tang, controllable) for b in range(5)]
    np.testing.assert_allclose(batch, one, rtol=1e-12)


def test_relative_residuals_take_the_object_shift_from_the_static_keypoints_only() -> None:
    rng = np.random.default_rng(4)
    n_hand, n_unseen, n_static = 20, 30, 25
    k = n_hand + n_unseen + n_static
    target = rng.uniform(0, 300, size=(k, 4))
    current = target.copy()
    current[n_hand + n_unseen :, :2] += 7.0  # the object moved 7 px; the hand did not
    controllable = np.arange(k) < n_hand  # J_v rows known only for the first hand keypoints
    static = np.arange(k) >= n_hand + n_unseen  # measured not to move with the arm
    residual = servo.relative_residuals(current, target, controllable, static)
    np.testing.assert_allclose(residual[:, :2], -7.0)  # the hand must follow the object
    # without the static mask the unseen hand keypoints outvote the object: no residual left
    blind = servo.relative_residuals(current, target, controllable)
    np.testing.assert_allclose(blind, 0.0)


def test_a_single_frame_below_epsilon_does_not_pass_the_epsilon_test() -> None:
    """One noisy frame that dips below ε, then one above: not converged, and the arm is held
    still (zero step) while the next frames are judged; k passing frames in a row converge."""
    from sim_worker.servo.controller import Proposal
    from sim_worker.servo.probe_gn import EpsilonStreak

    step = np.full(7, 0.01)
    passing = Proposal(step, True, 1.0, 1.0)
    failing = Proposal(step, False, 3.0, 3.0)
    streak = EpsilonStreak(3)
    dip = streak.judge(passing, 7)
    assert not dip.converged
    assert not np.any(dip.step_rad)  # held still for a fresh frame at the same pose
    assert not streak.judge(failing, 7).converged  # the dip is forgotten
    assert not streak.judge(passing, 7).converged
    assert not streak.judge(passing, 7).converged
    assert streak.judge(passing, 7).converged
    assert EpsilonStreak(1).judge(passing, 7).converged


def test_the_rotation_vector_of_a_known_rotation() -> None:
    from sim_worker.servo.orientation import OrientationHold, rotation_vector_rad

    angle = math.radians(7.0)
    c, s = math.cos(angle), math.sin(angle)
    about_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(rotation_vector_rad(about_z), [0.0, 0.0, angle], atol=1e-12)
    np.testing.assert_allclose(rotation_vector_rad(np.eye(3)), np.zeros(3), atol=1e-12)

    def turn(q: np.ndarray) -> np.ndarray:  # a wrist turning about z by q[0]
        cq, sq = math.cos(q[0]), math.sin(q[0])
        return np.array([[cq, -sq, 0.0], [sq, cq, 0.0], [0.0, 0.0, 1.0]])

    hold = OrientationHold(turn, np.array([0.1, 0.0]))
    deviation, jac = hold.linearised(np.array([0.1 + angle, 0.5]))
    np.testing.assert_allclose(deviation, [0.0, 0.0, angle], atol=1e-9)
    np.testing.assert_allclose(jac, [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]], atol=1e-4)


def test_the_orientation_prior_holds_a_joint_the_image_cannot_see() -> None:
    """Two joints move a keypoint the same way (a null direction of the image residual); the
    prior on the second joint's 'orientation' keeps that joint still."""
    residual = np.array([[2.0, 0.0, 0.0, 0.0]])
    rows = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    w = np.array([1.0, 1.0, 0.0, 1.0])
    free = servo.gn_step(residual, rows, w, 1.0, 0.0, 10.0)
    assert abs(free.delta_tau_rad[1]) > 0.5
    held = servo.gn_step(
        residual, rows, w, 1.0, 0.0, 10.0, prior=(np.array([[0.0, 100.0]]), np.array([0.0]))
    )
    assert abs(held.delta_tau_rad[1]) < 1e-3
    np.testing.assert_allclose(held.delta_tau_rad[0], -2.0, atol=1e-3)


def _frame_of(v: np.ndarray) -> Frame:
    k = v.shape[0]
    return Frame(v=v, target_index=np.arange(k), rgb=np.zeros((1, 1, 3)), response=np.ones(k))


def test_the_hand_shift_is_metric_and_moves_with_the_object() -> None:
    """hand_shift_m: 0 when hand and object moved together (even far, in depth); the hand's own
    3-D displacement otherwise, along the line of sight as well as across it."""
    from sim_worker.servo.target_error import hand_shift_m, keypoints_3d_m

    camera = (300.0, 300.0, 160.0, 120.0)
    ref_m = 0.6
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(-0.1, 0.1, (40, 2)), rng.uniform(0.7, 0.9, 40)])
    hand = np.zeros(40, bool)
    hand[:20] = True
    static = ~hand

    def project(p: np.ndarray) -> np.ndarray:
        fx, fy, cx, cy = camera
        return np.column_stack(
            [p[:, 0] / p[:, 2] * fx + cx, p[:, 1] / p[:, 2] * fy + cy, np.zeros(len(p)),
             fx * p[:, 2] / ref_m]
        )  # fmt: skip

    target_v = project(points)
    np.testing.assert_allclose(keypoints_3d_m(target_v, camera, ref_m), points, atol=1e-12)
    together = project(points + np.array([0.03, -0.02, 0.05]))
    assert hand_shift_m(_frame_of(together), target_v, hand, static, camera, ref_m) < 1e-9
    moved = points.copy()
    moved[hand] += np.array([0.0, 0.0, 0.005])  # 5 mm along the line of sight
    shift = hand_shift_m(_frame_of(project(moved)), target_v, hand, static, camera, ref_m)
    assert shift == pytest.approx(0.005, abs=1e-9)
    outlier = project(moved)
    outlier[0, 3] += 300.0  # one hand keypoint reads the background's depth
    assert hand_shift_m(_frame_of(outlier), target_v, hand, static, camera, ref_m) == (
        pytest.approx(0.005, abs=1e-9)
    )


# Recorded as plain numbers (they give the sha256 that commit bdcc02c recorded on its machine).
RECORDED_POTENTIALS = Path(__file__).with_name("recorded") / "potentials.json"


@pytest.mark.recorded
def test_the_potential_gives_the_values_it_gave_before_its_speedup() -> None:
    """The potentials over seeded sets (2-150 keypoints, with and without a controllable mask)
    as commit bdcc02c computed them."""
    recorded = json.loads(RECORDED_POTENTIALS.read_text())["potentials"]
    rng = np.random.default_rng(0)
    got = []
    for k in (2, 3, 10, 57, 150):
        for _ in range(20):
            xy = rng.uniform(0, 320, (k, 2))
            ang = rng.uniform(-3, 3, k)
            txy = xy + rng.normal(0, 2, (k, 2))
            tang = ang + rng.normal(0, 0.1, k)
            controllable = rng.random(k) < 0.5
            got.append(
                [
                    servo.potential(xy, ang, txy, tang),
                    servo.potential(xy, ang, txy, tang, controllable),
                ]
            )
    # The angle term is a BLAS dot product, whose summation order depends on the CPU's OpenBLAS
    # kernel. Its terms are non-negative, so any order is within n eps = 1.2e-12 (relative) of
    # another for the 11,175 pairs of 150 keypoints; a changed formula moves them by far more.
    np.testing.assert_allclose(got, recorded, rtol=2e-12, atol=0.0)

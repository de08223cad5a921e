"""The ε-test's reference check: the static keypoints must move together, as one object at rest
does, or a pass would mean the hand is at its pose relative to the stand, not to the tool."""

from __future__ import annotations

import numpy as np

from planner.enums import FunnelStop
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.controller import Proposal
from sim_worker.servo.observer import Frame
from sim_worker.servo.probe_gn import EpsilonStreak, gauss_newton_proposal
from sim_worker.servo.stops import Stop
from sim_worker.servo.target_error import reference_refusal, static_outliers

N_HAND, N_STAND, N_TOOL = 30, 40, 4


def _frame_of(v: np.ndarray) -> Frame:
    k = v.shape[0]
    return Frame(v=v, target_index=np.arange(k), rgb=np.zeros((1, 1, 3)), response=np.ones(k))


def _scene(tool_shift_px: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target (T, 4), current (T, 4) and the static mask: the hand at its target, the camera's
    error shifting every keypoint by 2 px, image noise of +-1 px, one gross mismatch on the stand,
    and the tool's keypoints moved by tool_shift_px more (a tool tilted in its stand)."""
    rng = np.random.default_rng(seed)
    k = N_HAND + N_STAND + N_TOOL
    target = np.column_stack([rng.uniform(0, 300, (k, 2)), np.zeros(k), rng.uniform(100, 200, k)])
    current = target.copy()
    current[:, :2] += 2.0 + rng.uniform(-1.0, 1.0, (k, 2))
    current[N_HAND, :2] += 60.0  # a mismatch
    current[N_HAND + N_STAND :, 0] += tool_shift_px
    static = np.arange(k) >= N_HAND
    return target, current, static


def test_a_tool_that_moved_on_its_stand_makes_the_reference_inconsistent() -> None:
    config = FunnelConfig()
    target, current, static = _scene(tool_shift_px=9.0)
    assert config.reference_outlier_px < 9.0
    assert static_outliers(_frame_of(current), target, static, config.reference_outlier_px) == (
        N_TOOL
    )
    reason = reference_refusal(_frame_of(current), target, static, config)
    assert reason is not None and "object reference inconsistent" in reason


def test_an_object_at_rest_with_one_mismatch_is_a_consistent_reference() -> None:
    config = FunnelConfig()
    for seed in range(5):
        target, current, static = _scene(tool_shift_px=0.0, seed=seed)
        frame = _frame_of(current)
        assert static_outliers(frame, target, static, config.reference_outlier_px) == 1
        assert reference_refusal(frame, target, static, config) is None
    assert reference_refusal(_frame_of(current), target, None, config) is None


def test_mismatches_that_move_apart_are_not_a_moved_part() -> None:
    """Two gross mismatches, 60 px one way and 30 px another (as persisted over a held arm's
    frames beside the tool and the tin), are two outliers but no group."""
    config = FunnelConfig()
    target, current, static = _scene(tool_shift_px=0.0)
    current[N_HAND + 1, :2] += (0.0, 30.0)
    frame = _frame_of(current)
    assert static_outliers(frame, target, static, config.reference_outlier_px) == 1
    assert reference_refusal(frame, target, static, config) is None


def _hand_jacobian(k: int) -> np.ndarray:
    """J_v (4 k, 7): the wrist joint 5 moves the hand keypoints' x by 100 px/rad."""
    jacobian = np.zeros((4 * k, 7))
    jacobian[4 * np.arange(N_HAND), 5] = 100.0
    return jacobian


def test_the_epsilon_test_refuses_a_hand_at_its_pose_relative_to_the_stand_only() -> None:
    config = FunnelConfig()
    for shift_px, refused in ((0.0, False), (9.0, True)):
        target, current, static = _scene(tool_shift_px=shift_px)
        proposal = gauss_newton_proposal(
            _frame_of(current), target, _hand_jacobian(len(target)), static, config
        )
        assert proposal.converged is not refused
        assert (proposal.refusal is not None) is refused
        if refused:
            assert proposal.refusal is not None
            assert proposal.refusal.kind is FunnelStop.REFERENCE_INCONSISTENT
            assert proposal.refusal.detail.startswith("object reference inconsistent: ")
            assert not np.any(proposal.step_rad)


def test_a_refusal_stands_after_as_many_frames_as_a_pass() -> None:
    step = np.full(7, 0.01)
    passing = Proposal(step, True, 1.0, 1.0)
    inconsistent = Stop(FunnelStop.REFERENCE_INCONSISTENT, "object reference inconsistent")
    refusing = Proposal(np.zeros(7), False, 1.0, 1.0, inconsistent)
    streak = EpsilonStreak(3)
    for _ in range(2):
        held = streak.judge(refusing, 7)
        assert held.refusal is None and not held.converged and not np.any(held.step_rad)
    assert streak.judge(refusing, 7).refusal is not None
    # a passing frame between refusals resets the refusals, a refusal resets the passes
    streak = EpsilonStreak(3)
    streak.judge(refusing, 7)
    streak.judge(refusing, 7)
    assert not streak.judge(passing, 7).converged
    assert streak.judge(refusing, 7).refusal is None
    assert not streak.judge(passing, 7).converged
    assert not streak.judge(passing, 7).converged
    assert streak.judge(passing, 7).converged


CAMERA_PX = (300.0, 300.0, 160.0, 120.0)
DEPTH_REF_M = 0.6


def _depth_scene(tool_gone: bool) -> tuple[Frame, np.ndarray, np.ndarray]:
    """Static keypoints at 0.7 m on a 320 x 240 depth image with 2 mm noise; the tool's
    keypoints are not matched, and where the tool stood the camera sees the wall at 1.0 m when
    it is gone."""
    rng = np.random.default_rng(1)
    k = N_STAND + N_TOOL
    xy = rng.uniform(10, 230, (k, 2))
    depth_px = CAMERA_PX[0] * 0.7 / DEPTH_REF_M
    target = np.column_stack([xy, np.zeros(k), np.full(k, depth_px)])
    depth = 0.7 + rng.normal(0.0, 0.002, (240, 320))
    if tool_gone:
        for x, y in np.rint(xy[N_STAND:]).astype(int):
            depth[y - 4 : y + 5, x - 4 : x + 5] = 1.0
    depth[0, :] = 0.0  # invalid pixels are skipped
    current = target[:N_STAND].copy()
    current[:, :2] += 1.5  # the camera's error
    frame = Frame(
        v=current,
        target_index=np.arange(N_STAND),
        rgb=np.zeros((1, 1, 3)),
        response=np.ones(N_STAND),
        depth_m=depth,
    )
    return frame, target, np.ones(k, bool)


def test_a_tool_gone_from_its_place_makes_the_reference_inconsistent_by_depth() -> None:
    from sim_worker.servo.target_error import static_depth_outliers

    config = FunnelConfig()
    bound_m = config.reference_depth_outlier_m
    frame, target, static = _depth_scene(tool_gone=True)
    assert static_depth_outliers(frame, target, static, CAMERA_PX, DEPTH_REF_M, bound_m) == (N_TOOL)
    reason = reference_refusal(frame, target, static, config, CAMERA_PX)
    assert reason is not None and "depth" in reason
    # without the camera model the depth cannot be compared: only the image test speaks
    assert reference_refusal(frame, target, static, config) is None
    frame, target, static = _depth_scene(tool_gone=False)
    assert static_depth_outliers(frame, target, static, CAMERA_PX, DEPTH_REF_M, bound_m) == 0
    assert reference_refusal(frame, target, static, config, CAMERA_PX) is None

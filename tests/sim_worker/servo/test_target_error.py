"""A moved object moves the goal in 3-D: the relative residual is zero at the hand's pose
relative to the object wherever the object went, and the ε-test's depth check does not take an
object moved whole for a part that left its place."""

from __future__ import annotations

import numpy as np

from sim_worker.servo import maths
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.observer import Frame
from sim_worker.servo.target_error import (
    keypoints_3d_m,
    moved_target_v,
    object_shift_m,
    project_keypoints,
    reference_refusal,
    static_depth_outliers,
)

CAMERA_PX = (300.0, 300.0, 160.0, 120.0)
DEPTH_REF_M = FunnelConfig().depth_ref_m
N_HAND, N_OBJECT, N_TOOL = 30, 60, 6
# the object moved 1.2 cm sideways and 1.2 cm nearer the camera (an object-noise grid's step)
OBJECT_SHIFT_M = np.array([0.012, 0.0, -0.012])


def _points(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (m): the object on a 12 cm patch 0.75 m away and 6 mm deep, the hand
    beside it, nearer the camera (as the hand beside the tool is)."""
    rng = np.random.default_rng(seed)
    obj = np.column_stack(
        [
            rng.uniform(-0.06, 0.06, N_OBJECT),
            rng.uniform(-0.04, 0.06, N_OBJECT),
            rng.uniform(0.747, 0.753, N_OBJECT),
        ]
    )
    # the last N_TOOL points: a part apart from the rest (a tool in its stand)
    obj[-N_TOOL:, :2] = np.column_stack(
        [rng.uniform(0.08, 0.10, N_TOOL), rng.uniform(-0.02, 0.02, N_TOOL)]
    )
    hand = np.column_stack(
        [
            rng.uniform(-0.12, -0.07, N_HAND),
            rng.uniform(-0.03, 0.03, N_HAND),
            rng.uniform(0.66, 0.70, N_HAND),
        ]
    )
    return hand, obj


def _frame(points_m: np.ndarray, depth_m: np.ndarray | None = None) -> Frame:
    k = points_m.shape[0]
    v = project_keypoints(points_m, np.zeros(k), CAMERA_PX, DEPTH_REF_M)
    return Frame(
        v=v,
        target_index=np.arange(k),
        rgb=np.zeros((1, 1, 3)),
        response=np.ones(k),
        depth_m=depth_m,
    )


def _residual_px(frame: Frame, target_v: np.ndarray, static: np.ndarray, in_3d: bool) -> float:
    """Median image norm (x, y) of the hand keypoints' relative residual."""
    camera = CAMERA_PX if in_3d else None
    goal = moved_target_v(frame, target_v, static, camera, DEPTH_REF_M)
    residual = maths.relative_residuals(frame.v, goal, ~static, static)
    return float(np.median(np.linalg.norm(residual[:, :2], axis=1)))


def test_project_inverts_back_projection() -> None:
    hand, obj = _points()
    points = np.vstack([hand, obj])
    v = project_keypoints(points, np.zeros(len(points)), CAMERA_PX, DEPTH_REF_M)
    np.testing.assert_allclose(keypoints_3d_m(v, CAMERA_PX, DEPTH_REF_M), points, atol=1e-12)


def test_the_goal_moves_with_the_object_in_3d() -> None:
    hand, obj = _points()
    target_v = _frame(np.vstack([hand, obj])).v
    static = np.arange(N_HAND + N_OBJECT) >= N_HAND
    # the hand at its pose relative to the moved object
    at_pose = _frame(np.vstack([hand, obj]) + OBJECT_SHIFT_M)
    shift = object_shift_m(at_pose, target_v, static, CAMERA_PX, DEPTH_REF_M)
    assert shift is not None
    np.testing.assert_allclose(shift, OBJECT_SHIFT_M, atol=1e-9)
    flat = _residual_px(at_pose, target_v, static, in_3d=False)
    solid = _residual_px(at_pose, target_v, static, in_3d=True)
    # the image shift alone leaves the perspective change: the pose does not look like the goal
    assert flat > 0.2
    assert solid < 1e-6
    # and a hand 4 mm off that pose is 4 mm off the moved goal (the residual can fail)
    off = _frame(np.vstack([hand + np.array([0.004, 0.0, 0.0]), obj]) + OBJECT_SHIFT_M)
    expected_px = CAMERA_PX[0] * 0.004 / np.median(hand[:, 2] + OBJECT_SHIFT_M[2])
    assert abs(_residual_px(off, target_v, static, in_3d=True) - expected_px) < 0.1 * expected_px


def test_without_a_camera_model_or_an_object_the_goal_is_the_target() -> None:
    hand, obj = _points()
    target_v = _frame(np.vstack([hand, obj])).v
    frame = _frame(np.vstack([hand, obj]) + OBJECT_SHIFT_M)
    static = np.arange(N_HAND + N_OBJECT) >= N_HAND
    np.testing.assert_array_equal(
        moved_target_v(frame, target_v, static, None, DEPTH_REF_M), target_v
    )
    none = np.zeros_like(static)
    np.testing.assert_array_equal(
        moved_target_v(frame, target_v, none, CAMERA_PX, DEPTH_REF_M), target_v
    )


def _depth_image(points_m: np.ndarray, background_m: float = 1.2) -> np.ndarray:
    """A sensed depth image (240, 320) m: each point a 9 x 9 px patch at its depth, nearer
    patches over farther ones, the wall behind, depth noise of 2 mm."""
    depth = np.full((240, 320), background_m) + np.random.default_rng(1).normal(
        0, 0.002, (240, 320)
    )
    points_m = points_m[np.argsort(-points_m[:, 2])]
    v = project_keypoints(points_m, np.zeros(len(points_m)), CAMERA_PX, DEPTH_REF_M)
    for (x, y), z in zip(np.rint(v[:, :2]).astype(int), points_m[:, 2], strict=True):
        depth[max(0, y - 4) : y + 5, max(0, x - 4) : x + 5] = z
    return depth


def test_an_object_moved_whole_is_a_consistent_reference_by_depth() -> None:
    config = FunnelConfig()
    _, obj = _points()
    target_v = _frame(obj).v
    static = np.ones(N_OBJECT, bool)
    moved = obj + OBJECT_SHIFT_M
    frame = _frame(moved, _depth_image(moved))
    bound = config.reference_depth_outlier_m
    assert abs(OBJECT_SHIFT_M[2]) > bound  # each point's depth changed by more than the bound
    assert static_depth_outliers(frame, target_v, static, CAMERA_PX, DEPTH_REF_M, bound) == 0
    assert reference_refusal(frame, target_v, static, config, CAMERA_PX) is None


def test_a_part_gone_from_a_moved_object_is_still_refused_by_depth() -> None:
    config = FunnelConfig()
    _, obj = _points()
    target_v = _frame(obj).v
    static = np.ones(N_OBJECT, bool)
    moved = obj + OBJECT_SHIFT_M
    # the tool left: its points are not matched, and the wall is behind where they were
    frame = _frame(moved[:-N_TOOL], _depth_image(moved[:-N_TOOL]))
    bound = config.reference_depth_outlier_m
    outliers = static_depth_outliers(frame, target_v, static, CAMERA_PX, DEPTH_REF_M, bound)
    assert outliers == N_TOOL
    reason = reference_refusal(frame, target_v, static, config, CAMERA_PX)
    assert reason is not None and "depth" in reason

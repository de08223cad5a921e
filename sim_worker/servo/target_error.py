"""How far a frame is from the target: the paper's potential, probe-gn's relative residual and
the hand error its ε-test reads."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim_worker.servo import maths
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.observer import Frame


def full_potential(frame: Frame, target_v: np.ndarray, max_keypoints: int = 150) -> float:
    """The paper's potential (px^2 + rad^2) over all pairs of the (at most max_keypoints
    strongest) matched keypoints: the paper mode's ε-test and every mode's records."""
    v, index = frame.v, frame.target_index
    if v.shape[0] > max_keypoints:
        top = np.sort(np.argsort(-frame.response, kind="stable")[:max_keypoints])
        v, index = v[top], index[top]
    t = target_v[index]
    return maths.potential(v[:, :2], v[:, 2], t[:, :2], t[:, 2])


def relative_residual(
    frame: Frame,
    target_v: np.ndarray,
    jacobian: np.ndarray,
    config: FunnelConfig,
    static: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """probe-gn residual (C, 4) of the controllable keypoints, their J_v rows (4 C, n) and
    keypoint weights (C,): 1 for keypoints the wrist joints move (the hand), and
    `gn_proximal_weight` for the others (the forearm: it outnumbers the hand's keypoints and,
    when the object moved, cannot be where the demonstration saw it). static (T,) bool: the
    target keypoints measured not to move with the arm (`Measurement.static`), the reference of
    the relative residual; None: every keypoint J_v does not show to be controllable. goal: the
    frame's matched target keypoints moved with the object (`moved_target_v`); None: as
    recorded."""
    rows_per = maths.GN_ROWS_PER_KEYPOINT
    controllable = maths.controllable_keypoints(
        jacobian, frame.target_index, rows_per, config.controllable_px_per_rad
    )
    fixed = None if static is None else np.asarray(static, bool)[frame.target_index]
    if goal is None:
        goal = target_v[frame.target_index]
    residual = maths.relative_residuals(frame.v, goal, controllable, fixed)
    index = frame.target_index[controllable]
    distal = maths.distal_keypoints(
        jacobian, index, rows_per, config.gn_distal_joints, config.controllable_px_per_rad
    )
    weights = np.where(distal, 1.0, config.gn_proximal_weight)
    return residual, jacobian[maths.keypoint_rows(index, rows_per)], weights


class HandError(NamedTuple):
    """How far the hand is from the target relative to the object, and how much of each was seen.

    median_px: median over the matched hand keypoints of the channel-weighted norm of their
    relative residual (inf when none matched). A median, not a trimmed mean: trimming drops the
    largest residuals, and when the hand is off those are the hand's own; a median passes only
    when most matched hand keypoints are where the target has them.
    """

    median_px: float
    hand_matched: int  # matched keypoints among the target's hand keypoints
    hand_total: int  # the target's hand keypoints: those J_v shows the wrist joints move
    static_matched: int  # matched keypoints among the target's static (object) keypoints
    static_total: int

    def seen_enough(self, config: FunnelConfig) -> bool:
        """Enough of the target's hand and of its object matched for the median to speak for
        them: a few matched keypoints can agree with the target while the rest of the hand, or
        the object the residual is relative to, is elsewhere or hidden."""
        need_hand = max(config.min_matched, math.ceil(config.min_hand_fraction * self.hand_total))
        need_static = max(3, math.ceil(config.min_static_fraction * self.static_total))
        return self.hand_matched >= need_hand and self.static_matched >= need_static


def hand_keypoints(jacobian: np.ndarray, config: FunnelConfig) -> np.ndarray:
    """(T,) bool: the target keypoints J_v (4 T, n) shows the wrist joints to move (the hand)."""
    rows_per = maths.GN_ROWS_PER_KEYPOINT
    every = np.arange(jacobian.shape[0] // rows_per)
    controllable = maths.controllable_keypoints(
        jacobian, every, rows_per, config.controllable_px_per_rad
    )
    distal = maths.distal_keypoints(
        jacobian, every, rows_per, config.gn_distal_joints, config.controllable_px_per_rad
    )
    return np.asarray(controllable & distal)


def hand_error(
    frame: Frame,
    target_v: np.ndarray,
    jacobian: np.ndarray,
    config: FunnelConfig,
    static: np.ndarray | None,
    goal: np.ndarray | None = None,
) -> HandError:
    """The Gauss-Newton modes' ε-test quantity: the hand keypoints' residual relative to the
    static keypoints (`relative_residual`), restricted to the hand (the keypoints the wrist
    joints move, per J_v). The forearm is left out: the redundant arm reaches the same hand pose
    in other forearm positions, and the forearm's many keypoints would outvote the hand's."""
    hand = hand_keypoints(jacobian, config)
    fixed = np.zeros(target_v.shape[0], bool) if static is None else np.asarray(static, bool)
    index = frame.target_index
    matched_hand = hand[index]
    if goal is None:
        goal = target_v[index]
    residual = maths.relative_residuals(
        frame.v, goal, matched_hand, fixed[index] if static is not None else None
    )
    w = np.asarray(config.gn_channel_weights)
    norms = np.sqrt(np.sum(w * residual**2, axis=1))
    return HandError(
        median_px=float(np.median(norms)) if norms.size else float("inf"),
        hand_matched=int(np.count_nonzero(matched_hand)),
        hand_total=int(np.count_nonzero(hand)),
        static_matched=int(np.count_nonzero(fixed[index])),
        static_total=int(np.count_nonzero(fixed)),
    )


def static_outliers(frame: Frame, target_v: np.ndarray, static: np.ndarray, bound_px: float) -> int:
    """The largest group of matched static keypoints (static (T,) bool) that moved in the image
    (x, y px) by more than bound_px from where the static keypoints' median displacement puts
    them, and together: each within bound_px of the group's first. The parts of an object at
    rest on its support move together in the image (by the camera's error) to within the image
    noise; a part that moved on its own (a tool tilted in a stand that stayed) moves its
    keypoints away from the others' and with each other, and the relative residual's reference
    is then no longer one object: the hand may sit at its pose relative to the stand and off the
    tool. Mismatches move apart, each its own way, and do not make a group."""
    index = frame.target_index
    fixed = np.asarray(static, bool)[index]
    if np.count_nonzero(fixed) < 3:
        return 0
    e = np.asarray(frame.v[fixed, :2] - target_v[index][fixed, :2], np.float64)
    offset = e - np.median(e, axis=0)
    moved = offset[np.linalg.norm(offset, axis=1) > bound_px]
    if moved.shape[0] == 0:
        return 0
    together = np.linalg.norm(moved[:, None, :] - moved[None, :, :], axis=2) <= bound_px
    return int(np.max(np.count_nonzero(together, axis=1)))


def static_depth_outliers(
    frame: Frame,
    target_v: np.ndarray,
    static: np.ndarray,
    camera_px: tuple[float, float, float, float],
    depth_ref_m: float,
    bound_m: float,
) -> int:
    """How many of the target's static keypoints (static (T,) bool), matched or not, see a depth
    more than bound_m from their target depth moved with the object (`object_shift_m` of the
    matched static keypoints), at the pixel the moved point projects to (the median of the valid
    sensed depths in the 3 x 3 pixels there; skipped when those span more than bound_m, a depth
    edge, where a sub-pixel shift flips the reading between the two sides, as a real sensor's
    invalid pixels at discontinuities do). A part of the reference that left its place (a
    tool knocked out of its stand) leaves no keypoint to match and no residual, but the scene
    behind it where it was; an object moved whole moves every point the same way. 0 without a
    depth image or with fewer than 3 matched static keypoints."""
    depth = frame.depth_m
    fixed = np.asarray(static, bool)
    shift_m = object_shift_m(frame, target_v, fixed, camera_px, depth_ref_m)
    if depth is None or shift_m is None:
        return 0
    moved = project_keypoints(
        keypoints_3d_m(target_v[fixed], camera_px, depth_ref_m) + shift_m,
        target_v[fixed, 2],
        camera_px,
        depth_ref_m,
    )
    expected_m = moved[:, 3] * depth_ref_m / camera_px[0]
    height, width = depth.shape
    count = 0
    for (x, y), want_m in zip(np.rint(moved[:, :2]).astype(int), expected_m, strict=True):
        if not (0 <= x < width and 0 <= y < height) or not np.isfinite(want_m):
            continue
        patch = depth[max(0, y - 1) : y + 2, max(0, x - 1) : x + 2]
        valid = patch[np.isfinite(patch) & (patch > 0.0)]
        if not valid.size or float(np.ptp(valid)) > bound_m:
            continue  # no reading, or the pixels span a depth edge: no depth there to compare
        if abs(float(np.median(valid)) - float(want_m)) > bound_m:
            count += 1
    return count


def reference_refusal(
    frame: Frame,
    target_v: np.ndarray,
    static: np.ndarray | None,
    config: FunnelConfig,
    camera_px: tuple[float, float, float, float] | None = None,
) -> str | None:
    """Why the relative residual's reference does not speak for one object at rest, or None:
    more than `reference_outliers_max` matched static keypoints moved together by more than
    `reference_outlier_px` from the others (`static_outliers`), or, given the camera's pinhole
    model, more than that many static keypoints see another depth than the target's by more
    than `reference_depth_outlier_m` where they should be (`static_depth_outliers`)."""
    if static is None:
        return None
    outliers = static_outliers(frame, target_v, static, config.reference_outlier_px)
    if outliers > config.reference_outliers_max:
        return (
            f"object reference inconsistent: {outliers} static keypoints moved together more "
            f"than {config.reference_outlier_px:.1f} px from the others (a part of the object "
            "moved on its own: the hand's pose relative to it is unknown)"
        )
    if camera_px is None:
        return None
    bound_m = config.reference_depth_outlier_m
    gone = static_depth_outliers(frame, target_v, static, camera_px, config.depth_ref_m, bound_m)
    if gone > config.reference_outliers_max:
        return (
            f"object reference inconsistent: {gone} static keypoints see a depth more than "
            f"{100.0 * bound_m:.1f} cm from the target's where they should be (a part of the "
            "object left its place: the hand's pose relative to it is unknown)"
        )
    return None


def interquartile_mean(values: np.ndarray) -> np.ndarray:
    """Per column (N, c) -> (c,): the mean of the values between the column's quartiles (a robust
    mean: continuous below the keypoints' pixel quantisation, unmoved by a quarter of outliers)."""
    lo, hi = np.percentile(values, [25.0, 75.0], axis=0)
    inside = (values >= lo) & (values <= hi)
    return np.asarray(np.sum(np.where(inside, values, 0.0), axis=0) / np.sum(inside, axis=0))


def keypoints_3d_m(
    v: np.ndarray, camera_px: tuple[float, float, float, float], depth_ref_m: float
) -> np.ndarray:
    """Camera-frame points (K, 3) m of keypoints v (K, 4) (x_px, y_px, angle, depth_px) by the
    pinhole model camera_px = (fx, fy, cx, cy); depth_px is fx * depth_m / depth_ref_m."""
    fx, fy, cx, cy = camera_px
    z = v[:, 3] * depth_ref_m / fx
    return np.column_stack([(v[:, 0] - cx) / fx * z, (v[:, 1] - cy) / fy * z, z])


def project_keypoints(
    points_m: np.ndarray,
    angle_rad: np.ndarray,
    camera_px: tuple[float, float, float, float],
    depth_ref_m: float,
) -> np.ndarray:
    """Camera-frame points (K, 3) m and keypoint angles (K,) rad -> keypoints (K, 4) (x_px,
    y_px, angle, depth_px) by the pinhole model: the inverse of `keypoints_3d_m`."""
    fx, fy, cx, cy = camera_px
    z = points_m[:, 2]
    return np.column_stack(
        [
            fx * points_m[:, 0] / z + cx,
            fy * points_m[:, 1] / z + cy,
            angle_rad,
            fx * z / depth_ref_m,
        ]
    )


def object_shift_m(
    frame: Frame,
    target_v: np.ndarray,
    static: np.ndarray | None,
    camera_px: tuple[float, float, float, float] | None,
    depth_ref_m: float,
) -> np.ndarray | None:
    """The object's 3-D displacement (3,) m (camera frame) since the target was recorded: the
    robust mean (`interquartile_mean`) of the matched static keypoints' back-projected
    displacements, as `hand_shift_m` measures it. None without a pinhole model or with fewer
    than 3 matched static keypoints."""
    if camera_px is None or static is None:
        return None
    index = frame.target_index
    fixed = np.asarray(static, bool)[index]
    if np.count_nonzero(fixed) < 3:
        return None
    d = keypoints_3d_m(frame.v[fixed], camera_px, depth_ref_m) - keypoints_3d_m(
        target_v[index][fixed], camera_px, depth_ref_m
    )
    return interquartile_mean(d)


def moved_target_v(
    frame: Frame,
    target_v: np.ndarray,
    static: np.ndarray | None,
    camera_px: tuple[float, float, float, float] | None,
    depth_ref_m: float,
) -> np.ndarray:
    """The frame's matched target keypoints (K, 4) moved with the object: back-projected, shifted
    by `object_shift_m` and projected again. A moved object changes the view by perspective (a
    nearer object looks larger, so the hand's keypoints beside it move farther in the image than
    the object's median), and a residual relative to the object's image shift alone has its
    minimum millimetres from the pose relative to the object; moved in 3-D, the target is that
    pose. The matched target keypoints unchanged when the shift is unknown (`object_shift_m`)."""
    goal = target_v[frame.target_index]
    shift_m = object_shift_m(frame, target_v, static, camera_px, depth_ref_m)
    if shift_m is None or camera_px is None:
        return goal
    points_m = keypoints_3d_m(goal, camera_px, depth_ref_m) + shift_m
    return project_keypoints(points_m, goal[:, 2], camera_px, depth_ref_m)


def hand_shift_m(
    frame: Frame,
    target_v: np.ndarray,
    hand: np.ndarray,
    static: np.ndarray,
    camera_px: tuple[float, float, float, float],
    depth_ref_m: float,
) -> float:
    """How far (m) the hand is from the target relative to the object, in 3-D: the keypoints
    back-projected with their depth, each keypoint's displacement from its target point, the
    object's (static keypoints') robust mean displacement subtracted, and the robust mean
    (`interquartile_mean`) over the matched hand keypoints. Metric, so the line of sight (Z)
    counts as much as the image plane; a mean over the hand, so per-keypoint depth noise and
    pixel quantisation average out; a moved object moves its points the same way, without the
    perspective change that biases image residuals. hand, static: (T,) bool. inf when fewer than
    3 of either are matched."""
    index = frame.target_index
    on_hand = hand[index]
    object_m = object_shift_m(frame, target_v, static, camera_px, depth_ref_m)
    if np.count_nonzero(on_hand) < 3 or object_m is None:
        return float("inf")
    d = keypoints_3d_m(frame.v[on_hand], camera_px, depth_ref_m) - keypoints_3d_m(
        target_v[index][on_hand], camera_px, depth_ref_m
    )
    return float(np.linalg.norm(interquartile_mean(d) - object_m))

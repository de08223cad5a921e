"""ε-region calibration: the thresholds from observations inside an aspect's ε-region."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from sim_worker.errors import InvalidArgument
from sim_worker.servo import maths
from sim_worker.servo.config import Epsilon, FunnelConfig
from sim_worker.servo.observer import Observer, SceneLike
from sim_worker.servo.probing import measure_at
from sim_worker.servo.target_error import full_potential, hand_error, moved_target_v
from sim_worker.vision.target import ServoTarget


class Calibration(NamedTuple):
    """What `calibrate_epsilon` measured at an aspect."""

    epsilon: Epsilon
    jacobian: np.ndarray  # the probe-gn J_v (4 T, n) used for the controllable mask
    static: np.ndarray  # (T,) bool: target keypoints measured not to move with the arm


def calibrate_epsilon(
    scene: SceneLike,
    target: ServoTarget,
    joint_configs: list[np.ndarray],
    jacobian: np.ndarray | None = None,
    config: FunnelConfig | None = None,
    margin: float = 1.0,
    detect_kwargs: dict[str, Any] | None = None,
    static: np.ndarray | None = None,
) -> Calibration:
    """ε thresholds from observations inside the ε-region: at the aspect and at small offsets.

    joint_configs: arm configurations whose hands lie within the aspect's ε radius (the caller
    makes them, e.g. with IK, from proprioception: no ground truth is read here); the first is
    the aspect itself. jacobian, static: a probe-gn J_v (4 T, 7) for the controllable mask and
    the static keypoints, or None (both measured by finite differences at the first
    configuration). Returns the Epsilon with the median potential and the median hand residual
    (`target_error.HandError.median_px`) over the offset configurations, times `margin`, and the
    J_v and static keypoints used. The scene is
    left at the first configuration.
    """
    if not joint_configs:
        raise InvalidArgument("joint_configs", [], "at least the aspect's own configuration")
    cfg = config if config is not None else FunnelConfig()
    observer = Observer(scene, target, cfg, detect_kwargs or {}, cfg.gn_max_matched)
    q0 = np.asarray(scene.move_joints(np.asarray(joint_configs[0], np.float64)), np.float64)
    fixed: np.ndarray | None
    if jacobian is None:
        measured = measure_at(scene, observer, q0, cfg.probe_rad)
        jac = measured.jacobian
        fixed = measured.static if static is None else np.asarray(static, bool)
    else:
        jac = np.array(jacobian, np.float64)
        fixed = None if static is None else np.asarray(static, bool)
    if fixed is None:
        rows_per = maths.GN_ROWS_PER_KEYPOINT
        every = np.arange(target.size)
        fixed = ~maths.controllable_keypoints(jac, every, rows_per, cfg.controllable_px_per_rad)
    potentials, residuals = [], []
    for q in joint_configs:
        scene.move_joints(np.asarray(q, np.float64))
        frame = observer.observe()
        potentials.append(full_potential(frame, observer.target_v))
        goal = moved_target_v(frame, observer.target_v, fixed, observer.camera_px, cfg.depth_ref_m)
        residuals.append(hand_error(frame, observer.target_v, jac, cfg, fixed, goal).median_px)
    scene.move_joints(q0)
    # the median over the ring, not the max: one bad match among 150 can add 50 to phi
    ring_p = potentials[1:] or potentials
    ring_r = residuals[1:] or residuals
    eps = Epsilon(
        potential=margin * float(np.median(ring_p)), residual_px=margin * float(np.median(ring_r))
    )
    return Calibration(eps, jac, fixed)

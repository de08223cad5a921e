"""The funnel's per-iteration observation: render, detect, match to the target, filter."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from sim_worker.servo.config import FunnelConfig
from sim_worker.vision.matching import Matcher
from sim_worker.vision.target import ServoTarget


class SceneLike(Protocol):
    """The part of sim_worker.sim.scene.Scene the funnel uses."""

    def joint_positions(self) -> np.ndarray: ...

    def move_joints(self, q_target: np.ndarray) -> np.ndarray: ...

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]: ...

    def hand_position_from_joints_m(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics (3,) m of joints q (7,): the funnel's excursion test."""
        ...


@dataclass(frozen=True, slots=True)
class Frame:
    """One processed observation: v (K, 4) = x_px, y_px, angle_rad, depth_px of the matched
    current keypoints (sorted by target index), target_index (K,), rgb, response (K,), and the
    sensed depth image (H, W) m it was taken with (None when not kept)."""

    v: np.ndarray
    target_index: np.ndarray
    rgb: np.ndarray
    response: np.ndarray
    depth_m: np.ndarray | None = None

    @property
    def matched(self) -> int:
        return int(self.v.shape[0])


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the figure needs of one observation: rgb (H, W, 3) and the matched keypoints,
    current xy_px (K, 2) against target index (K,)."""

    rgb: np.ndarray
    current_xy_px: np.ndarray
    target_index: np.ndarray

    @classmethod
    def of(cls, frame: Frame) -> Snapshot:
        return cls(frame.rgb, frame.v[:, :2].copy(), frame.target_index)


class Observer:
    """Render, detect, match, filter: the per-iteration observation (one renderer, one matcher).

    Holds the time spent rendering and detecting, so callers can leave it out of control time.
    """

    def __init__(
        self,
        scene: SceneLike,
        target: ServoTarget,
        config: FunnelConfig,
        detect_kwargs: dict[str, Any],
        max_matched: int = 150,
    ) -> None:
        from sim_worker.vision.keypoints import detect  # imported here: keeps this module light

        self._detect = detect
        self.scene = scene
        self.target = target
        self.config = config
        self.matcher = Matcher(target.kind, method=config.match_method)
        self.max_matched = max_matched
        self.detect_kwargs = dict(detect_kwargs)
        table_depth = getattr(scene, "table_depth_m", None)
        if "background_depth_m" not in self.detect_kwargs and callable(table_depth):
            # the paper's depth filter: the table plane from the robot's own camera pose
            self.detect_kwargs["background_depth_m"] = table_depth()
        intr = getattr(scene, "intrinsics", None)
        self.fx_px = float(getattr(intr, "fx", 300.0))
        # the pinhole model (fx, fy, cx, cy) px, when the scene has one: the metric ε-test
        self.camera_px: tuple[float, float, float, float] | None = (
            None if intr is None else (self.fx_px, float(intr.fy), float(intr.cx), float(intr.cy))
        )
        t_depth = np.asarray(target.depth_m, np.float64)
        # (T, 4) = x_px, y_px, angle_rad, depth_px: the target in a Frame's units
        self.target_v = np.column_stack(
            [target.xy_px, target.angle_rad, self.fx_px * t_depth / config.depth_ref_m]
        )
        self.render_s = 0.0
        self.features_s = 0.0
        self.count = 0

    @property
    def busy_s(self) -> float:
        """Seconds spent observing so far (render + features)."""
        return self.render_s + self.features_s

    def observe(self) -> Frame:
        t0 = time.perf_counter()
        rgb, depth = self.scene.render_rgbd()
        t1 = time.perf_counter()
        kp = self._detect(rgb, depth, kind=self.target.kind, **self.detect_kwargs)
        m = self.matcher.match(np.asarray(kp.descriptors), self.target.descriptors)
        cur_depth = np.asarray(kp.depth_m, np.float64)[m.current_index]
        ok = np.isfinite(cur_depth) & (cur_depth > 0.0) & (cur_depth < self.config.max_depth_m)
        cur, tgt = m.current_index[ok], m.target_index[ok]
        response = np.asarray(kp.response, np.float64)[cur]
        if cur.size > self.max_matched:
            top = np.argsort(-response, kind="stable")[: self.max_matched]
            cur, tgt, response = cur[top], tgt[top], response[top]
        order = np.argsort(tgt, kind="stable")
        cur, tgt, response = cur[order], tgt[order], response[order]
        xy = np.asarray(kp.xy_px, np.float64)[cur]
        ang = np.deg2rad(np.asarray(kp.angle_deg, np.float64)[cur])
        dpx = self.fx_px * np.asarray(kp.depth_m, np.float64)[cur] / self.config.depth_ref_m
        v = np.column_stack([xy, ang, dpx]) if cur.size else np.zeros((0, 4))
        t2 = time.perf_counter()
        self.render_s += t1 - t0
        self.features_s += t2 - t1
        self.count += 1
        return Frame(v=v, target_index=tgt, rgb=rgb, response=response, depth_m=depth)

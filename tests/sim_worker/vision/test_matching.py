"""The ratio matcher gives exactly the matches of BFMatcher.knnMatch's ratio test, and detect's
keypoint centres are the cv2 keypoints' own, on real renders."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim_worker.sim.scene import READY_Q, Scene
from sim_worker.vision.keypoints import detect, detector
from sim_worker.vision.matching import Matcher

pytestmark = pytest.mark.sim


def knn_ratio_matches(
    kind: str, cur: np.ndarray, tgt: np.ndarray, ratio: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ratio test over knnMatch's DMatch objects, one current keypoint at a time."""
    norm = cv2.NORM_HAMMING if kind == "orb" else cv2.NORM_L2
    pairs = cv2.BFMatcher(norm).knnMatch(cur, tgt, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    return (
        np.array([m.queryIdx for m in good], np.int64),
        np.array([m.trainIdx for m in good], np.int64),
        np.array([m.distance for m in good], np.float32),
    )


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_ratio_matches_are_knn_matchs(sim_scene: Scene, kind: str) -> None:
    background = sim_scene.table_depth_m()
    sim_scene.reset(q_arm=READY_Q)
    target = detect(*sim_scene.render_rgbd(), kind, background_depth_m=background)
    rng = np.random.default_rng(2)
    for _ in range(4):
        sim_scene.reset(q_arm=READY_Q + rng.normal(0.0, 0.02, 7))
        current = detect(*sim_scene.render_rgbd(), kind, background_depth_m=background)
        for ratio in (0.8, 1.0):
            expected = knn_ratio_matches(kind, current.descriptors, target.descriptors, ratio)
            # the matcher's own filters, applied to the reference: one current keypoint per
            # target keypoint (the nearest), and ORB's distance cap
            q, t, d = expected
            order = np.argsort(d, kind="stable")
            _, first = np.unique(t[order], return_index=True)
            keep = np.sort(order[first])
            q, t, d = q[keep], t[keep], d[keep]
            matcher = Matcher(kind, method="ratio", ratio=ratio)
            if matcher.max_distance is not None:
                ok = d <= matcher.max_distance
                q, t, d = q[ok], t[ok], d[ok]
            got = matcher.match(current.descriptors, target.descriptors)
            assert got.current_index.size > 20
            np.testing.assert_array_equal(got.current_index, q)
            np.testing.assert_array_equal(got.target_index, t)
            np.testing.assert_array_equal(got.distance, d)
            assert got.current_index.dtype == np.int64 and got.distance.dtype == np.float32
    one = Matcher(kind, method="ratio").match(target.descriptors[:5], target.descriptors[:1])
    assert one.current_index.size == 0  # no second neighbour: no ratio


def test_keypoint_centres_are_the_detectors(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    rgb, _ = sim_scene.render_rgbd()
    everywhere = np.ones(rgb.shape[:2], np.float32)  # every pixel in the depth range: no subset
    found = detect(rgb, everywhere, "orb", depth_range_m=(0.5, 1.5))
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    kps, _ = detector("orb", 500).detectAndCompute(gray, np.full(gray.shape, 255, np.uint8))
    assert len(found) == len(kps) > 50
    np.testing.assert_array_equal(found.xy_px, np.array([k.pt for k in kps], np.float32))

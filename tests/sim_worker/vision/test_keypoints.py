"""Keypoints: every textured part yields some, the depth filter drops the background, the
observation body round-trips. Keypoints are attributed to bodies by the segmentation render
(ground truth, tests only)."""

from __future__ import annotations

import base64
from collections import Counter

import numpy as np
import pytest

from sim_worker.errors import InvalidArgument, UnknownChoice
from sim_worker.sim.scene import PARK_Q, READY_Q, Scene
from sim_worker.trial.demonstration import Demonstration
from sim_worker.vision.keypoints import Keypoints, detect, detector
from sim_worker.vision.observation import Observation, observe

pytestmark = pytest.mark.sim

# Minimum keypoints per part at the demonstrated poses, 320x240, detector capacity 3000 (so
# the budget does not decide). Measured with mujoco 4.0.1 / OpenCV 5.1 at hand-beside-tool:
# ORB palm 277, forearm 757, index 102, middle 74, thumb 78, screwdriver 226, stand 585;
# SIFT 37, 63, 7, 9, 13, 32, 91. The minimums are about a third of that (rendering and
# detector versions shift counts), and each is above the servo's 8-match floor for the large
# parts; a finger is only a dozen pixels wide, so it is asked for fewer.
ORB_MIN = {
    "hand": 90, "forearm": 250, "index": 30, "middle": 25, "thumb": 25,
    "screwdriver": 70, "tool_stand": 190,
}  # fmt: skip
SIFT_MIN = {
    "hand": 12, "forearm": 20, "index": 2, "middle": 3, "thumb": 4,
    "screwdriver": 10, "tool_stand": 30,
}  # fmt: skip


def per_body(scene: Scene, kps: Keypoints) -> Counter[str]:
    seg = scene.render_segmentation()
    xy = np.rint(kps.xy_px).astype(int)
    ids = seg[xy[:, 1], xy[:, 0]]
    return Counter(scene.model.body(int(i)).name if i >= 0 else "background" for i in ids)


@pytest.mark.parametrize(("kind", "minimum"), [("orb", ORB_MIN), ("sift", SIFT_MIN)])
def test_every_textured_part_yields_keypoints(
    sim_scene: Scene, kind: str, minimum: dict[str, int]
) -> None:
    sim_scene.reset(q_arm=READY_Q)
    rgb, depth = sim_scene.render_rgbd()
    kps = detect(rgb, depth, kind, 3000, background_depth_m=sim_scene.table_depth_m())
    counts = per_body(sim_scene, kps)
    for body, at_least in minimum.items():
        assert counts[body] >= at_least, (body, counts)


def test_the_depth_filter_drops_the_table_and_beyond(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    rgb, depth = sim_scene.render_rgbd()
    kept = detect(rgb, depth, "orb", 3000, background_depth_m=sim_scene.table_depth_m())
    counts = per_body(sim_scene, kept)
    assert counts["table"] == 0 and counts["background"] == 0 and counts["world"] == 0
    assert np.all(kept.depth_m < sim_scene.table_depth_m()[
        np.rint(kept.xy_px[:, 1]).astype(int), np.rint(kept.xy_px[:, 0]).astype(int)
    ])  # fmt: skip
    # Without the background, the depth range alone keeps the table edge's corners.
    unfiltered = detect(rgb, depth, "orb", 3000, depth_range_m=(0.1, 10.0))
    assert len(unfiltered) > len(kept)


def test_the_park_pose_yields_only_tool_keypoints(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    rgb, depth = sim_scene.render_rgbd()
    kps = detect(rgb, depth, "orb", background_depth_m=sim_scene.table_depth_m())
    assert set(per_body(sim_scene, kps)) <= {"screwdriver", "tool_stand"}
    assert len(kps) > 100


def test_descriptors_have_the_contract_shapes(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    rgb, depth = sim_scene.render_rgbd()
    orb = detect(rgb, depth, "orb", 200, background_depth_m=sim_scene.table_depth_m())
    assert orb.descriptors.dtype == np.uint8 and orb.descriptors.shape == (len(orb), 32)
    assert 0 < len(orb) <= 200
    sift = detect(rgb, depth, "sift", 200, background_depth_m=sim_scene.table_depth_m())
    assert sift.descriptors.dtype == np.float32 and sift.descriptors.shape == (len(sift), 128)
    for kps in (orb, sift):
        assert kps.xy_px.shape == (len(kps), 2) and kps.xy_px.dtype == np.float32
        assert kps.depth_m.shape == kps.size_px.shape == kps.octave.shape == (len(kps),)
        assert np.all((kps.depth_m > 0.3) & (kps.depth_m < 1.5))


def test_the_detector_is_created_once() -> None:
    assert detector("orb", 500) is detector("orb", 500)


def test_surf_is_refused_with_the_reason_and_the_choices() -> None:
    rgb = np.zeros((24, 32, 3), np.uint8)
    depth = np.ones((24, 32), np.float32)
    with pytest.raises(UnknownChoice, match=r"known: orb, sift.*non-free"):
        detect(rgb, depth, "surf")
    with pytest.raises(UnknownChoice, match="known: orb, sift"):
        detect(rgb, depth, "akaze")
    with pytest.raises(InvalidArgument, match=r"depth\.shape"):
        detect(rgb, np.ones((10, 10), np.float32))


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_an_observation_survives_its_json_body(sim_scene: Scene, kind: str) -> None:
    sim_scene.reset(q_arm=READY_Q)
    obs = observe(sim_scene, kind, 300)
    body = obs.to_body()
    assert set(body) == {
        "width", "height", "intrinsics", "descriptor_kind", "keypoints", "descriptors_b64",
        "rgb_png_b64", "depth_b64", "joint_positions", "hand_pose_truth",
    }  # fmt: skip
    assert (body["width"], body["height"], body["descriptor_kind"]) == (320, 240, kind)
    assert len(base64.b64decode(body["depth_b64"])) == 320 * 240 * 4
    back = Observation.from_body(body)
    np.testing.assert_array_equal(back.rgb, obs.rgb)
    np.testing.assert_array_equal(back.depth_m, obs.depth_m)
    np.testing.assert_array_equal(back.keypoints.descriptors, obs.keypoints.descriptors)
    np.testing.assert_allclose(back.keypoints.xy_px, obs.keypoints.xy_px)
    np.testing.assert_allclose(back.keypoints.angle_deg, obs.keypoints.angle_deg)
    np.testing.assert_array_equal(back.keypoints.octave, obs.keypoints.octave)
    np.testing.assert_allclose(back.keypoints.depth_m, obs.keypoints.depth_m)
    assert back.intrinsics == obs.intrinsics
    assert back.joint_positions is not None and obs.joint_positions is not None
    np.testing.assert_allclose(back.joint_positions, obs.joint_positions)
    assert back.hand_pose_truth_m is not None and obs.hand_pose_truth_m is not None
    np.testing.assert_allclose(back.hand_pose_truth_m, obs.hand_pose_truth_m)


def test_a_bad_observation_body_names_the_field(demo: Demonstration) -> None:
    body = demo.aspect("pregrasp").observation.to_body()
    with pytest.raises(InvalidArgument, match="descriptor_kind"):
        Observation.from_body({**body, "descriptor_kind": "surf"})
    with pytest.raises(InvalidArgument, match="descriptors_b64"):
        Observation.from_body({**body, "descriptors_b64": base64.b64encode(b"123").decode()})
    with pytest.raises(InvalidArgument, match="depth_b64"):
        Observation.from_body({**body, "depth_b64": "not base64!"})
    with pytest.raises(InvalidArgument, match="joint_positions"):
        Observation.from_body({**body, "joint_positions": [0.0] * 6})
    with pytest.raises(InvalidArgument, match="width"):
        Observation.from_body({k: v for k, v in body.items() if k != "width"})

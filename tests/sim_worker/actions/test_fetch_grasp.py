"""The Fetch's grasp, lift and place controllers in the real MuJoCo contact world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from planner.objects import load_object
from sim_worker.actions.fetch_motion import cartesian_move
from sim_worker.actions.grasp import (
    SLIDE_SPEED_RAD_S,
    centre_on_handle,
    grasp,
    grasp_yaw_rad,
    pregrasp,
    shape_model,
    visible_face_offset_m,
)
from sim_worker.actions.lift import hold, lift
from sim_worker.actions.place import place
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_world import SOCKET_PLUG_BODY, fetch_world_model, load_fetch
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.grasp_trial import run_grasp_trial

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def scene() -> FetchScene:
    return FetchScene(load_object("screwdriver"), load_fetch(), REALISTIC, socket_plug=True)


def test_grasp_lift_hold_place_of_the_screwdriver(scene: FetchScene) -> None:
    # seed 1 of realistic: a trial whose peg finds the socket at the first lowering
    result = run_grasp_trial(scene, REALISTIC, 1)
    assert result["grasped"] and result["lifted"] and not result["dropped"], result
    assert 9.0 < result["lift_height_cm"] < 11.0
    assert result["slip_cm"] < 0.2
    assert result["max_grip_force_n"] == pytest.approx(40.0, abs=0.5)
    assert result["placed"] and result["place_tilt_deg"] < 2.0, result
    assert all(v["ok"] for v in result["robot"].values()), result["robot"]


def test_the_hex_driver_is_placed_with_the_hand_turned_as_it_grasped() -> None:
    # seed 1 of realistic: placed at the nominal grasp rotation, the turned hand's forearm roll
    # (20 mrad short at the grasp) put the peg 2-3 mm onto the socket's rim at all 49 tries
    hex_scene = FetchScene(load_object("hex-driver"), load_fetch(), REALISTIC)
    try:
        result = run_grasp_trial(hex_scene, REALISTIC, 1)
    finally:
        hex_scene.close()
    assert result["lifted"] and not result["dropped"], result
    assert result["placed"] and result["place_tilt_deg"] < 2.0, result
    place_verdict = result["robot"]["place"]
    assert place_verdict["ok"] and abs(place_verdict["met_above_place_m"]) < 0.005, place_verdict


def test_closing_on_nothing_is_not_in_hand(scene: FetchScene) -> None:
    scene.reset(draw_trial_errors(REALISTIC, 2, 7))
    outcome, target = pregrasp(scene, scene.obj)
    assert outcome.ok and target is not None
    # beside the handle instead of around it: the fingers close on air
    verdict = grasp(scene, target + np.array([-0.12, 0.0, 0.0]))
    assert not verdict.ok and "nothing" in verdict.reason


def test_a_place_into_an_occupied_socket_fails_safely(scene: FetchScene) -> None:
    scene.reset(draw_trial_errors(REALISTIC, 1, 7))
    outcome, target = pregrasp(scene, scene.obj)
    assert outcome.ok and target is not None
    grasped = grasp(scene, target)
    assert grasped.ok
    grasp_pose, grasp_rotation = scene.believed_hand()
    grasp_fingers = scene.finger_positions_m()
    assert (
        lift(scene, scene.obj, grasped.readings["empty_load_n"]).ok
        and hold(scene, scene.obj, 0.5).ok
    )
    plug = int(scene.model.body_mocapid[scene.model.body(SOCKET_PLUG_BODY).id])
    rest = scene.truth_tool_rest_pos_m()
    scene.data.mocap_pos[plug] = [rest[0], rest[1], rest[2] + 0.005]  # on the post's top
    verdict = place(scene, scene.obj, grasp_pose, grasp_fingers, grasp_rotation)
    assert not verdict.ok and "still holding" in verdict.reason
    assert scene.truth_fingers_on_tool() == 2  # it kept the tool
    assert scene.truth_tool_pos_m()[2] > rest[2] + 0.02  # above the plug, not dropped


def test_the_head_camera_turns_with_its_pan_and_tilt_joints(scene: FetchScene) -> None:
    scene.reset(draw_trial_errors(REALISTIC, 0, 7))
    rgb, depth = scene.rgbd_frame()
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320)
    before = scene.believed_camera()
    scene.look(0.3, 0.5)
    after = scene.believed_camera()
    # the optical axis (rotation's third column) turned left and up with the joints
    assert after.rotation[1, 2] > before.rotation[1, 2] + 0.2
    assert after.rotation[2, 2] > before.rotation[2, 2] + 0.1
    assert not np.allclose(after.position_m, before.position_m)  # the camera is off the axes


def test_a_tin_is_grasped_lifted_and_set_down_upright() -> None:
    tin = FetchScene(load_object("tin-blue"), load_fetch(), REALISTIC)
    try:
        result = run_grasp_trial(tin, REALISTIC, 0)
    finally:
        tin.close()
    assert result["grasped"] and result["lifted"] and not result["dropped"], result
    assert result["placed"] and result["place_tilt_deg"] < 2.0, result


@pytest.mark.parametrize(
    ("name", "yaw_deg"), [("screwdriver", 0.0), ("tin-red", 0.0), ("hex-driver", 30.0)]
)
def test_the_hand_turns_to_close_across_the_narrowest_width(name: str, yaw_deg: float) -> None:
    # a round handle: no turn; a tin: its 2.8 cm side is already across the fingers; a hexagon
    # with its corners across the fingers: 30° puts the pads on two flats
    scene = FetchScene(load_object(name), load_fetch(), REALISTIC)
    try:
        assert math.degrees(grasp_yaw_rad(scene, scene.obj)) == pytest.approx(yaw_deg, abs=1e-9)
    finally:
        scene.close()


def test_the_shape_comes_from_the_believed_spec_not_the_scenes_body() -> None:
    # an identify trial's scene holds an object the robot has yet to tell apart: the hand turns
    # for the hexagon it believes in, whatever stands there, and back for the round handle
    scene = FetchScene(load_object("screwdriver"), load_fetch(), REALISTIC)
    try:
        hex_driver = load_object("hex-driver")
        assert math.degrees(grasp_yaw_rad(scene, hex_driver)) == pytest.approx(30.0, abs=1e-9)
        assert grasp_yaw_rad(scene, scene.obj) == 0.0
        assert shape_model(scene, hex_driver) is shape_model(scene, hex_driver)  # compiled once
    finally:
        scene.close()


@pytest.mark.parametrize(
    ("name", "view_deg", "offset_m"),
    [
        # a round handle of radius 16 mm: its visible points' median is (√3/2)r in front
        ("screwdriver", 0.0, 0.016 * math.sqrt(3.0) / 2.0),
        ("screwdriver", 25.0, 0.016 * math.sqrt(3.0) / 2.0),
        # the hexagon (corners along y, 17.5 mm) seen along x: a flat, at its apothem
        ("hex-driver", 0.0, 0.0175 * math.sqrt(3.0) / 2.0),
    ],
)
def test_the_handles_axis_lies_beyond_its_visible_face_by_its_model(
    name: str, view_deg: float, offset_m: float
) -> None:
    obj = load_object(name)
    model = fetch_world_model(obj, load_fetch())
    view = np.array([math.cos(math.radians(view_deg)), math.sin(math.radians(view_deg))])
    assert visible_face_offset_m(model, obj, view) == pytest.approx(offset_m, abs=2e-4)


def test_one_finger_from_each_side_finds_where_the_handle_stands_upright(
    scene: FetchScene,
) -> None:
    scene.reset(draw_trial_errors(REALISTIC, 3, 7))
    outcome, target = pregrasp(scene, scene.obj)
    assert outcome.ok and target is not None
    # 6 mm off the handle across the fingers: a close would push it over in its socket
    cartesian_move(scene, target + np.array([0.0, 0.006, 0.0]), SLIDE_SPEED_RAD_S)
    site = scene.grasp_site_id
    hand_rot = scene.data.site_xmat[site].reshape(3, 3)
    upright = hand_rot.T @ (scene.truth_tool_rest_pos_m() - scene.data.site_xpos[site])
    moved_m = centre_on_handle(scene)
    assert moved_m == pytest.approx(upright[1], abs=0.001)  # evaluation: ground truth
    after = scene.data.site_xmat[site].reshape(3, 3).T @ (
        scene.truth_tool_rest_pos_m() - scene.data.site_xpos[site]
    )
    assert abs(after[1]) < 0.001  # the hand now straddles it


def test_a_finger_that_meets_nothing_still_brings_the_hand_over_the_handle(
    scene: FetchScene,
) -> None:
    scene.reset(draw_trial_errors(REALISTIC, 3, 7))
    outcome, target = pregrasp(scene, scene.obj)
    assert outcome.ok and target is not None
    # the hand well off the handle across the fingers, as in the place's misses (decision
    # 0042): the near finger pushes the handle clear of the far one, which closes on nothing
    cartesian_move(scene, target + np.array([0.0, -0.003, 0.0]), SLIDE_SPEED_RAD_S)
    site = scene.grasp_site_id
    hand_rot = scene.data.site_xmat[site].reshape(3, 3)
    before = hand_rot.T @ (scene.truth_tool_rest_pos_m() - scene.data.site_xpos[site])
    assert abs(before[1]) > 0.011  # evaluation: ground truth
    centre_on_handle(scene)
    after = scene.data.site_xmat[site].reshape(3, 3).T @ (
        scene.truth_tool_rest_pos_m() - scene.data.site_xpos[site]
    )
    assert abs(after[1]) < 0.001  # the hand now straddles it

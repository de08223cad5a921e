"""The inspection's weight on each candidate's belief rows (decision 0050): relative to the best
candidate, never zero, and no evidence for a candidate without a comparable signature; a look
turns the head (decision 0051)."""

from __future__ import annotations

import math

import pytest

from planner.inspection import BandView, Signature, signature_log_likelihood
from planner.noise_profile import REALISTIC
from planner.objects import load_object
from sim_worker.actions.inspect import InspectCamera
from sim_worker.robots import load_robot
from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD, FetchScene
from sim_worker.sim.fetch_world import fetch_description
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.fetch_demonstration import build_fetch_demonstration
from sim_worker.trial.fetch_identify import FetchRunner, inspection_weights, keypoint_rows

TURNS = (-1.5, -1.0)


def _sig(width_m: float, red: float) -> Signature:
    chroma = (red, (1.0 - red) / 2, (1.0 - red) / 2)
    return Signature(TURNS, (BandView(width_m, chroma, 50), BandView(width_m, chroma, 50)))


def test_the_best_candidate_weighs_1_and_the_others_by_their_likelihood_ratio() -> None:
    seen = _sig(0.006, 0.33)
    stored = {1: _sig(0.006, 0.33), 2: _sig(0.0065, 0.33), 3: _sig(0.002, 0.33)}
    w = inspection_weights(seen, stored)
    assert w[1] == 1.0
    ratio = math.exp(signature_log_likelihood(seen, stored[2]))
    assert math.isclose(w[2], ratio) and 0.0 < w[2] < 1.0  # 0.5 mm off: exp(-0.25) per view
    assert w[3] < w[2]


def test_a_label_far_off_is_floored_above_zero_and_a_foreign_signature_is_no_evidence() -> None:
    seen = _sig(0.03, 0.54)
    other_turns = Signature((0.0, -1.0), (BandView(0.03, None, 50), BandView(0.03, None, 50)))
    stored = {5: _sig(0.03, 0.54), 6: _sig(0.03, 0.13), 7: other_turns, 8: _sig(0.0, 0.13)}
    w = inspection_weights(seen, stored)
    assert w[5] == 1.0 and 0.0 < w[6] < 1e-200  # the other tin's label: about e^-630
    assert w[8] == 1e-300  # beyond a double's range: floored, so its update is never all zero
    assert 7 not in w  # weighed as 1 by keypoint_rows: a reading it cannot be compared with


@pytest.mark.sim
def test_a_look_turns_the_fetch_s_head_and_the_view_s_aspect_is_then_the_likeliest() -> None:
    # decision 0051: the look's controller turns the head; the next observation's likelihood
    # (what the trial posts) puts the robot in that view; a slide turns the head back first
    obj, fetch = load_object("screwdriver"), load_robot("fetch")
    assets = build_fetch_demonstration(obj, fetch).assets()
    scene = FetchScene(obj, fetch_description(fetch), REALISTIC)
    camera = InspectCamera(scene)
    try:
        scene.reset(draw_trial_errors(REALISTIC, 3, len(scene.qpos_index)))
        runner = FetchRunner(scene, camera, lambda _: None)
        rows = keypoint_rows(scene, {1: assets})
        assert max(rows, key=lambda r: r.likelihood).aspect == "tool-in-view"
        for action, view in (("look-left", "tool-from-left"), ("look-down", "tool-from-above")):
            assert runner.run(assets, action, obj).ok
            params = assets.model.action(action).parameters
            assert scene.data.qpos[scene.head_qpos].tolist() == [
                params["pan_rad"], params["tilt_rad"],
            ]  # fmt: skip
            rows = keypoint_rows(scene, {1: assets})
            assert max(rows, key=lambda r: r.likelihood).aspect == view
        assert runner.run(assets, "slide-to-pregrasp", obj).ok
        assert scene.data.qpos[scene.head_qpos].tolist() == pytest.approx(
            [0.0, HEAD_LOOK_TILT_RAD], abs=1e-3
        )  # the servos hold it within a milliradian through the slide
    finally:
        camera.close()
        scene.close()

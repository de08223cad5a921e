"""A funnel into the Fetch's pregrasp aspect converges (real MuJoCo rendering and physics, real
OpenCV, the realistic profile's noise and errors)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.enums import FunnelStop
from planner.noise_profile import REALISTIC
from planner.objects import load_object
from sim_worker.actions.grasp import pregrasp
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_servo import FetchServoBody
from sim_worker.sim.fetch_world import load_fetch
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.demonstration import BUILD_SEED_BASE
from sim_worker.trial.fetch_funnel import (
    FUNNEL_HEIGHT_PX,
    FUNNEL_WIDTH_PX,
    FunnelAspect,
    build_pregrasp_aspect,
    move_hand_by,
    run_pregrasp_funnel,
)

pytestmark = pytest.mark.sim


def hand_to_tool_m(scene: FetchScene) -> np.ndarray:
    """The true hand relative to the true tool (3,) m: evaluation only."""
    return scene.truth_hand_pos_m() - scene.truth_tool_pos_m()


@pytest.fixture(scope="module")
def built() -> tuple[FetchScene, FunnelAspect, np.ndarray]:
    obj = load_object("screwdriver")
    scene = FetchScene(obj, load_fetch(), REALISTIC, FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX)
    aspect = build_pregrasp_aspect(scene, obj, draw_trial_errors(REALISTIC, BUILD_SEED_BASE, 7))
    return scene, aspect, hand_to_tool_m(scene)


def test_the_aspect_keeps_repeatable_keypoints_of_hand_and_tool(
    built: tuple[FetchScene, FunnelAspect, np.ndarray],
) -> None:
    _, aspect, _ = built
    cal = aspect.calibration
    assert cal.jacobian.shape == (4 * aspect.target.size, 7)
    # the ε-test needs 3 matched static (tool) keypoints: the 640x480 frame sees tens of them
    assert cal.static.sum() >= 10
    assert np.isfinite(cal.epsilon.residual_px) and cal.epsilon.residual_px > 0.0


def test_a_funnel_from_2_cm_beside_the_pregrasp_converges_onto_it(
    built: tuple[FetchScene, FunnelAspect, np.ndarray],
) -> None:
    scene, aspect, demonstrated_m = built
    # seed 5 of realistic: its own jitter, encoder offsets, lighting and frame noise
    scene.reset(draw_trial_errors(REALISTIC, 5, 7))
    assert pregrasp(scene, scene.obj)[0].ok
    body = FetchServoBody(scene)
    turn = np.radians(225.0)  # back and to the right, 2 cm in the table plane
    move_hand_by(body, 0.02 * np.array([np.cos(turn), np.sin(turn), 0.0]))
    start_cm = 100.0 * np.linalg.norm((hand_to_tool_m(scene) - demonstrated_m)[:2])
    result = run_pregrasp_funnel(body, aspect, max_iterations=300)
    final_cm = 100.0 * np.linalg.norm((hand_to_tool_m(scene) - demonstrated_m)[:2])
    assert result.converged and result.stop is FunnelStop.CONVERGED, result.reason
    # measured (decision 0047): converged funnels end 0.04-0.33 cm from the demonstrated pose
    assert final_cm < 0.5, (start_cm, final_cm)
    assert final_cm < start_cm

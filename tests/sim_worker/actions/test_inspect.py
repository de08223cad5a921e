"""The Fetch's inspect controller in the real MuJoCo contact world, at the Carmine's VGA."""

from __future__ import annotations

import numpy as np
import pytest

from planner.inspection import posterior
from planner.noise_profile import REALISTIC
from planner.objects import load_object
from sim_worker.actions.grasp import grasp, pregrasp
from sim_worker.actions.inspect import INSPECT_TURNS_RAD, Inspection, inspect
from sim_worker.actions.lift import lift
from sim_worker.actions.place import place
from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD, FetchScene
from sim_worker.sim.fetch_world import load_fetch
from sim_worker.sim.sensor import draw_trial_errors

pytestmark = pytest.mark.sim


Grasp = tuple[np.ndarray, np.ndarray, np.ndarray]


def lifted(scene: FetchScene, seed: int) -> tuple[Grasp, float]:
    """The scene's object grasped and lifted on realistic draw `seed`: what place needs of the
    grasp (the hand's position (3,) m and rotation (3, 3), the fingers (2,) m by the encoders),
    and the open hand's load (N)."""
    scene.reset(draw_trial_errors(REALISTIC, seed, 7))
    outcome, target = pregrasp(scene, scene.obj)
    assert outcome.ok and target is not None, outcome
    outcome = grasp(scene, target, free=scene.obj.rests_on == "table")
    assert outcome.ok, outcome
    pose, rotation = scene.believed_hand()
    grasped = (pose, scene.finger_positions_m(), rotation)
    empty_n = outcome.readings["empty_load_n"]
    assert lift(scene, scene.obj, empty_n).ok
    return grasped, empty_n


def inspected(name: str, seed: int) -> tuple[FetchScene, Inspection, Grasp]:
    scene = FetchScene(load_object(name), load_fetch(), REALISTIC, 640, 480)
    grasped, empty_n = lifted(scene, seed)
    return scene, inspect(scene, scene.obj, empty_n), grasped


def test_the_awls_needle_is_thinner_than_the_screwdrivers_shaft_and_both_go_back() -> None:
    widths = {}
    for name in ("screwdriver", "awl"):
        scene, seen, grasped = inspected(name, 3)
        try:
            assert seen.outcome.ok, seen.outcome
            assert seen.signature is not None
            assert len(seen.frames) == len(INSPECT_TURNS_RAD)
            widths[name] = [v.width_m for v in seen.signature.views]
            # back where it was lifted, the head on the stand again: the place still works
            assert scene.data.qpos[scene.head_qpos][1] == pytest.approx(
                HEAD_LOOK_TILT_RAD, abs=1e-3
            )
            assert place(scene, scene.obj, *grasped).ok
            assert scene.truth_tool_tilt_deg() < 5.0
        finally:
            scene.close()
    # true diameters 9 mm and 4 mm; the depth's edge noise takes about a pixel off each side
    for shaft, needle in zip(widths["screwdriver"], widths["awl"], strict=True):
        assert 0.004 < shaft < 0.010 and 0.0 <= needle < 0.0035, widths
        assert shaft - needle > 0.002, widths


def test_the_tins_are_told_apart_by_their_labels_and_set_down_upright() -> None:
    signatures = {}
    for name in ("tin-blue", "tin-red"):
        scene, seen, grasped = inspected(name, 4)
        try:
            assert seen.outcome.ok and seen.signature is not None, seen.outcome
            signatures[name] = seen.signature
            assert place(scene, scene.obj, *grasped).ok
            assert scene.truth_tool_tilt_deg() < 5.0  # upright: no toppling
        finally:
            scene.close()
    red_share = {n: s.views[0].chroma[0] for n, s in signatures.items() if s.views[0].chroma}
    blue_share = {n: s.views[0].chroma[2] for n, s in signatures.items() if s.views[0].chroma}
    assert red_share["tin-red"] > red_share["tin-blue"] + 0.2, red_share
    assert blue_share["tin-blue"] > blue_share["tin-red"] + 0.2, blue_share
    for name, sig in signatures.items():
        assert posterior(sig, signatures)[name] > 0.99


def test_an_object_dropped_before_the_inspection_is_reported_dropped() -> None:
    scene = FetchScene(load_object("screwdriver"), load_fetch(), REALISTIC, 640, 480)
    try:
        _, empty_n = lifted(scene, 5)
        q = scene.encoders_rad()
        scene.move_fingers(scene.fetch.open_m)  # let go: the tool falls back onto the stand
        scene.hold(0.5)
        seen = inspect(scene, scene.obj, empty_n)
        assert not seen.outcome.ok and "not holding" in seen.outcome.reason, seen.outcome
        assert seen.signature is None and seen.frames == ()
        assert np.max(np.abs(scene.encoders_rad() - q)) < 1e-3  # it did not move
    finally:
        scene.close()

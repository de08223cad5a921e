"""The contact world's move planner: a target near the tool is reached through the tool, never by
a route that sweeps the arm through the table. A reset contact scene moves as a fresh one (the
session's shared `contact_scene` relies on it)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_worker.sim.scene import READY_Q, Scene

pytestmark = pytest.mark.sim


def test_a_target_every_route_to_which_touches_the_tool_is_still_reached(
    contact_scene: Scene,
) -> None:
    scene = contact_scene
    beside_m, rotation = scene.ik.forward(READY_Q)
    # 4 cm nearer the handle than the ready pose: the fingers sweep the handle on every route
    target_m = beside_m + np.array([0.0, 0.04, 0.0])
    ik = scene.ik.solve(target_m, rotation, READY_Q)
    assert ik.converged
    start = scene.data.ctrl[scene._actuator_index].copy()
    assert all(scene._route_left_at_contact(start, r) > 0.0 for r in scene._routes(ik.q))
    scene.move_joints(ik.q)
    with scene.evaluation():
        reached_m = scene.hand_position_m()
        force_n = scene.last_move.max_contact_force_n
    # Before: the straight route from the park pose, which jams the palm on the table
    # about 48 cm from the target.
    assert np.linalg.norm(reached_m - target_m) < 0.01, reached_m
    assert force_n > 0.0  # it met the tool on the way


def _moves(scene: Scene) -> list[np.ndarray]:
    """A start with the stand moved, a move into the tool and a look: every state they leave."""
    scene.reset(object_offset_m=(0.01, -0.005), q_arm=READY_Q)
    beside_m, rotation = scene.ik.forward(READY_Q)
    scene.move_joints(scene.ik.solve(beside_m + np.array([0.0, 0.04, 0.0]), rotation, READY_Q).q)
    scene.move_head(0.05, -0.03, 1.2)
    rgb, depth = scene.render_rgbd()
    return [scene.data.qpos.copy(), scene.data.qvel.copy(), scene.data.ctrl.copy(), rgb, depth]


def test_a_used_and_reset_contact_scene_moves_bit_for_bit_as_a_fresh_one(
    contact_scene: Scene,
) -> None:
    used = _moves(contact_scene)
    contact_scene.truth_guarded = True  # what a test may leave behind
    contact_scene.reset()
    contact_scene.truth_guarded = False
    again = _moves(contact_scene)
    with Scene(world="contact") as fresh:
        first = _moves(fresh)
    for a, b, c in zip(first, used, again, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)

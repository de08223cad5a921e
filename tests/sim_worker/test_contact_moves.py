"""The contact world's move planner: a target near the tool is reached through the tool, never by
a route that sweeps the arm through the table."""

from __future__ import annotations

import numpy as np
import pytest

from sim_worker.sim.scene import READY_Q, Scene

pytestmark = pytest.mark.sim


def test_a_target_every_route_to_which_touches_the_tool_is_still_reached() -> None:
    with Scene(world="contact") as scene:
        scene.reset()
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

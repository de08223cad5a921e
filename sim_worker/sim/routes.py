"""Routes for the contact world's moves: a planner of one or two waypoints that keeps the arm's
joint path out of the table and the tool (kinematic collision checks on a scratch state)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import mujoco
import numpy as np

from sim_worker.sim.ik import ArmIk
from sim_worker.sim.robot_body import RobotBody

PATH_CHECK_STEP_RAD = 0.05
# When the leg from the robot's lift pose down to a target collides, the planner tries a second
# waypoint with the hand this far above the target.
APPROACH_RISE_M = 0.05


class RoutePlanner:
    """Candidate routes to a joint target and their first contacts, checked against `data`'s
    current tool pose on a scratch MjData (the simulation is not touched)."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, body: RobotBody, ik: ArmIk
    ) -> None:
        self._model, self._data, self._body, self._ik = model, data, body, ik
        self._is_robot_geom = body.robot_geom_mask(model)
        self._check_data = mujoco.MjData(model)  # scratch state for path collision checks

    def choose(self, start: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
        """The legs (waypoints, then q) of the first collision-free route from start (n,) rad
        to q (n,) rad; when none is free (the target itself touches the object), the route
        that gets nearest the target before its first contact."""
        legs, least_left = [q], math.inf
        for route in self.routes(q):
            left = self.left_at_contact(start, route)
            if left < least_left:
                legs, least_left = route, left
            if left == 0.0:
                break
        return legs

    def above(self, q: np.ndarray) -> np.ndarray | None:
        """Joints (n,) with the hand APPROACH_RISE_M above where q puts it, at q's hand
        orientation (IK seeded at q), or None when no configuration reaches it."""
        hand_m, rotation = self._ik.forward(q)
        raised = self._ik.solve(hand_m + np.array([0.0, 0.0, APPROACH_RISE_M]), rotation, q)
        return self._body.clip(raised.q) if raised.converged else None

    def routes(self, q: np.ndarray) -> Iterator[list[np.ndarray]]:
        """The candidate routes to q, in order of preference (waypoints, then q): straight;
        through the lift pose; through the lift pose and the hand above the target."""
        lift_q = self._body.description.lift_q
        yield [q]
        yield [lift_q.copy(), q]
        # A low target (an object on the table) whose leg from the lift pose sweeps the hand
        # through the table: come down onto it from above.
        above = self.above(q)
        if above is not None:
            yield [lift_q.copy(), above, q]

    def left_at_contact(self, start: np.ndarray, route: Sequence[np.ndarray]) -> float:
        """How much of the joint route start -> route[0] -> ... is left (rad, the sum of each
        leg's largest joint change) at its first robot-world penetration; 0 when it is free."""
        ends = [start, *route]
        for k in range(len(route)):
            hit = self.first_contact(ends[k], ends[k + 1])
            if hit is not None:
                rest = sum(
                    float(np.max(np.abs(b - a)))
                    for a, b in zip(ends[k + 1 : -1], ends[k + 2 :], strict=True)
                )
                return (1.0 - hit) * float(np.max(np.abs(ends[k + 1] - ends[k]))) + rest
        return 0.0

    def first_contact(self, q0: np.ndarray, q1: np.ndarray) -> float | None:
        """The fraction (0..1) of the straight joint path q0 -> q1 at which a robot geom first
        penetrates a world geom, or None when none does (kinematic check at the current tool
        pose, every PATH_CHECK_STEP_RAD)."""
        m, d = self._model, self._check_data
        d.qpos[:] = self._data.qpos
        d.mocap_pos[:] = self._data.mocap_pos
        n = max(2, math.ceil(float(np.max(np.abs(q1 - q0))) / PATH_CHECK_STEP_RAD) + 1)
        for s in np.linspace(0.0, 1.0, n):
            d.qpos[self._body.qpos_index] = q0 + (q1 - q0) * s
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            geoms = d.contact.geom[: d.ncon]
            robot = self._is_robot_geom[geoms]
            if np.any((robot[:, 0] | robot[:, 1]) & (d.contact.dist[: d.ncon] < 0.0)):
                return float(s)
        return None

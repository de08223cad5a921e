"""Driving the arm: moves stepped by physics until settled, contact-world ramps and guarded
stops, teleports, and the check that the simulation is still a physical world."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from sim_worker.errors import PhysicsUnstable
from sim_worker.sim.free_tool import FreeTool
from sim_worker.sim.load_cell import LoadCell
from sim_worker.sim.robot_body import RobotBody
from sim_worker.sim.routes import RoutePlanner

# Settling of move_joints with physics: stop when every joint is this close to its target and
# this slow, or after the step cap.
SETTLE_TOL_RAD = 2e-5
SETTLE_VEL_RAD_S = 1e-3
SETTLE_MAX_STEPS = 4000

# Moves in the contact world: the command ramps to the target at a joint speed a real arm's
# trajectory generator would allow, then physics runs until every arm joint has been slower
# than SETTLE_VEL_RAD_S for SETTLE_STILL_STEPS steps (gravity and contacts leave a tracking
# error, so no position tolerance), or for at most CONTACT_SETTLE_MAX_S.
MAX_JOINT_SPEED_RAD_S = 1.0
# A guarded move ramps at this speed instead: a contact stops it before the hand's momentum has
# pushed what it touched (a real arm's guarded approach is slow for the same reason).
GUARDED_JOINT_SPEED_RAD_S = 0.2
SETTLE_STILL_STEPS = 10
CONTACT_SETTLE_MAX_S = 2.0
# The physics has gone wrong when the tool moves faster than this (a fall from the table ends
# at under 4 m/s; the arm's joints ramp at MAX_JOINT_SPEED_RAD_S) or is this far below the floor.
MAX_TOOL_SPEED_M_S = 10.0
BELOW_FLOOR_M = 0.05
# MuJoCo's warnings of a step it could not take faithfully (a non-finite qacc also resets mjData).
INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)
#: A guarded move's stop test: the wrist load cell's noise-free reading (3,) N -> stop now.
MoveGuard = Callable[[np.ndarray], bool]


class MoveReport(NamedTuple):
    """What one move (or the settling of a reset) did.

    q: reached arm joints (n,) rad. max_contact_force_n: the largest normal force of any contact
    between the robot and the tool, stand, table or floor during the move (0 in the ideal world,
    where nothing collides; ground truth, evaluation only). sim_time_s: simulated duration.
    settled: False when the step or time cap ended the move. stopped: a guard stopped it.
    """

    q: np.ndarray
    max_contact_force_n: float
    sim_time_s: float
    settled: bool
    stopped: bool = False


@dataclass(frozen=True, slots=True)
class ContactParts:
    """What only the contact world has: the free tool and the route planner."""

    tool: FreeTool
    routes: RoutePlanner


class ArmDriver:
    """Moves the arm of `data` (stateful: `last_move` is what the last move or reset did).

    physics: False -> moves set the joints directly (kinematic). contact: the contact world's
    parts (None in the ideal world).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: RobotBody,
        physics: bool,
        load_cell: LoadCell,
        contact: ContactParts | None,
    ) -> None:
        self.model, self.data, self.body = model, data, body
        self.physics = physics
        self.load_cell = load_cell
        self.contact = contact
        self.last_move = MoveReport(body.description.park_q.copy(), 0.0, 0.0, True)

    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (n,) rad."""
        return self.body.joint_positions(self.data)

    def move_joints(
        self, q_target: np.ndarray, guard: MoveGuard | None = None, detours: bool = True
    ) -> np.ndarray:
        """Move the arm to q_target (n,) rad, clipped to the limits; returns the reached q (n,)
        (see Scene.move_joints)."""
        q = self.body.clip(self.body.check_q("q_target", q_target))
        m, d, b = self.model, self.data, self.body
        if self.contact is not None:
            self.last_move = self._contact_move(self.contact, q, guard, detours)
            return self.last_move.q
        t0 = d.time
        d.ctrl[b.actuator_index] = q
        if not self.physics:
            d.qpos[b.qpos_index] = q
            d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
            self.last_move = MoveReport(self.joint_positions(), 0.0, 0.0, True)
            return self.joint_positions()
        settled = False
        for _ in range(SETTLE_MAX_STEPS):
            mujoco.mj_step(m, d)
            if (
                np.max(np.abs(d.qpos[b.qpos_index] - q)) < SETTLE_TOL_RAD
                and np.max(np.abs(d.qvel[b.dof_index])) < SETTLE_VEL_RAD_S
            ):
                settled = True
                break
        mujoco.mj_forward(m, d)
        self.check_stable()
        self.last_move = MoveReport(self.joint_positions(), 0.0, float(d.time - t0), settled)
        return self.joint_positions()

    def _contact_move(
        self,
        contact: ContactParts,
        q: np.ndarray,
        guard: MoveGuard | None = None,
        detours: bool = True,
    ) -> MoveReport:
        """Contact world: ramp the command to q along the route the planner chooses (the
        straight joint path only with detours False), leg by leg, until a guard stops it."""
        b = self.body
        start = self.data.ctrl[b.actuator_index].copy()
        legs = contact.routes.choose(start, q) if detours else [q]
        t0, max_force, settled, stopped = self.data.time, 0.0, True, False
        # The servos' tracking error at rest (gravity), which a stop keeps in its command.
        lag = self.data.ctrl[b.actuator_index] - self.data.qpos[b.qpos_index]
        for leg_end in legs:
            leg_start = self.data.ctrl[b.actuator_index].copy()
            speed = MAX_JOINT_SPEED_RAD_S if guard is None else GUARDED_JOINT_SPEED_RAD_S
            ramp_steps = math.ceil(
                float(np.max(np.abs(leg_end - leg_start))) / (speed * self.model.opt.timestep)
            )
            report = self.settle(leg_end, ramp_steps, leg_start, guard, lag)
            self.check_stable()
            max_force = max(max_force, report.max_contact_force_n)
            settled, stopped = report.settled, report.stopped
            if stopped:
                break
        return MoveReport(
            self.joint_positions(), max_force, float(self.data.time - t0), settled, stopped
        )

    def settle(
        self,
        q: np.ndarray,
        ramp_steps: int,
        start: np.ndarray | None = None,
        guard: MoveGuard | None = None,
        lag: np.ndarray | None = None,
    ) -> MoveReport:
        """Contact world: ramp the command from start to q over ramp_steps steps, then hold q
        until the arm is still or CONTACT_SETTLE_MAX_S has passed. When guard (see
        Scene.move_joints) trips, hold the joints where they are plus `lag` (default none)."""
        m, d, b = self.model, self.data, self.body
        t0 = d.time
        max_force = self.load_cell.robot_contact_force_n()
        stopped = False

        def tripped() -> bool:
            nonlocal stopped
            if guard is None or stopped or not guard(self.load_cell.wrist_force_n()):
                return False
            stopped = True
            hold = d.qpos[b.qpos_index] + (0.0 if lag is None else lag)
            d.ctrl[b.actuator_index] = b.clip(hold)
            return True

        if start is not None:
            for k in range(1, ramp_steps + 1):
                d.ctrl[b.actuator_index] = start + (q - start) * (k / ramp_steps)
                mujoco.mj_step(m, d)
                max_force = max(max_force, self.load_cell.robot_contact_force_n())
                if tripped():
                    break
        if not stopped:
            d.ctrl[b.actuator_index] = q
        still, settled = 0, False
        for _ in range(round(CONTACT_SETTLE_MAX_S / m.opt.timestep)):
            mujoco.mj_step(m, d)
            max_force = max(max_force, self.load_cell.robot_contact_force_n())
            tripped()
            still = still + 1 if np.max(np.abs(d.qvel[b.dof_index])) < SETTLE_VEL_RAD_S else 0
            if still >= SETTLE_STILL_STEPS:
                settled = True
                break
        mujoco.mj_forward(m, d)
        return MoveReport(self.joint_positions(), max_force, float(d.time - t0), settled, stopped)

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Teleport the arm to q (n,) rad at rest (no physics)."""
        q = self.body.clip(self.body.check_q("q", q))
        self.data.qpos[self.body.qpos_index] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[self.body.actuator_index] = q
        mujoco.mj_forward(self.model, self.data)

    def rest_at(self, q: np.ndarray) -> None:
        """Put the arm at q (n,) rad (clipped), its servos commanded to hold it there."""
        b, d = self.body, self.data
        d.qpos[b.qpos_index] = b.clip(q)
        d.ctrl[b.actuator_index] = d.qpos[b.qpos_index]

    def settle_reset(self) -> None:
        """After a reset's placement: in the contact world the arm sinks under gravity until
        held (a start that throws the tool is the trial's to report, so its speed is not
        judged); in the ideal world the arm is at rest already."""
        if self.contact is None:
            self.last_move = MoveReport(self.joint_positions(), 0.0, 0.0, True)
            return
        self.last_move = self.settle(self.data.ctrl[self.body.actuator_index].copy(), 0)
        self.check_stable(tool_speed=False)

    def check_stable(self, tool_speed: bool = True) -> None:
        """Raise PhysicsUnstable when the simulation has left what a physical world can do (the
        tool's speed is judged unless tool_speed is False)."""
        m, d = self.model, self.data
        warned = [
            f"{w.name} x{d.warning[int(w)].number}"
            for w in INSTABILITY_WARNINGS
            if d.warning[int(w)].number > 0
        ]
        problems = [f"MuJoCo warned {', '.join(warned)}"] if warned else []
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            problems.append("the state is not finite")
        if self.contact is not None:
            tool = self.contact.tool
            speed_m_s = float(np.linalg.norm(d.qvel[tool.dof_index[:3]]))
            z_m = float(d.qpos[tool.qpos_index[2]])
            if tool_speed and not speed_m_s <= MAX_TOOL_SPEED_M_S:
                problems.append(
                    f"the tool moves at {speed_m_s:.1f} m/s (at most {MAX_TOOL_SPEED_M_S} m/s)"
                )
            if not z_m >= tool.floor_z_m - BELOW_FLOOR_M:
                problems.append(f"the tool is {tool.floor_z_m - z_m:.2f} m below the floor")
        if problems:
            raise PhysicsUnstable(
                f"physics instability at t={d.time:.3f} s (timestep {m.opt.timestep} s): "
                + "; ".join(problems)
            )

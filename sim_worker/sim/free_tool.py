"""The contact world's free tool: where its state lives, its tip, and its rest pose in the stand.

In the contact world the tool is a free body resting in a socket of the stand (or on the table);
the ideal world fixes it to the stand's carrier and has none of this.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim_worker.sim.assembly import yaw_quat
from sim_worker.sim.contact_world import FLOOR_PLANE_GEOM
from sim_worker.sim.lookup import object_id
from sim_worker.sim.object_mjcf import TOOL_JOINT, TOOL_TIP_SITE
from sim_worker.sim.robot_body import RobotBody

# Time the tool is left to settle in its socket once, when a contact scene is built; every
# reset then puts it back at that rest pose.
TOOL_REST_SETTLE_S = 1.0


@dataclass(frozen=True, slots=True, eq=False)
class FreeTool:
    """qpos_index (7,) and dof_index (6,): the tool's free joint in qpos and qvel. tip_site_id:
    its peg's tip. floor_z_m: the collision floor's height. rest_qpos (7,): the tool at rest in
    its stand, position relative to the stand's carrier (m) and quaternion."""

    qpos_index: np.ndarray
    dof_index: np.ndarray
    tip_site_id: int
    floor_z_m: float
    rest_qpos: np.ndarray

    @classmethod
    def settled(
        cls, model: mujoco.MjModel, data: mujoco.MjData, body: RobotBody, tool_mocap_id: int
    ) -> FreeTool:
        """The model's free tool, its rest pose found by letting it settle into its contacts
        for TOOL_REST_SETTLE_S with the arm parked (this resets and steps data)."""
        m = model
        tool_joint = object_id(m, mujoco.mjtObj.mjOBJ_JOINT, TOOL_JOINT)
        adr, dof = int(m.jnt_qposadr[tool_joint]), int(m.jnt_dofadr[tool_joint])
        qpos_index = np.arange(adr, adr + 7)
        tip_site_id = object_id(m, mujoco.mjtObj.mjOBJ_SITE, TOOL_TIP_SITE)
        floor_z_m = float(m.geom_pos[object_id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_PLANE_GEOM)][2])
        park_q = body.description.park_q
        mujoco.mj_resetData(m, data)
        data.qpos[body.qpos_index] = park_q
        data.ctrl[body.actuator_index] = park_q
        for _ in range(round(TOOL_REST_SETTLE_S / m.opt.timestep)):
            mujoco.mj_step(m, data)
        rest = data.qpos[qpos_index].copy()
        rest[:3] -= data.mocap_pos[tool_mocap_id]
        return cls(qpos_index, np.arange(dof, dof + 6), tip_site_id, floor_z_m, rest)

    def placed_qpos(self, carrier_pos_m: np.ndarray, yaw_rad: float) -> np.ndarray:
        """The tool's qpos (7,) at rest in the stand whose carrier is at carrier_pos_m (3,) m,
        turned with it by yaw_rad (the turn only when non-zero)."""
        tool = self.rest_qpos.copy()
        if yaw_rad != 0.0:
            turn = yaw_quat(yaw_rad)
            rotated = np.empty(3)
            mujoco.mju_rotVecQuat(rotated, tool[:3], turn)
            tool[:3] = rotated
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, turn, tool[3:7])
            tool[3:7] = quat
        tool[:3] += carrier_pos_m
        return tool

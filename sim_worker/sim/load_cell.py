"""The forearm load cell and the robot's contact forces (contact world; the ideal world has no
load cell and nothing there touches anything)."""

from __future__ import annotations

import mujoco
import numpy as np

from sim_worker.sim.contact_world import WRIST_FORCE_SENSOR
from sim_worker.sim.ik import ArmIk
from sim_worker.sim.lookup import object_id
from sim_worker.sim.robot_body import RobotBody


class LoadCell:
    """The wrist force sensor of `data` (when `contact`), the robot's contact forces, and the
    load cell's reading by the arm's nominal model (on the IK's scratch state)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: RobotBody,
        ik: ArmIk,
        contact: bool,
    ) -> None:
        self._model, self._data, self._body, self._ik = model, data, body, ik
        self._force6 = np.zeros(6)
        self._is_robot_geom: np.ndarray | None = None
        self._wrist_force_adr: int | None = None
        if contact:
            self._is_robot_geom = body.robot_geom_mask(model)
            sensor = object_id(model, mujoco.mjtObj.mjOBJ_SENSOR, WRIST_FORCE_SENSOR)
            self._wrist_force_adr = int(model.sensor_adr[sensor])

    @property
    def present(self) -> bool:
        """Whether the world has the load cell (the contact world)."""
        return self._wrist_force_adr is not None

    def wrist_force_n(self) -> np.ndarray:
        """The load cell's noise-free reading (3,) N in the wrist's frame; zeros without one."""
        if self._wrist_force_adr is None:
            return np.zeros(3)
        adr = self._wrist_force_adr
        return self._data.sensordata[adr : adr + 3].copy()

    def weight_n(self, q: np.ndarray) -> np.ndarray:
        """The reading (3,) N at rest at joints q (n,) rad by the arm's nominal model: the
        weight of the wrist and hand in the wrist's frame."""
        m, d = self._ik.model, self._ik.data
        d.qpos[self._ik.qpos_index] = self._body.check_q("q", q)
        mujoco.mj_kinematics(m, d)
        rotation = d.xmat[self._body.wrist_body_id].reshape(3, 3)
        return rotation.T @ np.array(
            [0.0, 0.0, -float(m.opt.gravity[2]) * self._body.wrist_mass_kg]
        )

    def robot_contact_force_n(self) -> float:
        """The largest normal force (N) of the current contacts between a robot geom and
        anything; 0 when none (always, without the contact world)."""
        d = self._data
        if self._is_robot_geom is None or d.ncon == 0:
            return 0.0
        geoms = d.contact.geom[: d.ncon]
        robot = self._is_robot_geom[geoms]
        largest = 0.0
        for i in np.flatnonzero(robot[:, 0] | robot[:, 1]):
            mujoco.mj_contactForce(self._model, d, int(i), self._force6)
            largest = max(largest, float(self._force6[0]))
        return largest

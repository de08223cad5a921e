"""The robot's self-filter: which points of its point cloud are its own arm.

The robot knows its body: the arm's geoms in its nominal kinematic model, placed by forward
kinematics of its encoder readings. A point within `margin_m` of one of them is taken for the
arm and dropped, so a cloud-centre slide segments the object only, wherever the hand is. This is
what the robot believes, not ground truth: encoder offsets and the believed camera pose move the
points and the geoms apart by a few millimetres, which the margin covers.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim_worker.errors import InvalidArgument, UnknownChoice

#: The first body of the arm (shoulder, arm, wrist, hand and fingers below it).
ARM_ROOT_BODY = "shoulder"
#: 1.5 cm: three standard deviations of where the robot's cloud and its believed arm disagree
#: in the realistic profile (encoder offsets 2 mrad per joint over a 0.6 m arm, ~3 mm at the
#: hand; the believed camera pose 2 mm and 0.2 degrees at ~1 m, ~4 mm; depth noise ~2 mm;
#: together ~5 mm), so the arm's surface points are dropped and the object is kept (the handle
#: is farther from the hand than this in every aspect but the grasp itself).
SELF_FILTER_MARGIN_M = 0.015


class SelfFilter:
    """The arm's geoms of a MuJoCo model (below `root_body`), posed at given joint positions.

    qpos_index: the arm's joints' qpos addresses, in the order the joint vectors are given.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        qpos_index: np.ndarray,
        root_body: str = ARM_ROOT_BODY,
        margin_m: float = SELF_FILTER_MARGIN_M,
    ) -> None:
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root_body)
        if root < 0:
            known = [model.body(i).name for i in range(model.nbody)]
            raise UnknownChoice("root_body", root_body, known)
        if not margin_m >= 0.0:
            raise InvalidArgument("margin_m", margin_m, "a distance >= 0 (metres)")
        self.model = model
        self.data = mujoco.MjData(model)
        self.qpos_index = np.asarray(qpos_index, np.intp)
        self.margin_m = float(margin_m)
        arm_bodies = {root}
        for b in range(model.nbody):  # parents come before children in MuJoCo's body order
            if int(model.body_parentid[b]) in arm_bodies and b != 0:
                arm_bodies.add(b)
        self.geoms = np.array(
            [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in arm_bodies], np.intp
        )

    def distance_m(self, points_m: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) distance of each world point (N, 3) to the nearest arm geom's surface (negative
        inside) at joint positions q (one per arm joint)."""
        pts = np.asarray(points_m, np.float64).reshape(-1, 3)
        q = np.asarray(q, np.float64).reshape(-1)
        if q.shape != self.qpos_index.shape or not np.all(np.isfinite(q)):
            raise InvalidArgument("q", q.tolist(), f"{self.qpos_index.size} joint positions (rad)")
        self.data.qpos[self.qpos_index] = q
        mujoco.mj_kinematics(self.model, self.data)
        best = np.full(len(pts), np.inf)
        for g in self.geoms:
            best = np.minimum(best, self._geom_distance(int(g), pts))
        return best

    def keep(self, points_m: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) bool: the points farther than the margin from the arm at q."""
        return self.distance_m(points_m, q) > self.margin_m

    def _geom_distance(self, g: int, pts: np.ndarray) -> np.ndarray:
        m, d = self.model, self.data
        local = (pts - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)  # into the geom's frame
        size = m.geom_size[g]
        kind = int(m.geom_type[g])
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            return np.linalg.norm(local, axis=1) - size[0]
        if kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            # A cylinder is bounded by its capsule (a little generous at its rims).
            z = np.clip(local[:, 2], -size[1], size[1])
            return np.linalg.norm(local - np.c_[np.zeros((len(z), 2)), z], axis=1) - size[0]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            outside = np.abs(local) - size
            return np.linalg.norm(np.maximum(outside, 0.0), axis=1) + np.minimum(
                outside.max(axis=1), 0.0
            )
        # Any other shape: its bounding sphere.
        return np.linalg.norm(local, axis=1) - float(m.geom_rbound[g])

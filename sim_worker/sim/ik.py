"""Damped least-squares inverse kinematics of the arm for a site's position and orientation.

dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e with e = [position error (3,) m; w · rotation error (3,) rad], then
q ← clip(q + dq) to the joint limits. Runs on its own MjData, so solving never disturbs the
scene's simulation state. All joints of the chain are hinges (qpos index == dof index).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from sim_worker.errors import InvalidArgument, UnknownChoice


class IkResult(NamedTuple):
    """q: (n,) joint positions, rad. Errors are what remains at q."""

    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    converged: bool


def rotation_error_rad(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad, world frame, that turns `current` (3, 3) into `target` (3, 3)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).reshape(9))
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class ArmIk:
    """IK for one site over a chain of hinge joints (stateful: owns a scratch MjData).

    rotation_weight_m: metres of position error one radian of orientation error counts as.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site_name: str,
        joint_names: Sequence[str],
        damping: float = 0.02,
        rotation_weight_m: float = 0.1,
        max_step_rad: float = 0.25,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        if site_id < 0:
            known = [model.site(i).name for i in range(model.nsite)]
            raise UnknownChoice("site_name", site_name, known)
        self.site_id = site_id
        joint_ids = []
        for name in joint_names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                known = [model.joint(i).name for i in range(model.njnt)]
                raise UnknownChoice("joint_names", name, known)
            if model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                raise InvalidArgument("joint_names", name, "hinge joints only")
            joint_ids.append(jid)
        self.qpos_index = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.dof_index = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self.lower = model.jnt_range[joint_ids, 0].copy()
        self.upper = model.jnt_range[joint_ids, 1].copy()
        self.damping = damping
        self.rotation_weight_m = rotation_weight_m
        self.max_step_rad = max_step_rad
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position (3,) m and rotation (3, 3) at joint positions q (n,)."""
        self.data.qpos[self.qpos_index] = q
        mujoco.mj_kinematics(self.model, self.data)
        return (
            self.data.site_xpos[self.site_id].copy(),
            self.data.site_xmat[self.site_id].reshape(3, 3).copy(),
        )

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The site's Jacobian (6, n) at joint positions q (n,): rows m/rad of position, then
        rad/rad of angular velocity (world axes), by mj_jacSite (analytic)."""
        self.data.qpos[self.qpos_index] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dof_index], self._jacr[:, self.dof_index]])

    def solve(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None,
        q_init: np.ndarray,
        tol_m: float = 5e-5,
        tol_rad: float = 5e-4,
        max_iterations: int = 200,
    ) -> IkResult:
        """Joint positions that put the site at target_pos_m (3,) [and target_rot (3, 3)].

        Starts from q_init (n,); keeps every iterate inside the joint limits.
        """
        target = np.asarray(target_pos_m, float).reshape(3)
        q = np.clip(np.asarray(q_init, float).copy(), self.lower, self.upper)
        m, d = self.model, self.data
        n_rows = 3 if target_rot is None else 6
        eye = np.eye(n_rows) * self.damping**2
        pos_err = rot_err = np.inf
        for iteration in range(max_iterations + 1):
            d.qpos[self.qpos_index] = q
            mujoco.mj_kinematics(m, d)
            e_pos = target - d.site_xpos[self.site_id]
            pos_err = float(np.linalg.norm(e_pos))
            if target_rot is None:
                rot_err = 0.0
                error = e_pos
            else:
                e_rot = rotation_error_rad(d.site_xmat[self.site_id].reshape(3, 3), target_rot)
                rot_err = float(np.linalg.norm(e_rot))
                error = np.concatenate([e_pos, self.rotation_weight_m * e_rot])
            if pos_err < tol_m and rot_err < tol_rad:
                return IkResult(q, pos_err, rot_err, iteration, True)
            if iteration == max_iterations:
                break
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site_id)
            jac = self._jacp[:, self.dof_index]
            if target_rot is not None:
                jac = np.vstack([jac, self.rotation_weight_m * self._jacr[:, self.dof_index]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + eye, error)
            norm = float(np.max(np.abs(dq)))
            if norm > self.max_step_rad:
                dq *= self.max_step_rad / norm
            q = np.clip(q + dq, self.lower, self.upper)
        return IkResult(q, pos_err, rot_err, max_iterations, False)

    def solve_or_retry(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None,
        q_init: np.ndarray,
        retry_q: np.ndarray,
    ) -> IkResult:
        """`solve` from q_init (n,); when that does not converge (far moves), again from
        retry_q (n,) (a seed near the work), keeping the better result."""
        best = self.solve(target_pos_m, target_rot, q_init)
        if not best.converged:
            retry = self.solve(target_pos_m, target_rot, retry_q)
            if (retry.converged, -retry.position_error_m) > (
                best.converged,
                -best.position_error_m,
            ):
                best = retry
        return best

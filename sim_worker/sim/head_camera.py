"""The head and its RGB-D camera in the simulation: pan, tilt and zoom placed on the model's
camera, and the frames it renders (stateful: owns the renderer).

The head's servos are stiff and it carries nothing, so it is placed kinematically in both
worlds (its maths is head.py). At head (0, 0) and zoom 1 the camera is exactly where the scene
file puts it, so the default view renders as it always has.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import (
    CameraPose,
    Intrinsics,
    intrinsics_from_fovy,
    plane_depth_m,
    pose_from_mujoco,
)
from sim_worker.sim.head import (
    camera_frame,
    check_head,
    check_zoom,
    zoomed_fovy_deg,
    zoomed_intrinsics,
)
from sim_worker.sim.rendering import make_renderer
from sim_worker.sim.robot_body import RobotBody


class HeadCamera:
    """The head camera of `body` in model/data, rendering width_px x height_px frames (which
    must fit the model's offwidth x offheight)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: RobotBody,
        width_px: int,
        height_px: int,
    ) -> None:
        max_w, max_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if not (0 < width_px <= max_w and 0 < height_px <= max_h):
            raise InvalidArgument(
                "width_px x height_px", (width_px, height_px), f"sizes up to {max_w}x{max_h}"
            )
        self.model, self.data, self.body = model, data, body
        self.width_px = int(width_px)
        self.height_px = int(height_px)
        self.camera_id = body.camera_id
        self._head_rad = (0.0, 0.0)
        self._zoom = 1.0
        self.intrinsics: Intrinsics = intrinsics_from_fovy(
            body.camera_rest_fovy_deg, self.width_px, self.height_px
        )
        self.renderer = make_renderer(model, self.width_px, self.height_px)
        self._table_depth: np.ndarray | None = None

    # -- the head ------------------------------------------------------------------------------

    def place(self, pan_rad: float, tilt_rad: float, zoom: float) -> None:
        """Put the model's camera at head (pan, tilt) with the lens at zoom (checked values)."""
        m, b = self.model, self.body
        if (pan_rad, tilt_rad) == (0.0, 0.0):
            # exactly the scene file's pose, so the default view renders as it always has
            m.cam_pos[self.camera_id] = b.camera_rest_pos_m
            m.cam_quat[self.camera_id] = b.camera_rest_quat
        else:
            rest_rot = np.empty(9)
            mujoco.mju_quat2Mat(rest_rot, b.camera_rest_quat)
            position, rotation = camera_frame(
                b.camera_rest_pos_m, rest_rot.reshape(3, 3), pan_rad, tilt_rad
            )
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
            m.cam_pos[self.camera_id] = position
            m.cam_quat[self.camera_id] = quat
        # zoom 1 gives the scene file's exact fovy back, so the default view renders as it did
        m.cam_fovy[self.camera_id] = zoomed_fovy_deg(b.camera_rest_fovy_deg, zoom)
        self.intrinsics = zoomed_intrinsics(
            b.camera_rest_fovy_deg, zoom, self.width_px, self.height_px
        )
        if (self._head_rad, self._zoom) != ((pan_rad, tilt_rad), zoom):
            self._table_depth = None
        self._head_rad = (pan_rad, tilt_rad)
        self._zoom = zoom

    def move(self, pan_rad: float, tilt_rad: float, zoom: float = 1.0) -> tuple[float, float]:
        """Turn the head to (pan, tilt) rad and set the lens to zoom (InvalidArgument outside
        their ranges); returns the head's joint angles. The arm and object are untouched."""
        pan, tilt = check_head(pan_rad, tilt_rad)
        self.place(pan, tilt, check_zoom(zoom))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self._head_rad

    def head_joint_positions(self) -> tuple[float, float]:
        """The head's (pan, tilt) rad."""
        return self._head_rad

    def zoom(self) -> float:
        """The lens's zoom (focal-length multiple of the scene file's camera)."""
        return self._zoom

    # -- frames --------------------------------------------------------------------------------

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and z-depth (H, W) float32 metres, from one render pass."""
        self.renderer.update_scene(self.data, camera=self.camera_id)
        return self.renderer.render_rgbd()

    def render_rgbd_two_pass(self) -> tuple[np.ndarray, np.ndarray]:
        """The same images through the stock renderer's RGB then depth modes (two passes)."""
        r = self.renderer
        r.update_scene(self.data, camera=self.camera_id)
        rgb = r.render()
        r.enable_depth_rendering()
        try:
            depth = r.render()
        finally:
            r.disable_depth_rendering()
        return rgb, depth.astype(np.float32, copy=False)

    def render_body_ids(self) -> np.ndarray:
        """Body id per pixel (H, W) int32, -1 for background (MuJoCo's segmentation mode)."""
        r = self.renderer
        r.update_scene(self.data, camera=self.camera_id)
        r.enable_segmentation_rendering()
        try:
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        geom = seg[..., 0]
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom >= 0)
        body = np.full(geom.shape, -1, np.int32)
        body[is_geom] = self.model.geom_bodyid[geom[is_geom]]
        return body

    def true_pose(self) -> CameraPose:
        """The camera's true pose (optical frame: x right, y down, z forward)."""
        return pose_from_mujoco(
            self.data.cam_xpos[self.camera_id], self.data.cam_xmat[self.camera_id]
        )

    def plane_depth_m(self, plane_z_m: float) -> np.ndarray:
        """Z-depth (H, W) float32 of the horizontal plane z = plane_z_m per pixel from the true
        pose, cached until the head moves (one plane: the table's)."""
        if self._table_depth is None:
            self._table_depth = plane_depth_m(self.intrinsics, self.true_pose(), plane_z_m)
        return self._table_depth

    def close(self) -> None:
        """Free the renderer's GL context."""
        self.renderer.close()

"""Ground truth behind the truth guard: what the simulation knows and the robot does not.

The true hand and tool poses, the stand's offset, the true camera pose and table depth, the
segmentation, contact forces and the last move, the tool's displacement and tilt are for
evaluation and tests only; the robot senses through `sim_worker.sim.robot.Robot`. With
`truth_guarded` set, every accessor called outside `with evaluation():` raises GroundTruthAccess
naming it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import mujoco
import numpy as np

from planner.objects import ObjectSpec
from sim_worker.errors import InvalidArgument, SceneError, SimError
from sim_worker.sim.assembly import Fixtures, socket_of
from sim_worker.sim.camera import CameraPose
from sim_worker.sim.contact_world import POST_TOP_Z_M
from sim_worker.sim.head_camera import HeadCamera
from sim_worker.sim.lookup import object_id
from sim_worker.sim.robot_body import RobotBody
from sim_worker.sim.segmentation import segment_cloud
from sim_worker.sim.stepping import ArmDriver, MoveReport

# The tool is out of its stand when its shaft tip has left the socket: above the post's top
# face, or beyond the socket's wall by more than this margin.
OUT_OF_STAND_MARGIN_M = 0.002
# An object resting on the table is out of place when it has tipped further than this.
TIPPED_OVER_RAD = 0.35


class GroundTruthAccess(SimError):
    """A ground-truth accessor of a guarded Scene was called outside `scene.evaluation()`."""

    def __init__(self, accessor: str) -> None:
        super().__init__(
            f"Scene.{accessor} is ground truth: read it only inside `with scene.evaluation():` "
            "(the robot senses through sim_worker.sim.robot.Robot)"
        )
        self.accessor = accessor


class GroundTruth:
    """The scene's ground truth, read from its parts, behind the guard (stateful: the guard,
    and the handle's place at the last reset)."""

    def __init__(
        self,
        data: mujoco.MjData,
        body: RobotBody,
        fixtures: Fixtures,
        head: HeadCamera,
        driver: ArmDriver,
        object_spec: ObjectSpec,
    ) -> None:
        self._data, self._body, self._fixtures = data, body, fixtures
        self._head, self._driver, self._object_spec = head, driver, object_spec
        self._object_body_id = object_id(head.model, mujoco.mjtObj.mjOBJ_BODY, object_spec.name)
        self.truth_guarded = False
        self._evaluating = 0
        self._handle_at_reset_m = np.zeros(3)

    # -- the guard -----------------------------------------------------------------------------

    @contextmanager
    def evaluation(self) -> Iterator[None]:
        """Within this block ground truth may be read even when `truth_guarded` is set."""
        self._evaluating += 1
        try:
            yield
        finally:
            self._evaluating -= 1

    @contextmanager
    def guarded(self) -> Iterator[None]:
        """Set `truth_guarded` for the block (restored after it)."""
        before = self.truth_guarded
        self.truth_guarded = True
        try:
            yield
        finally:
            self.truth_guarded = before

    def check(self, accessor: str) -> None:
        """GroundTruthAccess naming accessor when guarded outside an evaluation."""
        if self.truth_guarded and not self._evaluating:
            raise GroundTruthAccess(accessor)

    def mark_reset(self) -> None:
        """Remember where the handle is now (a reset's tool pose): tool_displacement_cm's zero."""
        self._handle_at_reset_m = self._handle_m()

    # -- the hand, the tool, the stand ---------------------------------------------------------

    def last_move(self) -> MoveReport:
        self.check("last_move")
        return self._driver.last_move

    def robot_contact_force_n(self) -> float:
        self.check("robot_contact_force_n")
        return self._driver.load_cell.robot_contact_force_n()

    def hand_position_m(self) -> np.ndarray:
        self.check("hand_position_m")
        return self._data.site_xpos[self._body.hand_site_id].copy()

    def hand_rotation(self) -> np.ndarray:
        self.check("hand_rotation")
        return self._data.site_xmat[self._body.hand_site_id].reshape(3, 3).copy()

    def _handle_m(self) -> np.ndarray:
        return self._data.site_xpos[self._fixtures.handle_site_id].copy()

    def tool_handle_position_m(self) -> np.ndarray:
        self.check("tool_handle_position_m")
        return self._handle_m()

    def hand_relative_to_tool_m(self) -> np.ndarray:
        self.check("hand_relative_to_tool_m")
        return self._data.site_xpos[self._body.hand_site_id] - self._handle_m()

    def tool_displacement_cm(self) -> float:
        self.check("tool_displacement_cm")
        return float(100.0 * np.linalg.norm(self._handle_m() - self._handle_at_reset_m))

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        self.check("tool_pose")
        body = self._object_body_id
        return self._data.xpos[body].copy(), self._data.xmat[body].reshape(3, 3).copy()

    def tool_tilt_rad(self) -> float:
        self.check("tool_tilt_rad")
        axis_z = float(self._data.xmat[self._object_body_id].reshape(3, 3)[2, 2])
        return float(np.arccos(np.clip(axis_z, -1.0, 1.0)))

    def tool_out_of_stand(self) -> bool:
        """On the stand: its peg's tip above the post's top face, or further than
        OUT_OF_STAND_MARGIN_M beyond the socket's wall; on the table: tipped over by more
        than TIPPED_OVER_RAD. Always False in the ideal world (the tool is fixed)."""
        self.check("tool_out_of_stand")
        contact = self._driver.contact
        if contact is None:
            return False
        socket = socket_of(self._object_spec)
        if socket is None:
            return self.tool_tilt_rad() > TIPPED_OVER_RAD
        tip = (
            self._data.site_xpos[contact.tool.tip_site_id]
            - self._data.mocap_pos[self._fixtures.tool_mocap_id]
        )
        wall_m = np.array(socket[:2]) + OUT_OF_STAND_MARGIN_M
        return bool(tip[2] > POST_TOP_Z_M or np.any(np.abs(tip[:2]) > wall_m))

    def object_offset_m(self) -> np.ndarray:
        self.check("object_offset_m")
        f = self._fixtures
        return (self._data.mocap_pos[f.tool_mocap_id] - f.tool_nominal_pos_m)[:2].copy()

    # -- the camera ----------------------------------------------------------------------------

    def render_segmentation(self) -> np.ndarray:
        self.check("render_segmentation")
        return self._head.render_body_ids()

    def camera_pose(self) -> CameraPose:
        self.check("camera_pose")
        return self._head.true_pose()

    def table_depth_m(self) -> np.ndarray:
        self.check("table_depth_m")
        return self._head.plane_depth_m(self._fixtures.table_top_z_m)

    def segment_cloud(self, depth: np.ndarray) -> np.ndarray:
        self.check("segment_cloud")
        h = self._head
        depth = np.asarray(depth, np.float32)
        if depth.shape != (h.height_px, h.width_px):
            raise InvalidArgument(
                "depth.shape", depth.shape, f"({h.height_px}, {h.width_px}) metres"
            )
        return segment_cloud(
            depth,
            h.intrinsics,
            h.true_pose(),
            self.table_depth_m(),
            self._fixtures.table_xy_bounds_m,
        )

    def tool_cloud_centre_m(self, depth: np.ndarray) -> np.ndarray:
        points = self.segment_cloud(depth)
        if len(points) == 0:
            raise SceneError("no pixel is above the table: the tool is not in the camera's view")
        return points.mean(axis=0)

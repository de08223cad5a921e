"""The Fetch's head view and the funnel's body over a FetchScene, from the robot's senses only.

`HeadView` is what `observe` reads (the head camera's noisy frames, the believed table plane,
the encoders): the Fetch's aspects are marked through it.

`sim_worker.servo.loop.run_funnel` drives any body that gives joints, moves, frames and the hand's
kinematics. Over a FetchScene each of those is what the Fetch senses or believes:
- joints: the encoders (the true angles plus the trial's offsets), in the encoder frame;
- a move: `move_arm` to the believed joints (its servos close their loop on the encoders), the
  ramp then the hold until the arm is still, so the next frame sees a settled arm; a joint the
  encoders say ended short under load is commanded on by what it lacks (as the place does);
- frames: the head camera's noisy RGB-D (`rgbd_frame`), and the table plane from the believed
  camera pose (the paper's depth filter);
- kinematics: the scene's `ik` (torso raised) on believed joints: forward kinematics, the hand's
  6-D Jacobian and IK, as the torso's Robot gives them.
Ground truth (`truth_*`, the true joints) never enters.
"""

from __future__ import annotations

import numpy as np

from sim_worker.sim.camera import Intrinsics, plane_depth_m
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.ik import IkResult

#: A servo step's joint speed, rad/s: the torso's free moves' speed (stepping), capped by
#: FetchScene per joint at what its torque-limited servos can follow.
SERVO_SPEED_RAD_S = 1.0
#: A joint whose encoder ends farther than this from its target is commanded on by what it
#: lacks, up to ARRIVE_TRIES times: a turned hand's forearm roll sags under its weight by more
#: than the funnel's command lead (FunnelConfig.max_command_lead_rad), so each step would
#: restart from the sagged joint; the tolerance sits above a level hand's ringing about its
#: command, so those moves stay plain `move_arm` (figures: decision 0047).
ARRIVE_TOLERANCE_RAD = 0.005
ARRIVE_TRIES = 3


class HeadView:
    """What `observe` reads of a FetchScene, as the robot senses it: the head camera's noisy
    RGB-D frames, the table plane from the believed camera pose, the encoders."""

    def __init__(self, scene: FetchScene) -> None:
        self.scene = scene

    @property
    def intrinsics(self) -> Intrinsics:
        """The head camera's pinhole model (the metric ε-test reads it)."""
        return self.scene.intrinsics

    def joint_positions(self) -> np.ndarray:
        """The arm's encoders (7,) rad."""
        return self.scene.encoders_rad()

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """One head-camera frame as the sensor reports it: rgb (H, W, 3) uint8, depth (H, W) m."""
        return self.scene.rgbd_frame()

    def table_depth_m(self) -> np.ndarray:
        """Z-depth (H, W) float32 m of the table plane, from the believed camera pose."""
        s = self.scene
        return plane_depth_m(s.intrinsics, s.believed_camera(), s.fixtures.table_top_z_m)


class FetchServoBody(HeadView):
    """What the funnel reads and commands of the Fetch in `scene` (satisfies SceneLike)."""

    def __init__(self, scene: FetchScene, speed_rad_s: float = SERVO_SPEED_RAD_S) -> None:
        super().__init__(scene)
        self.speed_rad_s = speed_rad_s
        # what the last move had to add to its target (7,) rad: a steady sag, carried forward
        # so the next small step arrives at once
        self._sag_rad = np.zeros(len(scene.qpos_index))

    def move_joints(self, q_target: np.ndarray) -> np.ndarray:
        """Move the arm until its encoders read q_target (7,) rad (within ARRIVE_TOLERANCE_RAD, or
        after ARRIVE_TRIES re-commands) and it is still; returns the encoders (7,) rad after."""
        target = np.asarray(q_target, np.float64)
        first = target + self._sag_rad
        command = self.scene.move_arriving(
            target, self.speed_rad_s, ARRIVE_TOLERANCE_RAD, ARRIVE_TRIES, first
        )
        if command is not first:  # re-commanded: the sag it took is the next move's
            self._sag_rad = command - target
        return self.scene.encoders_rad()

    def hand_pose_from_joints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The grasp site's position (3,) m and rotation (3, 3) at encoder joints q (7,) rad."""
        return self.scene.ik.forward(np.asarray(q, np.float64))

    def hand_position_from_joints_m(self, q: np.ndarray) -> np.ndarray:
        """The grasp site's position (3,) m at encoder joints q (7,) rad."""
        return self.hand_pose_from_joints(q)[0]

    def hand_jacobian_from_joints(self, q: np.ndarray) -> np.ndarray:
        """The grasp site's Jacobian (6, 7) at encoder joints q: m/rad, then rad/rad."""
        return self.scene.ik.jacobian(np.asarray(q, np.float64))

    def hand_position_m(self) -> np.ndarray:
        """The believed grasp site (3,) m (forward kinematics of the encoders)."""
        return self.scene.believed_hand()[0]

    def hand_rotation(self) -> np.ndarray:
        """The believed hand rotation (3, 3)."""
        return self.scene.believed_hand()[1]

    def solve_ik(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None,
        start: np.ndarray | None = None,
    ) -> IkResult:
        """Encoder joints (7,) rad that put the believed hand at target_pos_m (3,) m [and
        target_rot (3, 3)], from `start` (default: the encoders)."""
        q0 = self.joint_positions() if start is None else np.asarray(start, np.float64)
        return self.scene.ik.solve(np.asarray(target_pos_m, np.float64), target_rot, q0)

"""The robot as it knows itself: what it senses and what it commands, over a Scene (stateful).

A `Robot` is built per trial from the Scene, the trial's NoiseProfile and its TrialErrors
(`sim_worker.sim.sensor.draw_trial_errors`). Everything a controller reads goes through it:
- joints: encoder readings, the true joints plus the trial's encoder offsets; `move_joints`
  takes and returns encoder-frame joints;
- the hand: forward kinematics of the sensed joints (what the robot believes, not the site);
- the head camera: noisy frames (`noisy_frame` with the trial's frame stream) and the camera
  pose the robot believes (`believed_camera_pose`), from which its table plane, its table depth
  and its point cloud follow.
In the `ideal` profile every error is zero and the Robot reads exactly what the Scene does.
Ground truth stays on the Scene, read by the trial's evaluation only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from planner.enums import ProfileName
from planner.noise_profile import IDEAL, NoiseProfile
from sim_worker.errors import InvalidArgument, SceneError, UnknownChoice
from sim_worker.sim.camera import (
    CameraPose,
    Intrinsics,
    plane_depth_m,
    pose_from_mujoco,
)
from sim_worker.sim.head import camera_frame, zoomed_intrinsics
from sim_worker.sim.ik import IkResult
from sim_worker.sim.scene import GRASP_ROTATION, Scene
from sim_worker.sim.segmentation import segment_above_fitted_table
from sim_worker.sim.sensor import (
    TrialErrors,
    believed_camera_pose,
    draw_trial_errors,
    force_generator,
    frame_generator,
    noisy_force_n,
    noisy_frame,
)
from sim_worker.sim.worlds import World

#: A guarded move stops when the forearm load cell's reading, tared at the start of the move,
#: has changed by more than this (N): about five sigma of the load cell's noise (docs/noise.md)
#: above the arm's own peak load at the wrist in free motion at the guarded speed
#: (stepping.GUARDED_JOINT_SPEED_RAD_S; docs/decisions/0023-guarded-moves.md), so the arm alone
#: does not trip it.
GUARD_FORCE_THRESHOLD_N = 2.0
#: Readings averaged to tare the load cell before a guarded move (the arm at rest).
GUARD_TARE_SAMPLES = 20

#: The scene world each named profile runs in: `ideal` is today's world, every other profile
#: the world with contacts and an arm under gravity.
PROFILE_WORLDS: dict[ProfileName, World] = {
    ProfileName.IDEAL: World.IDEAL,
    ProfileName.REALISTIC: World.CONTACT,
}

MoveListener = Callable[[], None]


def world_for(profile: NoiseProfile) -> World:
    """The Scene world (`Scene(world=...)`) the profile's trials run in."""
    world = (
        PROFILE_WORLDS.get(ProfileName(profile.name)) if profile.name in PROFILE_WORLDS else None
    )
    if world is None:
        raise UnknownChoice("noise.profile", profile.name, PROFILE_WORLDS)
    return world


class Robot:
    """What the robot senses and commands in `scene` under `profile` with the trial's `errors`
    (default: the profile's draws for seed 0). Satisfies the servo's SceneLike.

    frames: the per-frame noise stream (default: `frame_generator(errors.seed)`).
    """

    def __init__(
        self,
        scene: Scene,
        profile: NoiseProfile = IDEAL,
        errors: TrialErrors | None = None,
        frames: np.random.Generator | None = None,
    ) -> None:
        self.scene = scene
        self.profile = profile
        self.errors = errors if errors is not None else draw_trial_errors(profile, 0)
        n = len(scene.arm_joint_names)
        offsets = np.asarray(self.errors.joint_encoder_offsets_rad, np.float64)
        if offsets.shape != (n,):
            raise InvalidArgument(
                "errors.joint_encoder_offsets_rad", offsets.shape, f"({n},) offsets, one per joint"
            )
        self._offsets = offsets
        self._frames = frames if frames is not None else frame_generator(self.errors.seed)
        self._forces = force_generator(self.errors.seed)
        self._frame_noise = not profile.is_ideal()
        self._intrinsics_at: float | None = None
        self._intrinsics = scene.intrinsics
        self.arm_joint_names = scene.arm_joint_names
        self.width_px, self.height_px = scene.width_px, scene.height_px
        self._camera_at: tuple[tuple[float, float], float] | None = None
        self._camera = self.camera_pose()
        self._table_depth: np.ndarray | None = None
        self._listeners: list[MoveListener] = []

    # -- joints --------------------------------------------------------------------------------

    def joint_positions(self) -> np.ndarray:
        """Encoder readings (7,) rad: the true joints plus the trial's offsets."""
        return self.scene.joint_positions() + self._offsets

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (7,), upper (7,)) rad, the arm's nominal limits."""
        return self.scene.joint_limits()

    def move_joints(self, q_target: np.ndarray) -> np.ndarray:
        """Command encoder-frame joints q_target (7,) rad; returns the encoder reading after the
        move. The servos track the encoders, so the true arm goes to q_target − offsets."""
        q = np.asarray(q_target, np.float64)
        reached = self.scene.move_joints(q - self._offsets)
        for listener in tuple(self._listeners):
            listener()
        return reached + self._offsets

    @property
    def has_load_cell(self) -> bool:
        """Whether the arm has the forearm load cell a guarded move reads."""
        return self.scene.has_load_cell

    def tare_load_cell(self) -> np.ndarray:
        """The forearm load cell's tare (3,) N: the mean of GUARD_TARE_SAMPLES noisy readings at
        rest, less the hand's weight at the encoders' joints by the arm's model."""
        at_rest = self.scene.wrist_force_n()
        return np.mean([self._compensated_n(at_rest) for _ in range(GUARD_TARE_SAMPLES)], axis=0)

    def _compensated_n(self, force_n: np.ndarray) -> np.ndarray:
        reading = noisy_force_n(force_n, self.profile.wrist_force_sigma_n, self._forces)
        return reading - self.scene.load_cell_weight_n(self.joint_positions())

    def move_joints_guarded(
        self,
        q_target: np.ndarray,
        detours: bool = False,
        threshold_n: float = GUARD_FORCE_THRESHOLD_N,
        tare_n: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool]:
        """A guarded move: `move_joints`, stopped where the arm is as soon as the forearm load
        cell's reading (with the profile's noise, less the hand's weight at the encoders' joints
        by the arm's model) differs by more than threshold_n from tare_n (default: a tare taken
        now, `tare_load_cell`). detours: the move may take the scene's detours (a straight joint
        path otherwise). Returns the encoder reading after the move and whether the guard
        stopped it."""
        if not (np.isfinite(threshold_n) and threshold_n > 0.0):
            raise InvalidArgument("threshold_n", threshold_n, "a finite force > 0 (N)")
        tare = self.tare_load_cell() if tare_n is None else np.asarray(tare_n, np.float64)
        tripped = False

        def guard(force_n: np.ndarray) -> bool:
            nonlocal tripped
            change_n = float(np.linalg.norm(self._compensated_n(force_n) - tare))
            tripped = tripped or change_n > threshold_n
            return tripped

        q = np.asarray(q_target, np.float64)
        reached = self.scene.move_joints(q - self._offsets, guard=guard, detours=detours)
        for listener in tuple(self._listeners):
            listener()
        return reached + self._offsets, tripped

    @contextmanager
    def watching(self, listener: MoveListener) -> Iterator[None]:
        """Call listener() after every move inside the block (the evaluation's per-move
        readings; the robot itself never learns what the listener reads)."""
        self._listeners.append(listener)
        try:
            yield
        finally:
            self._listeners.remove(listener)

    # -- kinematics ----------------------------------------------------------------------------

    def hand_pose_from_joints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand grasp site position (3,) m and rotation (3, 3) by forward kinematics at
        encoder-frame joints q (7,): the robot's nominal kinematic model."""
        return self.scene.ik.forward(self._encoder_q(q))

    def hand_jacobian_from_joints(self, q: np.ndarray) -> np.ndarray:
        """The hand grasp site's Jacobian (6, 7) at encoder-frame joints q (7,): position rows
        m/rad, then angular rad/rad (world axes), of the robot's nominal kinematic model."""
        return self.scene.ik.jacobian(self._encoder_q(q))

    def _encoder_q(self, q: np.ndarray) -> np.ndarray:
        """q as (7,) float64, or InvalidArgument naming `q`."""
        arr = np.asarray(q, np.float64).reshape(-1)
        if arr.shape != self._offsets.shape or not np.all(np.isfinite(arr)):
            raise InvalidArgument("q", q, f"{self._offsets.size} finite joint positions (rad)")
        return arr

    def hand_position_from_joints_m(self, q: np.ndarray) -> np.ndarray:
        """Hand position (3,) m by forward kinematics at encoder-frame joints q (7,)."""
        return self.hand_pose_from_joints(q)[0]

    def hand_position_m(self) -> np.ndarray:
        """Where the robot believes its hand is (3,) m: forward kinematics of its encoders."""
        return self.hand_pose_from_joints(self.joint_positions())[0]

    def hand_rotation(self) -> np.ndarray:
        """The hand's believed orientation (3, 3): forward kinematics of its encoders."""
        return self.hand_pose_from_joints(self.joint_positions())[1]

    def solve_ik(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None = GRASP_ROTATION,
        q_init: np.ndarray | None = None,
    ) -> IkResult:
        """Encoder-frame joints (7,) putting the hand at target_pos_m (3,) with target_rot
        (None: position only), from q_init (default: the encoder reading). Does not move."""
        start = self.joint_positions() if q_init is None else q_init
        return self.scene.solve_ik(target_pos_m, target_rot, start)

    # -- camera --------------------------------------------------------------------------------

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """The head camera's frame as the sensor reports it: rgb (H, W, 3) uint8, z-depth (H, W)
        float32 m with missing depth as 0 (noise-free in the ideal profile)."""
        rgb, depth = self.scene.render_rgbd()
        if not self._frame_noise:
            return rgb, depth
        return noisy_frame(rgb, depth, self.profile, self.errors, self._frames)

    def head_joint_positions(self) -> tuple[float, float]:
        """The head's encoders: (pan, tilt) rad."""
        return self.scene.head_joint_positions()

    def head_zoom(self) -> float:
        """The lens's zoom encoder: focal-length multiple of the camera at zoom 1."""
        return self.scene.head_zoom()

    def move_head(self, pan_rad: float, tilt_rad: float, zoom: float = 1.0) -> tuple[float, float]:
        """Turn the head to (pan, tilt) rad with the lens at `zoom`; returns the head's encoder
        reading (pan, tilt)."""
        reached = self.scene.move_head(pan_rad, tilt_rad, zoom)
        for listener in tuple(self._listeners):
            listener()
        return reached

    @property
    def intrinsics(self) -> Intrinsics:
        """The camera's intrinsics as the robot knows them: its lens model (the camera at zoom
        1) at the zoom encoder's reading."""
        zoom = self.head_zoom()
        if zoom != self._intrinsics_at:
            self._intrinsics = zoomed_intrinsics(
                self.scene.camera_rest_fovy_deg(), zoom, self.width_px, self.height_px
            )
            self._intrinsics_at = zoom
        return self._intrinsics

    def camera_pose(self) -> CameraPose:
        """The head camera pose the robot believes (optical frame): its head's kinematic model
        at the head encoders, with the trial's camera calibration error."""
        head = (self.head_joint_positions(), self.head_zoom())
        if head != self._camera_at:
            rest_m, rest_rot = self.scene.camera_rest_frame()
            nominal = pose_from_mujoco(*camera_frame(rest_m, rest_rot, *head[0]))
            self._camera = believed_camera_pose(nominal, self.errors)
            self._camera_at = head
            self._table_depth = None
        return self._camera

    def table_depth_m(self) -> np.ndarray:
        """Z-depth (H, W) float32 of the table plane through every pixel, seen from the believed
        camera pose (cached until the head moves)."""
        self.camera_pose()
        if self._table_depth is None:
            self._table_depth = plane_depth_m(
                self.intrinsics, self._camera, self.scene.table_top_z_m
            )
        return self._table_depth

    def segment_cloud(self, depth: np.ndarray) -> np.ndarray:
        """World points (N, 3), placed by the believed camera pose, of the depth pixels above
        the table plane fitted to this depth (pixels with missing depth excluded). The plane is
        fitted, not placed from the believed pose: a small tilt of that pose would put part of
        its plane under the real table."""
        depth = np.asarray(depth, np.float32)
        if depth.shape != (self.height_px, self.width_px):
            raise InvalidArgument(
                "depth.shape", depth.shape, f"({self.height_px}, {self.width_px}) metres"
            )
        return segment_above_fitted_table(
            depth,
            self.intrinsics,
            self.camera_pose(),
            self.scene.table_top_z_m,
            self.scene.table_xy_bounds_m,
        )

    def tool_cloud_centre_m(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Centre (3,) world m of the robot's segmented point cloud (rgb unused)."""
        del rgb
        points = self.segment_cloud(depth)
        if len(points) == 0:
            raise SceneError("no pixel is above the table: the tool is not in the camera's view")
        return np.asarray(points.mean(axis=0))

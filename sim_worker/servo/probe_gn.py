"""probe-gn: beyond the paper, measured against it.

J_v (4 T, n) adds each keypoint's depth (pixel-equivalent units) against the line-of-sight
ambiguity. It is measured by n orthogonal probe moves from the start (one joint at a time,
Broyden with mu = 1) unless a memorised J_v is given, and the step is a Levenberg-Marquardt step
on the hand keypoints' residuals relative to the static (object) keypoints, with the hand's
orientation and the arm's self-motion held at the start's by proprioception
(`orientation.OrientationHold`, `self_motion.SelfMotionHold`). The ε-test is
the hand keypoints' median relative residual below `Epsilon.residual_px`, with enough of the hand
and of the object matched and the hand not turned from its start, on `epsilon_frames`
consecutive frames with the arm held still (`EpsilonStreak`): the potential is outlier-sensitive
and flat along the line of sight, and one noisy frame can dip below ε.
"""

from __future__ import annotations

import numpy as np

from planner import ServoMode
from planner.enums import FunnelStop
from sim_worker.errors import InvalidArgument
from sim_worker.servo import maths
from sim_worker.servo.broyden import broyden_between
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.controller import ControllerSetup, Opening, Proposal, hold
from sim_worker.servo.observer import Frame, SceneLike
from sim_worker.servo.orientation import OrientationHold, rotation_from_joints
from sim_worker.servo.probing import probe_jacobian, static_keypoints
from sim_worker.servo.self_motion import SelfMotionHold, jacobian_from_joints
from sim_worker.servo.stops import Stop
from sim_worker.servo.target_error import (
    hand_error,
    hand_keypoints,
    hand_shift_m,
    moved_target_v,
    reference_refusal,
    relative_residual,
)


def gauss_newton_proposal(
    frame: Frame,
    target_v: np.ndarray,
    jacobian: np.ndarray,
    static: np.ndarray | None,
    config: FunnelConfig,
    q: np.ndarray | None = None,
    hold: OrientationHold | None = None,
    camera_px: tuple[float, float, float, float] | None = None,
    self_motion: SelfMotionHold | None = None,
) -> Proposal:
    """The single-frame ε-test and, when it fails, the damped Gauss-Newton step (probe-gn's and
    oracle-gn's).

    The ε-test: the hand's median relative residual below `Epsilon.residual_px`, with enough of
    the target's hand and object matched (`HandError.seen_enough`) and, given `hold` and the
    sensed joints q, the hand turned by at most `epsilon_max_rotation_rad` from the start and, given
    the camera's pinhole model camera_px, the hand's 3-D displacement from the target relative to
    the object (`hand_shift_m`) below `epsilon_shift_m`. A frame that passes all that while the
    static keypoints do not move together (`reference_refusal`) is refused instead: its
    Proposal holds still and carries the reason. The
    step uses every controllable keypoint, trimmed: the forearm helps to steer, gross mismatches
    do not; with `hold` it also holds the start orientation (`gn_rotation_px_per_rad`), and with
    `self_motion` the arm's self-motion (`gn_self_motion_px_per_rad`)."""
    goal = moved_target_v(frame, target_v, static, camera_px, config.depth_ref_m)
    error = hand_error(frame, target_v, jacobian, config, static, goal)
    converged = error.median_px < config.epsilon.residual_px and error.seen_enough(config)
    if converged and camera_px is not None and static is not None:
        shift_m = hand_shift_m(
            frame,
            target_v,
            hand_keypoints(jacobian, config),
            np.asarray(static, bool),
            camera_px,
            config.depth_ref_m,
        )
        converged = shift_m < config.epsilon_shift_m
    deviation = jac_rot = None
    if hold is not None and q is not None:
        deviation, jac_rot = hold.linearised(q)
        converged = converged and float(np.linalg.norm(deviation)) <= (
            config.epsilon_max_rotation_rad
        )
    refusal = reference_refusal(frame, target_v, static, config, camera_px) if converged else None
    if refusal is not None:
        stop = Stop(FunnelStop.REFERENCE_INCONSISTENT, refusal)
        return Proposal(np.zeros(jacobian.shape[1]), False, error.median_px, error.median_px, stop)
    residual, rows, weights = relative_residual(frame, target_v, jacobian, config, static, goal)
    step = np.zeros(jacobian.shape[1])
    if not converged and residual.shape[0] > 0:
        orientation = None if deviation is None or jac_rot is None else (jac_rot, deviation)
        swivel = None
        if self_motion is not None and q is not None and config.gn_self_motion_px_per_rad > 0:
            swivel = self_motion.linearised(q)
        prior = gn_prior(residual.shape[0], config, orientation, swivel)
        step = maths.gn_step(
            residual,
            rows,
            np.asarray(config.gn_channel_weights),
            config.step_size,
            config.gn_damping,
            config.max_step_rad,
            keypoint_weights=weights,
            prior=prior,
        ).delta_tau_rad
    return Proposal(step, converged, error.median_px, error.median_px)


def gn_prior(
    n_keypoints: int,
    config: FunnelConfig,
    orientation: tuple[np.ndarray, np.ndarray] | None,
    self_motion: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The Gauss-Newton step's proprioceptive prior rows and residual, weighted: the orientation
    hold (J_omega (3, n), deviation (3,) rad) and the self-motion hold (N (n, n), N (q - q_start)
    (n,) rad), each as heavy as its px/rad weight at every one of the residual's n_keypoints."""
    scale = float(np.sqrt(n_keypoints))
    parts = []
    if orientation is not None and config.gn_rotation_px_per_rad > 0:
        parts.append((config.gn_rotation_px_per_rad * scale, orientation))
    if self_motion is not None and config.gn_self_motion_px_per_rad > 0:
        parts.append((config.gn_self_motion_px_per_rad * scale, self_motion))
    if not parts:
        return None
    rows = np.vstack([w * np.asarray(r, np.float64) for w, (r, _) in parts])
    return rows, np.concatenate([w * np.asarray(e, np.float64) for w, (_, e) in parts])


def self_motion_hold(scene: SceneLike, q: np.ndarray) -> SelfMotionHold | None:
    """The start self-motion to hold, when the scene has the hand's kinematics."""
    jacobian = jacobian_from_joints(scene)
    return None if jacobian is None else SelfMotionHold(jacobian, q)


def orientation_hold(scene: SceneLike, q: np.ndarray) -> OrientationHold | None:
    """The start orientation to hold, when the scene has forward kinematics of rotations."""
    rotation = rotation_from_joints(scene)
    if rotation is None:
        return None
    jacobian = jacobian_from_joints(scene)
    return OrientationHold(rotation, q, None if jacobian is None else jacobian(q)[3:])


class EpsilonStreak:
    """`epsilon_frames` consecutive frames passing the single-frame ε-test, the arm held still
    after each pass: a pass then means the hand stayed in the ε-region over fresh frames. A
    refusal (within ε, but the reference inconsistent) holds the arm still likewise and stands
    only after as many consecutive refusing frames: one frame's mismatches do not stop a funnel."""

    def __init__(self, frames: int) -> None:
        self._frames = max(1, int(frames))
        self._count = 0
        self._refused = 0

    def judge(self, proposal: Proposal, n_joints: int) -> Proposal:
        if proposal.refusal is not None:
            self._count = 0
            self._refused += 1
            if self._refused >= self._frames:
                return proposal
            return proposal._replace(step_rad=np.zeros(n_joints), refusal=None)
        self._refused = 0
        if not proposal.converged:
            self._count = 0
            return proposal
        self._count += 1
        if self._count >= self._frames:
            return proposal
        return proposal._replace(step_rad=np.zeros(n_joints), converged=False)


class ProbeGnController:
    """Probe-measured (or memorised) J_v with depth, Gauss-Newton steps on relative residuals."""

    mode = ServoMode.PROBE_GN
    error_name = "hand median residual px"

    def __init__(self, setup: ControllerSetup) -> None:
        if setup.jacobian is not None and setup.static is None:
            # without the aspect's static keypoints every keypoint the memorised J_v lacks a row
            # for is taken as the reference: the hand is compared with itself and "converges"
            raise InvalidArgument(
                "static",
                None,
                "the aspect's static keypoints (T,) bool with a memorised probe-gn jacobian "
                "(calibrate_epsilon measures both)",
            )
        self._setup = setup
        self._memorised = setup.jacobian is not None
        size = setup.observer.target.size
        self.jacobian = (
            np.array(setup.jacobian, np.float64, copy=True)
            if setup.jacobian is not None
            else np.zeros((maths.GN_ROWS_PER_KEYPOINT * size, setup.n_joints))
        )
        self.static = setup.static
        self._streak = EpsilonStreak(setup.config.epsilon_frames)
        self._hold: OrientationHold | None = None
        self._self_motion: SelfMotionHold | None = None

    def start(self, frame: Frame, q: np.ndarray, max_iterations: int) -> Opening:
        cfg = self._setup.config
        self._hold = orientation_hold(self._setup.scene, q)
        self._self_motion = self_motion_hold(self._setup.scene, q)
        if self._memorised and not cfg.probe_when_memorised:
            return Opening([])
        if q.shape[0] + 1 > max_iterations:
            return Opening(
                [], Stop(FunnelStop.START_REFUSED, "iteration cap too small for the probe moves")
            )
        # the servo starts from the last probe: n observations, not n + 1
        moves = probe_jacobian(
            self._setup.scene,
            self._setup.observer,
            q,
            cfg.probe_rad,
            frame,
            self.jacobian,
            return_to_start=False,
        )
        self.jacobian = moves.jacobian
        if self.static is None and not self._memorised:
            probes = [f for f, _ in moves.observations]
            self.static = static_keypoints(
                frame, probes, self.jacobian, cfg.controllable_px_per_rad
            )
        return Opening(moves.observations)

    def learn(self, before: Frame, after: Frame, delta_q_rad: np.ndarray) -> None:
        mu = self._setup.config.gn_online_mu
        if mu is not None:
            self.jacobian = broyden_between(
                self.jacobian, before, after, delta_q_rad, maths.GN_ROWS_PER_KEYPOINT, mu
            )

    def propose(self, frame: Frame, q: np.ndarray, potential: float) -> Proposal:
        cfg = self._setup.config
        if frame.matched < cfg.min_matched:
            return hold(self._setup.n_joints, float("nan"))
        target_v = self._setup.observer.target_v
        proposal = gauss_newton_proposal(
            frame,
            target_v,
            self.jacobian,
            self.static,
            cfg,
            q,
            self._hold,
            self._setup.observer.camera_px,
            self._self_motion,
        )
        return self._streak.judge(proposal, self._setup.n_joints)

"""A funnel into the Fetch's pregrasp aspect: the aspect built from what the robot senses, and
the funnel from a start beside it (decision 0047).

The aspect is marked as demo-build marks the Fetch's `pregrasp` (the open-loop `pregrasp`
action, then the head camera's frame through the keypoint pipeline, `HeadView`), and measured
for the funnel there, as the torso's `calibrate_in_place` does: J_v and the static keypoints by
probe moves, ε on a ring of `RING_RADIUS_M` (the hand moved by IK of its encoders). Two things
differ from the torso's, both for what the Fetch's camera sees (figures: decision 0047):
- **The frames are 640x480.** At 320x240 a pixel is millimetres at the pregrasp, and the hand
  covers the tool but for its top, leaving too few static keypoints for the ε-test.
- **Only keypoints the sensor sees again are kept.** The target's keypoints are those matched
  in at least `STABLE_FRACTION` of `STABLE_FRAMES` further frames at the aspect, under the
  trials' noise profile: the Fetch's flat-coloured hand gives keypoints on its outline, and an
  outline's corner in one noisy frame is often not one in the next, so a target of
  unrepeatable keypoints fails the ε-test's "enough of the hand matched" at the pose itself.
So the aspect is built in the world of the trials it serves (the profile's noise, the build's
own errors), as the torso's models built under a profile are. Ground truth never enters the
aspect's target or calibration; the observation carries the true hand relative to the true tool
beside them (`hand_pose_truth_m`, evaluation only), as the torso's observations do.
A model's funnel into the aspect (decision 0049) runs `funnel_into` with the target and
calibration the service stored.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planner import ServoMode
from planner.objects import ObjectSpec
from sim_worker.actions.grasp import pregrasp
from sim_worker.errors import DemonstrationError
from sim_worker.servo import Calibration, FunnelConfig, FunnelResult, calibrate_epsilon, run_funnel
from sim_worker.servo.observer import Observer
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_servo import FetchServoBody
from sim_worker.sim.sensor import TrialErrors
from sim_worker.trial.assets import RING_DIRECTIONS, RING_IK_TOLERANCE_M, TARGET_KEYPOINTS
from sim_worker.trial.fetch_demonstration import ASPECT_EPSILON_M
from sim_worker.vision.observation import Observation, observe
from sim_worker.vision.target import ServoTarget, as_target

#: The head camera's frames for the Fetch's funnel, px (see the module docstring).
FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX = 640, 480
#: Frames at the aspect that judge which target keypoints the sensor sees again.
STABLE_FRAMES = 10
#: A target keypoint is kept when matched in at least this fraction of STABLE_FRAMES.
STABLE_FRACTION = 0.5
#: The ε ring's radius, m: the 2 mm of the aspects where no slide ends (the pregrasp's 1 cm
#: ε-region is what the slide into it may miss by; the funnel is to do better).
RING_RADIUS_M = ASPECT_EPSILON_M
#: The keypoints of an aspect's observation, as demo-build's (`--max-features`).
MAX_FEATURES = 500


@dataclass(frozen=True, slots=True)
class FunnelAspect:
    """The pregrasp aspect as the funnel needs it: the target (its repeatable keypoints), the
    calibration measured at it, and the believed joints (7,) rad and hand (3,) m there; the
    observation (640x480, only the target's keypoints, so `as_target` of it is the target: what
    the model stores) with the true hand relative to the true tool (3,) m (evaluation only)."""

    target: ServoTarget
    calibration: Calibration
    joints_rad: np.ndarray
    hand_m: np.ndarray
    observation: Observation


def stable_mask(
    body: FetchServoBody,
    target: ServoTarget,
    frames: int = STABLE_FRAMES,
    fraction: float = STABLE_FRACTION,
) -> np.ndarray:
    """(T,) bool: the target's keypoints matched in at least `fraction` of `frames` fresh
    frames of the arm at rest where the target was seen."""
    observer = Observer(body, target, FunnelConfig(), {}, target.size)
    counts = np.zeros(target.size, np.int64)
    for _ in range(frames):
        counts[observer.observe().target_index] += 1
    return np.asarray(counts >= fraction * frames)


def stable_target(
    body: FetchServoBody,
    target: ServoTarget,
    frames: int = STABLE_FRAMES,
    fraction: float = STABLE_FRACTION,
) -> ServoTarget:
    """`target` less the keypoints matched in fewer than `fraction` of `frames` fresh frames
    of the arm at rest where the target was seen."""
    return _subset(target, stable_mask(body, target, frames, fraction))


def _subset(target: ServoTarget, keep: np.ndarray) -> ServoTarget:
    return ServoTarget(
        xy_px=target.xy_px[keep],
        angle_rad=target.angle_rad[keep],
        depth_m=target.depth_m[keep],
        descriptors=np.ascontiguousarray(target.descriptors[keep]),
        kind=target.kind,
        rgb=target.rgb,
    )


def ring_joints(body: FetchServoBody, radius_m: float) -> list[np.ndarray]:
    """The believed joints now, then those (7,) rad that put the believed hand radius_m away
    in the table plane in RING_DIRECTIONS directions, its rotation held (as calibrate_in_place)."""
    q_here = body.joint_positions()
    hand, rotation = body.hand_position_m(), body.hand_rotation()
    configs = [q_here]
    for k in range(RING_DIRECTIONS):
        angle = 2.0 * np.pi * k / RING_DIRECTIONS
        offset = radius_m * np.array([np.cos(angle), np.sin(angle), 0.0])
        ik = body.solve_ik(hand + offset, rotation, q_here)
        if ik.position_error_m <= RING_IK_TOLERANCE_M:
            configs.append(ik.q)
    return configs


def build_pregrasp_aspect(
    scene: FetchScene, obj: ObjectSpec, errors: TrialErrors, kind: str = "orb"
) -> FunnelAspect:
    """Mark the pregrasp aspect of `obj` in `scene` (reset with the build's `errors`): the
    open-loop pregrasp, the target from the head camera's frame there, kept to its repeatable
    keypoints, and the calibration measured there. The arm is left at the aspect.
    DemonstrationError when the pregrasp fails."""
    scene.reset(errors)
    outcome, _ = pregrasp(scene, obj)
    if not outcome.ok:
        raise DemonstrationError(f"the Fetch's pregrasp of {obj.name} failed: {outcome.reason}")
    body = FetchServoBody(scene)
    seen = observe(body, kind, MAX_FEATURES, with_truth=False)
    truth_m = scene.truth_hand_pos_m() - scene.truth_tool_pos_m()  # evaluation only
    whole = as_target(seen, MAX_FEATURES)
    keep = stable_mask(body, whole)
    target = _subset(whole, keep)
    # The stored observation holds exactly the target's keypoints (as_target keeps the strongest
    # in their order), so a worker's target of it is this one and the calibration fits it.
    strongest = np.sort(np.argsort(-seen.keypoints.response, kind="stable")[:MAX_FEATURES])
    observation = dataclasses.replace(
        seen, keypoints=seen.keypoints.subset(strongest[keep]), hand_pose_truth_m=truth_m
    )
    assert as_target(observation, TARGET_KEYPOINTS).size == target.size
    q_aspect = body.joint_positions()
    calibration = calibrate_epsilon(body, target, ring_joints(body, RING_RADIUS_M))
    body.move_joints(q_aspect)
    return FunnelAspect(target, calibration, q_aspect, body.hand_position_m(), observation)


def move_hand_by(body: FetchServoBody, offset_m: np.ndarray) -> np.ndarray:
    """Move the believed hand by offset_m (3,) m, its rotation held (IK of the encoders); the
    encoders (7,) rad after. The start of a funnel from beside its aspect."""
    hand, rotation = body.hand_position_m(), body.hand_rotation()
    solved = body.solve_ik(hand + np.asarray(offset_m, np.float64), rotation)
    return body.move_joints(solved.q)


def run_pregrasp_funnel(
    body: FetchServoBody, aspect: FunnelAspect, max_iterations: int = 1000
) -> FunnelResult:
    """The funnel into `aspect` from where the arm is (funnel_into its target and calibration)."""
    return funnel_into(body, aspect.target, aspect.calibration, max_iterations)


def funnel_into(
    body: FetchServoBody,
    target: ServoTarget,
    calibration: Calibration,
    max_iterations: int = 1000,
) -> FunnelResult:
    """The funnel into the aspect of `target` from where the arm is, in the torso trials'
    default mode: probe-gn with the J_v and static keypoints of `calibration` (measured at the
    aspect), and its ε."""
    return run_funnel(
        body,
        target,
        jacobian=calibration.jacobian,
        mode=ServoMode.PROBE_GN,
        max_iterations=max_iterations,
        config=dataclasses.replace(FunnelConfig(), epsilon=calibration.epsilon),
        static=calibration.static,
    )

"""A model's assets on this worker: its aspects' observations, servo targets, memorised J_v and
each funnel aspect's calibration (probe-gn J_v, static keypoints, ε thresholds).

A calibration is measured once, when the model is built (`calibrate_in_place` by the building
robot, at each aspect the demonstrator reached), and stored with the aspect in the service; a
worker loading the model fetches it (`fetch_calibrations`). Loading never moves the arm or resets
the scene: a real robot cannot put its world back into the demonstrated state.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner import Aspect, ObjectModel
from planner.contract import CalibrationOut
from sim_worker.errors import InvalidArgument, SimError
from sim_worker.servo import Calibration, Epsilon, calibrate_epsilon
from sim_worker.servo.maths import GN_ROWS_PER_KEYPOINT
from sim_worker.sim.robot import Robot
from sim_worker.trial.calibration_body import calibration_from_body
from sim_worker.vision.observation import Observation
from sim_worker.vision.target import ServoTarget, as_target

#: Keypoints kept per servo target (the strongest ones).
TARGET_KEYPOINTS = 500
#: Directions on the ε ring at which calibrate_in_place observes an aspect.
RING_DIRECTIONS = 8
#: How far the IK may miss a ring point for it to count, m.
RING_IK_TOLERANCE_M = 1e-4


class MissingCalibration(SimError):
    """A funnel into an aspect whose model was stored without its calibration."""

    def __init__(self, aspect: str) -> None:
        super().__init__(
            f"aspect {aspect} has no calibration: rebuild the model with atg-worker demo-build"
        )
        self.aspect = aspect


class CalibrationSource(Protocol):
    """What fetch_calibrations needs of the service client."""

    def get_calibration(self, model_id: int, aspect: str) -> CalibrationOut | None: ...


@dataclass
class ModelAssets:
    """A model and what the worker knows about its aspects. Mutable on purpose: it is this
    worker's cache, and each funnel's learned J_v replaces the memorised one for the next trial.

    jacobians: the memorised J_v per aspect (from the service, or learned in this process).
    epsilons, aspect_jacobians, static: each calibrated aspect's ε thresholds, probe-gn J_v
        (4 T, 7) and (T,) bool target keypoints that do not move with the arm, measured when
        the model was built (see `set_calibration`).
    """

    model: ObjectModel
    observations: dict[str, Observation]
    targets: dict[str, ServoTarget]
    jacobians: dict[str, np.ndarray]
    epsilons: dict[str, Epsilon] = field(default_factory=dict)
    aspect_jacobians: dict[str, np.ndarray] = field(default_factory=dict)
    static: dict[str, np.ndarray] = field(default_factory=dict)

    def truth_m(self, aspect: str) -> np.ndarray | None:
        """The demonstrated hand pose relative to the tool (3,) m: ground truth, for errors only."""
        obs = self.observations.get(aspect)
        return None if obs is None else obs.hand_pose_truth_m

    def set_calibration(self, aspect: str, calibration: Calibration) -> None:
        """Use `calibration` for funnels into `aspect`; its J_v must fit the aspect's target."""
        target = self.targets.get(aspect)
        if target is None:
            raise InvalidArgument("aspect", aspect, "an aspect with a stored observation")
        rows = int(np.asarray(calibration.jacobian).shape[0])
        if rows != GN_ROWS_PER_KEYPOINT * target.size:
            raise InvalidArgument(
                f"calibration of {aspect}: jacobian.rows",
                rows,
                f"{GN_ROWS_PER_KEYPOINT * target.size} (4 per keypoint of the aspect's "
                f"{target.size}-keypoint target; the observation changed since it was measured)",
            )
        self.epsilons[aspect] = calibration.epsilon
        self.aspect_jacobians[aspect] = np.asarray(calibration.jacobian, np.float64)
        self.static[aspect] = np.asarray(calibration.static, bool)

    def require_calibration(self, aspect: str) -> None:
        """Raise MissingCalibration unless a funnel into `aspect` has its calibration."""
        if aspect not in self.epsilons:
            raise MissingCalibration(aspect)


def assets_from_observations(
    model: ObjectModel,
    observations: Mapping[str, Observation],
    jacobians: Mapping[str, np.ndarray] | None = None,
    calibrations: Mapping[str, Calibration] | None = None,
) -> ModelAssets:
    assets = ModelAssets(
        model=model,
        observations=dict(observations),
        targets={a: as_target(o, TARGET_KEYPOINTS) for a, o in observations.items()},
        jacobians=dict(jacobians or {}),
    )
    for aspect, calibration in (calibrations or {}).items():
        assets.set_calibration(aspect, calibration)
    return assets


def needs_calibration(aspect: Aspect) -> bool:
    """Whether funnels servo into `aspect` (it has a region of attraction)."""
    return aspect.roa_radius_m > 0.0


def fetch_calibrations(source: CalibrationSource, model_id: int, assets: ModelAssets) -> None:
    """Every stored calibration of the model's aspects that have a target, into `assets`. An
    aspect without one is left without: a funnel into it fails (ModelAssets.require_calibration)."""
    for aspect in assets.model.aspects:
        if aspect.name not in assets.targets:
            continue
        body = source.get_calibration(model_id, aspect.name)
        if body is not None:
            where = f"calibration of {aspect.name}"
            assets.set_calibration(aspect.name, calibration_from_body(body, where))


def calibrate_in_place(robot: Robot, aspect: Aspect, target: ServoTarget) -> Calibration:
    """The aspect's calibration from where the arm is (it must be at the aspect), measured by
    `robot`'s own sensors: J_v and the static keypoints by probe moves here, ε from its frames
    here and on a ring of the aspect's ε radius (the hand moved there by IK of its encoders:
    proprioception, no ground truth). The ε-region is task dependent (the paper), so it is
    measured per aspect rather than assumed; measured with noisy frames, ε includes their noise."""
    q_here = robot.joint_positions()
    hand, rotation = robot.hand_position_m(), robot.hand_rotation()
    configs = [q_here]
    for k in range(RING_DIRECTIONS):
        angle = 2.0 * np.pi * k / RING_DIRECTIONS
        offset = aspect.epsilon_radius_m * np.array([np.cos(angle), np.sin(angle), 0.0])
        ik = robot.solve_ik(hand + offset, rotation)
        if ik.position_error_m <= RING_IK_TOLERANCE_M:
            configs.append(ik.q)
    return calibrate_epsilon(robot, target, configs)

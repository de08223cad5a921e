"""How well the first observation tells two library objects apart: the likelihood ratio.

Each object's model is built by its demonstration (build seed 0, uncalibrated: only the
observations matter) under a noise profile; then, for each trial seed, the robot of that trial
takes its first observation (arm parked, the object alone in view) of the true object, and
sim_worker.vision.likelihood scores it against the first aspect of both models. The ratio is
the true model's likelihood over the other's: near 1 the view cannot tell them apart; the issue
asks for < 3 for a look-alike pair.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.noise_profile import PROFILES
from planner.objects import load_pair
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import TARGET_KEYPOINTS
from sim_worker.trial.demonstration import build_demonstration
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import observe
from sim_worker.vision.target import ServoTarget, as_target

#: The library's look-alike pairs (same handle, another tip; the same tin, another back label).
LOOKALIKE_PAIRS: tuple[tuple[str, str], ...] = (
    ("screwdriver", "awl"),
    ("screwdriver", "chisel"),
    ("tin-red", "tin-blue"),
)
#: Pairs that do look different (a red hexagonal handle), compared the same way for contrast.
CONTROL_PAIRS: tuple[tuple[str, str], ...] = (("screwdriver", "hex-driver"),)
#: The issue's bound: a pair the default head view cannot tell apart.
LOOKALIKE_RATIO_MAX = 3.0


@dataclass(frozen=True, slots=True)
class PairRatios:
    """Likelihood ratios true/other at the first observation, per trial seed, each way."""

    first: str
    second: str
    profile: str
    ratios_first_true: tuple[float, ...]
    ratios_second_true: tuple[float, ...]

    @property
    def worst(self) -> float:
        """The largest ratio either way: how well the better-placed model wins at best."""
        return max(*self.ratios_first_true, *self.ratios_second_true)


def _first_target(name: str, profile_name: str, width_px: int, height_px: int) -> ServoTarget:
    obj, demo_spec = load_pair(name)
    profile = PROFILES[profile_name]
    with Scene(width_px, height_px, world=world_for(profile), object_spec=obj) as scene:
        demo = build_demonstration(scene, profile=profile, spec=demo_spec, calibrate=False)
    return as_target(demo.aspects[0].observation, TARGET_KEYPOINTS)


def _first_observations(
    name: str, profile_name: str, seeds: range, width_px: int, height_px: int
) -> list[ServoTarget]:
    obj = load_pair(name)[0]
    profile = PROFILES[profile_name]
    out = []
    with Scene(width_px, height_px, world=world_for(profile), object_spec=obj) as scene:
        for seed in seeds:
            errors = draw_trial_errors(profile, seed, len(scene.arm_joint_names))
            scene.reset(
                q_arm=PARK_Q,
                stand_jitter_m=errors.tool_xy_jitter_m,
                stand_yaw_rad=errors.tool_yaw_jitter_rad,
            )
            robot = Robot(scene, profile, errors)
            with scene.guarded():
                out.append(as_target(observe(robot, with_truth=False), TARGET_KEYPOINTS))
    return out


def pair_ratios(
    first: str,
    second: str,
    profile_name: str = "realistic",
    seeds: range = range(5),
    width_px: int = 320,
    height_px: int = 240,
) -> PairRatios:
    """The likelihood ratios of the pair at the first observation of each trial seed."""
    targets = {n: _first_target(n, profile_name, width_px, height_px) for n in (first, second)}
    ratios: dict[str, tuple[float, ...]] = {}
    for true, other in ((first, second), (second, first)):
        values = []
        for current in _first_observations(true, profile_name, seeds, width_px, height_px):
            likelihood = observation_likelihoods(current, targets)
            values.append(likelihood[true] / likelihood[other])
        ratios[true] = tuple(values)
    return PairRatios(first, second, profile_name, ratios[first], ratios[second])

"""How well each head view tells two library objects apart: the likelihood ratio.

Each object's model is built by its demonstration (build seed 0, uncalibrated: only the
observations matter) under a noise profile; then, for each trial seed, the robot of that trial
looks at the true object from each head view both demonstrations define (arm parked: the first
aspect, then every `views:` entry), and sim_worker.vision.likelihood scores the frame against
both models' aspects of that view. The ratio is the true model's likelihood over the other's:
near 1 the view cannot tell them apart; the object-library issue asks for < 3 at the first
observation of a look-alike pair, the active-belief issue for a view that does tell them apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.noise_profile import PROFILES, TOOLS_PROFILE
from planner.objects import DemonstrationSpec, load_pair
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import TARGET_KEYPOINTS
from sim_worker.trial.demonstration import build_demonstration
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import observe
from sim_worker.vision.target import ServoTarget, as_target

#: The library's look-alike pairs (same handle, another tip; the same tin, another side label).
LOOKALIKE_PAIRS: tuple[tuple[str, str], ...] = (
    ("screwdriver", "awl"),
    ("screwdriver", "chisel"),
    ("awl", "chisel"),
    ("tin-red", "tin-blue"),
)
#: Pairs that do look different (a red hexagonal handle), compared the same way for contrast.
CONTROL_PAIRS: tuple[tuple[str, str], ...] = (("screwdriver", "hex-driver"),)
#: The issue's bound: a pair the default head view cannot tell apart.
LOOKALIKE_RATIO_MAX = 3.0

#: A head pose: (pan_rad, tilt_rad, zoom).
Head = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class PairRatios:
    """Likelihood ratios true/other at one head view, per trial seed, each way."""

    first: str
    second: str
    profile: str
    ratios_first_true: tuple[float, ...]
    ratios_second_true: tuple[float, ...]
    #: The view's aspect name (the first aspect: the default view, the first observation).
    view: str = ""

    @property
    def worst(self) -> float:
        """The largest ratio either way: how well the better-placed model wins at best."""
        return max(*self.ratios_first_true, *self.ratios_second_true)

    @property
    def least(self) -> float:
        """The smallest ratio either way: how surely the view tells the pair apart."""
        return min(*self.ratios_first_true, *self.ratios_second_true)


def view_heads(demo: DemonstrationSpec) -> dict[str, Head]:
    """{aspect name: head pose} of the demonstration's head views, the default view first."""
    out: dict[str, Head] = {demo.aspects[0].name: (0.0, 0.0, 1.0)}
    for v in demo.views:
        out[v.name] = (float(v.head.pan_rad), float(v.head.tilt_rad), float(v.head.zoom))
    return out


def _view_targets(
    name: str, profile_name: str, width_px: int, height_px: int
) -> dict[str, ServoTarget]:
    obj, demo_spec = load_pair(name)
    profile = PROFILES[profile_name]
    with Scene(width_px, height_px, world=world_for(profile), object_spec=obj) as scene:
        demo = build_demonstration(scene, profile=profile, spec=demo_spec, calibrate=False)
    views = view_heads(demo_spec)
    return {
        a.name: as_target(a.observation, TARGET_KEYPOINTS) for a in demo.aspects if a.name in views
    }


def _view_observations(
    name: str,
    heads: dict[str, Head],
    profile_name: str,
    seeds: range,
    width_px: int,
    height_px: int,
) -> dict[str, list[ServoTarget]]:
    """{view: [the robot's keypoints at that view, per trial seed]} of the object `name`."""
    obj = load_pair(name)[0]
    profile = PROFILES[profile_name]
    out: dict[str, list[ServoTarget]] = {view: [] for view in heads}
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
                for view, head in heads.items():
                    robot.move_head(*head)
                    out[view].append(as_target(observe(robot, with_truth=False), TARGET_KEYPOINTS))
    return out


def view_ratios(
    first: str,
    second: str,
    profile_name: str = TOOLS_PROFILE,
    seeds: range = range(5),
    width_px: int = 320,
    height_px: int = 240,
) -> list[PairRatios]:
    """The pair's likelihood ratios at every head view both demonstrations define at the same
    head pose, the default view (the first observation) first."""
    heads = view_heads(load_pair(first)[1])
    other_heads = view_heads(load_pair(second)[1])
    shared = {v: h for v, h in heads.items() if other_heads.get(v) == h}
    targets = {n: _view_targets(n, profile_name, width_px, height_px) for n in (first, second)}
    ratios: dict[tuple[str, str], tuple[float, ...]] = {}
    for true, other in ((first, second), (second, first)):
        seen = _view_observations(true, shared, profile_name, seeds, width_px, height_px)
        for view, observations in seen.items():
            values = []
            for current in observations:
                likelihood = observation_likelihoods(
                    current, {"true": targets[true][view], "other": targets[other][view]}
                )
                values.append(likelihood["true"] / likelihood["other"])
            ratios[(true, view)] = tuple(values)
    return [
        PairRatios(first, second, profile_name, ratios[(first, v)], ratios[(second, v)], view=v)
        for v in shared
    ]


def pair_ratios(
    first: str,
    second: str,
    profile_name: str = TOOLS_PROFILE,
    seeds: range = range(5),
    width_px: int = 320,
    height_px: int = 240,
) -> PairRatios:
    """The likelihood ratios of the pair at the first observation of each trial seed."""
    return view_ratios(first, second, profile_name, seeds, width_px, height_px)[0]


def ratio_table(rows: Sequence[PairRatios]) -> list[str]:
    """Markdown rows: one per pair, the smallest-largest ratio at each view (the views of the
    first row's pair, in its order)."""
    views: list[str] = []
    for r in rows:
        if r.view not in views:
            views.append(r.view)
    lines = [
        "| pair | " + " | ".join(views) + " |",
        "|---|" + "---|" * len(views),
    ]
    pairs: dict[tuple[str, str], dict[str, PairRatios]] = {}
    for r in rows:
        pairs.setdefault((r.first, r.second), {})[r.view] = r
    for (a, b), by_view in pairs.items():
        cells = [
            f"{by_view[v].least:.2f}-{by_view[v].worst:.2f}" if v in by_view else "" for v in views
        ]
        lines.append(f"| {a} / {b} | " + " | ".join(cells) + " |")
    return lines

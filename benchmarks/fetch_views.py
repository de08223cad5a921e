"""How well each of the Fetch's head views tells two library objects apart (decision 0051).

As sim_worker.objects.lookalike does for the torso (decision 0031): each object's view is marked
once in the ideal world on the build's draw (the arm parked, the head at the view's pose), as
build_fetch_demonstration marks it; then for each trial seed the robot of a `realistic` trial
looks at the true object from the same pose, and sim_worker.vision.likelihood scores its frame
against both objects' marked views. The ratio is the true object's likelihood over the other's,
every seed, both ways: the smallest below 1 means the view can rank the wrong object first.
Also printed: in how many seeds the robot still finds the object's cloud at the view
(object_centre_m), so a view that loses the object shows.

    python -m benchmarks.fetch_views [--seeds 5] [--views default:0,0.7 left:0.3,0.7 ...]

The default views are the default head pose and FETCH_VIEWS. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

OBJECTS = ("screwdriver", "awl", "chisel", "hex-driver", "tin-blue", "tin-red")
#: {view: (pan_rad, tilt_rad)}
Heads = dict[str, tuple[float, float]]


def observe_views(
    name: str, heads: Heads, profile_name: str, seeds: Sequence[int]
) -> tuple[dict[str, list[Any]], dict[str, int]]:
    """{view: [the robot's keypoint target per seed]} of object `name` under the profile, and
    {view: seeds in which the object's cloud was found}."""
    from planner.noise_profile import PROFILES
    from planner.objects import load_object
    from sim_worker.actions.fetch_motion import object_centre_m
    from sim_worker.robots import load_robot
    from sim_worker.sim.fetch_scene import FetchScene
    from sim_worker.sim.fetch_servo import HeadView
    from sim_worker.sim.fetch_world import fetch_description
    from sim_worker.sim.sensor import draw_trial_errors
    from sim_worker.trial.assets import TARGET_KEYPOINTS
    from sim_worker.vision.observation import observe
    from sim_worker.vision.target import as_target

    obj = load_object(name)
    profile = PROFILES[profile_name]
    scene = FetchScene(obj, fetch_description(load_robot("fetch")), profile)
    targets: dict[str, list[Any]] = {v: [] for v in heads}
    found = dict.fromkeys(heads, 0)
    try:
        for seed in seeds:
            scene.reset(draw_trial_errors(profile, seed, len(scene.qpos_index)))
            for view, (pan, tilt) in heads.items():
                scene.look(pan, tilt)
                observation = observe(HeadView(scene), with_truth=False)
                targets[view].append(as_target(observation, TARGET_KEYPOINTS))
                found[view] += object_centre_m(scene, obj) is not None
    finally:
        scene.close()
    return targets, found


def pair_ratios(
    marked: dict[str, dict[str, list[Any]]],
    seen: dict[str, dict[str, list[Any]]],
    view: str,
    pair: tuple[str, str],
) -> list[float]:
    """The true object's likelihood over the other's at `view`, each seed, both ways."""
    from sim_worker.vision.likelihood import observation_likelihoods

    ratios = []
    for true, other in (pair, pair[::-1]):
        for current in seen[true][view]:
            p = observation_likelihoods(
                current, {"true": marked[true][view][0], "other": marked[other][view][0]}
            )
            ratios.append(p["true"] / p["other"])
    return ratios


def default_heads() -> Heads:
    from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD
    from sim_worker.trial.fetch_demonstration import FETCH_VIEWS, TOOL_IN_VIEW

    heads = {TOOL_IN_VIEW: (0.0, HEAD_LOOK_TILT_RAD)}
    heads.update({v.name: (v.pan_rad, v.tilt_rad) for v in FETCH_VIEWS})
    return heads


def main(argv: list[str] | None = None) -> int:
    from sim_worker.trial.demonstration import BUILD_SEED_BASE

    parser = argparse.ArgumentParser(prog="python -m benchmarks.fetch_views", description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    parser.add_argument("--views", nargs="+", help="name:pan_rad,tilt_rad (default FETCH_VIEWS)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds: must be >= 1")
    heads = default_heads()
    if args.views:
        try:
            heads = {
                n: (float(pt.split(",")[0]), float(pt.split(",")[1]))
                for n, pt in (v.split(":") for v in args.views)
            }
        except (ValueError, IndexError):
            parser.error("--views: each is name:pan_rad,tilt_rad, e.g. left:0.3,0.7")
    marked = {o: observe_views(o, heads, "ideal", [BUILD_SEED_BASE])[0] for o in args.objects}
    seen: dict[str, dict[str, list[Any]]] = {}
    found: dict[str, dict[str, int]] = {}
    for o in args.objects:
        seen[o], found[o] = observe_views(o, heads, "realistic", range(args.seeds))
    table: dict[str, dict[str, list[float]]] = {}
    print("| pair | " + " | ".join(heads) + " |")
    print("|---|" + "---|" * len(heads))
    for pair in itertools.combinations(args.objects, 2):
        cells = []
        for view in heads:
            r = pair_ratios(marked, seen, view, pair)
            table.setdefault(view, {})[f"{pair[0]}/{pair[1]}"] = [min(r), max(r)]
            cells.append(f"{min(r):.2f}-{max(r):.2f}")
        print(f"| {pair[0]} / {pair[1]} | " + " | ".join(cells) + " |")
    out = {"heads": heads, "seeds": args.seeds, "object_found": found, "ratios": table}
    print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

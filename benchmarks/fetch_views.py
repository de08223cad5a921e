"""How well each of the Fetch's head views tells two library objects apart (decision 0051).

As sim_worker.objects.lookalike does for the torso (decision 0031): each object's view is
marked once in the ideal world (the build's draw, arm parked, the head at the view's pose), then
for each trial seed the robot of a `realistic` trial looks at the true object from the same pose
and sim_worker.vision.likelihood scores its frame against both objects' marked views. The ratio
is the true object's likelihood over the other's, both ways: near 1 the view cannot tell the
pair apart. Also printed: how many of the object's points the view keeps (object_centre_m's
band), so a view that loses the object is seen.

    python -m benchmarks.fetch_views [--seeds 5] [--views default:0,0.7 left:0.15,0.7 ...]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

OBJECTS = ("screwdriver", "awl", "chisel", "hex-driver", "tin-blue", "tin-red")


def _observe_views(name: str, heads: dict[str, tuple[float, float]], profile_name: str, seeds, save_dir=None):
    """{view: [target per seed]} and {view: [object points per seed]} of object `name`."""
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
    targets: dict[str, list] = {v: [] for v in heads}
    visible: dict[str, list[float]] = {v: [] for v in heads}
    try:
        for seed in seeds:
            scene.reset(draw_trial_errors(profile, seed, len(scene.qpos_index)))
            for view, (pan, tilt) in heads.items():
                scene.look(pan, tilt)
                targets[view].append(as_target(observe(HeadView(scene), with_truth=False),
                                               TARGET_KEYPOINTS))
                centre = object_centre_m(scene, obj)
                visible[view].append(0.0 if centre is None else 1.0)
                if save_dir and seed == seeds[0]:
                    import cv2

                    cv2.imwrite(f"{save_dir}/{name}-{view}.png", scene.rgbd_frame()[0][:, :, ::-1])
    finally:
        scene.close()
    return targets, visible


def main(argv: list[str] | None = None) -> int:
    from sim_worker.trial.demonstration import BUILD_SEED_BASE
    from sim_worker.vision.likelihood import observation_likelihoods

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--objects", nargs="+", default=list(OBJECTS))
    p.add_argument("--views", nargs="+", default=["default:0,0.7"])
    p.add_argument("--save", default=None)
    args = p.parse_args(argv)
    heads = {}
    for v in args.views:
        n, pt = v.split(":")
        pan, tilt = (float(x) for x in pt.split(","))
        heads[n] = (pan, tilt)
    marked = {o: _observe_views(o, heads, "ideal", [BUILD_SEED_BASE], args.save)[0] for o in args.objects}
    seen, found = {}, {}
    for o in args.objects:
        seen[o], found[o] = _observe_views(o, heads, "realistic", range(args.seeds))
        print(o, {v: sum(f) for v, f in found[o].items()}, "object found, of", args.seeds)
    out = {}
    for view in heads:
        print(f"## {view} {heads[view]}")
        for a, b in itertools.combinations(args.objects, 2):
            ratios = []
            for true, other in ((a, b), (b, a)):
                for cur in seen[true][view]:
                    lk = observation_likelihoods(
                        cur, {"t": marked[true][view][0], "o": marked[other][view][0]}
                    )
                    ratios.append(lk["t"] / lk["o"])
            out[f"{view}|{a}/{b}"] = (min(ratios), max(ratios))
            print(f"  {a:11s}/{b:11s} {min(ratios):8.2f} - {max(ratios):8.2f}")
        sys.stdout.flush()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

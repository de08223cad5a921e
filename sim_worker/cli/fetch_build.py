"""`atg-worker demo-build --robot fetch`: an object's model for a robot with a gripper, built by
running its grasp sequence once (sim_worker.trial.fetch_demonstration; decision 0046), with its
funnel into pregrasp built under `--noise-profile` (decision 0049)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim_worker.errors import InvalidArgument
from sim_worker.robots import LoadedRobot


def builds_with_gripper(robot: LoadedRobot) -> bool:
    """Whether demo-build demonstrates `robot`'s model by its grasp sequence (a gripper) rather
    than by the torso's scripted demonstration."""
    return robot.spec.gripper is not None


def demo_build_gripper(args: argparse.Namespace, robot: LoadedRobot) -> int:
    """Build, save the aspect images of and post the model of args.object for `robot` (in the
    ideal world, errors from args.seed); print its id."""
    from planner.noise_profile import PROFILES
    from planner.objects import load_object
    from sim_worker.remote.client import ServiceClient
    from sim_worker.trial.demonstration import post_demonstration, save_aspect_images
    from sim_worker.trial.fetch_demonstration import build_fetch_demonstration

    if args.demo is not None:
        raise InvalidArgument(
            "--demo",
            args.demo,
            f"no demonstration file with --robot {robot.name} (its grasp "
            "sequence is the demonstration)",
        )
    from sim_worker.errors import SceneError
    from sim_worker.robots.errors import RobotUnsupported
    from sim_worker.sim.fetch_world import fetch_description

    try:  # checked before the service is asked: a robot the Fetch world cannot take costs nothing
        fetch_description(robot)
    except SceneError as exc:
        reason = str(exc).split(": ", 1)[-1]
        raise RobotUnsupported(robot.name, f"{reason} (its grasp sequence runs there)") from exc
    obj = load_object(args.object)
    with ServiceClient(args.service, token=args.token, retry_s=args.retry_s) as client:
        client.health()  # a wrong URL or token fails before the scene is built
        demo = build_fetch_demonstration(
            obj,
            robot,
            name=args.name,
            kind=args.descriptor,
            max_features=args.max_features,
            seed=args.seed,
            width_px=args.width,
            height_px=args.height,
            # the funnel's pregrasp is built in the world of the trials it serves (D0049)
            funnel_profile=PROFILES[args.noise_profile],
        )
        try:
            save_aspect_images(demo, Path(args.out))
        except OSError as exc:
            raise InvalidArgument("--out", args.out, f"a writable directory ({exc})") from exc
        model_id = post_demonstration(
            client, demo, description=f"built by atg-worker demo-build --robot {robot.name}"
        )
    print(model_id)
    return 0

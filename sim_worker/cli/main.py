"""`atg-worker`: the sim worker's command line. One subparser per command.

Every command's errors derive from SimError; `main` catches them once, prints one line on
stderr and exits 2 (no tracebacks for user mistakes or an unreachable service).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from planner.objects import SpecError
from sim_worker.cli.commands import add_noise_profile_flag, add_run, add_trial
from sim_worker.cli.demo import add_demo
from sim_worker.cli.experiment import add_experiment
from sim_worker.cli.fetch_build import builds_with_gripper, demo_build_gripper
from sim_worker.cli.objects import add_object_targets, add_objects
from sim_worker.cli.robots import add_robot_flag, add_robots, scene_robot
from sim_worker.errors import InvalidArgument, SimError
from sim_worker.robots import load_robot

Command = Callable[[argparse.Namespace], int]
EXIT_ERROR = 2


def _demo_build(args: argparse.Namespace) -> int:
    # Imported here so `atg-worker --help` does not load MuJoCo or create a GL context.
    from planner.noise_profile import PROFILES
    from planner.objects import load_pair
    from sim_worker.remote.client import ServiceClient
    from sim_worker.sim.robot import world_for
    from sim_worker.sim.scene import Scene
    from sim_worker.trial.demonstration import (
        build_demonstration,
        post_demonstration,
        save_aspect_images,
    )

    if args.seed < 0:
        raise InvalidArgument("--seed", args.seed, "a whole number >= 0")
    profile = PROFILES[args.noise_profile]
    # A bad spec fails here, naming its file and field, before anything is built or posted.
    loaded = load_robot(args.robot)
    if builds_with_gripper(loaded):
        return demo_build_gripper(args, loaded)
    robot = scene_robot(args.robot)
    obj, demo_spec = load_pair(args.object, args.demo)
    demo_source = args.demo or f"the demonstration of {args.object}"
    with ServiceClient(args.service, token=args.token, retry_s=args.retry_s) as client:
        # Fail fast on a wrong URL or token before the scene is built.
        client.health()
        world = world_for(profile)
        with Scene(
            width_px=args.width,
            height_px=args.height,
            physics=True,
            world=world,
            object_spec=obj,
            robot=robot,
        ) as scene:
            # The demonstration ends by calibrating its funnel aspects: build time.
            demo = build_demonstration(
                scene,
                kind=args.descriptor,
                max_features=args.max_features,
                name=args.name,
                profile=profile,
                seed=args.seed,
                spec=demo_spec,
                source=str(demo_source),
            )
        # Images first: a bad --out fails before anything is created on the service.
        try:
            save_aspect_images(demo, Path(args.out))
        except OSError as exc:
            raise InvalidArgument("--out", args.out, f"a writable directory ({exc})") from exc
        model_id = post_demonstration(client, demo, description="built by atg-worker demo-build")
    print(model_id)
    return 0


def _add_demo_build(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo-build",
        help="build an object's model by a scripted demonstration and post it",
        description="Run the object's demonstration (default: the screwdriver's: parked -> "
        "hand beside the tool -> pregrasp) in the noise profile's world, the robot observing "
        "through its own sensors (noisy frames, encoders, believed camera pose; errors drawn "
        "from --seed), calibrate each funnel aspect there by the same sensors (J_v, static "
        "keypoints, ε), save the aspect images, POST the model with its object spec and each "
        "aspect's observation and calibration (a failed post deletes the model again), print "
        "the model id. A bad spec (or a pose the arm cannot reach) is refused, naming its file "
        "and field, before anything is posted. With a robot that has a gripper (--robot fetch) "
        "the demonstration is its grasp sequence, run once in the ideal world: tool-in-view, "
        "pregrasp, grasped, lifted, placed, with pregrasp built again under --noise-profile for "
        "the funnel into it (decision 0049).",
    )
    p.add_argument("--service", required=True, help="service base URL, e.g. http://127.0.0.1:8000")
    p.add_argument(
        "--token",
        default=os.environ.get("ATG_API_TOKEN"),
        help="API token (default: $ATG_API_TOKEN; prefer the variable: argv shows in ps)",
    )
    p.add_argument(
        "--object",
        default="screwdriver",
        metavar="NAME_OR_FILE",
        help="a library object (atg-worker objects) or an object spec file (default: screwdriver)",
    )
    p.add_argument(
        "--demo",
        default=None,
        metavar="FILE",
        help="a demonstration spec file (default: the demo.yaml beside the object's spec)",
    )
    p.add_argument("--name", default=None, help="model name (default: the object's name)")
    p.add_argument(
        "--out",
        default="./atg-output/aspects/",
        help="directory for the aspect PNGs (default: ./atg-output/aspects/)",
    )
    p.add_argument("--descriptor", choices=("orb", "sift"), default="orb")
    p.add_argument("--max-features", type=int, default=500)
    p.add_argument("--width", type=int, default=320, help="image width, px")
    p.add_argument("--height", type=int, default=240, help="image height, px")
    add_noise_profile_flag(p, what="the model is built in")
    add_robot_flag(p, what="that demonstrates")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the build's sensor and robot errors (default: 0; drawn apart from every "
        "trial's)",
    )
    p.add_argument(
        "--retry-s",
        type=float,
        default=2.0,
        help="how long to retry an unreachable service, s (default: 2)",
    )
    p.set_defaults(command=_demo_build)


# One entry per command group; each adds its own subparser(s).
SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_demo_build,
    add_run,
    add_trial,
    add_demo,
    add_experiment,
    add_objects,
    add_object_targets,
    add_robots,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="atg-worker", description="atg MuJoCo sim worker")
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    command: Command = args.command
    try:
        return command(args)
    except (SimError, SpecError) as exc:
        print(f"atg-worker {args.subcommand}: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"atg-worker {args.subcommand}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

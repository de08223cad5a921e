"""The `run` and `trial` subcommands of `atg-worker` (the worker loop and a local trial)."""

from __future__ import annotations

import argparse
import base64
import os
from pathlib import Path

from planner import ServoMode, Structure
from planner.enums import Outcome
from planner.noise_profile import PROFILES, TOOLS_PROFILE
from sim_worker.cli.robots import add_robot_flag, scene_robot
from sim_worker.errors import InvalidArgument

#: The CLIs' noise profile when --noise-profile is not given (the API's default is "ideal").
CLI_NOISE_PROFILE = TOOLS_PROFILE


def parse_xy(text: str, flag: str) -> tuple[float, float]:
    """'0.01,-0.005' -> (0.01, -0.005) metres."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise InvalidArgument(flag, text, "DX,DY in metres, e.g. 0.01,0") from None
    if not all(abs(v) < 1.0 for v in (x, y)):
        raise InvalidArgument(flag, text, "offsets smaller than 1 m")
    return x, y


def parse_slide_noise(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """['slide-to-beside=0.01,0'] -> {'slide-to-beside': (0.01, 0.0)}."""
    out: dict[str, tuple[float, float]] = {}
    for item in items or []:
        name, sep, xy = item.partition("=")
        if not sep or not name:
            raise InvalidArgument(
                "--slide-noise", item, "ACTION=DX,DY, e.g. slide-to-beside=0.01,0"
            )
        out[name] = parse_xy(xy, "--slide-noise")
    return out


def add_servo_mode_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--servo-mode",
        choices=[m.value for m in ServoMode],
        default=ServoMode.PROBE_GN.value,
        help=f"the funnel's servo mode (default: {ServoMode.PROBE_GN.value})",
    )


def add_noise_profile_flag(p: argparse.ArgumentParser, what: str = "the trials run in") -> None:
    p.add_argument(
        "--noise-profile",
        choices=sorted(PROFILES),
        default=CLI_NOISE_PROFILE,
        help=f"the world {what}: its sensor and robot errors "
        f"(default: {CLI_NOISE_PROFILE}; ideal is the world without error)",
    )


def add_structure_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--structure",
        choices=[s.value for s in Structure],
        default=Structure.FUNNEL_SLIDE_FUNNEL.value,
    )


def _add_noise_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--slide-noise",
        action="append",
        metavar="ACTION=DX,DY",
        help="kinematic noise (m) added to a slide's target in X-Y; repeatable",
    )
    p.add_argument(
        "--object-offset",
        default="0,0",
        metavar="DX,DY",
        help="move the tool stand by DX,DY metres (the paper's second kind of noise)",
    )
    p.add_argument(
        "--start-offset",
        default="0,0",
        metavar="DX,DY",
        help="displace the hand by DX,DY metres from the start aspect's demonstrated pose",
    )


def _run(args: argparse.Namespace) -> int:
    from sim_worker.remote.worker import WorkerConfig, run_workers

    if args.workers < 1:
        raise InvalidArgument("--workers", args.workers, "a whole number >= 1")
    if args.lease_s <= 0:
        raise InvalidArgument("--lease-s", args.lease_s, "a number of seconds > 0")
    config = WorkerConfig(
        service_url=args.service,
        token=args.token,
        worker_id=args.worker_id or "",
        lease_s=args.lease_s,
        max_trials=args.max_trials,
        exit_when_idle=args.exit_when_idle,
        output_dir=args.out,
        connect_s=args.connect_s,
    )
    run_workers(config, args.workers)
    return 0


def add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="claim trials from the service and execute them in simulation",
        description="Claim queued trials, heartbeat their leases, execute the plan (slides, "
        "Bayesian filtering in the service, funnels) and post the results.",
    )
    p.add_argument("--service", required=True, help="service base URL, e.g. http://127.0.0.1:8000")
    p.add_argument(
        "--token",
        default=os.environ.get("ATG_API_TOKEN"),
        help="API token (default: $ATG_API_TOKEN; prefer the variable: argv shows in ps)",
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    p.add_argument("--worker-id", default=None, help="default: HOST-PID")
    p.add_argument("--lease-s", type=float, default=60.0, help="lease length asked for, s")
    p.add_argument("--max-trials", type=int, default=None, help="stop after this many trials")
    p.add_argument("--exit-when-idle", action="store_true", help="stop when no trial is queued")
    p.add_argument("--out", default="atg-output", help="output directory (default: atg-output)")
    p.add_argument(
        "--connect-s",
        type=float,
        default=30.0,
        help="how long to wait for the service at start, s (default: 30)",
    )
    p.set_defaults(command=_run)


def _trial(args: argparse.Namespace) -> int:
    import planner
    from sim_worker.sim.robot import world_for
    from sim_worker.sim.scene import Scene
    from sim_worker.trial.demonstration import build_demonstration
    from sim_worker.trial.execute import execute_plan
    from sim_worker.trial.filters import LocalFilter
    from sim_worker.trial.result import result_body
    from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan

    noise = parse_slide_noise(args.slide_noise)
    object_offset = parse_xy(args.object_offset, "--object-offset")
    start_offset = parse_xy(args.start_offset, "--start-offset")
    structure = Structure(args.structure)
    profile = PROFILES[args.noise_profile]
    world = world_for(profile)
    if args.build_seed < 0:
        raise InvalidArgument("--build-seed", args.build_seed, "a whole number >= 0")
    robot = scene_robot(args.robot)
    with Scene(world=world, robot=robot) as scene:
        # Build time: the model is demonstrated in the trial's world, sensed by the robot of
        # the build's errors; the trial then resets the scene and draws its own.
        demo = build_demonstration(scene, profile=profile, seed=args.build_seed)
        model = demo.model
        for name in noise:
            model.action(name)  # an unknown action names the known ones
        assets = demo.assets()  # calibrated right after its demonstration: build time

        def replan(start: str) -> tuple[PlannedStep, ...]:
            return steps_from_plan(planner.plan(model, args.goal, structure, start=start))

        the_plan = planner.plan(model, args.goal, structure, start=args.start)
        print(
            f"plan {structure} {args.start} -> {args.goal}: "
            f"p = {the_plan.success_probability:.3f}, guaranteed = {the_plan.guaranteed}"
        )
        print(f"noise profile: {profile.name} (the trial runs in the {world} world)")
        spec = TrialSpec(
            start=args.start,
            goal=args.goal,
            structure=structure,
            steps=steps_from_plan(the_plan),
            servo_mode=ServoMode(args.servo_mode),
            seed=args.seed,
            slide_offsets_m=noise,
            object_offset_m=object_offset,
            start_offset_m=start_offset,
            max_iterations=args.max_iterations,
            noise_profile=profile,
        )
        result = result_body(
            execute_plan(scene, assets, spec, LocalFilter(model), replan, log=print)
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, png in result.images.items():
        (out / f"{name}.png").write_bytes(base64.b64decode(png))
    final = result.final_error_xy_cm
    print(
        f"{result.outcome}: final X-Y error "
        + (f"{final:.2f} cm" if final is not None else "unknown")
        + (f" ({result.reason})" if result.reason else "")
        + f"; pictures in {out}/"
    )
    return 0 if result.outcome == Outcome.SUCCEEDED else 1


def add_trial(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "trial",
        help="run one trial locally, without a service (for debugging)",
        description="Build the screwdriver model by demonstration in this process (in the "
        "noise profile's world), plan with the planner library and execute the plan in "
        "simulation.",
    )
    p.add_argument("--start", default="tool-in-view")
    p.add_argument("--goal", default="pregrasp")
    add_structure_flag(p)
    add_servo_mode_flag(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--build-seed",
        type=int,
        default=0,
        help="seed of the model build's sensor and robot errors (default: 0)",
    )
    p.add_argument("--max-iterations", type=int, default=1000)
    p.add_argument("--out", default="atg-output/trial", help="where the pictures go")
    add_noise_profile_flag(p)
    add_robot_flag(p, what="that runs the trial")
    _add_noise_flags(p)
    p.set_defaults(command=_trial)

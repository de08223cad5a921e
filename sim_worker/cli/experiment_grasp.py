"""`atg-worker experiment grasp` (issue 26, decision 0046): every library object's grasp trials
through the service.

Without --service it starts its own (SQLite, in --out); with --service it uses that one. It
builds each object's model for the robot (`demo-build --robot fetch`, in this process) unless
--models names existing ones, submits one grasp experiment (`--trials` trials per model under
--noise-profile), runs `--workers` local workers until the queue is empty, prints each
object's figures and, with --docs, replaces the grasp section of results.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

from sim_worker.errors import InvalidArgument
from sim_worker.experiments.submit import (
    NOISE_PROFILES,
    create,
    parse_ids,
    parse_names,
    wait_for,
)
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.local import LocalStack, console_script

DEFAULT_TRIALS = 100
DEFAULT_ROBOT = "fetch"


def _build_models(
    client: ServiceClient, objects: Sequence[str], robot: str, out: Path
) -> list[int]:
    """Each object's model for `robot`, demonstrated here and posted; the ids in order."""
    from planner.objects import load_object
    from sim_worker.robots import load_robot
    from sim_worker.trial.demonstration import post_demonstration, save_aspect_images
    from sim_worker.trial.fetch_demonstration import build_fetch_demonstration

    loaded = load_robot(robot)
    if loaded.spec.gripper is None:
        raise InvalidArgument("--robot", robot, "a robot with a gripper (atg-worker robots)")
    ids = []
    for name in objects:
        demo = build_fetch_demonstration(load_object(name), loaded, name=f"{name}-{robot}")
        save_aspect_images(demo, out / f"aspects-{name}")
        model_id = post_demonstration(
            client, demo, description=f"built by atg-worker experiment grasp --robot {robot}"
        )
        print(f"model {model_id}: {name} for {robot}")
        ids.append(model_id)
    return ids


def _start_workers(url: str, workers: int, out: Path, env: dict[str, str]) -> subprocess.Popen:
    log_path = out / "workers.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            [console_script("atg-worker"), "run", "--service", url, "--workers", str(workers),
             "--exit-when-idle", "--out", str(out / "worker")],
            env=env, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
    print(f"workers: {workers} (log: {log_path})")
    return process


def _grasp(args: argparse.Namespace) -> int:
    from planner.objects import library_names
    from sim_worker.experiments.grasp_report import (
        describe_grasp,
        grasp_body,
        write_grasp_report,
    )

    started = time.monotonic()
    if args.trials < 1:
        raise InvalidArgument("--trials", args.trials, "a whole number >= 1")
    if args.workers < 0:
        raise InvalidArgument("--workers", args.workers, "a whole number >= 0")
    models = None if args.models is None else parse_ids(args.models, "--models")
    objects = (
        list(library_names())
        if args.objects is None
        else parse_names(args.objects, "--objects", library_names())
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        if args.service is None:
            local = stack.enter_context(LocalStack(out, args.port))
            client = local.start_service()
            url, env = local.url, local.env
            print(f"service: {url} on SQLite {local.db_path} (log: {local.log_path})")
        else:
            client = stack.enter_context(
                ServiceClient(args.service, token=args.token, retry_s=args.retry_s)
            )
            client.health()
            url, env = args.service, {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        if models is None:
            models = _build_models(client, objects, args.robot, out)
        created = create(client, grasp_body(models, args.trials, args.noise_profile, args.seed))
        print(f"experiment {created.id}: {created.progress.total} grasp trials queued")
        worker = _start_workers(url, args.workers, out, env) if args.workers else None
        try:
            done = wait_for(client, [created.id], show=not args.quiet)
        finally:
            if worker is not None and worker.poll() is None:
                worker.terminate()
                worker.wait(timeout=30)
        wall_s = time.monotonic() - started
        for e in done:
            print(describe_grasp(e))
        print(f"wall time: {wall_s:.1f} s")
        if args.docs:
            command = "atg-worker experiment grasp " + " ".join(sys.argv[3:])
            notes = [f"{args.workers} local workers; models built by demo-build --robot "
                     f"{args.robot} (the grasp sequence once, ideal world, seed 0)."]  # fmt: skip
            path = write_grasp_report(client, Path(args.docs), done, command.strip(), wall_s, notes)
            print(f"wrote {path}")
    return 0


def add_grasp_parser(kinds: argparse._SubParsersAction) -> None:
    p = kinds.add_parser(
        "grasp",
        help="grasp, lift, hold and place every library object on the Fetch (issue 26)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--service", default=None, help="service base URL (default: start one)")
    p.add_argument(
        "--token",
        default=os.environ.get("ATG_API_TOKEN"),
        help="API token (default: $ATG_API_TOKEN; prefer the variable: argv shows in ps)",
    )
    p.add_argument("--retry-s", type=float, default=10.0, help="retry an unreachable service, s")
    p.add_argument("--out", default="atg-output/grasp", help="database, logs, aspect images")
    p.add_argument("--docs", default=None, help="replace the grasp section of DOCS/results.md")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--models", default=None, help="existing model ids (default: build them)")
    p.add_argument("--objects", default=None, help="library objects, comma-separated (all)")
    p.add_argument(
        "--trials", type=int, default=DEFAULT_TRIALS, help=f"trials per object ({DEFAULT_TRIALS})"
    )
    p.add_argument(
        "--noise-profile",
        choices=NOISE_PROFILES,
        default="realistic",
        help="the world every trial runs in (default: realistic)",
    )
    p.add_argument("--seed", type=int, default=0, help="the first trial's seed")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (0: none)")
    p.add_argument("--port", type=int, default=None, help="the started service's port")
    p.add_argument(
        "--robot", default=DEFAULT_ROBOT, help=f"a robot with a gripper (default {DEFAULT_ROBOT})"
    )
    p.set_defaults(command=_grasp)

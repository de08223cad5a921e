"""`atg-worker experiment`: the paper's section-5 experiments through the service (HTTP only).

- `experiment roa`: submit a region-of-attraction grid (Figures 7-9), show progress, wait, and
  write the figures (rendered by the service) and a CSV of every case to --out.
- `experiment convergence`: the 72-case convergence test with both structures (Figure 10,
  Table 1), likewise.
- `experiment report`: regenerate docs/results.md and docs/images/*.png from the service's
  finished experiments.
- `experiment all` (`make experiments`): start a service on SQLite and a pool of workers, build one
  model per servo mode and noise profile by demonstration, run every roa grid and the
  convergence test in each mode under each profile, and write the report.
- `experiment grasp` (issue 26): every library object's Fetch model, N grasp trials each under
  realistic, local workers, a table with Wilson 95 % intervals (sim_worker/cli/experiment_grasp.py).
- `experiment identification` (issue 14): every library object on the stand, M seeded identify
  trials each per policy (entropy, random, POUCT), every library model a candidate; against
  --service, or with --local its own service, models (one demo-build per library object) and
  workers (`make experiments`). --docs replaces the identification section of results.md only.

Every experiment runs under one noise profile (`--noise-profile`, default realistic; `all` takes
`--profiles`, default both): it is the experiment's `params.noise_profile`.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from planner import ServoMode
from planner.contract.experiments import ExperimentIn, ExperimentOut
from planner.enums import RoaNoise, TrialKind
from planner.paper import PAPER_GRID_SIZE
from sim_worker.cli.commands import add_servo_mode_flag
from sim_worker.cli.experiment_args import grid_sizes_for, parse_half_ranges, parse_modes
from sim_worker.cli.experiment_grasp import add_grasp_parser
from sim_worker.cli.robots import add_robot_flag, robot_argument, scene_robot
from sim_worker.errors import InvalidArgument, SimError
from sim_worker.experiments.naming import experiment_slug
from sim_worker.experiments.report import (
    describe,
    download,
    write_identification_report,
    write_report,
)
from sim_worker.experiments.submit import (
    DEFAULT_NOISE_PROFILE,
    IDENTIFY_TRIAL_KINDS,
    NOISE_PROFILES,
    POLICIES,
    ROA_ASPECTS,
    ROA_NOISE_KINDS,
    claim_priority,
    convergence_body,
    create,
    experiment_bodies,
    identification_body,
    parse_ids,
    parse_names,
    parse_profiles,
    roa_body,
    submit_phases,
    wait_for,
)
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.local import LocalStack, console_script

#: Cells per side of `experiment all`'s realistic and post-slide grids: fewer than the paper's
#: 17, for the wall time of a run with both profiles (the report states the sizes).
REDUCED_GRID_SIZE = 11
#: How long an idle worker pool may take to notice the empty queue and exit, s.
POOL_EXIT_S = 120.0


def _client(args: argparse.Namespace) -> ServiceClient:
    return ServiceClient(args.service, token=args.token, retry_s=args.retry_s)


def _finish(client: ServiceClient, created: ExperimentOut, args: argparse.Namespace) -> int:
    print(f"experiment {created.id}: {created.progress.total} cases queued")
    if args.no_wait:
        return 0
    (done,) = wait_for(client, [created.id], show=not args.quiet)
    for path in download(client, done, Path(args.out)):
        print(f"wrote {path}")
    print(describe(done))
    return 0


def _roa(args: argparse.Namespace) -> int:
    body = roa_body(
        args.model,
        args.aspect,
        args.noise,
        args.grid_size,
        args.max_iterations,
        args.half_range_m,
        args.seed,
        ServoMode(args.servo_mode),
        args.noise_profile,
    )
    with _client(args) as client:
        return _finish(client, create(client, body), args)


def _convergence(args: argparse.Namespace) -> int:
    body = convergence_body(
        args.model, args.max_iterations, args.seed, ServoMode(args.servo_mode), args.noise_profile
    )
    with _client(args) as client:
        return _finish(client, create(client, body), args)


def _report(args: argparse.Namespace) -> int:
    with _client(args) as client:
        command = args.command_line or "atg-worker experiment report"
        path = write_report(
            client, Path(args.docs), command, None, args.note or (), parse_profiles(args.profiles)
        )
    print(f"wrote {path}")
    return 0


def _build_model(
    url: str, env: dict[str, str], name: str, out: Path, profile: str, robot: str
) -> int:
    built = subprocess.run(
        [console_script("atg-worker"), "demo-build", "--service", url, "--name", name,
         "--out", str(out), "--noise-profile", profile, "--robot", robot],
        env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if built.returncode != 0:
        raise SimError(f"demo-build failed: {built.stderr.strip()[-500:]}")
    return int(built.stdout.strip().splitlines()[-1])


def _start_workers(stack: LocalStack, workers: int, out: Path, log_name: str) -> Path:
    log_path = out / log_name
    with log_path.open("wb") as workers_log:
        worker = subprocess.Popen(
            [console_script("atg-worker"), "run", "--service", stack.url, "--workers",
             str(workers), "--exit-when-idle", "--out", str(out / "worker")],
            env=stack.env, stdout=workers_log, stderr=subprocess.STDOUT,
        )  # fmt: skip
    stack.processes.append(worker)
    return log_path


def _submit(client: ServiceClient, bodies: Sequence[ExperimentIn]) -> list[int]:
    ids: list[int] = []
    for body in sorted(bodies, key=claim_priority):
        created = create(client, body)
        ids.append(created.id)
        print(
            f"model {body.model_id}: experiment {created.id} "
            f"{experiment_slug(created)}: {created.progress.total} cases"
        )
    return ids


def _all_notes(
    args: argparse.Namespace, modes: Sequence[ServoMode], profiles: Sequence[str]
) -> list[str]:
    notes = [
        "Profiles: " + ", ".join(profiles) + ". probe-gn roa grids: "
        f"{args.grid_size}x{args.grid_size} (ideal relative and object), "
        f"{args.realistic_grid_size}x{args.realistic_grid_size} (every realistic grid), "
        f"{args.post_slide_grid_size}x{args.post_slide_grid_size} (post-slide; the smaller of "
        "the two under realistic). The smaller grids were chosen so that both profiles fit in "
        "about 45 min on 2 cores (an estimate; the wall time above is the measurement); "
        "`--realistic-grid-size 17 --post-slide-grid-size 17` give the full grids. "
        f"Funnel iteration cap {args.roa_max_iterations} in the grids (probe-gn); "
        f"convergence cap {args.max_iterations}. A cell that would converge after the cap "
        "counts as not converged.",
        "Claim order per model: the convergence test of paper mode first (its grids run with the "
        "J_v it learned there), then the relative, post-slide and object grids; the other modes' "
        "convergence tests are submitted after every grid has finished, so their certificates "
        "are checked against the radii the grids wrote back.",
    ]
    if ServoMode.PAPER in modes:
        notes.append(
            f"paper mode: funnel iteration cap {args.paper_max_iterations} (the paper uses "
            "1000; a paper-mode funnel that does not converge costs minutes at 1000), "
            + (
                f"roa grids {args.paper_grid_size}x{args.paper_grid_size}, relative noise only."
                if args.paper_grid_size
                else "no roa grids (convergence test only)."
            )
        )
    return notes


def _all(args: argparse.Namespace) -> int:
    started = time.monotonic()
    out = Path(args.out)
    modes = parse_modes(args.modes)
    profiles = parse_profiles(args.profiles)
    halves = parse_half_ranges(args.half_range)
    paper_halves = parse_half_ranges(args.paper_half_range)
    scene_robot(args.robot)  # a bad or unsupported robot fails before anything starts
    robot = robot_argument(args.robot)
    with LocalStack(out, args.port) as stack:
        client = stack.start_service()
        print(f"service: {stack.url} on SQLite {stack.db_path} (log: {stack.log_path})")
        bodies: list[ExperimentIn] = []
        for mode in modes:
            paper = mode == ServoMode.PAPER
            for profile in profiles:
                # One model per mode and profile: radii written back and J_v learned online
                # in one must not reach another.
                model_id = _build_model(
                    stack.url, stack.env, f"screwdriver-{mode}-{profile}",
                    out / f"aspects-{mode}-{profile}", profile, robot,
                )  # fmt: skip
                bodies += experiment_bodies(
                    model_id,
                    mode,
                    args.grid_size if not paper else args.paper_grid_size,
                    args.roa_max_iterations if not paper else args.paper_max_iterations,
                    args.max_iterations if not paper else args.paper_max_iterations,
                    roa=not (paper and args.paper_grid_size == 0),
                    seed=args.seed,
                    half_ranges_m=paper_halves if paper else halves,
                    noise_kinds=(RoaNoise.RELATIVE,) if paper else ROA_NOISE_KINDS,
                    noise_profile=profile,
                    grid_sizes=None
                    if paper
                    else grid_sizes_for(
                        profile, args.realistic_grid_size, args.post_slide_grid_size
                    ),
                )
        first, then = submit_phases(bodies)
        ids = _submit(client, first)
        log_path = _start_workers(stack, args.workers, out, "workers.log")
        print(f"workers: {args.workers} (log: {log_path})")
        done = wait_for(client, ids, show=not args.quiet)
        if then:
            # The first pool exits once the queue is empty; a fresh one takes the second phase.
            try:
                stack.processes[-1].wait(timeout=POOL_EXIT_S)
            except subprocess.TimeoutExpired:
                raise SimError(
                    f"the worker pool did not exit {POOL_EXIT_S:.0f} s after its queue emptied "
                    f"(log: {log_path})"
                ) from None
            ids = _submit(client, then)
            log_path = _start_workers(stack, args.workers, out, "workers-2.log")
            print(f"workers: {args.workers} (log: {log_path})")
            done += wait_for(client, ids, show=not args.quiet)
        for e in done:
            download(client, e, out / experiment_slug(e))
            print(describe(e))
        command = "atg-worker experiment all " + " ".join(sys.argv[3:])
        path = write_report(
            client,
            Path(args.docs),
            command.strip(),
            time.monotonic() - started,
            _all_notes(args, modes, profiles),
            profiles,
        )
        print(f"wrote {path} in {(time.monotonic() - started) / 60:.1f} min")
        return 0


def _identification_body(
    args: argparse.Namespace, models: Sequence[int] | None, trial_kind: str
) -> ExperimentIn:
    from planner.objects import library_names

    scene = (
        None
        if args.scene_objects is None
        else parse_names(args.scene_objects, "--scene-objects", library_names())
    )
    return identification_body(
        models,
        scene,
        args.seeds_per_object,
        parse_names(args.policies, "--policies", POLICIES),
        args.noise_profile,
        args.max_actions,
        args.stop_entropy_bits,
        args.horizon,
        trial_kind,
        args.seed,
        ServoMode(args.servo_mode),
    )


def _identification_notes(args: argparse.Namespace, built: Sequence[str]) -> list[str]:
    notes = []
    if built:
        notes.append(
            "Models: one per library object, built by `atg-worker demo-build --object NAME "
            f"--noise-profile {args.noise_profile}` on a fresh service: " + ", ".join(built) + "."
        )
    return notes


def _identification_finish(
    client: ServiceClient, created: Sequence[ExperimentOut], args: argparse.Namespace,
    wall_start: float, built: Sequence[str] = (),
) -> int:  # fmt: skip
    for done in wait_for(client, [c.id for c in created], show=not args.quiet):
        for path in download(client, done, Path(args.out) / experiment_slug(done)):
            print(f"wrote {path}")
        print(describe(done))
    if args.docs:
        command = "atg-worker experiment identification " + " ".join(sys.argv[3:])
        path = write_identification_report(
            client,
            Path(args.docs),
            command.strip(),
            time.monotonic() - wall_start,
            _identification_notes(args, built),
        )
        print(f"wrote {path}")
    return 0


def _identification(args: argparse.Namespace) -> int:
    started = time.monotonic()
    models = None if args.models is None else parse_ids(args.models, "--models")
    kinds = parse_names(args.trial_kind, "--trial-kind", IDENTIFY_TRIAL_KINDS)
    bodies = [_identification_body(args, models, kind) for kind in kinds]
    if not args.local:
        if args.service is None:
            raise InvalidArgument("--service", "(missing)", "a service URL, or --local")
        with _client(args) as client:
            created = _create_identification(client, bodies)
            if args.no_wait:
                return 0
            return _identification_finish(client, created, args, started)
    from planner.objects import library_names

    out = Path(args.out)
    objects = (
        list(library_names())
        if args.objects is None
        else parse_names(args.objects, "--objects", library_names())
    )
    scene_robot(args.robot)  # a bad or unsupported robot fails before anything starts
    robot = robot_argument(args.robot)
    with LocalStack(out, args.port) as stack:
        client = stack.start_service()
        print(f"service: {stack.url} on SQLite {stack.db_path} (log: {stack.log_path})")
        for name in objects:
            model_id = _build_object_model(
                stack.url, stack.env, name, out, args.noise_profile, robot
            )
            print(f"model {model_id}: {name}")
        created = _create_identification(client, bodies)
        log_path = _start_workers(stack, args.workers, out, "workers.log")
        print(f"workers: {args.workers} (log: {log_path})")
        return _identification_finish(client, created, args, started, objects)


def _create_identification(
    client: ServiceClient, bodies: Sequence[ExperimentIn]
) -> list[ExperimentOut]:
    """One identification experiment per trial kind, in order."""
    created = []
    for body in bodies:
        c = create(client, body)
        print(f"experiment {c.id}: {c.progress.total} cases queued")
        created.append(c)
    return created


def _build_object_model(
    url: str, env: dict[str, str], obj: str, out: Path, profile: str, robot: str
) -> int:
    built = subprocess.run(
        [console_script("atg-worker"), "demo-build", "--service", url, "--object", obj,
         "--name", f"{obj}-{profile}", "--out", str(out / f"aspects-{obj}"),
         "--noise-profile", profile, "--robot", robot],
        env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if built.returncode != 0:
        raise SimError(f"demo-build --object {obj} failed: {built.stderr.strip()[-500:]}")
    return int(built.stdout.strip().splitlines()[-1])


def _identification_parser(kinds: argparse._SubParsersAction) -> None:
    p = kinds.add_parser(
        "identification",
        help="identify each library object on the stand with every policy (issue 14)",
    )
    p.add_argument("--service", default=None, help="service base URL (else --local)")
    p.add_argument(
        "--local",
        action="store_true",
        help="start a service, build every library object's model, run --workers workers",
    )
    p.add_argument(
        "--token",
        default=os.environ.get("ATG_API_TOKEN"),
        help="API token (default: $ATG_API_TOKEN; prefer the variable: argv shows in ps)",
    )
    p.add_argument("--retry-s", type=float, default=10.0, help="retry an unreachable service, s")
    p.add_argument("--out", default="atg-output/identification", help="figures, CSV, database")
    p.add_argument("--docs", default=None, help="replace the identification section of results.md")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-wait", action="store_true", help="submit and print the id only")
    p.add_argument("--models", default=None, help="candidate model ids (default: the library's)")
    p.add_argument("--objects", default=None, help="--local: library objects to build (all)")
    p.add_argument(
        "--scene-objects", default=None, help="objects on the stand (default: the candidates')"
    )
    p.add_argument("--seeds-per-object", type=grid_size, default=5, help="M (default 5)")
    p.add_argument("--policies", default=",".join(POLICIES), help="comma-separated")
    p.add_argument(
        "--trial-kind",
        default=TrialKind.IDENTIFY.value,
        help="comma-separated, one experiment each: " + ", ".join(IDENTIFY_TRIAL_KINDS),
    )
    p.add_argument(
        "--noise-profile",
        choices=NOISE_PROFILES,
        default=DEFAULT_NOISE_PROFILE,
        help=f"the world every trial runs in (default: {DEFAULT_NOISE_PROFILE})",
    )
    p.add_argument("--max-actions", type=grid_size, default=20)
    p.add_argument("--stop-entropy-bits", type=float, default=0.2)
    p.add_argument("--horizon", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    add_servo_mode_flag(p)
    p.add_argument("--workers", type=int, default=2, help="--local: worker processes")
    p.add_argument("--port", type=int, default=None, help="--local: the service's port")
    add_robot_flag(p, what="that demonstrates every model (--local)")
    p.set_defaults(command=_identification)


def grid_size(text: str) -> int:
    """An argparse type: cells per side, a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a whole number >= 1") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"got {n}; expected a whole number >= 1")
    return n


def _common(p: argparse.ArgumentParser, out: str) -> None:
    p.add_argument("--service", required=True, help="service base URL, e.g. http://127.0.0.1:8000")
    p.add_argument(
        "--token",
        default=os.environ.get("ATG_API_TOKEN"),
        help="API token (default: $ATG_API_TOKEN; prefer the variable: argv shows in ps)",
    )
    p.add_argument("--retry-s", type=float, default=10.0, help="retry an unreachable service, s")
    p.add_argument("--out", default=out, help=f"figures and CSV go here (default: {out})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _submit_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", type=int, required=True, help="model id (atg-worker demo-build)")
    add_servo_mode_flag(p)
    p.add_argument(
        "--noise-profile",
        choices=NOISE_PROFILES,
        default=DEFAULT_NOISE_PROFILE,
        help=f"the world every trial runs in (default: {DEFAULT_NOISE_PROFILE})",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-iterations", type=int, default=1000, help="funnel iteration cap")
    p.add_argument("--no-wait", action="store_true", help="submit and print the id only")


def _profiles_flag(p: argparse.ArgumentParser, help_text: str) -> None:
    both = ",".join(NOISE_PROFILES)
    p.add_argument(
        "--profiles", default=both, metavar="P[,P]", help=f"{help_text} (default: {both})"
    )


def add_experiment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="regions of attraction, the convergence test and Table 1, through the service",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    kinds = p.add_subparsers(dest="experiment_kind", required=True, metavar="KIND")

    roa = kinds.add_parser("roa", help="a region-of-attraction grid (Figures 7-9)")
    _common(roa, "atg-output/experiments")
    _submit_flags(roa)
    roa.add_argument("--aspect", required=True, help=" or ".join(ROA_ASPECTS))
    roa.add_argument("--noise", choices=ROA_NOISE_KINDS, required=True)
    roa.add_argument(
        "--grid-size",
        type=grid_size,
        default=PAPER_GRID_SIZE,
        help=f"cells per side (default {PAPER_GRID_SIZE})",
    )
    roa.add_argument("--half-range-m", type=float, default=None, help="default: per aspect")
    roa.set_defaults(command=_roa)

    conv = kinds.add_parser("convergence", help="the 72-case convergence test, both structures")
    _common(conv, "atg-output/experiments")
    _submit_flags(conv)
    conv.set_defaults(command=_convergence)

    rep = kinds.add_parser("report", help="write docs/results.md from the finished experiments")
    _common(rep, "atg-output/experiments")
    rep.add_argument("--docs", default="docs", help="where results.md and images/ go")
    rep.add_argument("--command-line", default=None, help="the command to quote in the report")
    rep.add_argument("--note", action="append", help="a line for the report's notes; repeatable")
    _profiles_flag(rep, "the profiles' columns, in order; any other that ran follows")
    rep.set_defaults(command=_report)

    _identification_parser(kinds)
    add_grasp_parser(kinds)
    _all_parser(kinds)


def _all_parser(kinds: argparse._SubParsersAction) -> None:
    everything = kinds.add_parser(
        "all", help="service + workers + models + every experiment + docs/results.md"
    )
    everything.add_argument("--out", default="atg-output/experiments")
    everything.add_argument("--docs", default="docs")
    everything.add_argument("--workers", type=int, default=2)
    everything.add_argument(
        "--modes", default="probe-gn,paper", help="servo modes, comma-separated"
    )
    _profiles_flag(everything, "noise profiles, comma-separated; every experiment runs in each")
    everything.add_argument("--grid-size", type=grid_size, default=PAPER_GRID_SIZE)
    everything.add_argument(
        "--realistic-grid-size",
        type=grid_size,
        default=REDUCED_GRID_SIZE,
        help=f"cells per side of the realistic probe-gn grids (default {REDUCED_GRID_SIZE})",
    )
    everything.add_argument(
        "--post-slide-grid-size",
        type=grid_size,
        default=REDUCED_GRID_SIZE,
        help=f"cells per side of the post-slide grids (default {REDUCED_GRID_SIZE})",
    )
    everything.add_argument("--roa-max-iterations", type=int, default=1000)
    everything.add_argument("--max-iterations", type=int, default=1000, help="convergence cap")
    everything.add_argument("--paper-max-iterations", type=int, default=300)
    everything.add_argument(
        "--paper-grid-size", type=int, default=0, help="roa grids in paper mode (0: none)"
    )
    everything.add_argument(
        "--half-range",
        action="append",
        metavar="ASPECT[/NOISE]=M",
        help="roa grid half-range (probe-gn), e.g. hand-beside-tool/relative=0.12",
    )
    everything.add_argument(
        "--paper-half-range",
        action="append",
        metavar="ASPECT[/NOISE]=M",
        help="the same, paper mode",
    )
    everything.add_argument("--seed", type=int, default=0)
    everything.add_argument("--port", type=int, default=None)
    everything.add_argument("--quiet", action="store_true")
    add_robot_flag(everything, what="that demonstrates every model")
    everything.set_defaults(command=_all)

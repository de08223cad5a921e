"""`atg-worker objects`: list the object library; --write-docs makes docs/objects.md.
`atg-worker object-targets`: each object's targets in process; --docs writes its results.md
section."""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from planner.objects import library_names


def _objects(args: argparse.Namespace) -> int:
    from planner.objects import load_pair

    for name in library_names():
        obj, demo = load_pair(name)
        aspects = " -> ".join(a.name for a in demo.aspects)
        print(f"{name:<12} on the {obj.rests_on:<5}  {obj.mass_kg:5.3f} kg  {aspects}")
    if args.write_docs is None:
        return 0
    # Imported here so listing does not load MuJoCo.
    from sim_worker.objects.docs import write_docs
    from sim_worker.objects.lookalike import CONTROL_PAIRS, LOOKALIKE_PAIRS, view_ratios

    ratios = []
    if args.ratio_seeds > 0:
        for first, second in LOOKALIKE_PAIRS + CONTROL_PAIRS:
            rows = view_ratios(first, second, seeds=range(args.ratio_seeds))
            ratios += rows
            views = ", ".join(f"{r.view} {r.least:.2f}-{r.worst:.2f}" for r in rows)
            print(f"{first} / {second}: ratios {views}")
    page = write_docs(Path(args.write_docs), ratios)
    print(f"wrote {page}")
    return 0


def add_objects(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "objects",
        help="list the object library (and write docs/objects.md)",
        description="List the library's objects (planner/objects/library): name, where it "
        "rests, mass, the demonstration's aspects. --write-docs DIR renders every aspect of "
        "every object to DIR/images/objects/ and writes DIR/objects.md, with the look-alike "
        "pairs' likelihood ratios at the first observation and after each head view.",
    )
    p.add_argument("--write-docs", metavar="DIR", default=None, help="e.g. docs")
    p.add_argument(
        "--ratio-seeds",
        type=int,
        default=5,
        help="trial seeds of the look-alike ratios in the docs (default 5; 0: none)",
    )
    p.set_defaults(command=_objects)


def _object_targets(args: argparse.Namespace) -> int:
    from planner import ServoMode
    from sim_worker.errors import InvalidArgument
    from sim_worker.objects.targets import TABLE_HEADER, measure_object, targets_row

    if args.cases < 1:
        raise InvalidArgument("--cases", args.cases, "a whole number >= 1")
    started_s = time.monotonic()
    rows = []
    for name in args.object:
        result = measure_object(
            name,
            args.demo,
            cases=args.cases,
            profile_name=args.noise_profile,
            servo_mode=ServoMode(args.servo_mode),
            build_seed=args.build_seed,
            log=print,
        )
        rows.append(targets_row(result))
        print(f"{rows[-1]}  ({result.seconds:.0f} s)", flush=True)
    table = "\n".join([*TABLE_HEADER, *rows]) + "\n"
    print(table)
    if args.out:
        Path(args.out).write_text(table, encoding="utf-8")
    if args.docs:
        path = write_targets_section(Path(args.docs), rows, args, time.monotonic() - started_s)
        print(f"wrote the object library's section of {path}")
    return 0


def write_targets_section(
    docs: Path, rows: list[str], args: argparse.Namespace, wall_s: float
) -> Path:
    """Replace (or add) the object library's section of docs/results.md, leaving the rest."""
    from sim_worker.experiments.results import OBJECTS_SECTION, section_markers, splice_section
    from sim_worker.objects.targets import TABLE_HEADER

    start, end = section_markers(OBJECTS_SECTION)
    command = "atg-worker object-targets " + " ".join(sys.argv[2:])
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    section = [
        start,
        "## Object library: funnel-slide-funnel per object (issue 13)",
        "",
        f"Generated {when} by `{command}` in {wall_s / 60:.1f} min: each object's model built by "
        f"its demonstration (build seed {args.build_seed}), then {args.cases} seeded "
        f"funnel-slide-funnel trials from its first aspect to its last under the paper's "
        f"slide-noise magnitudes, noise profile `{args.noise_profile}`, servo mode "
        f"`{args.servo_mode}`, in process (sim_worker/objects/targets.py).",
        "",
        "Targets: >= 95 % converge into the last aspect; mean final X-Y error <= 0.5 cm; every "
        "aspect >= 100 keypoints after the depth filter. A missed target is named in the last "
        "column.",
        "",
        *TABLE_HEADER,
        *rows,
        "",
        end,
    ]
    path = docs / "results.md"
    before = path.read_text(encoding="utf-8") if path.exists() else "# Results\n"
    path.write_text(splice_section(before, section, OBJECTS_SECTION), encoding="utf-8")
    return path


def add_object_targets(sub: argparse._SubParsersAction) -> None:
    from sim_worker.cli.commands import add_noise_profile_flag, add_servo_mode_flag

    p = sub.add_parser(
        "object-targets",
        help="measure an object's targets in process (convergence, final error, keypoints)",
        description="Build each object's model by its demonstration (in the noise profile's "
        "world, build seed --build-seed), then run --cases seeded funnel-slide-funnel trials "
        "from its first aspect to its last under the paper's slide-noise magnitudes "
        "(sim_worker/objects/targets.py), in this process like `atg-worker trial`; print a "
        "markdown row per object: converged cases, mean final X-Y error, each aspect's "
        "keypoints after the depth filter, and the issue's targets it misses.",
    )
    p.add_argument(
        "--object",
        nargs="+",
        default=list(library_names()),
        metavar="NAME_OR_FILE",
        help="default: every library object",
    )
    p.add_argument("--demo", default=None, metavar="FILE", help="with one --object only")
    p.add_argument("--cases", type=int, default=24)
    p.add_argument("--build-seed", type=int, default=0)
    p.add_argument("--out", default=None, metavar="FILE", help="also write the table here")
    p.add_argument(
        "--docs",
        default=None,
        metavar="DIR",
        help="also replace the object library's section of DIR/results.md",
    )
    add_noise_profile_flag(p)
    add_servo_mode_flag(p)
    p.set_defaults(command=_object_targets)

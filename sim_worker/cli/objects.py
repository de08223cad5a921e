"""`atg-worker objects`: list the object library; --write-docs makes docs/objects.md."""

from __future__ import annotations

import argparse
from pathlib import Path


def _objects(args: argparse.Namespace) -> int:
    from planner.objects import library_names, load_pair

    for name in library_names():
        obj, demo = load_pair(name)
        aspects = " -> ".join(a.name for a in demo.aspects)
        print(f"{name:<12} on the {obj.rests_on:<5}  {obj.mass_kg:5.3f} kg  {aspects}")
    if args.write_docs is None:
        return 0
    # Imported here so listing does not load MuJoCo.
    from sim_worker.objects.docs import write_docs
    from sim_worker.objects.lookalike import CONTROL_PAIRS, LOOKALIKE_PAIRS, pair_ratios

    ratios = []
    if args.ratio_seeds > 0:
        for first, second in LOOKALIKE_PAIRS + CONTROL_PAIRS:
            ratios.append(pair_ratios(first, second, seeds=range(args.ratio_seeds)))
            print(f"look-alikes {first} / {second}: largest ratio {ratios[-1].worst:.2f}")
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
        "pairs' likelihood ratios at the first observation.",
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
    return 0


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
    p.add_argument("--object", nargs="+", default=["screwdriver"], metavar="NAME_OR_FILE")
    p.add_argument("--demo", default=None, metavar="FILE", help="with one --object only")
    p.add_argument("--cases", type=int, default=24)
    p.add_argument("--build-seed", type=int, default=0)
    p.add_argument("--out", default=None, metavar="FILE", help="also write the table here")
    add_noise_profile_flag(p)
    add_servo_mode_flag(p)
    p.set_defaults(command=_object_targets)

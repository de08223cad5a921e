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

"""Region-of-attraction benchmark: one 289-case grid (17 x 17) through the service and workers.

    python -m benchmarks.roa [--workers 2] [--aspect pregrasp] [--noise relative]
                             [--half-range-m 0.01] [--max-iterations 200] [--grid-size 17]
                             [--noise-profile realistic]

Starts `atg-service serve` on a temporary SQLite file, builds the screwdriver model by
demonstration (`atg-worker demo-build`), POSTs the experiment (servo mode probe-gn), then starts
`atg-worker run --workers N --exit-when-idle` and times from the worker start until the
experiment is done (the demonstration is not timed). Every trial runs under --noise-profile
(default realistic, the world the target is set in). The last line printed is one JSON object:
{"cases", "workers", "wall_s", "cases_per_s", "noise_profile", "funnel_cases", ...}
(`funnel_cases`: the cases whose start could be set up, so a funnel ran). Target on the 2-core
machine: <= 600 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from planner import ServoMode
from planner.paper import PAPER_GRID_SIZE
from sim_worker.experiments.submit import (
    DEFAULT_NOISE_PROFILE,
    NOISE_PROFILES,
    ROA_NOISE_KINDS,
    body_json,
    roa_body,
)
from sim_worker.remote.local import LocalStack, console_script


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks.roa", description=__doc__)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--aspect", default="pregrasp")
    parser.add_argument("--noise", default="relative", choices=ROA_NOISE_KINDS)
    parser.add_argument("--half-range-m", type=float, default=None)
    parser.add_argument("--grid-size", type=int, default=PAPER_GRID_SIZE)
    parser.add_argument("--max-iterations", type=int, default=200)
    parser.add_argument(
        "--servo-mode", default=ServoMode.PROBE_GN.value, choices=[m.value for m in ServoMode]
    )
    parser.add_argument("--noise-profile", default=DEFAULT_NOISE_PROFILE, choices=NOISE_PROFILES)
    args = parser.parse_args(argv)

    with (
        tempfile.TemporaryDirectory(prefix="atg-bench-roa-") as tmp,
        LocalStack(Path(tmp)) as stack,
    ):
        out = Path(tmp)
        client = stack.start_service()
        url = stack.url
        built = subprocess.run(
            [
                console_script("atg-worker"),
                "demo-build",
                "--service",
                url,
                "--out",
                str(out / "a"),
                "--noise-profile",
                args.noise_profile,
            ],
            env=stack.env,
            capture_output=True,
            text=True,
            check=True,
        )
        model_id = int(built.stdout.strip().splitlines()[-1])
        body = roa_body(
            model_id,
            args.aspect,
            args.noise,
            args.grid_size,
            args.max_iterations,
            args.half_range_m,
            servo_mode=ServoMode(args.servo_mode),
            noise_profile=args.noise_profile,
        )
        created = client.create_experiment(body_json(body))
        experiment_id = int(created["id"])
        started = time.monotonic()
        with (out / "workers.log").open("wb") as wlog:
            worker = subprocess.Popen(
                [console_script("atg-worker"), "run", "--service", url, "--workers",
                 str(args.workers), "--exit-when-idle", "--out", str(out / "w")],
                stdout=wlog, stderr=subprocess.STDOUT, env=stack.env,
            )  # fmt: skip
        stack.processes.append(worker)
        while True:
            e = client.get_experiment(experiment_id)
            if e["status"] == "done":
                break
            time.sleep(1.0)
        wall_s = time.monotonic() - started
        s = e["summary"]
        print(
            f"roa grid {args.aspect} {args.noise} {args.noise_profile} "
            f"{args.grid_size}x{args.grid_size} "
            f"±{100 * e['params']['half_range_m']:.1f} cm: radius "
            f"{100 * s['radius_m']:.2f} cm, {s['converged_cases']}/{s['cases']} converged, "
            f"{s.get('excluded_cases', 0)} start not reachable, "
            f"load average {os.getloadavg()[0]:.1f}",
            file=sys.stderr,
        )
        print(
            json.dumps(
                {
                    "cases": int(e["progress"]["total"]),
                    "workers": args.workers,
                    "wall_s": round(wall_s, 1),
                    "cases_per_s": round(e["progress"]["total"] / wall_s, 3),
                    "aspect": args.aspect,
                    "noise": args.noise,
                    "noise_profile": args.noise_profile,
                    "max_iterations": args.max_iterations,
                    "converged_cases": s["converged_cases"],
                    # cases whose start could not be set up end after the set-up, without a
                    # funnel: the wall time covers funnel_cases funnels
                    "start_unreachable_cases": s.get("excluded_cases", 0),
                    "funnel_cases": int(e["progress"]["total"]) - s.get("excluded_cases", 0),
                    "radius_m": s["radius_m"],
                    "nproc": os.cpu_count(),
                }
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

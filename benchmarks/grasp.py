"""The grasp benchmark on the Fetch: every library object, N trials each under the `realistic`
profile's draws (placement jitter, encoder and camera-calibration errors, depth and load-cell
noise): pregrasp, grasp, lift 10 cm, hold 3 s, place (sim_worker/trial/grasp_trial.py).

Each trial's fields are judged by ground truth (evaluation only) and printed with the robot's
own verdicts; per object the rates with Wilson 95 % intervals, and the wall and CPU time per
trial. The last line printed is one JSON object. At most 2 processes (one object per process
at a time).

    python -m benchmarks.grasp [--trials N] [--objects screwdriver awl ...] [--processes 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from planner.intervals import wilson_interval_95

os.environ.setdefault("MUJOCO_GL", "egl")

OBJECTS = ("screwdriver", "awl", "chisel", "hex-driver", "tin-blue", "tin-red")
RATES = ("grasped", "lifted", "placed", "dropped", "knocked_out")
#: The issue's targets (realistic, fetch).
TARGETS = {
    "grasp_lift_hold": (">=", 0.95),
    "placed": (">=", 0.90),
    "dropped": ("<=", 0.01),
    "knocked_out": ("<=", 0.01),
}


def wilson_95(successes: int, n: int) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of a binomial proportion at 95 %; (0, 1) without trials."""
    return (0.0, 1.0) if n == 0 else wilson_interval_95(successes, n)


def run_object(name: str, trials: int) -> dict[str, Any]:
    """N trials of one object in this process (its own scene and renderer)."""
    from planner.noise_profile import REALISTIC
    from planner.objects import load_object
    from sim_worker.sim.fetch_scene import FetchScene
    from sim_worker.sim.fetch_world import load_fetch
    from sim_worker.trial.grasp_trial import run_grasp_trial

    scene = FetchScene(load_object(name), load_fetch(), REALISTIC)
    rows = []
    t0, cpu0 = time.perf_counter(), time.process_time()
    for seed in range(trials):
        row = run_grasp_trial(scene, REALISTIC, seed)
        row["seed"] = seed
        rows.append(row)
    ms = 1000.0 * (time.perf_counter() - t0) / max(1, trials)
    cpu_ms = 1000.0 * (time.process_time() - cpu0) / max(1, trials)
    scene.close()
    return {"object": name, "rows": rows, "ms_per_trial": ms, "cpu_ms_per_trial": cpu_ms}


def summarise(result: dict[str, Any]) -> dict[str, Any]:
    rows = result["rows"]
    n = len(rows)
    counts = {key: sum(bool(r[key]) for r in rows) for key in RATES}
    counts["grasp_lift_hold"] = sum(
        bool(r["lifted"]) and r["robot"].get("hold", {}).get("ok", False) and not r["dropped"]
        for r in rows
    )
    out: dict[str, Any] = {"object": result["object"], "trials": n}
    for key, k in counts.items():
        lo, hi = wilson_95(k, n)
        out[key] = {"rate": k / n if n else 0.0, "ci95": [round(lo, 4), round(hi, 4)], "n": k}
    robot_said = sum(bool(r["robot"].get("place", {}).get("ok", False)) for r in rows)
    out["robot_placed"] = robot_said
    out["robot_lifted"] = sum(bool(r["robot"].get("lift", {}).get("ok", False)) for r in rows)
    out["max_slip_cm"] = max((r["slip_cm"] for r in rows), default=0.0)
    out["ms_per_trial"] = round(result["ms_per_trial"], 1)
    # wall time counts the other processes sharing the cores; CPU time is this trial's own
    out["cpu_ms_per_trial"] = round(result["cpu_ms_per_trial"], 1)
    out["targets_met"] = {
        key: (out[key]["rate"] >= bound if op == ">=" else out[key]["rate"] <= bound)
        for key, (op, bound) in TARGETS.items()
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.grasp", description=__doc__)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    parser.add_argument("--processes", type=int, default=2, choices=(1, 2))
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials: must be >= 1")
    import mujoco

    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        results = list(pool.map(run_object, args.objects, [args.trials] * len(args.objects)))
    summaries = []
    for result in results:
        for row in result["rows"]:
            print(json.dumps({"object": result["object"], **row}, sort_keys=True))
        summary = summarise(result)
        summaries.append(summary)
        print(
            f"# {summary['object']}: grasp-lift-hold {summary['grasp_lift_hold']['rate']:.2%} "
            f"{summary['grasp_lift_hold']['ci95']}, placed {summary['placed']['rate']:.2%} "
            f"{summary['placed']['ci95']}, dropped {summary['dropped']['rate']:.2%}, "
            f"knocked out {summary['knocked_out']['rate']:.2%}, "
            f"{summary['ms_per_trial']:.0f} ms/trial ({summary['cpu_ms_per_trial']:.0f} ms CPU)",
            file=sys.stderr,
        )
    print(
        json.dumps(
            {
                "benchmark": "grasp",
                "robot": "fetch",
                "profile": "realistic",
                "mujoco": mujoco.__version__,
                "trials_per_object": args.trials,
                "objects": summaries,
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

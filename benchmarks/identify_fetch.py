"""Identification on the Fetch through the service (issue 26 item 4, decision 0050).

A real `atg-service` (uvicorn on loopback, SQLite in --out) gets the six library objects' Fetch
models, each demonstrated here with its inspection signature. Then for every object, seed and
policy one identify-then-manipulate trial is submitted, realistic profile, all six models as
candidates, the object as the scene object, goal `placed`. `atg-worker run --workers N` runs
them. Per policy it reports:
- accuracy: the identified model is the scene's object (the service's `correct`);
- mean actions: the identification's actions (each one the service proposed and the robot ran),
  and how many of them were head looks (decision 0051);
- not back in place: ground truth's `tool_out_of_stand` at the end (a topple is one);
- identify, then grasp and lift: correct, the robot grasped and lifted (as identification
  actions or as the identified model's plan) and the trial succeeded (every action the robot
  ran did what it planned, the goal reached);
- mean robot seconds: the executed actions' `time_cost_s` summed (the models' costs, which the
  cost-aware policy weighs).
Rates carry Wilson 95 % intervals. The last line printed is one JSON object.

    python -m benchmarks.identify_fetch [--seeds 5] [--objects ...] [--policies entropy random]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

OBJECTS = ("screwdriver", "awl", "chisel", "hex-driver", "tin-blue", "tin-red")
POLICIES = ("entropy", "random")
MAX_ACTIONS = 10
#: The Fetch models' look actions (sim_worker.trial.fetch_demonstration's views and look-ahead).
LOOKS = frozenset({"look-left", "look-right", "look-down", "look-ahead"})


def build_model(url: str, name: str) -> int:
    """Demonstrate obj `name` on the Fetch and post it to the service at url; its id."""
    from planner.objects import load_object
    from sim_worker.remote.client import ServiceClient
    from sim_worker.robots import load_robot
    from sim_worker.trial.demonstration import post_demonstration
    from sim_worker.trial.fetch_demonstration import build_fetch_demonstration

    demo = build_fetch_demonstration(load_object(name), load_robot("fetch"), name=f"{name}-fetch")
    with ServiceClient(url) as client:
        return post_demonstration(client, demo, description="benchmarks.identify_fetch")


def trial_body(models: list[int], obj: str, seed: int, policy: str) -> dict[str, Any]:
    return {
        "kind": "identify-then-manipulate",
        "models": models,
        "scene_object": obj,
        "policy": policy,
        "max_actions": MAX_ACTIONS,
        "start": "tool-in-view",
        "goal": "placed",
        "structure": "slide-slide",
        "noise": {"profile": "realistic"},
        "seed": seed,
    }


def row_of(trial: dict[str, Any], costs_s: dict[int, dict[str, float]]) -> dict[str, Any]:
    """One finished trial's figures (see the module docstring)."""
    result = trial.get("result") or {}
    found = result.get("identification") or {}
    actions = [a["action"] for a in found.get("actions", [])]
    steps = [s["action"] for s in result.get("steps", [])]
    identified = found.get("identified_model_id")
    cost = costs_s.get(identified or trial["models"][0], {})
    ran = actions + steps
    return {
        "object": trial["scene_object"],
        "seed": trial["seed"],
        "policy": trial["policy"],
        "correct": bool(found.get("correct")),
        "actions": len(actions),
        # Head views' looks (decision 0051), counted among the actions.
        "looks": sum(a in LOOKS for a in actions),
        "stop_reason": found.get("stop_reason"),
        "out_of_place": result.get("tool_out_of_stand") is not False,
        "grasp_lift": bool(found.get("correct"))
        and result.get("outcome") == "succeeded"
        and "grasp" in ran
        and "lift" in ran,
        "robot_s": sum(cost.get(a, 0.0) for a in ran),
        "reason": result.get("reason"),
        "ran": ran,
    }


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    from planner.intervals import wilson_interval_95

    n = len(rows)

    def rate(key: str) -> dict[str, Any]:
        k = sum(bool(r[key]) for r in rows)
        lo, hi = wilson_interval_95(k, n)
        return {"k": k, "n": n, "rate": k / n if n else 0.0, "wilson95": [lo, hi]}

    return {
        "accuracy": rate("correct"),
        "mean_actions": sum(r["actions"] for r in rows) / max(1, n),
        "mean_looks": sum(r["looks"] for r in rows) / max(1, n),
        "out_of_place": rate("out_of_place"),
        "identify_grasp_lift": rate("grasp_lift"),
        "mean_robot_s": sum(r["robot_s"] for r in rows) / max(1, n),
        "misses": [
            {k: r[k] for k in ("object", "seed", "ran", "reason")}
            for r in rows
            if not r["correct"] or not r["grasp_lift"]
        ],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.identify_fetch", description=__doc__
    )
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("atg-output/identify-fetch"))
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds: must be >= 1")
    import httpx

    from sim_worker.remote.local import LocalStack

    started = time.monotonic()
    with LocalStack(args.out) as local:
        local.start_service().close()
        with ProcessPoolExecutor(max_workers=2) as pool:
            ids = list(pool.map(build_model, [local.url] * len(args.objects), args.objects))
        built_s = time.monotonic() - started
        print(f"# models {ids} built in {built_s:.0f} s", file=sys.stderr)
        http = httpx.Client(base_url=local.url, timeout=30)
        costs_s = {
            m: {a["name"]: a["time_cost_s"] for a in http.get(f"/models/{m}").json()["actions"]}
            for m in ids
        }
        trial_ids = []
        for seed in range(args.seeds):
            for obj in args.objects:
                for policy in args.policies:
                    r = http.post("/trials", json=trial_body(ids, obj, seed, policy))
                    r.raise_for_status()
                    trial_ids.append(int(r.json()["id"]))
        worker = local.start(
            "run", "--service", local.url, "--workers", str(args.workers), "--exit-when-idle",
            "--out", str(args.out / "worker"),
        )  # fmt: skip
        worker.wait()
        trials = [http.get(f"/trials/{t}").json() for t in trial_ids]
    rows = [row_of(t, costs_s) for t in trials]
    for row in rows:
        print(
            f"# {row['policy']} {row['object']} seed {row['seed']}: correct {row['correct']}, "
            f"{row['actions']} actions ({row['stop_reason']}), ran {row['ran']}, "
            f"out of place {row['out_of_place']}, reason {row['reason']}",
            file=sys.stderr,
        )
    by_policy = {p: summary([r for r in rows if r["policy"] == p]) for p in args.policies}
    out: dict[str, Any] = {
        "benchmark": "identify_fetch",
        "robot": "fetch",
        "profile": "realistic",
        "objects": args.objects,
        "seeds": args.seeds,
        "candidates": len(ids),
        "policies": by_policy,
        "wall_s": round(time.monotonic() - started, 1),
    }
    if {"entropy", "random"} <= set(by_policy):
        random_actions = by_policy["random"]["mean_actions"]
        out["actions_ratio_entropy_to_random"] = (
            by_policy["entropy"]["mean_actions"] / random_actions if random_actions else None
        )
    print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

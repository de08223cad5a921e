"""The Fetch's models funnel (issue 26 items 3 and 6, decision 0049), through the service.

`python -m benchmarks.grasp_funnel [--objects a,b] [--seeds N] [--profile realistic]`: starts
its own service (SQLite in --out) and --workers local workers (`atg-worker run`, niced), builds
each library object's Fetch model with its funnel (`build_fetch_demonstration(...,
funnel_profile=profile)`, as `demo-build --robot fetch --noise-profile PROFILE` does), checks
that the service plans slide, funnel, grasp, lift, place for it (POST /models/{id}/plan,
funnel-slide-funnel), then
queues grasp trials (tool-in-view to placed, the profile, seeds F..F+N-1) twice per seed: one
funnel-slide-funnel (slide, funnel, grasp, lift, place) and one slide-slide (slide, grasp,
lift, place). The model's trials run at the funnel's resolution either way, so the two plans of
one seed make the same slide.

Per object and in total, from the trials' results (GET /trials/{id}):
- X-Y error at pregrasp, ground truth (evaluation only: the true hand relative to the true
  tool against the same at the model's pregrasp aspect), cm: after the slide alone (the funnel
  step's `start_error_xy_cm`: the same slide as the slide-slide trial's) and after the funnel
  (`error_xy_cm`); mean and median.
- The funnel: converged (its own ε-test), iterations (median of the converged), false
  convergences (converged, but more than the pregrasp's ε-region, 1 cm, off by ground truth;
  and beside it more than the 2 mm ring its ε was calibrated on).
- Grasp-lift-hold (grasped, lifted, not dropped) and placed, with the funnel and without.
Rates carry Wilson 95 % intervals. Trials are queued seed by seed across the objects; with
--budget-s the run stops waiting then and summarises the trials done (`trials_done` of
`trials_queued`); `--pool DB...` summarises earlier runs' SQLite files together. The last line
printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.intervals import wilson_interval_95
from planner.noise_profile import PROFILES
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.local import LocalStack, console_script

#: The issue's targets (realistic, fetch).
INTO_PREGRASP_TARGET = 0.95
FUNNEL_ERROR_TARGET_CM = 0.5
BELOW_SLIDE_TARGET = 0.70
FALSE_CONVERGENCE_TARGET = 0.02
#: The pregrasp's ε-region (fetch_demonstration.PREGRASP_EPSILON_M) and the ε ring, cm.
EPSILON_REGION_CM = 1.0
RING_CM = 0.2
POLL_S = 2.0


def _rate(k: int, n: int) -> dict[str, Any]:
    low, high = wilson_interval_95(k, n) if n else (0.0, 1.0)
    return {"k": k, "n": n, "rate": round(k / n, 4) if n else None,
            "wilson95": [round(low, 4), round(high, 4)]}  # fmt: skip


def build_models(client: ServiceClient, objects: list[str], profile: str) -> dict[str, int]:
    """Each object's Fetch model with its funnel, posted; {object: model id}. Each model's
    funnel-slide-funnel plan is checked to be slide, funnel, grasp, lift, place."""
    from planner.objects import load_object
    from sim_worker.robots import load_robot
    from sim_worker.trial.demonstration import post_demonstration
    from sim_worker.trial.fetch_demonstration import build_fetch_demonstration

    robot = load_robot("fetch")
    ids = {}
    for name in objects:
        t0 = time.perf_counter()
        demo = build_fetch_demonstration(
            load_object(name), robot, name=f"{name}-fetch", funnel_profile=PROFILES[profile]
        )
        model_id = post_demonstration(client, demo, "benchmarks.grasp_funnel")
        plan = client.plan(model_id, "placed", "funnel-slide-funnel", "tool-in-view")
        kinds = [s.kind for s in plan.steps]
        if kinds != ["slide", "funnel", "grasp", "lift", "place"]:
            raise SystemExit(f"{name}: the service planned {kinds}")
        print(json.dumps({"object": name, "model_id": model_id, "plan": kinds,
                          "build_s": round(time.perf_counter() - t0, 1)}), flush=True)  # fmt: skip
        ids[name] = model_id
    return ids


def queue(client: ServiceClient, ids: dict[str, int], seeds: range, profile: str) -> list[int]:
    """Two grasp trials per object and seed (funnel-slide-funnel, slide-slide); their ids."""
    trials = []
    # seed by seed across the objects, so a run cut short by --budget-s has them all alike
    for seed in seeds:
        for model_id in ids.values():
            for structure in ("funnel-slide-funnel", "slide-slide"):
                body = {"kind": "grasp", "model_id": model_id, "start": "tool-in-view",
                        "goal": "placed", "structure": structure, "seed": seed,
                        "noise": {"profile": profile}, "max_attempts": 1}  # fmt: skip
                trials.append(client.create_trial(body).id)
    return trials


def wait(client: ServiceClient, trial_ids: list[int], deadline: float) -> list[Any]:
    """Poll until every trial has a result, or time.monotonic() passes `deadline`; the trials
    that have one (GET /trials/{id}), in queue order."""
    pending, done = list(trial_ids), {}
    while pending and time.monotonic() < deadline:
        time.sleep(POLL_S)
        for i in list(pending):
            t = client.get_trial(i)
            if t.result is not None or t.status in ("failed", "dead"):
                done[i] = t
                pending.remove(i)
    return [done[i] for i in trial_ids if i in done]


def _grasp_ok(t: Any) -> tuple[bool, bool]:
    g = t.result.grasp if t.result is not None else None
    if g is None:
        return False, False
    return bool(g.grasped and g.lifted and not g.dropped), bool(g.placed)


def summarise(trials: list[Any]) -> dict[str, Any]:
    """The figures of the module docstring over `trials`."""
    funnel = [t for t in trials if t.structure == "funnel-slide-funnel"]
    plain = [t for t in trials if t.structure == "slide-slide"]
    steps = [s for t in funnel if t.result for s in t.result.steps if s.kind == "funnel"]
    slide = [s.start_error_xy_cm for s in steps if s.start_error_xy_cm is not None]
    after = [s.error_xy_cm for s in steps if s.error_xy_cm is not None]
    conv = [s for s in steps if s.converged]
    false_region = sum(
        1 for s in conv if s.error_xy_cm is not None and s.error_xy_cm > EPSILON_REGION_CM
    )
    false_ring = sum(1 for s in conv if s.error_xy_cm is not None and s.error_xy_cm > RING_CM)
    out: dict[str, Any] = {
        "funnels": len(steps),
        "converged": _rate(len(conv), len(funnel)),
        "iterations_median_converged": float(np.median([s.iterations for s in conv]))
        if conv else None,
        "slide_error_xy_cm_mean": round(float(np.mean(slide)), 4) if slide else None,
        "slide_error_xy_cm_median": round(float(np.median(slide)), 4) if slide else None,
        "funnel_error_xy_cm_mean": round(float(np.mean(after)), 4) if after else None,
        "funnel_error_xy_cm_median": round(float(np.median(after)), 4) if after else None,
        "false_convergences_over_1cm": _rate(false_region, len(conv)),
        "false_convergences_over_2mm": _rate(false_ring, len(conv)),
    }  # fmt: skip
    if slide and after:
        out["funnel_below_slide"] = round(1.0 - float(np.mean(after)) / float(np.mean(slide)), 4)
    for name, group in (("with_funnel", funnel), ("without_funnel", plain)):
        held = [_grasp_ok(t) for t in group]
        out[f"grasp_lift_hold_{name}"] = _rate(sum(h for h, _ in held), len(group))
        out[f"placed_{name}"] = _rate(sum(p for _, p in held), len(group))
        out[f"succeeded_{name}"] = _rate(
            sum(1 for t in group if t.result and t.result.outcome == "succeeded"), len(group)
        )
    return out


def pooled(databases: list[str]) -> None:
    """The summary over the trials of earlier runs' SQLite files (their stored results, as GET
    /trials/{id} serves them; an object's structure and seed counted once, from the first file
    that ran it), per object by the model's name `<object>-fetch`."""
    import sqlite3
    from types import SimpleNamespace

    from planner.contract.trials import TrialResultOut

    trials: list[Any] = []
    names: dict[str, list[Any]] = {}
    seen = set()
    for path in databases:
        with sqlite3.connect(path) as db:
            models = dict(db.execute("select id, name from models"))
            rows = db.execute("select model_id, structure, seed, result from trials")
            for model_id, structure, seed, result in rows:
                name = models[model_id].removesuffix("-fetch")
                if result is None or (name, structure, seed) in seen:
                    continue  # not run, or run by an earlier database: counted once
                seen.add((name, structure, seed))
                names.setdefault(name, [])
                trial = SimpleNamespace(
                    structure=structure, result=TrialResultOut.model_validate_json(result)
                )
                names[name].append(trial)
                trials.append(trial)
    rows_out = {name: summarise(group) for name, group in sorted(names.items())}
    for name, row in rows_out.items():
        print(json.dumps({"object": name, **row}), flush=True)
    print(json.dumps({"benchmark": "grasp_funnel", "pooled": databases,
                      "trials_done": len(trials), "total": summarise(trials),
                      "per_object": rows_out}))  # fmt: skip


def main() -> None:
    from planner.objects import library_names

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", default=",".join(library_names()))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0, help="seeds first..first+N-1 (0)")
    p.add_argument("--profile", default="realistic", choices=sorted(PROFILES))
    p.add_argument("--out", default="atg-output/grasp-funnel")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (1)")
    p.add_argument(
        "--budget-s", type=float, default=1e9,
        help="stop waiting after this long and summarise the trials done (the rest are said)",
    )  # fmt: skip
    p.add_argument("--pool", nargs="+", metavar="DB", help="summarise earlier runs' atg.db only")
    args = p.parse_args()
    if args.pool:
        pooled(args.pool)
        return
    objects = args.objects.split(",")
    started = time.monotonic()
    out = Path(args.out)
    with LocalStack(out) as local:
        client = local.start_service()
        ids = build_models(client, objects, args.profile)
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        trial_ids = queue(client, ids, seeds, args.profile)
        with (out / "worker.log").open("wb") as log:
            worker = subprocess.Popen(
                ["nice", "-n", "10", console_script("atg-worker"), "run", "--service", local.url,
                 "--workers", str(args.workers), "--exit-when-idle", "--out", str(out / "worker")],
                env=local.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
            )  # fmt: skip
        try:
            trials = wait(client, trial_ids, started + args.budget_s)
        finally:
            # its own session: the worker processes it spawned stop with it
            os.killpg(worker.pid, signal.SIGTERM)
            worker.wait(timeout=30)
        by_model = {v: k for k, v in ids.items()}
        rows: dict[str, Any] = {}
        for name in objects:
            mine = [t for t in trials if by_model[t.model_id] == name]
            rows[name] = summarise(mine)
            print(json.dumps({"object": name, **rows[name]}), flush=True)
        total = summarise(trials)
    print(json.dumps({"benchmark": "grasp_funnel", "profile": args.profile,
                      "seeds": [seeds.start, seeds.stop - 1], "objects": objects,
                      "trials_queued": len(trial_ids),
                      "trials_done": len(trials), "wall_s": round(time.monotonic() - started, 1),
                      "total": total, "per_object": rows}))  # fmt: skip


if __name__ == "__main__":
    main()

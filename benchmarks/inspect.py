"""The inspect benchmark on the Fetch: can the robot tell the look-alikes apart once it lifts
them, where their standing views cannot?

Per library object, its demonstration (the model build's seed) and N trials under the
`realistic` profile's draws (placement jitter, encoder and camera-calibration errors,
depth, RGB and load-cell noise) run: a standing view (the arm parked), then pregrasp, grasp,
lift, inspect (sim_worker/actions/inspect.py), and place. Each trial's readings are classified
against every object's demonstration, under a uniform prior, in two ways:
- standing: the keypoint likelihood of the standing view under each object's demonstrated
  standing view (sim_worker/vision/likelihood.py, as the identify trials' filter does);
- inspection: the posterior of the inspection's signature (planner/inspection.py);
- both: the two likelihoods multiplied, as a Bayes filter that saw both would.
Ground truth judges only the place (upright where it stood, as the grasp trials do). The head
camera renders at VGA (640 x 480, the Carmine's depth resolution): at QVGA the awl's needle
shows too few points to measure. The last line printed is one JSON object; `--figure PATH`
draws the three confusion matrices and the demonstrations' inspect views.

    python -m benchmarks.inspect [--trials N] [--objects ...] [--processes 2] [--figure PATH]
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

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

OBJECTS = ("screwdriver", "awl", "chisel", "hex-driver", "tin-blue", "tin-red")
WIDTH_PX, HEIGHT_PX = 640, 480
METHODS = ("standing", "inspection", "both")


def _sequence(scene: Any, obj: Any, seed: int, profile: Any) -> dict[str, Any]:
    """One standing view, then pregrasp, grasp, lift, inspect and place on `scene`."""
    from sim_worker.actions.grasp import grasp, pregrasp
    from sim_worker.actions.inspect import inspect
    from sim_worker.actions.lift import lift
    from sim_worker.actions.place import place
    from sim_worker.sim.fetch_servo import HeadView
    from sim_worker.sim.sensor import draw_trial_errors
    from sim_worker.trial.assets import TARGET_KEYPOINTS
    from sim_worker.trial.grasp_trial import stands_where_it_rested
    from sim_worker.vision.observation import observe
    from sim_worker.vision.target import as_target

    scene.reset(draw_trial_errors(profile, seed, len(scene.qpos_index)))
    rest = scene.truth_tool_rest_pos_m()
    standing = as_target(observe(HeadView(scene), with_truth=False), TARGET_KEYPOINTS)
    row: dict[str, Any] = {"seed": seed, "standing": standing, "signature": None, "frames": ()}
    outcome, target = pregrasp(scene, obj)
    if outcome.ok and target is not None:
        outcome = grasp(scene, target, free=obj.rests_on == "table")
    grasp_pose, grasp_rotation = scene.believed_hand()
    fingers = scene.finger_positions_m()
    empty_n = outcome.readings.get("empty_load_n", 0.0)
    if outcome.ok:
        outcome = lift(scene, obj, empty_n)
    if outcome.ok:
        seen = inspect(scene, obj, empty_n)
        row["signature"], row["frames"] = seen.signature, seen.frames
        outcome = seen.outcome
        if outcome.ok:
            outcome = place(scene, obj, grasp_pose, fingers, grasp_rotation)
            row["robot_placed"] = outcome.ok
    row["reason"] = outcome.reason
    row["placed"] = stands_where_it_rested(scene, rest)
    return row


def run_object(name: str, trials: int) -> dict[str, Any]:
    """The demonstration and N trials of one object in this process (its own scenes)."""
    from planner.noise_profile import REALISTIC
    from planner.objects import load_object
    from sim_worker.sim.fetch_scene import FetchScene
    from sim_worker.sim.fetch_world import load_fetch
    from sim_worker.trial.demonstration import BUILD_SEED_BASE

    obj, fetch = load_object(name), load_fetch()
    scene = FetchScene(obj, fetch, REALISTIC, WIDTH_PX, HEIGHT_PX)
    # The demonstration reads with the robot's own sensor, as on a real robot (an ideal-world
    # reading is 2 mm wider: the depth's edge noise drops the outermost pixels), on a draw of
    # its own, apart from every trial's.
    demo = _sequence(scene, obj, BUILD_SEED_BASE, REALISTIC)
    cpu0 = time.process_time()
    rows = []
    for seed in range(trials):
        row = _sequence(scene, obj, seed, REALISTIC)
        row["frames"] = ()  # only the demonstration's views are drawn
        rows.append(row)
    scene.close()
    cpu_ms = 1000.0 * (time.process_time() - cpu0) / trials
    return {"object": name, "demo": demo, "rows": rows, "cpu_ms_per_trial": cpu_ms}


def _standing_posterior(row: dict[str, Any], demos: dict[str, Any]) -> dict[str, float]:
    from sim_worker.vision.likelihood import observation_likelihoods

    p = observation_likelihoods(row["standing"], {n: d["standing"] for n, d in demos.items()})
    total = sum(p.values())
    return {n: v / total for n, v in p.items()}


def _inspection_posterior(row: dict[str, Any], demos: dict[str, Any]) -> dict[str, float] | None:
    from planner.inspection import posterior

    if row["signature"] is None:
        return None
    return posterior(row["signature"], {n: d["signature"] for n, d in demos.items()})


def _posterior(row: dict[str, Any], demos: dict[str, Any], method: str) -> dict[str, float] | None:
    """The posterior of one method; "both" is the Bayes filter's product of the two readings'
    likelihoods (independent sensors)."""
    if method == "standing":
        return _standing_posterior(row, demos)
    seen = _inspection_posterior(row, demos)
    if method == "inspection" or seen is None:
        return seen
    standing = _standing_posterior(row, demos)
    joint = {n: standing[n] * seen[n] for n in demos}
    total = sum(joint.values())
    return {n: v / total for n, v in joint.items()} if total > 0.0 else None


def confusion(results: list[dict[str, Any]], method: str) -> dict[str, Any]:
    """The confusion counts {true: {chosen: n}} (chosen: the posterior's argmax; "none" when
    the inspection read nothing), the accuracy and the mean posterior on the true object."""
    demos = {r["object"]: r["demo"] for r in results}
    names = list(demos)
    table = {n: dict.fromkeys([*names, "none"], 0) for n in names}
    right, on_truth, n_rows = 0, 0.0, 0
    for result in results:
        for row in result["rows"]:
            post = _posterior(row, demos, method)
            n_rows += 1
            if post is None:
                table[result["object"]]["none"] += 1
                continue
            chosen = max(post, key=lambda k: post[k])
            table[result["object"]][chosen] += 1
            right += chosen == result["object"]
            on_truth += post[result["object"]]
    return {
        "counts": table,
        "accuracy": right / max(1, n_rows),
        "mean_p_true": on_truth / max(1, n_rows),
    }


def draw(results: list[dict[str, Any]], tables: dict[str, Any], path: Path) -> Path:
    """The three confusion matrices and each demonstration's last inspect view, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["object"] for r in results]
    fig = plt.figure(figsize=(16, 8))
    grid = fig.add_gridspec(2, 6, height_ratios=[2.2, 1.0])
    thirds = [grid[0, 0:2], grid[0, 2:4], grid[0, 4:6]]
    for cell, method in zip(thirds, METHODS, strict=True):
        ax = fig.add_subplot(cell)
        counts = np.array([[tables[method]["counts"][t][c] for c in names] for t in names])
        ax.imshow(counts, cmap="Blues", vmin=0)
        for i, j in np.ndindex(counts.shape):
            ax.text(j, i, str(counts[i, j]), ha="center", va="center", fontsize=9)
        ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_xlabel("chosen")
        ax.set_ylabel("true object")
        ax.set_title(f"{method}: accuracy {tables[method]['accuracy']:.0%}", fontsize=10)
    for k, result in enumerate(results[:6]):
        ax = fig.add_subplot(grid[1, k])
        frames = result["demo"]["frames"]
        if frames:
            ax.imshow(frames[-1][150:330, 230:410])  # the band is centred: its tip
        ax.set_title(result["object"], fontsize=9)
        ax.axis("off")
    fig.suptitle("The Fetch: look-alikes told apart by lifting and turning them (realistic)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.inspect", description=__doc__)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    parser.add_argument("--processes", type=int, default=2, choices=(1, 2))
    parser.add_argument("--figure", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials: must be >= 1")
    if len(args.objects) < 2:
        parser.error("--objects: at least two, to tell apart")
    import mujoco

    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        results = list(pool.map(run_object, args.objects, [args.trials] * len(args.objects)))
    tables = {m: confusion(results, m) for m in METHODS}
    for result in results:
        for row in result["rows"]:
            sig = row["signature"]
            widths = None if sig is None else [round(1000 * v.width_m, 2) for v in sig.views]
            print(
                f"# {result['object']} seed {row['seed']}: widths_mm {widths}, "
                f"placed {row['placed']} ({row['reason']})",
                file=sys.stderr,
            )
    if args.figure is not None:
        print(f"# figure: {draw(results, tables, args.figure)}", file=sys.stderr)
    placed = {r["object"]: sum(bool(row["placed"]) for row in r["rows"]) for r in results}
    print(
        json.dumps(
            {
                "benchmark": "inspect",
                "robot": "fetch",
                "profile": "realistic",
                "mujoco": mujoco.__version__,
                "trials_per_object": args.trials,
                **tables,
                "placed_after_inspection": placed,
                "cpu_ms_per_trial": {r["object"]: round(r["cpu_ms_per_trial"]) for r in results},
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

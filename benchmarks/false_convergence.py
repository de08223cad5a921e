"""False-convergence harness: how often the funnel's ε-test passes with the hand off the pose.

    python -m benchmarks.false_convergence [--grid-size 9] [--half-range-m 0.06]
        [--profile ideal|realistic] [--aspects hand-beside-tool pregrasp]
        [--kinds object relative] [--max-iterations 200]

In process, one scene (320x240, kinematic moves), probe-gn as the worker runs it: per aspect the
target observed at the demonstrated joints with the object at its nominal place, then the ε
thresholds, J_v and static keypoints calibrated at the aspect and on a ring of its ε radius
(proprioception + IK, `benchmarks.servo.calibrate`). Then a grid of `grid_size` x `grid_size`
X-Y offsets over [-half_range_m, half_range_m]^2 (the region-of-attraction grid of
`planner.paper`; 9 cells per side are every other cell of the paper's 17):
- object: the tool stand moved by the offset, the arm at the aspect's joints;
- relative: the hand moved by the offset from the aspect (IK), the object in place.
A false convergence is a funnel whose ε-test passed with the hand more than
`planner.paper.false_convergence_bound_m(aspect)` from the demonstrated pose relative to the tool
(3-D, ground truth: read here only to evaluate). `--profile realistic` adds the realistic
profile's per-frame sensor noise (depth and RGB, with per-cell lighting) to every frame the
funnel and the calibration see.
The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from benchmarks.servo import NoisyScene, calibrate, hand_offset_q
from planner.noise_profile import PROFILES
from planner.paper import DEFAULT_HALF_RANGE_M, false_convergence_bound_m, grid_axis_m
from sim_worker.servo import FunnelConfig, run_funnel
from sim_worker.sim.ik import ArmIk
from sim_worker.sim.scene import ARM_JOINT_NAMES, READY_Q, Scene
from sim_worker.vision.keypoints import detect
from sim_worker.vision.target import ServoTarget, target_from_keypoints

ASPECTS = ("hand-beside-tool", "pregrasp")
KINDS = ("object", "relative")


def observe(scene: Any) -> ServoTarget:
    rgb, depth = scene.render_rgbd()
    return target_from_keypoints(detect(rgb, depth, background_depth_m=scene.table_depth_m()), rgb)


def run_grid(
    scene: Scene,
    sensed: Any,
    ik: ArmIk,
    aspect: str,
    q_aspect: np.ndarray,
    kind: str,
    axis_m: np.ndarray,
    max_iterations: int,
    seed: int,
) -> dict[str, Any]:
    scene.reset(q_arm=q_aspect)
    if isinstance(sensed, NoisyScene):
        sensed.reseed(seed)
    target = observe(sensed)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    cal = calibrate(sensed, target, ik, q_aspect)
    config = FunnelConfig(epsilon=cal.epsilon)
    bound = false_convergence_bound_m(aspect)
    cells: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for n, (dy, dx) in enumerate((y, x) for y in axis_m for x in axis_m):
        if kind == "object":
            scene.reset(object_offset_m=(float(dx), float(dy)), q_arm=q_aspect)
        else:
            scene.reset(q_arm=q_aspect)
            pos, rot = ik.forward(q_aspect)
            solved = ik.solve(pos + np.array([dx, dy, 0.0]), rot, q_aspect)
            if not solved.converged:
                cells.append({"dx": float(dx), "dy": float(dy), "reachable": False})
                continue
            scene.reset(q_arm=solved.q)
        if isinstance(sensed, NoisyScene):
            sensed.reseed(seed + 1 + n)
        start_cm = 100.0 * float(np.linalg.norm(scene.hand_relative_to_tool_m() - truth))
        result = run_funnel(
            sensed, target, jacobian=cal.jacobian, static=cal.static, mode="probe-gn",
            max_iterations=max_iterations, config=config,
        )  # fmt: skip
        error_cm = 100.0 * float(np.linalg.norm(scene.hand_relative_to_tool_m() - truth))
        cells.append(
            {
                "dx": round(float(dx), 4),
                "dy": round(float(dy), 4),
                "reachable": True,
                "converged": bool(result.converged),
                "false": bool(result.converged and error_cm > 100.0 * bound),
                "start_error_cm": round(start_cm, 3),
                "error_cm": round(error_cm, 3),
                "iterations": int(result.iterations),
                "diverged": bool(getattr(result, "diverged", False)),
                "max_excursion_cm": round(
                    100.0 * float(getattr(result, "max_excursion_m", 0.0)), 3
                ),
                "reason": result.reason,
            }
        )
    return summarise(aspect, kind, cells, bound, time.perf_counter() - t0, cal.epsilon)


def summarise(
    aspect: str, kind: str, cells: list[dict[str, Any]], bound: float, wall_s: float, eps: Any
) -> dict[str, Any]:
    run = [c for c in cells if c["reachable"]]
    conv = [c for c in run if c["converged"]]
    false = [c for c in conv if c["false"]]
    within = [c for c in run if c["error_cm"] <= 100.0 * bound]
    beyond = [c["error_cm"] - c["start_error_cm"] for c in run]
    return {
        "aspect": aspect,
        "kind": kind,
        "cells": len(run),
        "unreachable": len(cells) - len(run),
        "converged": len(conv),
        "false_convergences": len(false),
        "false_convergence_rate": round(len(false) / len(conv), 4) if conv else None,
        "true_convergences": len(conv) - len(false),
        "convergence_rate": round(len(conv) / len(run), 4) if run else None,
        # cells whose hand ended within the bound, whatever the ε-test said
        "ended_within_bound": len(within),
        "converged_error_cm_mean": round(float(np.mean([c["error_cm"] for c in conv])), 3)
        if conv
        else None,
        "diverged": sum(c["diverged"] for c in run),
        "max_excursion_cm": max((c["max_excursion_cm"] for c in run), default=0.0),
        "max_end_beyond_start_cm": round(max(beyond, default=0.0), 3),
        "epsilon_residual_px": round(float(eps.residual_px), 3),
        "wall_s": round(wall_s, 1),
        "false_cells": [[c["dx"], c["dy"], c["error_cm"]] for c in false],
        "cell_list": cells,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="benchmarks.false_convergence", description=__doc__)
    parser.add_argument("--grid-size", type=int, default=9)
    parser.add_argument("--half-range-m", type=float, default=None)
    parser.add_argument("--profile", default="ideal", choices=sorted(PROFILES))
    parser.add_argument("--aspects", nargs="+", default=list(ASPECTS), choices=ASPECTS)
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    parser.add_argument("--max-iterations", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cells-out", default=None, help="write every cell's outcome (JSON)")
    args = parser.parse_args(argv)

    scene = Scene(320, 240, physics=False)
    profile = PROFILES[args.profile]
    sensed: Any = scene if args.profile == "ideal" else NoisyScene(scene, profile, args.seed)
    ik = ArmIk(scene.model, "grasp", ARM_JOINT_NAMES)
    aspects = {
        "hand-beside-tool": READY_Q.copy(),
        "pregrasp": hand_offset_q(ik, READY_Q, 0.0, 0.07),
    }
    out: dict[str, Any] = {"profile": args.profile, "grid_size": args.grid_size, "runs": []}
    cells_by_run: dict[str, Any] = {}
    t0 = time.perf_counter()
    for aspect in args.aspects:
        half = args.half_range_m if args.half_range_m is not None else DEFAULT_HALF_RANGE_M[aspect]
        axis = grid_axis_m(half, args.grid_size)
        for kind in args.kinds:
            stats = run_grid(
                scene, sensed, ik, aspect, aspects[aspect], kind, axis, args.max_iterations,
                args.seed,
            )  # fmt: skip
            cell_list = stats.pop("cell_list")
            print(json.dumps({k: v for k, v in stats.items() if k != "false_cells"}), flush=True)
            out["runs"].append(stats)
            cells_by_run[f"{aspect}/{kind}"] = cell_list
    runs = out["runs"]
    conv = sum(r["converged"] for r in runs)
    false = sum(r["false_convergences"] for r in runs)
    out["converged"] = conv
    out["false_convergences"] = false
    out["false_convergence_rate"] = round(false / conv, 4) if conv else None
    out["cells"] = sum(r["cells"] for r in runs)
    out["convergence_rate"] = round(conv / out["cells"], 4) if out["cells"] else None
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    scene.close()
    if args.cells_out:
        with open(args.cells_out, "w") as f:
            json.dump(cells_by_run, f)
    print(json.dumps(out))


if __name__ == "__main__":
    main()

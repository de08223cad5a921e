"""The Fetch's region of attraction of its pregrasp aspect: the paper's grid, on the Fetch.

    python -m benchmarks.roa_fetch [--noise-profile realistic] [--grid-size 9]
                                   [--half-range-m 0.04] [--max-iterations 300]
                                   [--object screwdriver] [--figure PATH]

The aspect is the Fetch funnel's (sim_worker/trial/fetch_funnel.py, decision 0047): built once
under the profile with the build's own errors (seed BUILD_SEED_BASE), at 640x480. Each cell of
the grid is one trial, seeded by its index under the profile (its own placement jitter, encoder
offsets, camera-pose error, lighting and frame noise): the open-loop pregrasp, then the hand set
up at the cell's X-Y offset from the aspect's pose relative to the tool (the set-up reads ground
truth, as the torso's grids' set-ups do; the funnel does not), then the funnel (probe-gn with
the aspect's J_v, static keypoints and ε; cap --max-iterations).

Per cell: converged (the funnel's own ε-test), iterations, the final X-Y and 3-D error against
the aspect's pose relative to the tool (ground truth, evaluation only). The radius is the
torso grids' estimate (service.experiments.summary.roa_radius: the converged cells 4-connected
to the centre, up to the nearest cell that is not); the accurate radius counts only cells that
converged within ACCURACY_TOLERANCE_CM in X-Y and did not converge falsely (3-D error beyond
planner.paper.false_convergence_bound_m("pregrasp")). One process, one core. The last line
printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.noise_profile import PROFILES
from planner.objects import load_object
from planner.paper import cell_spacing_m, false_convergence_bound_m, grid_axis_m
from service.experiments.plots import heatmap
from service.experiments.summary import roa_radius
from sim_worker.actions.grasp import pregrasp
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_servo import FetchServoBody
from sim_worker.sim.fetch_world import load_fetch
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.demonstration import BUILD_SEED_BASE
from sim_worker.trial.fetch_funnel import (
    FUNNEL_HEIGHT_PX,
    FUNNEL_WIDTH_PX,
    FunnelAspect,
    build_pregrasp_aspect,
    move_hand_by,
    run_pregrasp_funnel,
)

ASPECT = "pregrasp"
#: The accurate radius's X-Y tolerance, cm: the torso grids' (roa_summary's default).
ACCURACY_TOLERANCE_CM = 1.0
CM_PER_M = 100.0


def hand_to_tool_m(scene: FetchScene) -> np.ndarray:
    """The true hand relative to the true tool (3,) m: evaluation and set-up only."""
    return scene.truth_hand_pos_m() - scene.truth_tool_pos_m()


def cell(
    scene: FetchScene,
    aspect: FunnelAspect,
    seed: int,
    offset_m: np.ndarray,
    demonstrated_m: np.ndarray,
    max_iterations: int,
) -> dict[str, Any]:
    """One cell's trial (module docstring); offset_m (3,) m in the table plane."""
    scene.reset(draw_trial_errors(scene.profile, seed, len(scene.qpos_index)))
    outcome, _ = pregrasp(scene, scene.obj)
    body = FetchServoBody(scene)  # one body a trial: its carried sag is the trial's
    # The set-up: the true hand to the aspect's pose relative to the true tool, plus the offset.
    # The believed hand is moved by the true difference (the encoders' error is a near-constant
    # offset here, so the true hand lands within a millimetre of where it is sent).
    move_hand_by(body, demonstrated_m + offset_m - hand_to_tool_m(scene))
    start_m = hand_to_tool_m(scene) - demonstrated_m
    result = run_pregrasp_funnel(body, aspect, max_iterations)
    error_m = hand_to_tool_m(scene) - demonstrated_m
    return {
        "pregrasp_ok": outcome.ok,
        "converged": bool(result.converged),
        "stop": str(result.stop),
        "iterations": int(result.iterations),
        "start_error_xy_cm": round(CM_PER_M * float(np.linalg.norm(start_m[:2])), 3),
        "set_up_miss_cm": round(CM_PER_M * float(np.linalg.norm(start_m - offset_m)), 3),
        "final_error_xy_cm": round(CM_PER_M * float(np.linalg.norm(error_m[:2])), 3),
        "final_error_cm": round(CM_PER_M * float(np.linalg.norm(error_m)), 3),
    }


def grid_summary(rows: list[dict[str, Any]], axis_m: np.ndarray) -> dict[str, Any]:
    """The grid as the torso's ROA summaries give it (rows = Y), with both radii."""
    n = len(axis_m)
    spacing_m = cell_spacing_m(float(axis_m[-1]), n)
    converged = np.zeros((n, n), bool)
    accurate = np.zeros((n, n), bool)
    iterations: list[list[float | None]] = [[None] * n for _ in range(n)]
    bound_cm = CM_PER_M * false_convergence_bound_m(ASPECT)
    false_count = 0
    for r in rows:
        i, j = r["row"], r["col"]
        converged[i, j] = r["converged"]
        false = r["converged"] and r["final_error_cm"] > bound_cm
        false_count += int(false)
        accurate[i, j] = (
            r["converged"] and r["final_error_xy_cm"] <= ACCURACY_TOLERANCE_CM and not false
        )
        iterations[i][j] = float(r["iterations"]) if r["converged"] else None
    paper = roa_radius(converged, axis_m, spacing_m)
    accurate_r = roa_radius(accurate, axis_m, spacing_m)
    conv_err = [r["final_error_xy_cm"] for r in rows if r["converged"]]
    return {
        "axis_m": [float(a) for a in axis_m],
        "iterations": iterations,
        "converged": converged.tolist(),
        "accurate": accurate.tolist(),
        "radius_m": paper.radius_m,
        "radius_saturated": paper.saturated,
        "accurate_radius_m": accurate_r.radius_m,
        "accurate_radius_saturated": accurate_r.saturated,
        "accuracy_tolerance_cm": ACCURACY_TOLERANCE_CM,
        "cells": len(rows),
        "converged_cells": int(converged.sum()),
        "false_convergences": false_count,
        "false_convergence_bound_cm": bound_cm,
        "converged_final_error_xy_cm_median": (
            round(float(np.median(conv_err)), 3) if conv_err else None
        ),
    }


def figure(summary: dict[str, Any], obj: str, profile: str) -> bytes:
    """The grid's heatmap PNG, drawn as the torso's grids are (service.experiments.plots)."""
    title = f"the Fetch's {ASPECT} ({obj}, {profile})"
    return heatmap(summary, {"params": {"aspect": title, "noise": "relative"},
                             "servo_mode": "probe-gn"})  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    import mujoco

    parser = argparse.ArgumentParser(prog="benchmarks.roa_fetch", description=__doc__)
    parser.add_argument("--noise-profile", default="realistic", choices=sorted(PROFILES))
    parser.add_argument("--grid-size", type=int, default=9)
    parser.add_argument("--half-range-m", type=float, default=0.04)
    parser.add_argument("--max-iterations", type=int, default=300)
    parser.add_argument("--object", default="screwdriver")
    parser.add_argument("--figure", type=Path, default=None, help="write the heatmap PNG here")
    args = parser.parse_args(argv)
    if args.grid_size < 3 or args.grid_size % 2 == 0:
        parser.error("--grid-size: an odd number of at least 3 (the aspect's pose is a cell)")
    profile = PROFILES[args.noise_profile]
    obj = load_object(args.object)
    scene = FetchScene(obj, load_fetch("fetch"), profile, FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX)
    t0 = time.perf_counter()
    try:
        build = draw_trial_errors(profile, BUILD_SEED_BASE, len(scene.qpos_index))
        aspect = build_pregrasp_aspect(scene, obj, build)
        demonstrated_m = hand_to_tool_m(scene)  # the build leaves the arm at the aspect
        axis_m = grid_axis_m(args.half_range_m, args.grid_size)
        rows = []
        for i, y in enumerate(axis_m):
            for j, x in enumerate(axis_m):
                seed = 1 + i * args.grid_size + j
                offset = np.array([x, y, 0.0])
                row = {"row": i, "col": j, "x_cm": round(CM_PER_M * x, 2),
                       "y_cm": round(CM_PER_M * y, 2), "seed": seed}  # fmt: skip
                row.update(cell(scene, aspect, seed, offset, demonstrated_m, args.max_iterations))
                print(json.dumps(row), flush=True)
                rows.append(row)
    finally:
        scene.close()
    summary = grid_summary(rows, axis_m)
    if args.figure is not None:
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        args.figure.write_bytes(figure(summary, args.object, profile.name))
    out = {
        "robot": "fetch",
        "object": args.object,
        "aspect": ASPECT,
        "noise_profile": profile.name,
        "mujoco": mujoco.__version__,
        "grid_size": args.grid_size,
        "half_range_cm": CM_PER_M * args.half_range_m,
        "max_iterations": args.max_iterations,
        "radius_cm": round(CM_PER_M * summary["radius_m"], 2),
        "radius_saturated": summary["radius_saturated"],
        "accurate_radius_cm": round(CM_PER_M * summary["accurate_radius_m"], 2),
        "converged_cells": summary["converged_cells"],
        "cells": summary["cells"],
        "false_convergences": summary["false_convergences"],
        "converged_final_error_xy_cm_median": summary["converged_final_error_xy_cm_median"],
        "set_up_miss_cm_max": max(r["set_up_miss_cm"] for r in rows),
        "wall_s": round(time.perf_counter() - t0, 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The servo benchmark on a robot with a gripper (`python -m benchmarks.servo --robot fetch`).

The Fetch's funnel into its pregrasp aspect (sim_worker/trial/fetch_funnel.py, decision 0047):
the aspect built once under the profile (the build's own errors, seed BUILD_SEED_BASE + SEED),
at FUNNEL_WIDTH_PX x FUNNEL_HEIGHT_PX, in one process pinned to one core (as the torso's run).

Speed: from the hand 4 mm beside the aspect, probe-gn with the aspect's J_v and the ε-test off,
`SPEED_ITERATIONS` iterations, best of `SPEED_REPEATS`; per iteration render, features, control
and the arm's move (`move_arm` to the believed joints, ramp and settle, physics on: the rest of
the wall time) in milliseconds. The torso's rate, measured in the same process by the torso's
own speed run (its kinematic scene at 320x240), is printed beside it as the baseline of a
shared machine (`fetch_to_torso_rate`).

Convergence: trials seeded 1..`CASES_PER_RADIUS` under the profile, each its own jitter, encoder
offsets, lighting and frame noise: the open-loop pregrasp, then the believed hand moved by 1, 2
and 3 cm in the table plane in a seeded direction, then the funnel (cap `FUNNEL_CAP`).
Converged means its own ε-test passed; the final error is ground truth's (evaluation only): the
true hand relative to the true tool against the same at the build's aspect, in X-Y, cm.
The last line printed is one JSON object.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from typing import Any

import numpy as np

from planner.noise_profile import NoiseProfile
from planner.objects import load_object
from sim_worker.actions.grasp import pregrasp
from sim_worker.servo import Epsilon, FunnelConfig, run_funnel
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

OBJECT = "screwdriver"
SEED = 0
SPEED_ITERATIONS = 300
SPEED_REPEATS = 3
SPEED_OFFSET_M = 0.004  # the torso's speed run starts its hand 4 mm off the aspect too
RADII_M = (0.01, 0.02, 0.03)
CASES_PER_RADIUS = 5
FUNNEL_CAP = 300


def hand_to_tool_m(scene: FetchScene) -> np.ndarray:
    """The true hand relative to the true tool (3,) m: evaluation only."""
    return scene.truth_hand_pos_m() - scene.truth_tool_pos_m()


def speed(scene: FetchScene, aspect: FunnelAspect, errors: Any) -> dict[str, float]:
    """Iterations per second of the funnel at the aspect (see the module docstring)."""
    cfg = dataclasses.replace(FunnelConfig(), epsilon=Epsilon(potential=0.0, residual_px=0.0))
    best: dict[str, float] = {}
    for _ in range(SPEED_REPEATS):
        scene.reset(errors)
        pregrasp(scene, scene.obj)  # the build's own pregrasp again: the aspect
        body = FetchServoBody(scene)
        move_hand_by(body, np.array([SPEED_OFFSET_M, 0.0, 0.0]))
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_funnel(
            body, aspect.target, jacobian=aspect.calibration.jacobian, mode="probe-gn",
            max_iterations=SPEED_ITERATIONS, config=cfg, static=aspect.calibration.static,
        )  # fmt: skip
        wall_s = time.perf_counter() - t0
        rate = result.iterations / wall_s
        if rate > best.get("iterations_per_s", 0.0):
            t = result.timings_ms
            best = {
                "width": FUNNEL_WIDTH_PX,
                "height": FUNNEL_HEIGHT_PX,
                "iterations_per_s": round(rate, 1),
                "render_ms": round(t["render"], 2),
                "features_ms": round(t["features"], 2),
                "control_ms": round(t["control"], 2),
                # the rest of the wall time: move_arm's ramp and settle (physics)
                "move_ms": round(1e3 * wall_s / result.iterations - sum(t.values()), 2),
                "iterations_per_cpu_s": round(
                    result.iterations / max(time.process_time() - c0, 1e-9), 1
                ),
            }
    return best


def sweep(
    scene: FetchScene, aspect: FunnelAspect, profile: NoiseProfile, demonstrated_m: np.ndarray
) -> list[dict[str, Any]]:
    """One row per funnel (see the module docstring); demonstrated_m (3,) m: the true hand
    relative to the true tool at the build's aspect (evaluation only)."""
    rng = np.random.default_rng(SEED)
    rows = []
    for radius_m in RADII_M:
        for case in range(CASES_PER_RADIUS):
            turn = float(rng.uniform(0.0, 2.0 * np.pi))
            scene.reset(draw_trial_errors(profile, 1 + case, len(scene.qpos_index)))
            ok, _ = pregrasp(scene, scene.obj)
            body = FetchServoBody(scene)  # one body a trial: its carried sag is the trial's
            move_hand_by(body, radius_m * np.array([np.cos(turn), np.sin(turn), 0.0]))
            start_cm = 100.0 * np.linalg.norm((hand_to_tool_m(scene) - demonstrated_m)[:2])
            t0 = time.perf_counter()
            result = run_pregrasp_funnel(body, aspect, FUNNEL_CAP)
            error_m = hand_to_tool_m(scene) - demonstrated_m
            row = {
                "offset_cm": round(100.0 * radius_m, 1), "seed": 1 + case,
                "pregrasp_ok": ok.ok, "converged": result.converged, "stop": str(result.stop),
                "iterations": result.iterations, "start_error_xy_cm": round(start_cm, 3),
                "final_error_xy_cm": round(100.0 * float(np.linalg.norm(error_m[:2])), 3),
                "final_error_cm": round(100.0 * float(np.linalg.norm(error_m)), 3),
                "wall_s": round(time.perf_counter() - t0, 1),
            }  # fmt: skip
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per offset: converged of cases, the median iterations of those converged, the final X-Y
    error's median and max (cm) over every case and its mean over the converged."""
    out: dict[str, Any] = {}
    for radius_m in RADII_M:
        cm = round(100.0 * radius_m, 1)
        mine = [r for r in rows if r["offset_cm"] == cm]
        conv = [r for r in mine if r["converged"]]
        err = [r["final_error_xy_cm"] for r in mine]
        key = f"{cm:g}cm"
        out[f"converged_{key}"] = f"{len(conv)}/{len(mine)}"
        out[f"iterations_median_{key}"] = (
            float(np.median([r["iterations"] for r in conv])) if conv else None
        )
        out[f"final_error_xy_cm_median_{key}"] = round(float(np.median(err)), 3)
        out[f"final_error_xy_cm_max_{key}"] = round(float(np.max(err)), 3)
        out[f"final_error_xy_cm_converged_mean_{key}"] = (
            round(float(np.mean([r["final_error_xy_cm"] for r in conv])), 3) if conv else None
        )
    return out


def main(robot: str, profile: NoiseProfile, speed_only: bool, torso_rate: Any) -> None:
    """The Fetch's run; torso_rate() -> the torso's speed dict, measured after the Fetch's."""
    import mujoco

    obj = load_object(OBJECT)
    scene = FetchScene(obj, load_fetch(robot), profile, FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX)
    build_errors = draw_trial_errors(profile, BUILD_SEED_BASE + SEED, len(scene.qpos_index))
    t0 = time.perf_counter()
    aspect = build_pregrasp_aspect(scene, obj, build_errors)
    demonstrated_m = hand_to_tool_m(scene)  # the build leaves the arm at the aspect
    out: dict[str, Any] = {
        "robot": robot,
        "mujoco": mujoco.__version__,
        "noise_profile": profile.name,
        "object": OBJECT,
        "aspect": "pregrasp",
        "aspect_build_s": round(time.perf_counter() - t0, 1),
        "target_keypoints": aspect.target.size,
        "static_keypoints": int(np.count_nonzero(aspect.calibration.static)),
        "epsilon_residual_px": round(aspect.calibration.epsilon.residual_px, 3),
    }
    out.update(speed(scene, aspect, build_errors))
    torso = torso_rate()
    out["torso_iterations_per_s"] = torso["iterations_per_s"]
    out["torso_iterations_per_cpu_s"] = torso["iterations_per_cpu_s"]
    out["fetch_to_torso_rate"] = round(out["iterations_per_s"] / torso["iterations_per_s"], 3)
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out), flush=True)
    if not speed_only:
        rows = sweep(scene, aspect, profile, demonstrated_m)
        out.update(summary(rows))
        out["funnel_cap"] = FUNNEL_CAP
        out["cases_per_offset"] = CASES_PER_RADIUS
        print(json.dumps(out))
    scene.close()

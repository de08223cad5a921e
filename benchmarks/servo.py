"""Servo benchmark: iteration speed, and ours (probe-gn) vs the oracle and the paper's controller.

Speed: one process pinned to one core (sched_setaffinity, cv2.setNumThreads(1)), 320x240,
probe-gn running `SPEED_ITERATIONS` iterations with the ε-test off (so it keeps iterating at the
aspect), best of `SPEED_REPEATS` runs (the machine is shared: the load average is printed with
it); per iteration: render (RGB + depth), features (ORB detect + match + filter) and control (the
maths) in milliseconds, iterations per second over the wall clock of the whole loop, and
iterations per second of this process's CPU time (load-independent).

Convergence: the hand-beside-tool aspect (the scene's READY_Q, hand ~7 cm right of the handle);
16 start offsets of the hand in the table plane, seeded, uniform in a disc of radius
`START_RADIUS_M` (inside the paper's 1.5 cm region of attraction); every controller starts from the
same 16. Ground truth (`hand_relative_to_tool_m`) is read only to report the final X-Y error.
- ours: probe-gn as the worker runs it: the J_v (and the static keypoints, the reference of the
  relative residual) measured once at the aspect by the ε calibration (7 probe moves from the
  aspect's own joints, proprioception only; `sim_worker.trial.assets.calibrate_in_place`), then
  Gauss-Newton. "ours_probe_at_start": the same controller measuring J_v by 7 probe moves at
  every start instead (counted as iterations).
- oracle: oracle-gn, J_v re-measured by finite differences in the simulator before every step
  (perturb each joint, re-observe, restore; the probes are not counted as iterations).
- paper: the paper's controller (random seeded J_v on the first run, memorised across runs,
  Broyden mu = 0.1, dtau = -c J# phi); the cap is `PAPER_CAP` iterations, not the paper's 1000,
  to keep the benchmark to a few minutes. "paper_probe_seeded": the same controller with J_v
  seeded once by probe moves at the aspect (the paper's remedy), then memorised across runs.
Convergence means the controller's own ε-test passed (what the paper counts); the true errors
are reported beside it. The last line printed is one JSON object.

`--noise-profile realistic` sends every frame (the target's, the calibration's and the funnels')
through the realistic profile's per-frame sensor model (depth and RGB noise, one lighting draw),
as benchmarks.false_convergence does; the default `ideal` is the world without error.

`--robot fetch` runs the Fetch's pregrasp funnel instead, with the torso's speed as the
baseline in the same process (benchmarks/servo_fetch.py, decision 0047).
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

# One core: OpenBLAS's worker threads spin-wait, and pinned to one core with the loop they slow
# the 7-column least squares down. Must be set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from planner.noise_profile import PROFILES, NoiseProfile
from sim_worker.robots import TORSO_ROBOT, library_names
from sim_worker.servo import (
    Calibration,
    Epsilon,
    FunnelConfig,
    calibrate_epsilon,
    run_funnel,
    to_paper_layout,
)
from sim_worker.sim.ik import ArmIk
from sim_worker.sim.scene import ARM_JOINT_NAMES, READY_Q, Scene
from sim_worker.sim.sensor import TrialErrors, draw_trial_errors, frame_generator, noisy_frame
from sim_worker.vision.keypoints import detect
from sim_worker.vision.target import ServoTarget, target_from_keypoints

WIDTH, HEIGHT = 320, 240
SEED = 0
CASES = 16
START_RADIUS_M = 0.014
PREGRASP_RADIUS_M = 0.0045
EPSILON_RADIUS_M = 0.002  # the screwdriver model's ε radius of both aspects
SPEED_ITERATIONS = 300
SPEED_REPEATS = 3
OURS_CAP = 300
ORACLE_CAP = 300
PAPER_CAP = 200


class NoisyScene:
    """A Scene whose frames come through the sensor model: everything else is the scene's."""

    def __init__(self, scene: Scene, profile: NoiseProfile, seed: int) -> None:
        self._scene = scene
        self._profile = profile
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """New per-trial draws (lighting) and a new per-frame noise stream."""
        self._errors: TrialErrors = draw_trial_errors(self._profile, seed)
        self._rng = frame_generator(seed)

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        rgb, depth = self._scene.render_rgbd()
        return noisy_frame(rgb, depth, self._profile, self._errors, self._rng)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._scene, name)


def hand_offset_q(ik: ArmIk, q_aspect: np.ndarray, dx_m: float, dy_m: float) -> np.ndarray:
    pos, rot = ik.forward(q_aspect)
    return ik.solve(pos + np.array([dx_m, dy_m, 0.0]), rot, q_aspect).q


def start_offsets_m(rng: np.random.Generator, n: int, radius_m: float) -> np.ndarray:
    """n offsets (n, 2) m uniform in a disc of radius_m."""
    r = radius_m * np.sqrt(rng.uniform(0.0, 1.0, n))
    a = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def speed(scene: Any, target: ServoTarget, ik: ArmIk) -> dict[str, float]:
    scene.reset(q_arm=hand_offset_q(ik, READY_Q, 0.004, 0.0))
    # its J_v and static keypoints, memorised: the timed runs skip the probe moves
    first = run_funnel(scene, target, mode="probe-gn", max_iterations=40)
    cfg = FunnelConfig(epsilon=Epsilon(potential=0.0, residual_px=0.0))
    best: dict[str, float] = {}
    for _ in range(SPEED_REPEATS):
        scene.reset(q_arm=hand_offset_q(ik, READY_Q, 0.004, 0.0))
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_funnel(
            scene, target, jacobian=first.jacobian, static=first.static, mode="probe-gn",
            max_iterations=SPEED_ITERATIONS, config=cfg,
        )  # fmt: skip
        rate = result.iterations / (time.perf_counter() - t0)
        cpu_rate = result.iterations / max(time.process_time() - c0, 1e-9)
        if rate > best.get("iterations_per_s", 0.0):
            best = {
                "width": WIDTH,
                "height": HEIGHT,
                "iterations_per_s": round(rate, 1),
                "render_ms": round(result.timings_ms["render"], 2),
                "features_ms": round(result.timings_ms["features"], 2),
                "control_ms": round(result.timings_ms["control"], 2),
                # CPU time of this process (all its threads, pinned to one core): what the
                # loop costs when it has the core to itself, whatever else the machine runs
                "iterations_per_cpu_s": round(cpu_rate, 1),
            }
    # the paper's controller at the same size (8 potentials per iteration: phi and one per joint)
    scene.reset(q_arm=hand_offset_q(ik, READY_Q, 0.004, 0.0))
    t0 = time.perf_counter()
    paper = run_funnel(
        scene, target, mode="paper", max_iterations=100, config=cfg, rng=np.random.default_rng(SEED)
    )
    best["paper_iterations_per_s"] = round(paper.iterations / (time.perf_counter() - t0), 1)
    best["paper_control_ms"] = round(paper.timings_ms["control"], 2)
    best["load_average_1min"] = round(os.getloadavg()[0], 2)
    return best


def calibrate(scene: Any, target: ServoTarget, ik: ArmIk, q_aspect: np.ndarray) -> Calibration:
    """ε thresholds, J_v and static keypoints from the aspect and 8 configurations on its ε ring
    (proprioception + IK), as the model build's calibrate_in_place does."""
    ring = [
        hand_offset_q(ik, q_aspect, EPSILON_RADIUS_M * np.cos(a), EPSILON_RADIUS_M * np.sin(a))
        for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ]
    return calibrate_epsilon(scene, target, [q_aspect, *ring])


def sweep(
    scene: Any,
    target: ServoTarget,
    ik: ArmIk,
    offsets: np.ndarray,
    mode: str,
    cap: int,
    source: str,
    q_aspect: np.ndarray,
    calibration: Calibration,
) -> dict[str, object]:
    """source: "aspect" (the calibration's J_v and static keypoints), "probe" (probe moves at
    every start), "memorise" (the first run's J_v carried to the next: the paper's memorisation)
    or "memorise-seeded" (the same, J_v seeded by the calibration's probe moves)."""
    config = FunnelConfig(epsilon=calibration.epsilon)
    scene.reset(q_arm=q_aspect)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    jac: np.ndarray | None = None
    static = calibration.static if source == "aspect" else None
    if source == "aspect":
        jac = calibration.jacobian
    elif source == "memorise-seeded":
        jac = to_paper_layout(calibration.jacobian)
    converged, iterations, errors_cm = [], [], []
    t0 = time.perf_counter()
    for n, (dx, dy) in enumerate(offsets):
        scene.reset(q_arm=hand_offset_q(ik, q_aspect, float(dx), float(dy)))
        result = run_funnel(
            scene, target, jacobian=jac, mode=mode, max_iterations=cap,
            rng=np.random.default_rng(SEED + n), config=config, static=static,
        )  # fmt: skip
        if source.startswith("memorise"):
            jac = result.jacobian
        converged.append(result.converged)
        iterations.append(result.iterations)
        errors_cm.append(
            100.0 * float(np.linalg.norm((scene.hand_relative_to_tool_m() - truth)[:2]))
        )
    conv = np.array(converged)
    it = np.array(iterations)
    err = np.array(errors_cm)
    return {
        "converged": int(conv.sum()),
        "iterations_median": float(np.median(it[conv])) if conv.any() else None,
        "final_error_xy_cm_median": round(float(np.median(err)), 3),
        "final_error_xy_cm_max": round(float(np.max(err)), 3),
        "final_error_xy_cm_converged_mean": round(float(np.mean(err[conv])), 3)
        if conv.any()
        else None,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def torso_setup(profile: NoiseProfile) -> tuple[Any, ServoTarget, ArmIk]:
    """The torso's kinematic scene (its frames through `profile`'s sensor model), its IK and the
    hand-beside-tool target seen at READY_Q."""
    plain = Scene(WIDTH, HEIGHT, physics=False)
    scene: Any = plain if profile.is_ideal() else NoisyScene(plain, profile, SEED)
    ik = ArmIk(scene.model, "grasp", ARM_JOINT_NAMES)
    scene.reset(q_arm=READY_Q)
    rgb, depth = scene.render_rgbd()
    target = target_from_keypoints(
        detect(rgb, depth, background_depth_m=scene.table_depth_m()), rgb
    )
    return scene, target, ik


def main(argv: list[str] | None = None) -> None:
    import argparse

    import cv2
    import mujoco

    parser = argparse.ArgumentParser(description="servo benchmark (see the module docstring)")
    parser.add_argument("--speed-only", action="store_true", help="only the iteration timings")
    parser.add_argument(
        "--noise-profile",
        default="ideal",
        choices=sorted(PROFILES),
        help="per-frame sensor noise of this profile on every frame (default: ideal)",
    )
    parser.add_argument(
        "--robot",
        default=TORSO_ROBOT,
        choices=library_names(),
        help=f"a library robot (default {TORSO_ROBOT}); a robot with a gripper runs the Fetch's "
        "pregrasp funnel (benchmarks/servo_fetch.py)",
    )
    args = parser.parse_args(argv)

    # "one process on one core": pin before the renderer (llvmpipe) and OpenCV start threads
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cv2.setNumThreads(1)

    profile = PROFILES[args.noise_profile]
    if args.robot != TORSO_ROBOT:
        from benchmarks import servo_fetch

        def torso_rate() -> dict[str, float]:
            scene, target, ik = torso_setup(profile)
            try:
                return speed(scene, target, ik)
            finally:
                scene.close()

        servo_fetch.main(args.robot, profile, args.speed_only, torso_rate)
        return
    scene, target, ik = torso_setup(profile)
    out: dict[str, object] = {
        "mujoco": mujoco.__version__,
        "cases": CASES,
        "noise_profile": profile.name,
    }
    out.update(speed(scene, target, ik))
    print(json.dumps({k: out[k] for k in ("noise_profile", "width", "height", "iterations_per_s",
                                          "render_ms",
                                          "features_ms", "control_ms", "iterations_per_cpu_s",
                                          "paper_iterations_per_s",
                                          "paper_control_ms", "load_average_1min")}),
          flush=True)  # fmt: skip
    if args.speed_only:
        scene.close()
        return
    cal_beside = calibrate(scene, target, ik, READY_Q)
    eps_beside = cal_beside.epsilon
    offsets = start_offsets_m(np.random.default_rng(SEED), CASES, START_RADIUS_M)
    runs = {
        "ours": ("probe-gn", OURS_CAP, "aspect"),
        "ours_probe_at_start": ("probe-gn", OURS_CAP, "probe"),
        "oracle": ("oracle-gn", ORACLE_CAP, "probe"),
        "paper": ("paper", PAPER_CAP, "memorise"),
        "paper_probe_seeded": ("paper", PAPER_CAP, "memorise-seeded"),
    }
    for name, (mode, cap, source) in runs.items():
        stats = sweep(scene, target, ik, offsets, mode, cap, source, READY_Q, cal_beside)
        print(json.dumps({"aspect": "hand-beside-tool", "run": name, "mode": mode, "cap": cap,
                          **stats}), flush=True)  # fmt: skip
        out[f"{name}_converged"] = stats["converged"]
        out[f"{name}_iterations_median"] = stats["iterations_median"]
        out[f"{name}_final_error_xy_cm_median"] = stats["final_error_xy_cm_median"]
    # the pregrasp aspect (hand around the handle, 7 cm left of hand-beside), 0.5 cm funnel
    q_pre = hand_offset_q(ik, READY_Q, 0.0, 0.07)
    scene.reset(q_arm=q_pre)
    rgb, depth = scene.render_rgbd()
    pre_target = target_from_keypoints(
        detect(rgb, depth, background_depth_m=scene.table_depth_m()), rgb
    )
    cal_pre = calibrate(scene, pre_target, ik, q_pre)
    eps_pre = cal_pre.epsilon
    pre_offsets = start_offsets_m(np.random.default_rng(SEED + 1), CASES, PREGRASP_RADIUS_M)
    for name, (mode, cap, source) in runs.items():
        stats = sweep(scene, pre_target, ik, pre_offsets, mode, cap, source, q_pre, cal_pre)
        print(json.dumps({"aspect": "pregrasp", "run": name, "mode": mode, "cap": cap,
                          **stats}), flush=True)  # fmt: skip
        out[f"pregrasp_{name}_converged"] = stats["converged"]
        out[f"pregrasp_{name}_iterations_median"] = stats["iterations_median"]
        out[f"pregrasp_{name}_final_error_xy_cm_median"] = stats["final_error_xy_cm_median"]
    out["epsilon_hand_beside"] = {"potential": round(eps_beside.potential, 3),
                                  "residual_px": round(eps_beside.residual_px, 3)}  # fmt: skip
    out["epsilon_pregrasp"] = {"potential": round(eps_pre.potential, 3),
                               "residual_px": round(eps_pre.residual_px, 3)}  # fmt: skip
    out["pregrasp_start_radius_m"] = PREGRASP_RADIUS_M
    out["start_radius_m"] = START_RADIUS_M
    out["paper_cap"] = PAPER_CAP
    scene.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()

"""One grasp trial on the Fetch: pregrasp, grasp, lift 10 cm, hold 3 s, place, each decided by
the robot's own sensing (sim_worker/actions/grasp.py, lift.py, place.py), then judged by ground
truth for evaluation only.

`run_grasp_trial` is what a worker trial of kind `grasp` calls: it returns the contract's
`grasp` object ({"grasped", "lifted", "lift_height_cm", "slip_cm", "placed", "place_tilt_deg",
"dropped", "max_grip_force_n"}) plus "knocked_out" and the robot's own verdicts beside them.

With a `PregraspFunnel` (a model that funnels into its pregrasp, decision 0049) the slide is
followed by the funnel (`fetch_funnel.funnel_into` on a FetchServoBody: the robot's senses
only); when it converged the grasp closes on where the funnel put the hand (the pregrasp is
PREGRASP_BACK_M short of the grasp along the approach), else on the slide's own target, and
the trial goes on as the torso's does after a funnel that did not converge (its outcome then
fails). The row's "funnel" says what it did, with ground truth's errors (evaluation only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.noise_profile import NoiseProfile
from sim_worker.actions.fetch_motion import Outcome
from sim_worker.actions.grasp import PREGRASP_BACK_M, grasp, pregrasp
from sim_worker.actions.lift import LIFT_HEIGHT_M, hold, lift
from sim_worker.actions.place import place
from sim_worker.servo import Calibration
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_servo import FetchServoBody
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.result import servo_rows
from sim_worker.vision.target import ServoTarget

HOLD_S = 3.0
# Ground truth's judgement (evaluation only): lifted when the tool rose this fraction of the
# lift; placed when it ends this close to where it rested and this upright; knocked out when a
# trial that did not lift it leaves it this far from its rest or this tilted.
LIFTED_FRACTION = 0.8
PLACED_XY_M = 0.005
# A tin has no socket: set down upright on the table within 2 cm of where it stood (the first
# finger to touch it pushes it across the table by millimetres before the other meets it).
PLACED_TABLE_XY_M = 0.02
PLACED_Z_M = 0.005
PLACED_TILT_DEG = 5.0
KNOCKED_M = 0.01
KNOCKED_TILT_DEG = 10.0


def stands_where_it_rested(scene: FetchScene, rest_m: np.ndarray) -> bool:
    """Ground truth's judgement of a place (evaluation only): the object is back within
    PLACED_XY_M of where it rested (rest_m (3,) m; PLACED_TABLE_XY_M on a table), at its height
    and upright."""
    end = scene.truth_tool_pos_m()
    near_m = PLACED_XY_M if scene.obj.rests_on == "stand" else PLACED_TABLE_XY_M
    return bool(
        float(np.linalg.norm(end[:2] - rest_m[:2])) < near_m
        and abs(float(end[2] - rest_m[2])) < PLACED_Z_M
        and scene.truth_tool_tilt_deg() < PLACED_TILT_DEG
    )


def _verdict(outcome: Outcome) -> dict[str, Any]:
    return {"ok": outcome.ok, "reason": outcome.reason, **outcome.readings}


@dataclass(frozen=True, slots=True)
class PregraspFunnel:
    """The funnel a grasp trial runs after its slide: the model's stored target and calibration
    of its pregrasp, the iteration cap, and the demonstrated true hand relative to the true tool
    (3,) m there (ground truth, evaluation only; None: no errors reported)."""

    target: ServoTarget
    calibration: Calibration
    max_iterations: int = 1000
    truth_m: np.ndarray | None = None


def _error_cm(scene: FetchScene, truth_m: np.ndarray | None) -> tuple[float | None, float | None]:
    """Ground truth (evaluation only): the true hand relative to the true tool against truth_m,
    in X-Y and in 3-D, cm (None, None without truth_m)."""
    if truth_m is None:
        return None, None
    error_m = scene.truth_hand_pos_m() - scene.truth_tool_pos_m() - truth_m
    return (
        round(100.0 * float(np.linalg.norm(error_m[:2])), 4),
        round(100.0 * float(np.linalg.norm(error_m)), 4),
    )


def run_pregrasp_funnel(
    scene: FetchScene, funnel: PregraspFunnel, target_m: np.ndarray
) -> tuple[np.ndarray, dict[str, Any]]:
    """The funnel from where the slide left the hand; the grasp's target (3,) m after it (where
    the converged funnel put the hand, PREGRASP_BACK_M on along the approach; else target_m, the
    slide's) and the row's "funnel" record."""
    from sim_worker.trial.fetch_funnel import funnel_into

    start_xy_cm, start_cm = _error_cm(scene, funnel.truth_m)
    before_m = scene.believed_hand()[0]
    result = funnel_into(
        FetchServoBody(scene), funnel.target, funnel.calibration, funnel.max_iterations
    )
    after_m = scene.believed_hand()[0]
    if result.converged:
        target_m = after_m + PREGRASP_BACK_M * scene.hand_rotation[:, 0]
    error_xy_cm, error_cm = _error_cm(scene, funnel.truth_m)
    record = {
        "converged": bool(result.converged),
        "iterations": int(result.iterations),
        "stop": str(result.stop),
        "reason": result.reason,
        "diverged": bool(result.diverged),
        "moved_xy_m": float(np.linalg.norm((after_m - before_m)[:2])),
        "max_excursion_cm": 100.0 * float(result.max_excursion_m),
        "records": servo_rows(result.records),
        "start_error_xy_cm": start_xy_cm,
        "start_error_cm": start_cm,
        "error_xy_cm": error_xy_cm,
        "error_cm": error_cm,
    }
    return target_m, record


def run_grasp_trial(
    scene: FetchScene,
    profile: NoiseProfile,
    seed: int,
    funnel: PregraspFunnel | None = None,
) -> dict[str, Any]:
    """One trial on `scene` under `profile`'s draws for `seed`, with the pregrasp `funnel` after
    the slide when given; the `grasp` result object (and "funnel", see the module docstring)."""
    scene.reset(draw_trial_errors(profile, seed, len(scene.qpos_index)))
    rest = scene.truth_tool_rest_pos_m()
    verdicts: dict[str, Any] = {}
    max_grip = 0.0
    lift_cm = slip_cm = 0.0
    grasped = lifted = dropped = False
    outcome, target = pregrasp(scene, scene.obj)
    verdicts["pregrasp"] = _verdict(outcome)
    funnelled: dict[str, Any] | None = None
    if outcome.ok and target is not None and funnel is not None:
        target, funnelled = run_pregrasp_funnel(scene, funnel, target)
    if outcome.ok and target is not None:
        outcome = grasp(scene, target, free=scene.obj.rests_on == "table")
        verdicts["grasp"] = _verdict(outcome)
        max_grip = float(outcome.readings.get("max_grip_force_n", np.max(scene.grip_force_n())))
        grasped = scene.truth_fingers_on_tool() == 2
        grasp_pose, grasp_rotation = scene.believed_hand()
        grasp_fingers = scene.finger_positions_m()
        if outcome.ok:
            z0 = scene.truth_tool_pos_m()[2]
            outcome = lift(scene, scene.obj, outcome.readings["empty_load_n"])
            verdicts["lift"] = _verdict(outcome)
            lift_cm = 100.0 * float(scene.truth_tool_pos_m()[2] - z0)
            lifted = lift_cm >= 100.0 * LIFTED_FRACTION * LIFT_HEIGHT_M
            if outcome.ok:
                before = scene.truth_tool_pos_m() - scene.truth_hand_pos_m()
                outcome = hold(scene, scene.obj, HOLD_S)
                verdicts["hold"] = _verdict(outcome)
                after = scene.truth_tool_pos_m() - scene.truth_hand_pos_m()
                slip_cm = 100.0 * float(np.linalg.norm(after - before))
                dropped = lifted and scene.truth_tool_pos_m()[2] - z0 < 0.5 * LIFT_HEIGHT_M
                max_grip = max(max_grip, float(np.max(scene.grip_force_n())))
                if outcome.ok:
                    verdicts["place"] = _verdict(
                        place(scene, scene.obj, grasp_pose, grasp_fingers, grasp_rotation)
                    )
    end = scene.truth_tool_pos_m()
    tilt = scene.truth_tool_tilt_deg()
    placed = "place" in verdicts and stands_where_it_rested(scene, rest)
    fell = float(end[2] - rest[2]) < -0.02
    knocked = not lifted and (
        float(np.linalg.norm(end - rest)) > KNOCKED_M or tilt > KNOCKED_TILT_DEG
    )
    row: dict[str, Any] = {
        "grasped": bool(grasped),
        "lifted": bool(lifted),
        "lift_height_cm": round(lift_cm, 3),
        "slip_cm": round(slip_cm, 4),
        "placed": bool(placed),
        "place_tilt_deg": round(tilt, 3),
        "dropped": bool(dropped or (lifted and fell)),
        "max_grip_force_n": round(max_grip, 3),
        "knocked_out": bool(knocked),
        "robot": verdicts,
    }
    if funnel is not None:
        row["funnel"] = funnelled
    return row

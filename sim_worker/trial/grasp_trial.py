"""One grasp trial on the Fetch: pregrasp, grasp, lift 10 cm, hold 3 s, place, each decided by
the robot's own sensing (sim_worker/actions/grasp.py, lift.py, place.py), then judged by ground
truth for evaluation only.

`run_grasp_trial` is what a worker trial of kind `grasp` calls: it returns the contract's
`grasp` object ({"grasped", "lifted", "lift_height_cm", "slip_cm", "placed", "place_tilt_deg",
"dropped", "max_grip_force_n"}) plus "knocked_out" and the robot's own verdicts beside them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.noise_profile import NoiseProfile
from sim_worker.actions.fetch_motion import Outcome
from sim_worker.actions.grasp import grasp, pregrasp
from sim_worker.actions.lift import LIFT_HEIGHT_M, hold, lift
from sim_worker.actions.place import place
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.sensor import draw_trial_errors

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


def run_grasp_trial(scene: FetchScene, profile: NoiseProfile, seed: int) -> dict[str, Any]:
    """One trial on `scene` under `profile`'s draws for `seed`; the `grasp` result object."""
    scene.reset(draw_trial_errors(profile, seed, len(scene.qpos_index)))
    rest = scene.truth_tool_rest_pos_m()
    verdicts: dict[str, Any] = {}
    max_grip = 0.0
    lift_cm = slip_cm = 0.0
    grasped = lifted = dropped = False
    outcome, target = pregrasp(scene, scene.obj)
    verdicts["pregrasp"] = _verdict(outcome)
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
    return {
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

"""The Fetch's lift and hold controllers.

lift: raises the hand straight up by a height and judges from the robot's own sensing that the
object came with it: the wrist's load rose by the object's weight (its model's mass) above the
open hand's own load (read before the grip closed), and the depth image does not see it where
it stood (rays to that column end there: occupied; pass beyond it: clear). For the Fetch's
frontal grasp the forearm hides that column from the head camera (measured: every ray ends on
the arm), so the load alone decides and the verdict says so.
hold: keeps the object up for a time; it is still held when the fingers have not closed
further and the load has not fallen.
"""

from __future__ import annotations

import numpy as np

from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import (
    GRAVITY_M_S2,
    Outcome,
    cartesian_move,
    column_views,
    support_z_m,
    weight_load_n,
)
from sim_worker.actions.grasp import MIN_FINGER_GAP_M
from sim_worker.sim.fetch_scene import FetchScene

LIFT_HEIGHT_M = 0.10
LIFT_SPEED_RAD_S = 0.3
#: The load must rise by the object's weight within this fraction (the load cell's noise is a
#: quarter newton; the tools weigh 1.2-2 N).
WEIGHT_TOLERANCE = 0.5
#: The vacated column is looked at from this far above the support to this far below the
#: lifted object's bottom: a ray to its lowest point passes a descending 3 cm above the
#: support, so ends well beyond the tolerance; its highest stays clear of the lifted object.
COLUMN_MARGIN_M = 0.03
#: During a hold the fingers may close this much further before the object counts as slipping.
HOLD_SLIP_M = 0.002


def lift(
    scene: FetchScene, obj: ObjectSpec, empty_load_n: float, height_m: float = LIFT_HEIGHT_M
) -> Outcome:
    """Raise the hand by height_m and judge that obj rose with it: the load rose from
    empty_load_n (N, the open hand's, read by grasp) by obj's weight."""
    before_n = empty_load_n
    start, _ = scene.believed_hand()
    if cartesian_move(scene, start + np.array([0.0, 0.0, height_m]), LIFT_SPEED_RAD_S) is None:
        return Outcome(False, "the lifted pose is out of the arm's reach")
    after_n = weight_load_n(scene)
    weight_n = obj.mass_kg * GRAVITY_M_S2
    rise_n = after_n - before_n
    base = support_z_m(scene, obj)
    occupied, clear, hidden = column_views(
        scene, start, base + COLUMN_MARGIN_M, base + height_m - COLUMN_MARGIN_M
    )
    readings = {
        "load_rise_n": rise_n,
        "weight_n": weight_n,
        "column_occupied": float(occupied),
        "column_clear": float(clear),
        "column_hidden": float(hidden),
    }
    if abs(rise_n - weight_n) > WEIGHT_TOLERANCE * weight_n:
        return Outcome(
            False,
            f"the wrist load rose {rise_n:.2f} N, not the object's {weight_n:.2f} N",
            readings,
        )
    if occupied > 0:
        return Outcome(False, "the depth image still sees the object where it stood", readings)
    if clear == 0:
        # the head looks along the arm at a frontal grasp: its own forearm hides the column
        return Outcome(
            True,
            "lifted: the load rose by the object's weight (the arm hides where it stood from "
            "the head camera)",
            readings,
        )
    return Outcome(
        True, "lifted: the load rose by the object's weight and its place is empty", readings
    )


def hold(scene: FetchScene, obj: ObjectSpec, duration_s: float) -> Outcome:
    """Keep the hand still for duration_s and judge that obj is still held."""
    fingers_before = scene.finger_positions_m()
    load_before = weight_load_n(scene)
    scene.hold(duration_s)
    fingers_after = scene.finger_positions_m()
    load_after = weight_load_n(scene)
    closed_by = float((fingers_before - fingers_after).max())
    readings = {"fingers_closed_by_m": closed_by, "load_change_n": load_after - load_before}
    weight_n = obj.mass_kg * GRAVITY_M_S2
    if closed_by > HOLD_SLIP_M or (fingers_after < MIN_FINGER_GAP_M).any():
        return Outcome(False, "the fingers closed further: the object slipped", readings)
    if load_before - load_after > WEIGHT_TOLERANCE * weight_n:
        return Outcome(False, "the wrist load fell: the object dropped", readings)
    return Outcome(True, "held", readings)

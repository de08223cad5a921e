"""A trial's start: the scene reset to it, the hand displaced from it, and the rule that says
when a start could not be set up.

The reset parks the arm where the start aspect's stored observation was taken, with the
trial's object offset and the stand's drawn jitter; a trial with a start offset (the
region-of-attraction grid) then displaces the hand the way a robot gets there. A set-up that
moved the tool more than START_SETUP_TOOL_DISPLACEMENT_MAX_CM or pressed with more than
START_SETUP_CONTACT_FORCE_MAX_N (planner.paper) did not reach a state of the grid (the hand
relative to a tool at rest): the trial is recorded as "start not reachable"
(`TrialRecord.unreachable_start`), no case of its funnel.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from planner import ActionKind, ObjectModel
from planner.enums import Controller
from planner.paper import (
    START_SETUP_CONTACT_FORCE_MAX_N,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    START_UNREACHABLE,
)
from sim_worker.errors import SimError
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import TrialErrors
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.monitor import StepMonitor
from sim_worker.trial.result import TrialRecord
from sim_worker.trial.slides import slide_offset_m
from sim_worker.trial.spec import TrialSpec

#: A displaced start is set up by straight hand moves of at most this length, m.
SETUP_STEP_M = 0.01


def reset_to_start(
    scene: Scene, assets: ModelAssets, spec: TrialSpec, errors: TrialErrors
) -> TrialRecord | None:
    """Reset the scene to the trial's start: the arm at the start aspect's stored joints (the
    scene's default without one), the object at the trial's offset, the stand's jitter from
    `errors`. The "start not reachable" record when that state cannot be set up in this world
    (`unphysical_start`), else None."""
    start_obs = assets.observations.get(spec.start)
    q_start = start_obs.joint_positions if start_obs is not None else None
    scene.reset(
        object_offset_m=spec.object_offset_m,
        q_arm=q_start,
        stand_jitter_m=errors.tool_xy_jitter_m,
        stand_yaw_rad=errors.tool_yaw_jitter_rad,
    )
    refused = unphysical_start(scene, spec)
    if refused is not None:
        return TrialRecord.unreachable_start(refused)
    return None


def set_up_start(
    robot: Robot, model: ObjectModel, spec: TrialSpec, say: Callable[[str], None]
) -> TrialRecord | None:
    """Displace the hand by the trial's start offset, if it has one (`set_up_displaced_start`).
    The "start not reachable" record (said to `say`) when that set-up failed the rule, else
    None."""
    if not any(spec.start_offset_m):
        return None
    unreachable = set_up_displaced_start(robot, model, spec)
    if unreachable is None:
        return None
    say(f"  {unreachable}")
    return TrialRecord.unreachable_start(unreachable)


def unphysical_start(scene: Scene, spec: TrialSpec) -> str | None:
    """Why the trial's start state cannot be set up in this world, or None.

    A start that puts the hand into the tool (a stand moved onto the hand parked at its aspect)
    is not a state a robot can be in: the contact world's reset pushes the tool, tilts it in its
    stand or throws it out. By the rule of the displaced starts (`set_up_displaced_start`), a
    reset that moved the tool or pressed on something did not reach a state of the grid (the
    hand relative to a tool at rest). Judging the set-up is the experiment's business, not the
    robot's, so it reads the scene.
    """
    with scene.evaluation():
        out = scene.tool_out_of_stand()
        moved_cm = scene.tool_displacement_cm()
        force_n = scene.last_move.max_contact_force_n
    where = f"(object offset {list(spec.object_offset_m)} m at {spec.start!r})"
    if out:
        return (
            f"{START_UNREACHABLE}the start state puts the hand into the tool {where}: the reset "
            f"knocked the tool out of its stand ({force_n:.0f} N)"
        )
    disturbed = set_up_disturbance(moved_cm, force_n)
    if disturbed is None:
        return None
    return (
        f"{START_UNREACHABLE}the start state puts the hand into the tool {where}: the reset "
        f"{disturbed}"
    )


def set_up_disturbance(moved_cm: float, force_n: float) -> str | None:
    """How a start's set-up disturbed the tool beyond what a state of the grid allows (it moved
    the tool more than START_SETUP_TOOL_DISPLACEMENT_MAX_CM or pressed with more than
    START_SETUP_CONTACT_FORCE_MAX_N), or None."""
    if (
        moved_cm <= START_SETUP_TOOL_DISPLACEMENT_MAX_CM
        and force_n <= START_SETUP_CONTACT_FORCE_MAX_N
    ):
        return None
    return (
        f"moved the tool {moved_cm:.2f} cm with a contact force of {force_n:.0f} N "
        f"(allowed: {START_SETUP_TOOL_DISPLACEMENT_MAX_CM} cm, "
        f"{START_SETUP_CONTACT_FORCE_MAX_N:.0f} N)"
    )


def _back_out_m(model: ObjectModel, aspect: str) -> np.ndarray:
    """How far (3,) m the hand backs out of `aspect` before moving over: the demonstrated
    approach reversed (the offset of a hand-relative slide into it), zero when none enters it."""
    for edge in model.edges:
        action = model.action(edge.action)
        if (
            edge.target == aspect
            and edge.source != aspect
            and action.kind == ActionKind.SLIDE
            and action.controller == Controller.RELATIVE_TO_HAND
        ):
            return -slide_offset_m(action)
    return np.zeros(3)


def _straight_legs(start_m: np.ndarray, waypoints_m: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The hand targets (3,) m of straight lines start -> each waypoint in turn, every
    SETUP_STEP_M at most."""
    targets: list[np.ndarray] = []
    here = start_m
    for end in waypoints_m:
        steps = max(1, int(np.ceil(float(np.linalg.norm(end - here)) / SETUP_STEP_M)))
        targets.extend(here + (end - here) * (k / steps) for k in range(1, steps + 1))
        here = end
    return targets


def _displace_hand(robot: Robot, offset_xy_m: Sequence[float], back_out_m: np.ndarray) -> None:
    """Move the hand by (dx, dy) m in the table plane from where the robot believes it is,
    orientation kept, the way a robot gets there: back out along `back_out_m`, move over, and
    come in along the same approach (one move when back_out_m is zero)."""
    dx, dy = (float(v) for v in offset_xy_m)
    start_m = robot.hand_position_m()
    rotation = robot.hand_rotation()
    goal_m = start_m + np.array([dx, dy, 0.0])
    if np.any(back_out_m):
        targets = _straight_legs(start_m, [start_m + back_out_m, goal_m + back_out_m, goal_m])
    else:
        targets = [goal_m]
    q = robot.joint_positions()
    for target in targets:
        ik = robot.solve_ik(target, rotation, q)
        if ik.position_error_m > 1e-3:
            raise SimError(
                f"noise.start_offset_m: the hand cannot be displaced by {[dx, dy]} m "
                f"(IK residual {ik.position_error_m * 1e3:.1f} mm at "
                f"{np.round(target, 4).tolist()} m)"
            )
        q = ik.q
        robot.move_joints(q)


def set_up_displaced_start(robot: Robot, model: ObjectModel, spec: TrialSpec) -> str | None:
    """Displace the hand by the trial's start offset (`_displace_hand`); why that start is not
    reachable, or None.

    A set-up that moved the tool or pressed on something did not reach a state of the grid
    (the hand relative to a tool at rest), nor did one the arm cannot reach by IK: the trial is
    then not a case of the funnel (planner.paper.START_UNREACHABLE). Judging the set-up is the
    experiment's business, not the robot's, so it reads the scene.
    """
    scene = robot.scene
    monitor = StepMonitor(scene)
    try:
        with robot.watching(monitor):
            _displace_hand(robot, spec.start_offset_m, _back_out_m(model, spec.start))
    except SimError as exc:  # no arm configuration reaches it
        return f"{START_UNREACHABLE}{exc}"
    disturbed = set_up_disturbance(monitor.tool_displacement_cm(), monitor.max_contact_force_n)
    if disturbed is None:
        return None
    return (
        f"{START_UNREACHABLE}setting up the start offset {list(spec.start_offset_m)} m at "
        f"{spec.start!r} {disturbed}"
    )

"""Slides: open-loop actions a = φ|τ with memorised parameters σ̃ (the paper, section 3).

σ̃ is the planner Action's parameters {dx_m, dy_m, dz_m}, an offset in world axes, metres:
- "relative_to_cloud_centre": hand target = centre of the depth-segmented point cloud of the
  current observation + offset; the hand takes the demonstrated grasp orientation. With a
  self-filter (sim_worker.trial.self_filter) the points of the robot's own arm are dropped first,
  so the centre is the object's wherever the hand is.
- "relative_to_hand": hand target = where the hand is now (forward kinematics of the encoders)
  + offset; the hand keeps its current orientation (a straight translation).
Kinematic noise (the paper's first kind) is an (dx, dy) in metres added to the target in the
table's X-Y plane. Joint targets come from IK; the robot's `move_joints` executes them.
Everything is read from the robot (sim_worker.sim.robot.Robot): its noisy point cloud, placed
by the camera pose it believes, and the forward kinematics of its encoders.

A guarded slide (on a robot with a forearm load cell) is a guarded move: it stops where the
load cell first feels a contact and backs off by GUARD_BACK_OFF_M, so a slide whose error puts
the hand into the object does not push it; the funnel takes over from there. A hand-relative
slide is a straight approach (the straight joint path, backed off along it); a cloud-centre
slide from afar takes the scene's detours, whose last leg comes down onto the target, and backs
off upwards. A cloud-centre slide stopped more than RETRY_BEYOND_M short of its target then
tries again by another route (GUARD_RETRIES times): to a standoff RETRY_STANDOFF_M out from the
target on the horizontal line from the cloud's centre through it, then a guarded straight
approach in to the target, as a guarded approach to an object's side is made. The standoff
comes from what the robot senses (its cloud's centre and the target it set from it), never from
the object's true pose.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from planner.enums import Controller
from sim_worker.errors import InvalidArgument, SceneError, SimError, UnknownController
from sim_worker.sim.ik import IkResult
from sim_worker.sim.scene import GRASP_ROTATION
from sim_worker.trial.self_filter import SelfFilter

PARAMETER_NAMES = ("dx_m", "dy_m", "dz_m")
#: A guarded slide that stopped on a contact backs off along its approach by this much (m):
#: more than the contact's penetration and the tool's play in its socket (sub-millimetre
#: each), so the tool settles back; every millimetre more is one the funnel must make up
#: within its excursion bound.
GUARD_BACK_OFF_M = 0.002
#: The guarded controllers, and whether their moves may take the scene's detours.
GUARDED_CONTROLLERS: dict[str, bool] = {
    Controller.RELATIVE_TO_HAND: False,
    Controller.RELATIVE_TO_CLOUD_CENTRE: True,
}
UP = np.array([0.0, 0.0, 1.0])
#: Retries of a stopped cloud-centre slide. One: a second try by the same route meets the same
#: contact, and when the target itself is in the object the retry stops at its surface.
GUARD_RETRIES = 1
#: The retry's approach starts this far (m) beyond the target, away from the object: more
#: than the fingertips' 2.75 cm reach ahead of the grasp site, so the hand there is clear of a
#: surface the target's fingers touched.
RETRY_STANDOFF_M = 0.05
#: A slide stopped within this (m) of its target does not retry: the contact is at the target,
#: which is then at or in the object, and another route meets the same surface.
RETRY_BEYOND_M = 0.01
#: A target nearer the cloud's centre than this (m, horizontally) has no side to approach from.
MIN_OUTWARD_M = 0.005


class SlideAction(Protocol):
    """What a slide needs of planner.model.Action."""

    @property
    def name(self) -> str: ...

    @property
    def controller(self) -> str: ...

    @property
    def parameters(self) -> Mapping[str, float]: ...


class SlideRobot(Protocol):
    """What a slide needs of the robot (sim_worker.sim.robot.Robot; a Scene reads the same
    things from the ground truth)."""

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]: ...

    def tool_cloud_centre_m(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray: ...

    def segment_cloud(self, depth: np.ndarray) -> np.ndarray: ...

    def joint_positions(self) -> np.ndarray: ...

    def hand_position_m(self) -> np.ndarray: ...

    def hand_rotation(self) -> np.ndarray: ...

    def solve_ik(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None = ...,
        q_init: np.ndarray | None = ...,
    ) -> IkResult: ...

    def move_joints(self, q_target: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class GuardedRobot(Protocol):
    """A robot that can make a guarded move (sim_worker.sim.robot.Robot)."""

    def move_joints_guarded(
        self, q_target: np.ndarray, detours: bool = ...
    ) -> tuple[np.ndarray, bool]: ...


class SlideResult(NamedTuple):
    """One executed slide. Positions are world metres (3,); joints rad (7,).

    reference_m: the cloud centre or the starting hand position the offset was applied to.
    target_hand_m: reference + offset + noise, where the hand was sent.
    reached_hand_m: where the robot believes the hand ended (forward kinematics of its
        encoders after the move settled).
    ik_error_m: IK residual at q_target; reach_error_m: |reached - target|.
    guard_stopped: the guarded move stopped on a contact (then backed off); after a retry,
        whether the retry stopped too.
    guard_retries: how many times a stopped slide tried again by another route.
    """

    action: str
    controller: str
    reference_m: np.ndarray
    target_hand_m: np.ndarray
    reached_hand_m: np.ndarray
    noise_xy_m: np.ndarray
    q_target: np.ndarray
    q_reached: np.ndarray
    ik_error_m: float
    ik_converged: bool
    reach_error_m: float
    guard_stopped: bool = False
    guard_retries: int = 0


class SlideFailed(SimError):
    """IK found no joint configuration for the slide's target."""


def slide_offset_m(action: SlideAction) -> np.ndarray:
    """σ̃ as an offset (3,) m from the action's parameters dx_m, dy_m, dz_m."""
    params = dict(action.parameters)
    missing = [k for k in PARAMETER_NAMES if k not in params]
    if missing:
        raise InvalidArgument(
            f"actions[{action.name}].parameters",
            sorted(params),
            "dx_m, dy_m, dz_m (metres); missing " + ", ".join(missing),
        )
    return np.array([float(params[k]) for k in PARAMETER_NAMES])


def object_cloud_centre_m(
    robot: SlideRobot, depth: np.ndarray, self_filter: SelfFilter
) -> np.ndarray:
    """Centre (3,) world m of the robot's segmented cloud without the points of its own arm
    (posed by forward kinematics of its encoders)."""
    points = robot.segment_cloud(depth)
    if len(points):
        points = points[self_filter.keep(points, robot.joint_positions())]
    if len(points) == 0:
        raise SceneError("no pixel is above the table but the arm's: the object is not in view")
    return np.asarray(points.mean(axis=0))


def _cloud_centre(
    scene: SlideRobot,
    rgb_depth: tuple[np.ndarray, np.ndarray] | None,
    self_filter: SelfFilter | None,
) -> np.ndarray:
    rgb, depth = scene.render_rgbd() if rgb_depth is None else rgb_depth
    if self_filter is None:
        return scene.tool_cloud_centre_m(rgb, depth)
    return object_cloud_centre_m(scene, depth, self_filter)


def _reference_cloud(
    scene: SlideRobot,
    rgb_depth: tuple[np.ndarray, np.ndarray] | None,
    self_filter: SelfFilter | None,
) -> tuple[np.ndarray, np.ndarray]:
    return _cloud_centre(scene, rgb_depth, self_filter), GRASP_ROTATION


def _reference_hand(
    scene: SlideRobot,
    rgb_depth: tuple[np.ndarray, np.ndarray] | None,
    self_filter: SelfFilter | None,
) -> tuple[np.ndarray, np.ndarray]:
    del rgb_depth, self_filter
    return scene.hand_position_m(), scene.hand_rotation()


ReferenceFn = Callable[
    [SlideRobot, "tuple[np.ndarray, np.ndarray] | None", "SelfFilter | None"],
    "tuple[np.ndarray, np.ndarray]",
]
CONTROLLERS: dict[str, ReferenceFn] = {
    Controller.RELATIVE_TO_CLOUD_CENTRE: _reference_cloud,
    Controller.RELATIVE_TO_HAND: _reference_hand,
}


def execute_slide(
    scene: SlideRobot,
    action: SlideAction,
    noise_xy_m: Sequence[float] = (0.0, 0.0),
    rgb_depth: tuple[np.ndarray, np.ndarray] | None = None,
    self_filter: SelfFilter | None = None,
    guarded: bool = False,
) -> SlideResult:
    """Run one slide open loop: target from the observation, IK, move_joints.

    rgb_depth: the current observation's (rgb (H, W, 3), depth (H, W)); rendered when None
    (used by relative_to_cloud_centre only). self_filter: drops the arm's own points from that
    cloud (None: the whole segmented cloud, as the demonstration measured it with the arm parked).
    guarded: a slide of GUARDED_CONTROLLERS is a guarded move (the module docstring); scene
    must then be a GuardedRobot.
    """
    reference_fn = CONTROLLERS.get(action.controller)
    if reference_fn is None:
        raise UnknownController(action.controller, CONTROLLERS)
    noise = np.asarray(noise_xy_m, float).reshape(-1)
    if noise.shape != (2,) or not np.all(np.isfinite(noise)):
        raise InvalidArgument("noise_xy_m", noise_xy_m, "(dx_m, dy_m), finite")
    offset = slide_offset_m(action)
    reference, rotation = reference_fn(scene, rgb_depth, self_filter)
    target = reference + offset + np.array([noise[0], noise[1], 0.0])
    ik = scene.solve_ik(target, rotation)
    if not ik.converged and ik.position_error_m > 1e-3:
        raise SlideFailed(
            f"slide {action.name!r}: no joint configuration reaches the hand target "
            f"{np.round(target, 4).tolist()} m (IK residual {ik.position_error_m * 1e3:.1f} mm)"
        )
    stopped, retries = False, 0
    if guarded and action.controller in GUARDED_CONTROLLERS:
        if not isinstance(scene, GuardedRobot):
            raise InvalidArgument("scene", type(scene).__name__, "a robot with a load cell")
        detours = GUARDED_CONTROLLERS[action.controller]
        q_reached, stopped = scene.move_joints_guarded(ik.q, detours=detours)
        if stopped:
            q_reached = _back_off(scene, -UP if detours else target - reference, rotation)
        while stopped and detours and retries < GUARD_RETRIES:
            if np.linalg.norm(scene.hand_position_m() - target) <= RETRY_BEYOND_M:
                break
            retried = _retry(scene, target, reference, ik.q, rotation)
            if retried is None:
                break
            retries += 1
            q_reached, stopped = retried
    else:
        q_reached = scene.move_joints(ik.q)
    reached = scene.hand_position_m()
    return SlideResult(
        action=action.name,
        controller=action.controller,
        reference_m=reference,
        target_hand_m=target,
        reached_hand_m=reached,
        noise_xy_m=noise,
        q_target=ik.q,
        q_reached=q_reached,
        ik_error_m=ik.position_error_m,
        ik_converged=ik.converged,
        reach_error_m=float(np.linalg.norm(reached - target)),
        guard_stopped=stopped,
        guard_retries=retries,
    )


def retry_standoff_m(target_m: np.ndarray, centre_m: np.ndarray) -> np.ndarray | None:
    """Where a retry's approach starts (3,) m: RETRY_STANDOFF_M beyond the target, horizontally
    away from the cloud's centre at the target's height; None when the target is over the
    centre (no side to approach from)."""
    outward = (target_m - centre_m) * np.array([1.0, 1.0, 0.0])
    length = float(np.linalg.norm(outward))
    if length < MIN_OUTWARD_M:
        return None
    return target_m + outward * (RETRY_STANDOFF_M / length)


class _GuardedSlideRobot(SlideRobot, GuardedRobot, Protocol):
    """A slide robot with a load cell."""


def _retry(
    scene: _GuardedSlideRobot,
    target_m: np.ndarray,
    centre_m: np.ndarray,
    q_target: np.ndarray,
    rotation: np.ndarray,
) -> tuple[np.ndarray, bool] | None:
    """One retry: guarded straight moves to the standoff, then in to q_target; a stop on either
    backs off along that move and ends the retry. Returns the reached joints and whether it
    stopped; None when there is no standoff to start from (no side, or out of reach)."""
    standoff_m = retry_standoff_m(target_m, centre_m)
    if standoff_m is None:
        return None
    ik = scene.solve_ik(standoff_m, rotation)
    if ik.position_error_m > 1e-3:
        return None
    from_m = scene.hand_position_m()
    for leg_q, leg_m in ((ik.q, standoff_m - from_m), (q_target, target_m - standoff_m)):
        q_reached, stopped = scene.move_joints_guarded(leg_q, detours=False)
        if stopped:
            return _back_off(scene, leg_m, rotation), True
    return q_reached, False


def _back_off(scene: SlideRobot, approach_m: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Move the hand GUARD_BACK_OFF_M back along the approach from where it stopped; returns
    the reached joints."""
    length = float(np.linalg.norm(approach_m))
    if length == 0.0:
        return scene.joint_positions()
    back = scene.hand_position_m() - approach_m * (GUARD_BACK_OFF_M / length)
    ik = scene.solve_ik(back, rotation)
    return scene.move_joints(ik.q) if ik.position_error_m <= 1e-3 else scene.joint_positions()


def slide_result_dict(result: SlideResult) -> dict[str, Any]:
    """A JSON-friendly dict of a SlideResult (lists instead of arrays)."""
    return {
        k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in result._asdict().items()
    }

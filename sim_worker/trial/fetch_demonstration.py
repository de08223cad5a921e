"""An object's ATG model for the Fetch, demonstrated by running its grasp sequence once
(decision 0046).

The Fetch's controllers (sim_worker/actions/: pregrasp, grasp, lift and hold, inspect, place) run
once in the ideal world; the robot marks an aspect after each, observed by its head camera
(FetchScene's noisy RGB-D frames through the same keypoint pipeline as the torso's models,
sim_worker.vision.observation.observe):
1. `tool-in-view`: the arm parked, the object on its stand (or the table).
2. `pregrasp`: the open hand beside the object (a slide relative to the cloud's centre).
3. `grasped`: the fingers closed on it (`grasp`).
4. `lifted`: raised LIFT_HEIGHT_M and held HOLD_S (`lift`).
5. `inspected`: turned before the head camera and brought back (`inspect`, decision 0050); its
   appearance is the object's own name, what the inspection tells apart, and the inspect
   action's parameters carry the signature the robot read (demonstrated_signature).
6. `placed`: set back where it was grasped, the hand backed out (`place`); when the robot's
   place fails (the hex driver's peg on the socket's rim, decision 0042), the demonstrator puts
   the object back by hand and the place edge starts with that failure.
7. Head views (decision 0051): the object put back, the arm parked, the head turned to each of
   FETCH_VIEWS' poses (`look-left`, `look-right`, `look-down`), each reached by its look from
   tool-in-view and from every other view, and back by `look-ahead`.
Each edge starts with the demonstration's outcome as its statistics (one success), and learns
from every trial's outcome after.

Built for a noise profile (`funnel_profile`, demo-build's `--noise-profile`), the model also
funnels into `pregrasp` (decision 0049): the aspect is then built again for the funnel
(`fetch_funnel.build_pregrasp_aspect`, decision 0047: 640x480, its repeatable keypoints,
calibrated there) in that profile's world with the build's own errors; its observation becomes
the pregrasp's and its calibration is stored with it, the model gains the funnel action `servo`,
and the pregrasp's region of attraction is PREGRASP_ROA_M. Without one the model is today's:
no funnel, its plans slide-grasp-lift-place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner import Action, ActionEdge, ActionKind, Aspect, ObjectModel, OutcomeStats
from planner.enums import Controller
from planner.inspection import Signature, signature_parameters
from planner.noise_profile import IDEAL, REALISTIC, NoiseProfile
from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import Outcome, object_centre_m
from sim_worker.actions.grasp import grasp, pregrasp
from sim_worker.actions.inspect import INSPECT_HEIGHT_PX, INSPECT_WIDTH_PX, inspect
from sim_worker.actions.lift import LIFT_HEIGHT_M, hold, lift
from sim_worker.actions.place import place
from sim_worker.errors import DemonstrationError, InvalidArgument
from sim_worker.robots import LoadedRobot
from sim_worker.servo import Calibration
from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD, FetchScene
from sim_worker.sim.fetch_servo import HeadView
from sim_worker.sim.sensor import TrialErrors, draw_trial_errors
from sim_worker.trial.demonstration import (
    BUILD_SEED_BASE,
    DemoAspect,
    Demonstration,
    model_robot,
)
from sim_worker.trial.grasp_trial import HOLD_S
from sim_worker.vision.observation import Observation, observe

if TYPE_CHECKING:
    from sim_worker.trial.fetch_funnel import FunnelAspect

TOOL_IN_VIEW, PREGRASP, GRASPED, LIFTED, PLACED = (
    "tool-in-view",
    "pregrasp",
    "grasped",
    "lifted",
    "placed",
)
INSPECTED = "inspected"
SLIDE_TO_PREGRASP, GRASP, LIFT, PLACE = ("slide-to-pregrasp", "grasp", "lift", "place")
#: The funnel action, as the torso's (its visual servo).
SERVO = "servo"
INSPECT = "inspect"
#: The pregrasp's ε-region, m: the open fingers (about 5 cm apart) close on a handle a
#: centimetre off their centre, so a slide-slide plan's summed ε_u may be that large.
PREGRASP_EPSILON_M = 0.01
#: ε_u of the slide to pregrasp, m: its target is the depth cloud's centre, which the realistic
#: profile's camera-pose error moves by a few millimetres.
SLIDE_ERROR_BOUND_M = 0.005
#: ε_u of the look edges, m (as a demo.yaml view's default error_bound_m).
LOOK_ERROR_BOUND_M = 0.01
HOME_VIEW_ACTION = "look-ahead"


@dataclass(frozen=True, slots=True)
class FetchView:
    """A head view of the parked arm's scene: its aspect, its look action, the head's joint
    targets (pan left positive, tilt down positive, rad) and the library objects' own labels at
    it, ((object, appearance), ...): only objects that the measured likelihood ratios tell
    apart from the rest (decision 0051); every other object's appearance is the view's name."""

    name: str
    action: str
    pan_rad: float
    tilt_rad: float
    labels: tuple[tuple[str, str], ...] = ()


#: The Fetch's head views (decision 0051, benchmarks.fetch_views): the torso's three directions,
#: turned far enough to change what the camera sees and keep the object and stand in view. No
#: view has labels of its own: none tells apart what the default view (shared by every object,
#: decision 0050) does not already (the measured ratios: decision 0051).
FETCH_VIEWS: tuple[FetchView, ...] = (
    FetchView("tool-from-left", "look-left", 0.3, HEAD_LOOK_TILT_RAD),
    FetchView("tool-from-right", "look-right", -0.3, HEAD_LOOK_TILT_RAD),
    FetchView("tool-from-above", "look-down", 0.0, HEAD_LOOK_TILT_RAD + 0.25),
)
#: The aspects' ε-regions where no slide ends, m (the gripper's steps are certified by their
#: statistics, not by a region: decision 0043).
ASPECT_EPSILON_M = 0.002
#: The pregrasp funnel's region of attraction, m: the largest offset from which every funnel
#: of `benchmarks.servo --robot fetch --noise-profile realistic` converged (5 of 5 from 1 and
#: 2 cm, 3 of 5 from 3 cm: decision 0047's table; why this figure: decision 0049).
PREGRASP_ROA_M = 0.02


def _marked(scene: FetchScene, name: str, kind: str, max_features: int) -> DemoAspect:
    """The aspect `name` where the robot is now: its observation and believed hand (3,) m, with
    the demonstrator's true hand and joints beside them."""
    obs: Observation = observe(HeadView(scene), kind, max_features, with_truth=False)
    hand_m, _ = scene.believed_hand()
    return DemoAspect(
        name,
        obs,
        hand_m,
        None,
        scene.truth_hand_pos_m(),
        scene.data.qpos[scene.qpos_index].copy(),
    )


def _check(outcome: Outcome, what: str, obj: ObjectSpec) -> None:
    if not outcome.ok:
        raise DemonstrationError(
            f"demonstration of {obj.name} on the Fetch: {what} failed: {outcome.reason}"
        )


def fetch_model(
    name: str,
    robot: LoadedRobot,
    slide_offset_m: np.ndarray,
    obj: ObjectSpec,
    placed: bool = True,
    signature: Signature | None = None,
    view_appearances: Mapping[str, str] | None = None,
    funnel: bool = False,
) -> ObjectModel:
    """The Fetch's model `name` of `obj`: the five aspects, the slide (σ̃ = the pregrasp hand
    minus the parked view's cloud centre, (3,) m) and the gripper's actions, every edge
    starting with the demonstration's outcome: one success (the place's one failure when the
    demonstration's place failed, `placed` false). With the inspection's `signature`, also the
    inspected aspect (appearance: obj's name), the inspect action carrying it and the edges
    lifted -> inspected -> placed (lifted -> placed stays: the grasp trial's short path). With
    `view_appearances` ({view: appearance}), also FETCH_VIEWS' aspects, looks and edges.
    `funnel`: the funnel action too, and the pregrasp's region of attraction PREGRASP_ROA_M
    (else 0: no funnel into it)."""
    dx, dy, dz = (float(v) for v in slide_offset_m)
    actions: tuple[Action, ...] = (
        Action(
            SLIDE_TO_PREGRASP,
            ActionKind.SLIDE,
            controller=Controller.RELATIVE_TO_CLOUD_CENTRE,
            parameters={"dx_m": dx, "dy_m": dy, "dz_m": dz},
            motor_resources=("arm",),
        ),
        Action(GRASP, ActionKind.GRASP, motor_resources=("arm", "gripper")),
        Action(
            LIFT,
            ActionKind.LIFT,
            parameters={"height_m": LIFT_HEIGHT_M, "hold_s": HOLD_S},
            motor_resources=("arm", "gripper"),
        ),
        Action(PLACE, ActionKind.PLACE, motor_resources=("arm", "gripper")),
    )
    names: tuple[str, ...] = (TOOL_IN_VIEW, PREGRASP, GRASPED, LIFTED, PLACED)
    if signature is not None:
        actions += (_inspect_action(signature),)
        names = (*names[:-1], INSPECTED, PLACED)
    if funnel:
        actions += (
            Action(
                SERVO,
                ActionKind.FUNNEL,
                controller=Controller.VISUAL_SERVO,
                motor_resources=("arm",),
            ),
        )
    aspects = tuple(
        Aspect(
            a,
            epsilon_radius_m=PREGRASP_EPSILON_M if a == PREGRASP else ASPECT_EPSILON_M,
            roa_radius_m=PREGRASP_ROA_M if funnel and a == PREGRASP else 0.0,
            # What the inspection tells apart is the object itself (decision 0050).
            appearance=obj.name if a == INSPECTED else a,
        )
        for a in names
    )
    once = OutcomeStats(successes=1)
    edges: tuple[ActionEdge, ...] = (
        ActionEdge(TOOL_IN_VIEW, PREGRASP, SLIDE_TO_PREGRASP, SLIDE_ERROR_BOUND_M, once),
        ActionEdge(PREGRASP, GRASPED, GRASP, 0.0, once),
        ActionEdge(GRASPED, LIFTED, LIFT, 0.0, once),
        ActionEdge(LIFTED, PLACED, PLACE, 0.0, once if placed else OutcomeStats(failures=1)),
    )
    if signature is not None:
        edges += (
            ActionEdge(LIFTED, INSPECTED, INSPECT, 0.0, once),
            ActionEdge(INSPECTED, PLACED, PLACE, 0.0, once if placed else OutcomeStats(failures=1)),
        )
    if view_appearances is not None:
        aspects, actions, edges = _with_views(aspects, actions, edges, view_appearances)
    return ObjectModel(name, aspects, actions, edges, robot=model_robot(robot))


def _with_views(
    aspects: tuple[Aspect, ...],
    actions: tuple[Action, ...],
    edges: tuple[ActionEdge, ...],
    appearances: Mapping[str, str],
) -> tuple[tuple[Aspect, ...], tuple[Action, ...], tuple[ActionEdge, ...]]:
    """FETCH_VIEWS' aspects (appearance from `appearances`, else the view's name, shared by
    every object), their looks (the head-viewpoint controller, σ̃ = the head's joint targets)
    into each view from tool-in-view and every other view, and look-ahead back to tool-in-view,
    as planner.objects.model does for the torso's demo.yaml views."""
    head = ("head",)
    for v in FETCH_VIEWS:
        aspects += (
            Aspect(
                v.name,
                epsilon_radius_m=ASPECT_EPSILON_M,
                roa_radius_m=0.0,
                appearance=appearances.get(v.name, v.name),
            ),
        )
        actions += (
            Action(
                v.action,
                ActionKind.SLIDE,
                controller=Controller.HEAD_VIEWPOINT,
                parameters={"pan_rad": v.pan_rad, "tilt_rad": v.tilt_rad},
                motor_resources=head,
            ),
        )
        for source in [TOOL_IN_VIEW] + [w.name for w in FETCH_VIEWS if w != v]:
            edges += (ActionEdge(source, v.name, v.action, LOOK_ERROR_BOUND_M),)
        edges += (ActionEdge(v.name, TOOL_IN_VIEW, HOME_VIEW_ACTION, LOOK_ERROR_BOUND_M),)
    actions += (
        Action(
            HOME_VIEW_ACTION,
            ActionKind.SLIDE,
            controller=Controller.HEAD_VIEWPOINT,
            parameters={"pan_rad": 0.0, "tilt_rad": HEAD_LOOK_TILT_RAD},
            motor_resources=head,
        ),
    )
    return aspects, actions, edges


def view_appearances(obj: ObjectSpec) -> dict[str, str]:
    """{view: appearance} where FETCH_VIEWS give obj its own label (decision 0051); every
    other view's appearance is its name, shared by every object."""
    return {v.name: dict(v.labels)[obj.name] for v in FETCH_VIEWS if obj.name in dict(v.labels)}


def _marked_views(
    scene: FetchScene, errors: TrialErrors, kind: str, max_features: int
) -> list[DemoAspect]:
    """FETCH_VIEWS' aspects: the scene reset (the object back in place, the arm parked), the
    head turned to each view and marked, then back to its default view."""
    scene.reset(errors)
    marked = []
    for v in FETCH_VIEWS:
        scene.look(v.pan_rad, v.tilt_rad)
        marked.append(_marked(scene, v.name, kind, max_features))
    scene.look(0.0, HEAD_LOOK_TILT_RAD)
    return marked


def _inspect_action(signature: Signature) -> Action:
    return Action(
        INSPECT,
        ActionKind.INSPECT,
        parameters=signature_parameters(signature),
        motor_resources=("arm", "gripper", "head"),
    )


def demonstrated_signature(obj: ObjectSpec, robot: LoadedRobot, seed: int) -> Signature:
    """What the robot's own noisy sensor reads of obj's inspection: pregrasp, grasp, lift and
    inspect in a `realistic` scene at the inspection's VGA, on the build's draw (apart from
    every trial's), as benchmarks.inspect's demonstrations do (decision 0048: an ideal-world
    reading is 2 mm wider, the depth's edge noise dropping the outermost pixels)."""
    from sim_worker.sim.fetch_world import fetch_description

    scene = FetchScene(
        obj, fetch_description(robot), REALISTIC, INSPECT_WIDTH_PX, INSPECT_HEIGHT_PX
    )
    try:
        scene.reset(draw_trial_errors(REALISTIC, BUILD_SEED_BASE + seed, len(scene.qpos_index)))
        outcome, target = pregrasp(scene, obj)
        _check(outcome, "the inspection's pregrasp", obj)
        assert target is not None  # an ok pregrasp found its target
        outcome = grasp(scene, target, free=obj.rests_on == "table")
        _check(outcome, "the inspection's grasp", obj)
        empty_n = outcome.readings["empty_load_n"]
        _check(lift(scene, obj, empty_n), "the inspection's lift", obj)
        seen = inspect(scene, obj, empty_n)
        _check(seen.outcome, "the inspection", obj)
        assert seen.signature is not None  # an ok inspection reached every turn
        return seen.signature
    finally:
        scene.close()


def _grasp_to_place(
    scene: FetchScene,
    obj: ObjectSpec,
    target: np.ndarray,
    errors: TrialErrors,
    marked: list[DemoAspect],
    kind: str,
    max_features: int,
) -> bool:
    """Grasp at target (3,) m, lift and hold, inspect and place, marking grasped, lifted,
    inspected and placed onto `marked`; whether the robot's place succeeded."""
    outcome = grasp(scene, target, free=obj.rests_on == "table")
    _check(outcome, "the grasp", obj)
    grasp_pose, grasp_rotation = scene.believed_hand()
    grasp_fingers = scene.finger_positions_m()
    marked.append(_marked(scene, GRASPED, kind, max_features))
    _check(lift(scene, obj, outcome.readings["empty_load_n"]), "the lift", obj)
    _check(hold(scene, obj, HOLD_S), "the hold", obj)
    marked.append(_marked(scene, LIFTED, kind, max_features))
    _check(inspect(scene, obj, outcome.readings["empty_load_n"]).outcome, "the inspect", obj)
    marked.append(_marked(scene, INSPECTED, kind, max_features))
    placed = place(scene, obj, grasp_pose, grasp_fingers, grasp_rotation).ok
    if not placed:
        # The demonstrator puts the object back by hand (as it resets the scene between
        # demonstrations), so the model still has its placed aspect; the place edge starts
        # with this failure instead of a success.
        scene.reset(errors)
    marked.append(_marked(scene, PLACED, kind, max_features))
    return placed


def build_fetch_demonstration(
    obj: ObjectSpec,
    robot: LoadedRobot,
    name: str | None = None,
    kind: str = "orb",
    max_features: int = 500,
    seed: int = 0,
    width_px: int = 320,
    height_px: int = 240,
    funnel_profile: NoiseProfile | None = None,
) -> Demonstration:
    """Run the Fetch's grasp sequence on `obj` once in the ideal world (the build's errors drawn
    from `seed`, apart from every trial's) and mark the six aspects, with the inspection's
    signature read by demonstrated_signature; DemonstrationError when a
    step before the place fails, so no model is built of a sequence the robot could not start
    (a failed place is booked on its edge: see the module docstring). With `funnel_profile`
    the pregrasp is built again for the funnel in that profile's world (the module docstring)."""
    from sim_worker.sim.fetch_world import fetch_description

    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < BUILD_SEED_BASE:
        raise InvalidArgument("seed", seed, f"a whole number in [0, {BUILD_SEED_BASE})")
    scene = FetchScene(obj, fetch_description(robot), IDEAL, width_px, height_px)
    try:
        errors = draw_trial_errors(IDEAL, BUILD_SEED_BASE + seed, len(scene.qpos_index))
        scene.reset(errors)
        marked = [_marked(scene, TOOL_IN_VIEW, kind, max_features)]
        centre = object_centre_m(scene, obj)
        if centre is None:
            raise DemonstrationError(f"{obj.name} is not in the Fetch's head camera's view")
        outcome, target = pregrasp(scene, obj)
        _check(outcome, "the slide to pregrasp", obj)
        assert target is not None  # an ok pregrasp found its target
        marked.append(_marked(scene, PREGRASP, kind, max_features))
        placed = _grasp_to_place(scene, obj, target, errors, marked, kind, max_features)
        # Last, so the chain's aspects are observed as they always were.
        views = _marked_views(scene, errors, kind, max_features)
    finally:
        scene.close()
    signature = demonstrated_signature(obj, robot, seed)
    model = fetch_model(
        name or obj.name,
        robot,
        marked[1].hand_m - centre,
        obj,
        placed,
        signature,
        view_appearances(obj),
        funnel=funnel_profile is not None,
    )
    calibrations: dict[str, Calibration] = {}
    if funnel_profile is not None:
        aspect = _funnel_aspect(obj, robot, funnel_profile, seed, kind)
        marked[1] = dataclasses.replace(marked[1], observation=aspect.observation)
        calibrations[PREGRASP] = aspect.calibration
    marked[0] = dataclasses.replace(marked[0], cloud_centre_m=centre)
    return Demonstration(
        model,
        tuple(marked + views),
        np.zeros(2),
        calibrations,
        IDEAL,
        seed=seed,
        object_spec=obj,
        view_names=tuple(v.name for v in views),
    )


def _funnel_aspect(
    obj: ObjectSpec, robot: LoadedRobot, profile: NoiseProfile, seed: int, kind: str
) -> FunnelAspect:
    """The funnel's pregrasp aspect of `obj`, built in `profile`'s world at the funnel's
    resolution with the build's errors for `seed` under that profile (decision 0047)."""
    from sim_worker.sim.fetch_world import fetch_description
    from sim_worker.trial.fetch_funnel import (
        FUNNEL_HEIGHT_PX,
        FUNNEL_WIDTH_PX,
        build_pregrasp_aspect,
    )

    desc = fetch_description(robot)
    scene = FetchScene(obj, desc, profile, FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX)
    try:
        errors = draw_trial_errors(profile, BUILD_SEED_BASE + seed, len(scene.qpos_index))
        return build_pregrasp_aspect(scene, obj, errors, kind)
    finally:
        scene.close()

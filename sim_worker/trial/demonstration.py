"""Building an object's ATG model by a scripted demonstration (the paper, section 5).

The paper's teleoperator drives the hand and marks the moments that become aspects; here a
script plays the demonstrator, driven by a DemonstrationSpec (planner.objects; default: the
library's demonstration of the scene's object). Like a teleoperator looking at the scene, it
places the hand by where the object's grasp site is (ground truth); the *model* it builds holds
only what the robot sensed, through a `Robot` of the build's noise profile (its noisy frames, the
camera pose it believes, its encoders and the forward kinematics of them), in that profile's
world. The screwdriver's spec pair gives the paper's demonstration:
1. `tool-in-view`: arm parked, the screwdriver on its stand, no robot part in view.
2. `hand-beside-tool`: the hand about 7 cm right of the handle, at the grasp orientation.
3. `pregrasp`: after a straight move, thumb, index and middle finger around the handle.
Each slide's σ̃ is inferred from the aspects it joins: relative_to_cloud_centre, the hand at the
target aspect minus the segmented cloud centre at the (parked) source aspect; relative_to_hand,
the hand at the target minus the hand at the source (forward kinematics). Names, ε, RoA and
ε_u are the spec's.

Right after the demonstration, in the demonstrated world, each funnel aspect is calibrated (its
probe-gn J_v, static keypoints and ε thresholds) by the same Robot: that is build time, and the
calibrations are stored with the model, so no trial ever has to put the world back to measure them.
The build's errors (camera pose, encoder offsets, frame noise) are drawn from its own seed, kept
apart from every trial's: a real robot's model carries the errors of the day it was built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner import TORSO, ActionKind, ObjectModel, model_to_body
from planner import Robot as ModelRobot
from planner.enums import Controller
from planner.noise_profile import IDEAL, NoiseProfile
from planner.objects import (
    DemonstrationSpec,
    ObjectSpec,
    SpecError,
    demonstrated_model,
    load_demonstration,
    object_to_wire,
)
from planner.objects.spec import AspectSpec, HandPose
from sim_worker.actions.manual import run_manual_action
from sim_worker.errors import DemonstrationError, InvalidArgument, SimError
from sim_worker.remote.client import ServiceClient
from sim_worker.robots import LoadedRobot
from sim_worker.servo import Calibration
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import GRASP_ROTATION, PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.sim.worlds import World
from sim_worker.trial.assets import (
    TARGET_KEYPOINTS,
    ModelAssets,
    assets_from_observations,
    calibrate_in_place,
    needs_calibration,
)
from sim_worker.trial.calibration_body import calibration_to_body
from sim_worker.vision.observation import Observation, observe, rgb_png
from sim_worker.vision.target import as_target

#: How far the demonstrated hand may end from the demonstrator's intent, m.
DEMO_TOLERANCE_M = 1e-3
#: A reach closer than this is done; a farther one is corrected by re-aiming, m. The ideal
#: world's actuators settle an order of magnitude closer; an arm under gravity misses by its
#: servos' steady-state tracking error (about a millimetre at the hand), which the demonstrator
#: corrects as a teleoperator would, by nudging the hand by what it missed.
REACH_TOLERANCE_M = 1e-4
#: Corrections after the first reach.
MAX_REACH_CORRECTIONS = 4
#: A build seeded `seed` draws its errors as the trial seeded BUILD_SEED_BASE + seed would: above
#: every trial seed the API admits (< 2^32), so a model never shares a trial's errors.
BUILD_SEED_BASE = 2**32


@dataclass(frozen=True, slots=True)
class DemoAspect:
    """One marked moment: its observation, the hand (3,) m by forward kinematics of the robot's
    encoders, and the centre (3,) m of the robot's point cloud of the observation (None when no
    cloud was needed). hand_truth_m (3,) m and joints_truth_rad (7,) are the demonstrator's
    (ground truth): what it puts the arm back to when it calibrates the aspect, never the model."""

    name: str
    observation: Observation
    hand_m: np.ndarray
    cloud_centre_m: np.ndarray | None
    hand_truth_m: np.ndarray
    joints_truth_rad: np.ndarray


@dataclass(frozen=True, slots=True)
class Demonstration:
    """The demonstrated model and its aspects, in the demonstration's order."""

    model: ObjectModel
    aspects: tuple[DemoAspect, ...]
    object_offset_m: np.ndarray
    #: Each funnel aspect's calibration, measured in the demonstrated world.
    calibrations: Mapping[str, Calibration] = field(default_factory=dict)
    #: The noise profile and seed the model was built under.
    noise_profile: NoiseProfile = IDEAL
    seed: int = 0
    #: The object demonstrated on: posted with the model (`object`), so a worker can rebuild it.
    object_spec: ObjectSpec | None = None
    #: The information-gathering aspects (head views, manual actions), after the chain.
    view_names: tuple[str, ...] = ()

    def aspect(self, name: str) -> DemoAspect:
        for a in self.aspects:
            if a.name == name:
                return a
        raise InvalidArgument("aspect", name, "one of " + ", ".join(a.name for a in self.aspects))

    def assets(self) -> ModelAssets:
        """The worker's assets for this model, as a worker that fetched it would hold them."""
        observations = {a.name: a.observation for a in self.aspects}
        return assets_from_observations(self.model, observations, calibrations=self.calibrations)


def _move_hand_to(
    scene: Scene, target_m: np.ndarray, what: str, rotation: np.ndarray = GRASP_ROTATION
) -> None:
    """Reach target_m at `rotation` (default: the grasp orientation); a reach that falls short
    (the arm's tracking error) is re-aimed by what it missed, from where the arm is."""
    aim_m = np.asarray(target_m, float)
    for _ in range(1 + MAX_REACH_CORRECTIONS):
        scene.move_joints(scene.solve_ik(aim_m, rotation).q)
        miss_m = target_m - scene.hand_position_m()
        if np.linalg.norm(miss_m) <= REACH_TOLERANCE_M:
            return
        aim_m = aim_m + miss_m
    error = float(np.linalg.norm(miss_m))
    if error > DEMO_TOLERANCE_M:
        raise DemonstrationError(
            f"demonstration: the hand did not reach {what} "
            f"({error * 1e3:.1f} mm away; tolerance {DEMO_TOLERANCE_M * 1e3:.0f} mm)"
        )


def build_robot(scene: Scene, profile: NoiseProfile = IDEAL, seed: int = 0) -> Robot:
    """The robot that senses a build seeded `seed` under `profile`, in `scene` (which must be of
    the profile's world); its errors are drawn as for the trial seeded BUILD_SEED_BASE + seed."""
    world = world_for(profile)
    if scene.world != world:
        raise InvalidArgument(
            "scene.world", scene.world, f"{world!r}, the world of noise profile {profile.name!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < BUILD_SEED_BASE:
        raise InvalidArgument("seed", seed, f"a whole number in [0, {BUILD_SEED_BASE})")
    errors = draw_trial_errors(profile, BUILD_SEED_BASE + seed, len(scene.arm_joint_names))
    return Robot(scene, profile, errors)


def _observe(scene: Scene, robot: Robot, kind: str, max_features: int) -> Observation:
    """What the robot senses now, with the ground-truth hand pose for evaluation."""
    sensed = observe(robot, kind, max_features, with_truth=False)
    return dataclasses.replace(sensed, hand_pose_truth_m=scene.hand_relative_to_tool_m())


def _aspect(
    scene: Scene,
    robot: Robot,
    name: str,
    observation: Observation,
    cloud_centre_m: np.ndarray | None = None,
) -> DemoAspect:
    """The aspect `name` marked now: the robot's observation and hand, the demonstrator's truth."""
    return DemoAspect(
        name,
        observation,
        robot.hand_position_m(),
        cloud_centre_m,
        hand_truth_m=scene.hand_position_m(),
        joints_truth_rad=scene.joint_positions(),
    )


def _rpy_matrix(rpy_rad: Sequence[float]) -> np.ndarray:
    """Rotation (3, 3) of roll, pitch, yaw (rad) about x, y, z: Rz @ Ry @ Rx."""
    r, p, y = (float(a) for a in rpy_rad)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def hand_goal(grasp_site_m: np.ndarray, pose: HandPose) -> tuple[np.ndarray, np.ndarray]:
    """The hand's target (3,) world m and orientation (3, 3) of a spec pose, for the object at
    its nominal orientation (object axes = world axes) with its grasp site at grasp_site_m."""
    position = np.asarray(grasp_site_m, float) + np.asarray(pose.position_m, float)
    rotation = GRASP_ROTATION @ _rpy_matrix(pose.rotation_rpy_rad)
    return position, rotation


def check_reachable(scene: Scene, spec: DemonstrationSpec, source: str = "demonstration") -> None:
    """Raise SpecError naming `source` and the aspect's hand field for the first demonstrated
    pose no joint configuration reaches within DEMO_TOLERANCE_M (IK residual): before the arm
    moves, so nothing is built or posted. Reads the grasp site (the demonstrator's view)."""
    grasp = scene.tool_handle_position_m()
    for i, aspect in enumerate(spec.aspects):
        if not isinstance(aspect.hand, HandPose):
            continue
        target, rotation = hand_goal(grasp, aspect.hand)
        ik = scene.solve_ik(target, rotation)
        if ik.position_error_m > DEMO_TOLERANCE_M:
            raise SpecError(
                source,
                f"aspects.{i}.hand.position_m",
                f"aspect {aspect.name!r}: the arm cannot reach {np.round(target, 4).tolist()} m "
                f"(IK residual {ik.position_error_m * 1e3:.1f} mm; tolerance "
                f"{DEMO_TOLERANCE_M * 1e3:.0f} mm)",
            )


def _reach_aspect(
    scene: Scene, aspect: AspectSpec, grasp_m: np.ndarray, start_m: np.ndarray
) -> None:
    assert isinstance(aspect.hand, HandPose)  # the spec parks the first aspect only
    goal, rotation = hand_goal(grasp_m, aspect.hand)
    what = f"the pose of {aspect.name!r}"
    if aspect.approach == "direct":
        _move_hand_to(scene, goal, what, rotation)
        return
    # The demonstrator moves straight from where it sees the hand, to where it sees the goal.
    for fraction in np.linspace(0.0, 1.0, aspect.waypoints + 1)[1:]:
        _move_hand_to(scene, start_m + fraction * (goal - start_m), what, rotation)


def demonstrable(spec: DemonstrationSpec, world: str) -> DemonstrationSpec:
    """The part of `spec` a demonstration in `world` can show. Where nothing collides (the ideal
    world) a manual action moves nothing, so the chains that follow it from where it leaves the
    object are left out of the model: no pose relative to where a toppled object lies exists."""
    if world != World.IDEAL or not any(m.then for m in spec.manual):
        return spec
    manual = [m.model_copy(update={"then": []}) for m in spec.manual]
    return spec.model_copy(update={"manual": manual})


def build_demonstration(
    scene: Scene,
    kind: str = "orb",
    max_features: int = 500,
    name: str | None = None,
    object_offset_m: Sequence[float] = (0.0, 0.0),
    profile: NoiseProfile = IDEAL,
    seed: int = 0,
    spec: DemonstrationSpec | None = None,
    source: str = "demonstration",
    calibrate: bool = True,
) -> Demonstration:
    """Run the demonstration `spec` (default: the library's for the scene's object) in `scene`
    (of `profile`'s world) and build the model `name` (default: the object's name; no HTTP),
    sensed by the robot of `build_robot(scene, profile, seed)`, of the part of the spec the
    world can demonstrate (`demonstrable`). A pose the arm cannot reach is a SpecError naming
    `source` and the field, raised before anything moves (in a chain after a manual action, a
    DemonstrationError when it is reached). calibrate=False leaves the funnel aspects
    uncalibrated (pictures, quick checks)."""
    if spec is None:
        spec = load_demonstration(scene.object_spec.name)
    spec = demonstrable(spec, scene.world)
    robot = build_robot(scene, profile, seed)
    scene.reset(object_offset_m=object_offset_m, q_arm=PARK_Q)
    check_reachable(scene, spec, source)
    obs1 = _observe(scene, robot, kind, max_features)
    centre1 = robot.tool_cloud_centre_m(obs1.rgb, obs1.depth_m)
    aspects = [_aspect(scene, robot, spec.aspects[0].name, obs1, centre1)]
    grasp = scene.tool_handle_position_m()
    for aspect_spec in spec.aspects[1:]:
        _reach_aspect(scene, aspect_spec, grasp, aspects[-1].hand_truth_m)
        observation = _observe(scene, robot, kind, max_features)
        aspects.append(_aspect(scene, robot, aspect_spec.name, observation))

    offsets: dict[str, Sequence[float]] = {}
    for i, edge in enumerate(spec.edges):
        source_aspect, target = aspects[i], aspects[i + 1]
        if edge.controller == Controller.RELATIVE_TO_CLOUD_CENTRE:
            assert source_aspect.cloud_centre_m is not None  # the spec starts these parked
            offsets[edge.action] = (target.hand_m - source_aspect.cloud_centre_m).tolist()
        else:
            offsets[edge.action] = (target.hand_m - source_aspect.hand_m).tolist()
    # The chains after manual actions are demonstrated last; their slides' σ̃ are filled in then.
    provisional = {a: (0.0, 0.0, 0.0) for m in spec.manual for a in m.follow_actions()}
    model = demonstrated_model(name or scene.object_spec.name, spec, offsets | provisional)
    demo = Demonstration(
        model,
        tuple(aspects),
        np.asarray(object_offset_m, float),
        noise_profile=profile,
        seed=seed,
        object_spec=scene.object_spec,
    )
    if calibrate:
        demo = dataclasses.replace(demo, calibrations=calibrate_demonstration(scene, demo, robot))
    if not spec.views and not spec.manual:
        return demo
    # Last, so the chain's observations and calibrations draw the frame noise they always drew.
    views = _observe_views(scene, robot, spec, kind, max_features, object_offset_m)
    manual = _observe_manual(
        scene, robot, spec, demo.model, kind, max_features, object_offset_m, calibrate
    )
    if manual.offsets_m:
        model = demonstrated_model(model.name, spec, offsets | manual.offsets_m)
    return dataclasses.replace(
        demo,
        model=model,
        aspects=demo.aspects + views + manual.aspects,
        view_names=tuple(v.name for v in views + manual.aspects),
        calibrations={**demo.calibrations, **manual.calibrations},
    )


@dataclass(frozen=True, slots=True)
class _ManualMarks:
    """What the manual actions' demonstrations marked: their aspects and those of the chains
    after them, those chains' slide offsets (3,) m and their funnel aspects' calibrations."""

    aspects: tuple[DemoAspect, ...]
    offsets_m: dict[str, Sequence[float]]
    calibrations: dict[str, Calibration]


def _observe_manual(
    scene: Scene,
    robot: Robot,
    spec: DemonstrationSpec,
    model: ObjectModel,
    kind: str,
    max_features: int,
    object_offset_m: Sequence[float],
    calibrate: bool = True,
) -> _ManualMarks:
    """The aspect each manual action leaves, run by its own controller from the parked arm (the
    object put back in place first: a demonstrator resets the scene between demonstrations),
    then the chain after it: the hand placed relative to where the object now lies, each funnel
    aspect calibrated there (putting the object back would undo the action)."""
    marked: list[DemoAspect] = []
    offsets: dict[str, Sequence[float]] = {}
    calibrations: dict[str, Calibration] = {}
    for manual in spec.manual:
        scene.reset(object_offset_m=object_offset_m, q_arm=PARK_Q)
        run_manual_action(robot, model.action(manual.action))
        observation = _observe(scene, robot, kind, max_features)
        centre_m = None
        if manual.then:  # the chain's first slide is relative to this cloud's centre
            centre_m = robot.tool_cloud_centre_m(observation.rgb, observation.depth_m)
        source = _aspect(scene, robot, manual.name, observation, centre_m)
        marked.append(source)
        origin_m, rotation = scene.tool_pose()  # the demonstrator's view (ground truth)
        for follow in manual.then:
            target = origin_m + rotation @ np.asarray(follow.position_m, float)
            _move_hand_to(scene, target, f"the pose of {follow.name!r}")
            observation = _observe(scene, robot, kind, max_features)
            reached = _aspect(scene, robot, follow.name, observation)
            if follow.controller == Controller.RELATIVE_TO_CLOUD_CENTRE:
                assert source.cloud_centre_m is not None  # the spec starts it at the manual one
                offsets[follow.action] = (reached.hand_m - source.cloud_centre_m).tolist()
            else:
                offsets[follow.action] = (reached.hand_m - source.hand_m).tolist()
            aspect = model.aspect(follow.name)
            if calibrate and needs_calibration(aspect):
                target_view = as_target(observation, TARGET_KEYPOINTS)
                with scene.guarded():
                    calibrations[follow.name] = calibrate_in_place(robot, aspect, target_view)
            marked.append(reached)
            source = reached
    scene.reset(object_offset_m=object_offset_m, q_arm=PARK_Q)
    return _ManualMarks(tuple(marked), offsets, calibrations)


def _observe_views(
    scene: Scene,
    robot: Robot,
    spec: DemonstrationSpec,
    kind: str,
    max_features: int,
    object_offset_m: Sequence[float],
) -> tuple[DemoAspect, ...]:
    """The first aspect seen from each of the spec's head viewpoints, the arm parked; the head
    is turned back to its default view after."""
    if not spec.views:
        return ()
    scene.reset(object_offset_m=object_offset_m, q_arm=PARK_Q)
    marked = []
    for view in spec.views:
        robot.move_head(float(view.head.pan_rad), float(view.head.tilt_rad), float(view.head.zoom))
        observation = _observe(scene, robot, kind, max_features)
        marked.append(_aspect(scene, robot, view.name, observation))
    robot.move_head(0.0, 0.0)
    return tuple(marked)


def calibrate_demonstration(
    scene: Scene, demo: Demonstration, robot: Robot | None = None
) -> dict[str, Calibration]:
    """Each funnel aspect's calibration in the demonstrated world, measured by `robot` (default:
    `build_robot` of the demonstration's profile and seed). The demonstrator puts the arm back at
    the aspect's demonstrated joints: build time, when that world is the nominal one by
    definition; where the arm then sags off the demonstrated hand (an arm under gravity), it moves
    it back. The measurement itself reads only what the robot senses (the scene is guarded)."""
    if robot is None:
        robot = build_robot(scene, demo.noise_profile, demo.seed)
    calibrations: dict[str, Calibration] = {}
    targets = demo.assets().targets
    for demo_aspect in demo.aspects:
        aspect = demo.model.aspect(demo_aspect.name)
        if not needs_calibration(aspect) or demo_aspect.observation.joint_positions is None:
            continue
        scene.reset(
            object_offset_m=demo.object_offset_m.tolist(), q_arm=demo_aspect.joints_truth_rad
        )
        if np.linalg.norm(scene.hand_position_m() - demo_aspect.hand_truth_m) > REACH_TOLERANCE_M:
            _move_hand_to(scene, demo_aspect.hand_truth_m, f"{aspect.name} again to calibrate it")
        with scene.guarded():
            calibrations[aspect.name] = calibrate_in_place(robot, aspect, targets[aspect.name])
    return calibrations


def aspects_figure(demo: Demonstration, gap_px: int = 4) -> np.ndarray:
    """The paper's Figure 6: the demonstrated chain's aspect images (not the head views) side
    by side, (H, n W + (n - 1) gap, 3) uint8; a shorter image (a Fetch model's pregrasp is
    the funnel's 640x480 frame, the others 320x240) is padded white below to the tallest."""
    images = [a.observation.rgb for a in demo.aspects if a.name not in demo.view_names]
    h = max(image.shape[0] for image in images)
    images = [np.pad(i, ((0, h - i.shape[0]), (0, 0), (0, 0)), constant_values=255) for i in images]
    gap = np.full((h, gap_px, 3), 255, np.uint8)
    parts: list[np.ndarray] = []
    for i, image in enumerate(images):
        if i:
            parts.append(gap)
        parts.append(image)
    return np.hstack(parts)


def save_aspect_images(demo: Demonstration, out_dir: Path) -> list[Path]:
    """Write <aspect>.png for each aspect and aspects.png (Figure 6) into out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for a in demo.aspects:
        path = out_dir / f"{a.name}.png"
        path.write_bytes(rgb_png(a.observation.rgb))
        paths.append(path)
    figure = out_dir / "aspects.png"
    figure.write_bytes(rgb_png(aspects_figure(demo)))
    paths.append(figure)
    return paths


#: The robots whose visual servo (sim_worker/servo) runs, so their models may funnel: the
#: torso's, and the Fetch's through its servo body (decisions 0047, 0049).
SERVO_ROBOTS = frozenset({TORSO.name, "fetch"})


def model_robot(robot: LoadedRobot | None = None) -> ModelRobot:
    """The robot a demonstrated model is posted with (its `robot`: a name and the action kinds
    it executes, not the simulated Robot), from the loaded robot spec (default: the torso):
    every robot slides, those of SERVO_ROBOTS funnel, one with a gripper grasps, lifts and
    inspects and places. The one place it is chosen."""
    if robot is None:
        return TORSO
    kinds = [ActionKind.SLIDE]
    if robot.name in SERVO_ROBOTS:
        kinds.append(ActionKind.FUNNEL)
    if robot.spec.gripper is not None:
        kinds += [ActionKind.GRASP, ActionKind.LIFT, ActionKind.INSPECT, ActionKind.PLACE]
    return ModelRobot(robot.name, tuple(kinds))


def post_demonstration(client: ServiceClient, demo: Demonstration, description: str = "") -> int:
    """POST the model (with its object spec's wire form as `object`, and its robot, chosen by
    model_robot() when it was built, as `robot`), PUT each aspect's observation, then each
    funnel aspect's calibration (an observation PUT deletes the aspect's calibration, so
    calibrations go last); returns the model id.

    A failure after the model exists deletes it again, so no half-built model is left behind,
    and raises DemonstrationError saying so.
    """
    body = model_to_body(demo.model, description)
    if demo.object_spec is not None:
        body["object"] = object_to_wire(demo.object_spec)
    model_id = client.create_model(body).id
    try:
        for a in demo.aspects:
            client.put_observation(model_id, a.name, a.observation.to_contract())
        for aspect, calibration in demo.calibrations.items():
            client.put_calibration(model_id, aspect, calibration_to_body(calibration))
    except BaseException as exc:
        try:
            client.delete_model(model_id)
        except SimError as cleanup:
            raise DemonstrationError(
                f"posting model {model_id} failed: {exc}; and it could not be deleted again: "
                f"{cleanup}"
            ) from exc
        if isinstance(exc, SimError):
            raise DemonstrationError(
                f"posting model {model_id} failed, so it was deleted again: {exc}"
            ) from exc
        raise
    return model_id

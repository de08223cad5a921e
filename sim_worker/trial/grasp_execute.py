"""A claimed grasp trial on a model of a robot with a gripper (decision 0046): the worker runs
`run_grasp_trial` (sim_worker/trial/grasp_trial.py) on a FetchScene of the model's object, under
the trial's noise profile and seed, and reports it in the contract's terms.

- `grasp`: ground truth's fields (evaluation only), with the robot's own verdict beside them.
- `steps` and `edge_outcomes`: one per planned action (slide to pregrasp, grasp, lift with its
  hold, place) that ran; where it landed is the robot's verdict (its target when the robot
  judged it done, else its source), so the edges' statistics learn from the robot's sensing.
- A plan with the funnel into pregrasp after the slide (a model that funnels, decision 0049)
  runs it on the model's stored target and calibration (fetched from the service as the
  torso's ModelAssets are): its step says whether it converged (its own ε-test), its iterations
  and stop, with ground truth's errors beside them; as the torso's, the slide's edge outcome
  says whether the funnel after it converged and how far it moved the hand. The trial goes on
  when it did not converge (its outcome then fails). Such a model's trials run at its funnel's
  resolution (FUNNEL_WIDTH_PX x FUNNEL_HEIGHT_PX), its plans with and without the funnel alike,
  so the same seed gives both the same slide.
- `outcome`: succeeded when the robot judged every planned action done.
- `tool_out_of_stand` (ground truth): knocked out by a failed grasp, or lifted and not placed.
- `video`: the head camera's frames (noise drawn from a stream of its own, so filming changes
  nothing of the trial), one offered after every move, close and hold.

The robot is the model's (`robot.name`, a library robot the Fetch world can build); anything
else is a failed result that says why, never a crashed worker.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from planner import ActionKind
from planner.contract import EdgeOutcome, ModelOut, StepResult, TrialResultIn
from planner.contract.models import RobotOut
from planner.contract.trials import GraspResult, RobotVerdict
from planner.enums import FunnelStop, Outcome, ProfileName
from planner.noise_profile import NoiseProfile
from planner.objects import ObjectSpec
from sim_worker.errors import SimError
from sim_worker.servo import Calibration
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.sensor import noisy_frame
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.fetch_funnel import FUNNEL_HEIGHT_PX, FUNNEL_WIDTH_PX
from sim_worker.trial.grasp_trial import PregraspFunnel
from sim_worker.trial.spec import PlannedStep, TrialSpec
from sim_worker.trial.video import FrameRecorder

Log = Callable[[str], None]
#: The grasp trial's actions in order, each with the verdicts of run_grasp_trial that decide it
#: (the lift holds the tool HOLD_S before the place).
SEQUENCE: tuple[tuple[ActionKind, tuple[str, ...]], ...] = (
    (ActionKind.SLIDE, ("pregrasp",)),
    (ActionKind.GRASP, ("grasp",)),
    (ActionKind.LIFT, ("lift", "hold")),
    (ActionKind.PLACE, ("place",)),
)
#: The same with the funnel into pregrasp after the slide (its record is the row's "funnel").
FUNNEL_SEQUENCE: tuple[tuple[ActionKind, tuple[str, ...]], ...] = (
    SEQUENCE[0],
    (ActionKind.FUNNEL, ("funnel",)),
    *SEQUENCE[1:],
)
#: The head camera's frames of a model without a funnel (FetchScene's default), px.
PLAIN_SIZE_PX = (320, 240)
#: The video's sensor-noise stream: apart from the trial's frame stream (sensor.frame_generator).
VIDEO_STREAM = 0x766964


def grasps(trial: Mapping[str, Any]) -> bool:
    """Whether a claimed trial runs as a grasp trial: its kind, or a gripper step in its plan."""
    if trial.get("kind") == "grasp":
        return True
    steps = (trial.get("plan") or {}).get("steps") or []
    return any(ActionKind(str(s.get("kind"))).needs_gripper for s in steps if _known(s))


def _known(step: Mapping[str, Any]) -> bool:
    return str(step.get("kind")) in {k.value for k in ActionKind}


def check_sequence(spec: TrialSpec) -> tuple[tuple[ActionKind, tuple[str, ...]], ...]:
    """The grasp trial's sequence the plan's steps are (SEQUENCE, or FUNNEL_SEQUENCE with the
    funnel into the slide's aspect); SimError naming both when they are neither."""
    kinds = [s.kind for s in spec.steps]
    for sequence in (SEQUENCE, FUNNEL_SEQUENCE):
        if kinds == [k for k, _ in sequence]:
            break
    else:
        raise SimError(
            "a grasp trial on this robot runs "
            + ", ".join(k for k, _ in SEQUENCE)
            + " or "
            + ", ".join(k for k, _ in FUNNEL_SEQUENCE)
            + f" (from tool-in-view to placed); the plan from {spec.start} to {spec.goal} is "
            + (", ".join(kinds) or "empty")
        )
    if sequence is FUNNEL_SEQUENCE and spec.steps[1].target != spec.steps[0].target:
        raise SimError(
            f"the funnel {spec.steps[1].action} goes into {spec.steps[1].target}, not into "
            f"{spec.steps[0].target}, where the slide before it ends"
        )
    return sequence


def check_funnel(robot: RobotOut, spec: TrialSpec) -> None:
    """SimError when the plan funnels but the model's `robot` cannot (its `actions`)."""
    funnel = [s.action for s in spec.steps if s.kind == ActionKind.FUNNEL]
    if funnel and ActionKind.FUNNEL not in robot.actions:
        raise SimError(
            f"the plan funnels ({funnel[0]}), but the model's robot {robot.name} does not "
            "funnel (its actions: " + ", ".join(robot.actions) + ")"
        )


def funnels(body: ModelOut) -> bool:
    """Whether the model has a funnel action (its trials run at the funnel's resolution)."""
    return any(a.kind == ActionKind.FUNNEL for a in body.actions)


def pregrasp_funnel(assets: ModelAssets, spec: TrialSpec) -> PregraspFunnel:
    """The funnel into the plan's slide target from the model's stored target and calibration
    (MissingCalibration, or SimError for an aspect without an observation, when not stored)."""
    aspect = spec.steps[0].target
    target = assets.targets.get(aspect)
    if target is None:
        raise SimError(f"aspect {aspect} has no stored observation to servo to")
    assets.require_calibration(aspect)
    calibration = Calibration(
        assets.epsilons[aspect], assets.aspect_jacobians[aspect], assets.static[aspect]
    )
    return PregraspFunnel(target, calibration, spec.max_iterations, assets.truth_m(aspect))


def check_robot(robot: str) -> None:
    """SimError unless `robot` is a library robot this worker has (its world is built next)."""
    from sim_worker.robots import library_names

    if robot not in library_names():
        raise SimError(
            f"robot {robot!r} is not in this worker's robot library ("
            + ", ".join(library_names())
            + "): it cannot run the trial"
        )


class _Filming:
    """Offers `recorder` a head-camera frame after every arm move, finger move and hold of
    `scene` while active (rendered only when the recorder keeps it)."""

    METHODS = ("move_arm", "move_fingers", "hold")

    def __init__(self, scene: FetchScene, recorder: FrameRecorder, profile: NoiseProfile) -> None:
        self.scene, self.recorder, self.profile = scene, recorder, profile
        self.rng = np.random.default_rng(0)

    def frame(self) -> None:
        r, s = self.recorder, self.scene
        if r.offered % r.stride != 0:
            r.offered += 1  # a frame it would not keep: counted, not rendered
            return
        s.renderer.update_scene(s.data, camera=s.camera_id)
        rgb, depth = s.renderer.render_rgbd()
        if s.errors is not None:
            rgb, _ = noisy_frame(rgb, depth, self.profile, s.errors, self.rng)
        r.add(rgb)

    def __enter__(self) -> _Filming:
        for name in self.METHODS:
            original = getattr(self.scene, name)

            def filmed(*args: Any, _original: Any = original, **kwargs: Any) -> Any:
                out = _original(*args, **kwargs)
                self.frame()
                return out

            setattr(self.scene, name, filmed)
        return self

    def __exit__(self, *_exc: object) -> None:
        for name in self.METHODS:
            delattr(self.scene, name)


class GraspExecutor:
    """Runs grasp trials for a TrialExecutor: one FetchScene in this process, rebuilt when a
    trial needs another robot, object or noise profile."""

    def __init__(self, log: Log | None = None) -> None:
        self.log = log or (lambda _line: None)
        self._scene: FetchScene | None = None
        self._key: tuple[str, ObjectSpec, NoiseProfile, tuple[int, int]] | None = None

    def scene_for(
        self,
        robot: str,
        obj: ObjectSpec,
        profile: NoiseProfile,
        size_px: tuple[int, int] = PLAIN_SIZE_PX,
    ) -> FetchScene:
        """The Fetch world of library robot `robot` holding obj under profile, its head camera
        rendering size_px (width, height); SimError when this worker cannot build that world."""
        from sim_worker.robots import load_robot
        from sim_worker.sim.fetch_world import fetch_description

        key = (robot, obj, profile, size_px)
        if self._scene is not None and self._key == key:
            return self._scene
        check_robot(robot)
        self.close()
        self._scene = FetchScene(obj, fetch_description(load_robot(robot)), profile, *size_px)
        self._key = key
        return self._scene

    def run(
        self,
        trial: Mapping[str, Any],
        body: ModelOut,
        obj: ObjectSpec,
        recorder: FrameRecorder | None = None,
        assets: Callable[[], ModelAssets] | None = None,
    ) -> TrialResultIn:
        """The result of the claimed grasp trial `trial` on the model `body` with obj in the
        scene (filmed into recorder when given); `assets()` gives the model's assets when the
        plan funnels (SimError without)."""
        from sim_worker.trial.grasp_trial import run_grasp_trial

        spec = TrialSpec.from_trial(trial)
        check_robot(body.robot.name)
        sequence = check_sequence(spec)
        check_funnel(body.robot, spec)
        funnel = None
        if sequence is FUNNEL_SEQUENCE:
            if assets is None:
                raise SimError("this worker was given no model assets to funnel with")
            funnel = pregrasp_funnel(assets(), spec)
        size = (FUNNEL_WIDTH_PX, FUNNEL_HEIGHT_PX) if funnels(body) else PLAIN_SIZE_PX
        scene = self.scene_for(body.robot.name, obj, spec.noise_profile, size)
        self.log(f"trial {trial['id']}: grasp {spec.start} -> {spec.goal} ({obj.name})")
        if recorder is None:
            row = run_grasp_trial(scene, spec.noise_profile, spec.seed, funnel)
        else:
            with _Filming(scene, recorder, spec.noise_profile) as film:
                film.rng = np.random.default_rng([spec.seed, VIDEO_STREAM])
                row = run_grasp_trial(scene, spec.noise_profile, spec.seed, funnel)
                film.frame()
        return grasp_result(spec, row)

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
        self._scene, self._key = None, None


def _verdict_of(verdicts: Mapping[str, Any], keys: Sequence[str]) -> tuple[bool, str] | None:
    """(ok, reason) of the action decided by verdicts `keys` (all must be ok), None when its
    first did not run."""
    if keys[0] not in verdicts:
        return None
    for key in keys:
        if key not in verdicts:
            return False, f"{key} did not run"
        if not verdicts[key]["ok"]:
            reason = str(verdicts[key]["reason"])
            return False, reason if key == keys[0] else f"{key}: {reason}"
    return True, str(verdicts[keys[-1]]["reason"])


def _funnel_step(i: int, step: PlannedStep, record: Mapping[str, Any]) -> StepResult:
    """The contract's step of the grasp trial's funnel (run_pregrasp_funnel's record)."""
    return StepResult(
        index=i,
        kind=step.kind,
        action=step.action,
        aspect=step.target,
        converged=bool(record["converged"]),
        iterations=int(record["iterations"]),
        most_likely_aspect=step.target,
        records=[list(r) for r in record["records"]],
        error_xy_cm=record["error_xy_cm"],
        error_cm=record["error_cm"],
        start_error_xy_cm=record["start_error_xy_cm"],
        start_error_cm=record["start_error_cm"],
        max_excursion_cm=record["max_excursion_cm"],
        diverged=bool(record["diverged"]),
        stop=FunnelStop(record["stop"]),
    )


def _steps(
    spec: TrialSpec, row: Mapping[str, Any]
) -> tuple[list[StepResult], list[EdgeOutcome], list[str]]:
    """The steps and edge outcomes of the actions that ran, and the failures: the first action
    the robot judged not done ends the trial; a funnel that did not converge does not."""
    verdicts: Mapping[str, Any] = row["robot"]
    sequence = FUNNEL_SEQUENCE if len(spec.steps) == len(FUNNEL_SEQUENCE) else SEQUENCE
    steps: list[StepResult] = []
    edges: list[EdgeOutcome] = []
    failures: list[str] = []
    for i, (step, (kind, keys)) in enumerate(zip(spec.steps, sequence, strict=True)):
        if kind == ActionKind.FUNNEL:
            record = row.get("funnel")
            if record is None:
                break
            steps.append(_funnel_step(i, step, record))
            # as the torso's: the slide's outcome says whether the funnel after it converged
            # and how far it moved the hand
            converged = bool(record["converged"])
            moved = record["moved_xy_m"] if converged else None
            edges[-1] = edges[-1].model_copy(update={"landed_in_roa": converged, "error_m": moved})
            if not converged:
                failures.append(f"funnel into {step.target} did not converge: {record['reason']}")
            continue
        verdict = _verdict_of(verdicts, keys)
        if verdict is None:
            break
        ok, reason = verdict
        landed = step.target if ok else step.source
        steps.append(
            StepResult(
                index=i,
                kind=step.kind,
                action=step.action,
                aspect=step.target,
                most_likely_aspect=landed,
            )
        )
        edges.append(
            EdgeOutcome(
                source=step.source,
                target=step.target,
                action=step.action,
                landed_in_roa=ok,
                landed_in=landed,
            )
        )
        if not ok:
            failures.append(f"{step.action}: {reason}")
            break
    return steps, edges, failures


def grasp_result(spec: TrialSpec, row: Mapping[str, Any]) -> TrialResultIn:
    """The contract's result of one run_grasp_trial `row` for the trial `spec` (its plan is
    SEQUENCE's or FUNNEL_SEQUENCE's: check_sequence)."""
    verdicts: Mapping[str, Any] = row["robot"]
    steps, edges, failures = _steps(spec, row)
    failure = failures[0] if failures else None
    succeeded = failure is None and len(steps) == len(spec.steps)
    if not succeeded and failure is None:
        failure = f"ended after {len(steps)} of the plan's {len(spec.steps)} actions"
    lift = verdicts.get("lift")
    grasp = GraspResult(
        grasped=bool(row["grasped"]),
        lifted=bool(row["lifted"]),
        lift_height_cm=max(0.0, float(row["lift_height_cm"])),
        slip_cm=float(row["slip_cm"]),
        placed=bool(row["placed"]),
        place_tilt_deg=float(row["place_tilt_deg"]),
        dropped=bool(row["dropped"]),
        max_grip_force_n=float(row["max_grip_force_n"]),
        robot_verdict=RobotVerdict(
            grasped=bool(verdicts.get("grasp", {}).get("ok", False)),
            lifted=None if lift is None else bool(lift["ok"]),
            placed=None if "place" not in verdicts else bool(verdicts["place"]["ok"]),
            wrist_load_rise_n=None if lift is None else float(lift["load_rise_n"]),
            reason=failure,
        ),
    )
    return TrialResultIn(
        outcome=Outcome.SUCCEEDED if succeeded else Outcome.FAILED,
        reason=failure,
        steps=steps,
        edge_outcomes=edges,
        noise_profile=ProfileName(spec.noise_profile.name),
        tool_out_of_stand=bool(row["knocked_out"]) or (bool(row["lifted"]) and not row["placed"]),
        grasp=grasp,
    )

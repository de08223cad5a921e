"""A claimed grasp trial on a model of a robot with a gripper (decision 0046): the worker runs
`run_grasp_trial` (sim_worker/trial/grasp_trial.py) on a FetchScene of the model's object, under
the trial's noise profile and seed, and reports it in the contract's terms.

- `grasp`: ground truth's fields (evaluation only), with the robot's own verdict beside them.
- `steps` and `edge_outcomes`: one per planned action (slide to pregrasp, grasp, lift with its
  hold, place) that ran; where it landed is the robot's verdict (its target when the robot
  judged it done, else its source), so the edges' statistics learn from the robot's sensing.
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
from planner.contract.trials import GraspResult, RobotVerdict
from planner.enums import Outcome, ProfileName
from planner.noise_profile import NoiseProfile
from planner.objects import ObjectSpec
from sim_worker.errors import SimError
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.sensor import noisy_frame
from sim_worker.trial.spec import TrialSpec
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


def check_sequence(spec: TrialSpec) -> None:
    """SimError unless the plan's steps are the grasp trial's sequence, slide to place."""
    kinds = [s.kind for s in spec.steps]
    expected = [k for k, _ in SEQUENCE]
    if kinds != expected:
        raise SimError(
            "a grasp trial on this robot runs "
            + ", ".join(expected)
            + f" (from tool-in-view to placed); the plan from {spec.start} to {spec.goal} is "
            + (", ".join(kinds) or "empty")
        )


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
        self._key: tuple[str, ObjectSpec, NoiseProfile] | None = None

    def scene_for(self, robot: str, obj: ObjectSpec, profile: NoiseProfile) -> FetchScene:
        """The Fetch world of library robot `robot` holding obj under profile; SimError when
        this worker cannot build that robot's world."""
        from sim_worker.robots import load_robot
        from sim_worker.sim.fetch_world import fetch_description

        key = (robot, obj, profile)
        if self._scene is not None and self._key == key:
            return self._scene
        check_robot(robot)
        self.close()
        self._scene = FetchScene(obj, fetch_description(load_robot(robot)), profile)
        self._key = key
        return self._scene

    def run(
        self,
        trial: Mapping[str, Any],
        body: ModelOut,
        obj: ObjectSpec,
        recorder: FrameRecorder | None = None,
    ) -> TrialResultIn:
        """The result of the claimed grasp trial `trial` on the model `body` with obj in the
        scene (filmed into recorder when given)."""
        from sim_worker.trial.grasp_trial import run_grasp_trial

        spec = TrialSpec.from_trial(trial)
        check_robot(body.robot.name)
        check_sequence(spec)
        scene = self.scene_for(body.robot.name, obj, spec.noise_profile)
        self.log(f"trial {trial['id']}: grasp {spec.start} -> {spec.goal} ({obj.name})")
        if recorder is None:
            row = run_grasp_trial(scene, spec.noise_profile, spec.seed)
        else:
            with _Filming(scene, recorder, spec.noise_profile) as film:
                film.rng = np.random.default_rng([spec.seed, VIDEO_STREAM])
                row = run_grasp_trial(scene, spec.noise_profile, spec.seed)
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


def grasp_result(spec: TrialSpec, row: Mapping[str, Any]) -> TrialResultIn:
    """The contract's result of one run_grasp_trial `row` for the trial `spec` (its plan is
    SEQUENCE's: check_sequence)."""
    verdicts: Mapping[str, Any] = row["robot"]
    steps: list[StepResult] = []
    edges: list[EdgeOutcome] = []
    failure: str | None = None
    for i, (step, (_kind, keys)) in enumerate(zip(spec.steps, SEQUENCE, strict=True)):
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
            failure = f"{step.action}: {reason}"
            break
    succeeded = failure is None and len(steps) == len(SEQUENCE)
    if not succeeded and failure is None:
        failure = f"ended after {len(steps)} of the plan's {len(SEQUENCE)} actions"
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

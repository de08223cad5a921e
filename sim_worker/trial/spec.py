"""What one trial runs: its plan's steps, noise, seed, servo mode and funnel iteration cap.

`TrialSpec.from_trial` reads the trial body the service hands out (`POST /workers/claim`,
docs/contract.md); a field the worker cannot use raises InvalidArgument (or, for the noise
profile, a planner error) naming it and the valid choices, which the executor reports as the
trial's failure reason.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType
from typing import Any, TypeVar

import planner
from planner import ActionKind, ServoMode, Structure
from planner.contract import PlanOut
from planner.noise_profile import IDEAL, NoiseProfile, profile_from_body
from planner.objects import library_names
from planner.paper import DEFAULT_MAX_ITERATIONS
from sim_worker.errors import InvalidArgument

XY = tuple[float, float]

#: The keys of a trial's `noise` object that are injected offsets, not profile parameters.
OFFSET_KEYS: tuple[str, ...] = ("slide_offsets_m", "object_offset_m", "start_offset_m")

E = TypeVar("E", bound=StrEnum)


@dataclass(frozen=True, slots=True)
class PlannedStep:
    """One controller of a plan: a slide `source -> target` or a funnel into `target`."""

    kind: ActionKind
    action: str
    source: str
    target: str

    @classmethod
    def from_body(cls, body: Mapping[str, Any]) -> PlannedStep:
        """A step of the service's plan JSON (`{"kind", "action", "source", "target", ...}`)."""
        return cls(
            kind=_choice(ActionKind, body.get("kind"), "plan.steps.kind"),
            action=str(body["action"]),
            source=str(body["source"]),
            target=str(body["target"]),
        )

    @classmethod
    def from_plan(cls, step: planner.PlanStep) -> PlannedStep:
        return cls(ActionKind(step.kind), step.action, step.source, step.target)


def steps_of(plan: PlanOut) -> tuple[PlannedStep, ...]:
    """The steps of a plan the service returned (`POST /models/{id}/plan`)."""
    return tuple(PlannedStep(s.kind, s.action, s.source, s.target) for s in plan.steps)


def steps_from_plan(plan: planner.Plan) -> tuple[PlannedStep, ...]:
    """A planner Plan's steps (for the in-process trial and its replanning)."""
    return tuple(PlannedStep.from_plan(s) for s in plan.steps)


def steps_from_body(steps: Sequence[Mapping[str, Any]]) -> tuple[PlannedStep, ...]:
    """The steps of a plan as the service returns it (`POST /models/{id}/plan`)."""
    return tuple(PlannedStep.from_body(s) for s in steps)


@dataclass(frozen=True, slots=True)
class TrialSpec:
    """What to run. Offsets are X-Y metres in the table plane; `slide_offsets_m` maps a slide's
    action name to the kinematic noise added to its target. `noise_profile`: the sensor and
    robot errors of the world the trial runs in (its per-trial draws come from `seed`)."""

    start: str
    goal: str
    structure: Structure
    steps: tuple[PlannedStep, ...]
    servo_mode: ServoMode = ServoMode.PROBE_GN
    seed: int = 0
    slide_offsets_m: Mapping[str, XY] = field(default_factory=lambda: MappingProxyType({}))
    object_offset_m: XY = (0.0, 0.0)
    start_offset_m: XY = (0.0, 0.0)
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    noise_profile: NoiseProfile = IDEAL
    #: The library object placed in the scene instead of the model's own (None: the model's).
    scene_object: str | None = None
    #: Whether a slide the filter believes landed off plan is replanned (closed loop only);
    #: False runs the plan as planned, so its next funnel starts from where the slide left it.
    replan: bool = True

    @property
    def closed_loop(self) -> bool:
        """Whether funnels check the ε-regions (and a slide that lands elsewhere is replanned)."""
        return self.structure == Structure.FUNNEL_SLIDE_FUNNEL

    def slide_noise_m(self, action: str) -> XY:
        return self.slide_offsets_m.get(action, (0.0, 0.0))

    @classmethod
    def from_trial(cls, trial: Mapping[str, Any]) -> TrialSpec:
        """The spec of a claimed trial body. `max_iterations` is the trial's own top-level field;
        `noise` holds the offsets and the profile with its overrides (no "profile": ideal)."""
        noise = trial.get("noise") or {}
        if not isinstance(noise, Mapping):
            raise InvalidArgument("noise", noise, "an object")
        profile = profile_from_body(noise, other_keys=OFFSET_KEYS)
        slides = noise.get("slide_offsets_m") or {}
        return cls(
            start=str(trial["start"]),
            goal=str(trial["goal"]),
            structure=_choice(Structure, trial.get("structure"), "structure"),
            steps=steps_from_body(trial["plan"]["steps"]),
            servo_mode=_choice(ServoMode, trial.get("servo_mode"), "servo_mode"),
            seed=int(trial.get("seed", 0)),
            slide_offsets_m=MappingProxyType(
                {str(k): _xy(v, f"noise.slide_offsets_m.{k}") for k, v in slides.items()}
            ),
            object_offset_m=_xy(noise.get("object_offset_m"), "noise.object_offset_m"),
            start_offset_m=_xy(noise.get("start_offset_m"), "noise.start_offset_m"),
            max_iterations=_count(trial.get("max_iterations"), "max_iterations"),
            noise_profile=profile,
            scene_object=_library_name(trial.get("scene_object"), "scene_object"),
            replan=_flag(trial.get("replan", True), "replan"),
        )


def _choice(enum: type[E], value: object, name: str) -> E:
    try:
        return enum(str(value))
    except ValueError:
        raise InvalidArgument(name, value, "one of " + ", ".join(m.value for m in enum)) from None


def _xy(value: object, name: str) -> XY:
    if value is None:
        return (0.0, 0.0)
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise InvalidArgument(name, value, "[dx, dy] in metres")
    return (float(value[0]), float(value[1]))


def _library_name(value: object, name: str) -> str | None:
    if value is None:
        return None
    known = library_names()
    if not isinstance(value, str) or value not in known:
        raise InvalidArgument(name, value, "a library object: " + ", ".join(known))
    return value


def _flag(value: object, name: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidArgument(name, value, "true or false")
    return value


def _count(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidArgument(name, value, "a whole number >= 1")
    return value

"""Domain types of an Aspect Transition Graph (the paper, section 3).

An object model is a directed multigraph G = (X, U): aspects X (stored observations, each with an
ε-region and a region of attraction) joined by action edges U = (x1, x2, a). Several edges may join
one pair of aspects, one per action. Types are frozen; "changing" a model makes a new one
(`dataclasses.replace`). Construction validates everything, so a model that exists is consistent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType

from planner.errors import (
    DuplicateName,
    InvalidValue,
    NotExecutable,
    UnknownAction,
    UnknownAspect,
)


class ActionKind(StrEnum):
    """A slide is an open-loop move between aspects; a funnel converges into one aspect. The
    gripper's actions (decision 0043): `grasp` closes on the object (pregrasp -> grasped),
    `lift` raises it by a height, `inspect` turns the lifted object before the head camera
    (lifted -> an inspect view), `place` sets it back (-> placed)."""

    SLIDE = "slide"
    FUNNEL = "funnel"
    GRASP = "grasp"
    LIFT = "lift"
    INSPECT = "inspect"
    PLACE = "place"

    @property
    def needs_gripper(self) -> bool:
        return self in GRIPPER_KINDS


#: The kinds only a robot with a gripper can execute; a plan certifies them by their learned
#: outcome statistics, not by a region of attraction (planner.plan).
GRIPPER_KINDS = frozenset({ActionKind.GRASP, ActionKind.LIFT, ActionKind.INSPECT, ActionKind.PLACE})

#: What an action of each kind costs in robot time when its action names no `cost_s`, seconds:
#: the identification policy may weigh information against it (planner.identification).
#: Rough durations of the controllers at their usual settings (a slide's IK move, a funnel of a
#: few hundred servo iterations, the lift's 10 cm and 3 s hold, the place's guarded lowering).
DEFAULT_COST_S: Mapping[ActionKind, float] = MappingProxyType(
    {
        ActionKind.SLIDE: 2.0,
        ActionKind.FUNNEL: 5.0,
        ActionKind.GRASP: 3.0,
        ActionKind.LIFT: 5.0,
        ActionKind.INSPECT: 4.0,
        ActionKind.PLACE: 8.0,
    }
)


class ServoMode(StrEnum):
    """Which visual-servo funnel a trial runs: the paper's own (section 4); `probe-gn`
    (probe-measured Jacobian, depth, Gauss-Newton steps), the default; or `oracle-gn`, the
    benchmark's baseline that re-measures the Jacobian before every step."""

    PAPER = "paper"
    PROBE_GN = "probe-gn"
    ORACLE_GN = "oracle-gn"


class Structure(StrEnum):
    """How a plan combines controllers."""

    FUNNEL_SLIDE_FUNNEL = "funnel-slide-funnel"
    SLIDE_SLIDE = "slide-slide"


def check_finite(field_name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidValue(field_name, value, "a finite number")
    if not math.isfinite(value):
        raise InvalidValue(field_name, value, "a finite number")
    return float(value)


def check_nonnegative(field_name: str, value: float) -> float:
    value = check_finite(field_name, value)
    if value < 0.0:
        raise InvalidValue(field_name, value, "a number >= 0")
    return value


def check_probability(field_name: str, value: float) -> float:
    value = check_finite(field_name, value)
    if not 0.0 <= value <= 1.0:
        raise InvalidValue(field_name, value, "a probability in [0, 1]")
    return value


def check_count(field_name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidValue(field_name, value, "a whole number >= 0")
    return value


def check_name(field_name: str, value: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InvalidValue(field_name, value, "a non-empty name")
    return value


def _unique(field_name: str, names: list[str]) -> None:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise DuplicateName(field_name, n)
        seen.add(n)


@dataclass(frozen=True, slots=True)
class Aspect:
    """A stored observation.

    epsilon_radius_m: radius of the ε-region (inside it a funnel has converged), metres.
    roa_radius_m: radius of the funnel's region of attraction around the aspect, metres.
    appearance: label the sensor model reports when this aspect is observed; aspects of
        different models may share a label (that is what makes identification hard).
    """

    name: str
    epsilon_radius_m: float
    roa_radius_m: float
    appearance: str

    def __post_init__(self) -> None:
        check_name("aspect.name", self.name)
        check_nonnegative(f"aspects[{self.name}].epsilon_radius_m", self.epsilon_radius_m)
        check_nonnegative(f"aspects[{self.name}].roa_radius_m", self.roa_radius_m)
        check_name(f"aspects[{self.name}].appearance", self.appearance)


@dataclass(frozen=True, slots=True)
class Action:
    """An action a = φ|τ with memorised parameters σ̃.

    controller: which controller implements it (for example "relative_to_cloud_centre",
        "relative_to_hand", "visual_servo"); the worker maps it to code.
    parameters: σ̃, the memorised controller parameters (for example a target offset in metres).
    motor_resources: τ, the joints or effectors it drives.
    cost_s: its time cost in seconds; None for its kind's DEFAULT_COST_S (see time_cost_s).
    """

    name: str
    kind: ActionKind
    controller: str = ""
    parameters: Mapping[str, float] = field(default_factory=dict)
    motor_resources: tuple[str, ...] = ()
    cost_s: float | None = None

    def __post_init__(self) -> None:
        check_name("action.name", self.name)
        if not isinstance(self.kind, ActionKind):
            object.__setattr__(self, "kind", _kind(f"actions[{self.name}].kind", self.kind))
        params = {
            str(k): check_finite(f"actions[{self.name}].parameters.{k}", v)
            for k, v in dict(self.parameters).items()
        }
        object.__setattr__(self, "parameters", MappingProxyType(params))
        object.__setattr__(self, "motor_resources", tuple(self.motor_resources))
        if self.cost_s is not None:
            cost_s = check_finite(f"actions[{self.name}].cost_s", self.cost_s)
            if cost_s <= 0.0:  # the cost-aware policy divides by it
                raise InvalidValue(f"actions[{self.name}].cost_s", cost_s, "seconds > 0")
            object.__setattr__(self, "cost_s", cost_s)

    @property
    def time_cost_s(self) -> float:
        """What running the action costs in robot time, seconds (its own or its kind's)."""
        return DEFAULT_COST_S[self.kind] if self.cost_s is None else self.cost_s


def _kind(field_name: str, value: str) -> ActionKind:
    try:
        return ActionKind(value)
    except ValueError:
        raise InvalidValue(field_name, value, "one of " + ", ".join(ActionKind)) from None


@dataclass(frozen=True, slots=True)
class Robot:
    """The robot a model was built for: its name and the action kinds it can execute (a robot
    without a gripper can slide and funnel only). Kinds are kept in ActionKind's order."""

    name: str
    actions: tuple[ActionKind, ...]

    def __post_init__(self) -> None:
        check_name("robot.name", self.name)
        kinds = [_kind(f"robot.actions[{i}]", k) for i, k in enumerate(self.actions)]
        if not kinds:
            raise InvalidValue("robot.actions", [], "at least one action kind")
        _unique("robot.actions", [k.value for k in kinds])
        object.__setattr__(self, "actions", tuple(k for k in ActionKind if k in kinds))

    def can(self, kind: ActionKind) -> bool:
        return kind in self.actions

    @property
    def has_gripper(self) -> bool:
        return any(k.needs_gripper for k in self.actions)

    def refusal(self, kind: ActionKind) -> str:
        """Why this robot cannot execute `kind`, naming what it can do."""
        why = "needs a gripper" if kind.needs_gripper else "is not among its actions"
        return f"{kind.value} {why}; robot {self.name} can do " + ", ".join(self.actions)


#: Today's robot (sim_worker/sim/assets/tool_stand.xml): rigid fingers, so pregrasp is as far
#: as it goes. Models that record no robot were built for it.
TORSO = Robot("torso", (ActionKind.SLIDE, ActionKind.FUNNEL))


@dataclass(frozen=True, slots=True)
class OutcomeStats:
    """What trials of one edge have shown so far.

    successes: runs that landed inside the target's region of attraction.
    failures: runs that did not.
    errors_m: the observed end-of-slide errors relative to the target, metres.
    """

    successes: int = 0
    failures: int = 0
    errors_m: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check_count("stats.successes", self.successes)
        check_count("stats.failures", self.failures)
        errors = tuple(check_nonnegative("stats.errors_m", e) for e in self.errors_m)
        object.__setattr__(self, "errors_m", errors)

    @property
    def attempts(self) -> int:
        return self.successes + self.failures


@dataclass(frozen=True, slots=True)
class ActionEdge:
    """An edge (source, target, action) of the multigraph.

    error_bound_m: ε_u, the largest error between the target aspect and where the action lands
        when run from inside the source's ε-region, metres.
    """

    source: str
    target: str
    action: str
    error_bound_m: float
    stats: OutcomeStats = field(default_factory=OutcomeStats)

    def __post_init__(self) -> None:
        s, t, a, bound = self.source, self.target, self.action, self.error_bound_m
        # The usual valid edge in one test (models of 10,000 edges are built per request);
        # anything else takes the named checks, which accept the same values or say why not.
        if (
            type(s) is str and type(t) is str and type(a) is str
            and s.strip() and t.strip() and a.strip()
            and type(bound) is float and 0.0 <= bound < math.inf
        ):  # fmt: skip
            return
        check_name("edge.source", s)
        check_name("edge.target", t)
        check_name("edge.action", a)
        check_nonnegative(f"edges[{self.key}].error_bound_m", bound)

    @property
    def key(self) -> str:
        """Edges are unique per (source, target, action)."""
        return f"{self.source}->{self.target}:{self.action}"


@dataclass(frozen=True, slots=True)
class ObjectModel:
    """A directed multigraph of aspects and action edges. Validated on construction.

    robot: the robot the model was built for; every action is of a kind it can execute.
    """

    name: str
    aspects: tuple[Aspect, ...]
    actions: tuple[Action, ...]
    edges: tuple[ActionEdge, ...]
    robot: Robot = TORSO

    def __post_init__(self) -> None:
        check_name("model.name", self.name)
        object.__setattr__(self, "aspects", tuple(self.aspects))
        object.__setattr__(self, "actions", tuple(self.actions))
        object.__setattr__(self, "edges", tuple(self.edges))
        if not self.aspects:
            raise InvalidValue("aspects", [], "at least one aspect")
        _unique("aspects", [a.name for a in self.aspects])
        _unique("actions", [a.name for a in self.actions])
        _unique("edges", [e.key for e in self.edges])
        if not isinstance(self.robot, Robot):
            raise InvalidValue("robot", self.robot, "a Robot")
        for action in self.actions:
            if not self.robot.can(action.kind):
                raise NotExecutable(f"actions[{action.name}].kind", self.robot.refusal(action.kind))
        aspect_names = {a.name for a in self.aspects}
        action_names = {a.name for a in self.actions}
        for i, edge in enumerate(self.edges):
            if edge.source not in aspect_names:
                raise UnknownAspect(edge.source, aspect_names, field=f"edges[{i}].source")
            if edge.target not in aspect_names:
                raise UnknownAspect(edge.target, aspect_names, field=f"edges[{i}].target")
            if edge.action not in action_names:
                raise UnknownAction(edge.action, action_names, field=f"edges[{i}].action")

    def aspect(self, name: str) -> Aspect:
        for a in self.aspects:
            if a.name == name:
                return a
        raise UnknownAspect(name, self.aspect_names)

    def action(self, name: str) -> Action:
        for a in self.actions:
            if a.name == name:
                return a
        raise UnknownAction(name, [a.name for a in self.actions])

    @property
    def aspect_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.aspects)

    def edges_from(self, source: str) -> tuple[ActionEdge, ...]:
        return tuple(e for e in self.edges if e.source == source)

"""The planner's one root exception and its subclasses.

Every message names the offending value and, where there is a closed set, the valid choices,
so the service can hand it to a user unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable


class PlannerError(Exception):
    """Root of every error the planner raises."""


def _choices(known: Iterable[str]) -> str:
    names = sorted(known)
    return ", ".join(names) if names else "(none)"


class InvalidValue(PlannerError):
    """A field holds a value outside its domain (NaN, negative radius, p outside [0, 1] ...)."""

    def __init__(self, field: str, value: object, expected: str) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(f"{field}: {value!r} is not valid; expected {expected}")


class UnknownName(PlannerError):
    """A reference to an aspect, action or model that does not exist."""

    kind = "name"

    def __init__(self, name: str, known: Iterable[str], field: str | None = None) -> None:
        self.name = name
        self.known = sorted(known)
        self.field = field or self.kind
        super().__init__(
            f"{self.field}: unknown {self.kind} {name!r}; known: {_choices(self.known)}"
        )


class UnknownAspect(UnknownName):
    kind = "aspect"


class UnknownAction(UnknownName):
    kind = "action"


class UnknownModel(UnknownName):
    kind = "model"


class UnknownEdge(UnknownName):
    kind = "edge"


class UnknownNoiseProfile(UnknownName):
    kind = "noise profile"


class UnknownNoiseParameter(UnknownName):
    kind = "noise parameter"


class DuplicateName(PlannerError):
    """Two aspects, actions or models share a name where names must be unique."""

    def __init__(self, field: str, name: str) -> None:
        self.field = field
        self.name = name
        super().__init__(f"{field}: duplicate name {name!r}")


class CrossModelEdge(PlannerError):
    """An edge whose endpoints belong to different object models."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class NotExecutable(PlannerError):
    """An action (or a plan's step) of a kind the model's robot cannot execute."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class UnreachableGoal(PlannerError):
    """No path of the requested structure leads from the start to the goal."""

    def __init__(self, start: str, goal: str, structure: str) -> None:
        self.start = start
        self.goal = goal
        self.structure = structure
        super().__init__(
            f"goal: aspect {goal!r} cannot be reached from {start!r} with structure {structure!r}"
        )


class UnexplainedObservation(PlannerError):
    """An observation to which every hypothesis in the belief gives probability zero."""

    def __init__(self, detail: str) -> None:
        super().__init__(f"observation: no aspect in the belief can explain it ({detail})")

"""The ATG model a demonstration spec describes, with the slides' demonstrated offsets."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from planner.errors import InvalidValue
from planner.model import Action, ActionEdge, ActionKind, Aspect, ObjectModel
from planner.objects.spec import CONTROLLER_NAMES, DemonstrationSpec


def demonstrated_model(
    name: str, demo: DemonstrationSpec, offsets_m: Mapping[str, Sequence[float]]
) -> ObjectModel:
    """The model `name` of `demo`: its aspects in order (appearance defaults to the aspect's
    name), one slide per edge with σ̃ = {dx_m, dy_m, dz_m} from offsets_m[action] (3,) m, then
    the funnel action; every action drives demo.motor_resources."""
    resources = tuple(demo.motor_resources)
    actions = []
    for edge in demo.edges:
        if edge.action not in offsets_m:
            raise InvalidValue(f"offsets_m[{edge.action!r}]", None, "the slide's (dx, dy, dz) m")
        d = [float(x) for x in offsets_m[edge.action]]
        if len(d) != 3:
            raise InvalidValue(f"offsets_m[{edge.action!r}]", d, "three numbers (dx, dy, dz) m")
        actions.append(
            Action(
                edge.action,
                ActionKind.SLIDE,
                controller=CONTROLLER_NAMES[edge.controller],
                parameters={"dx_m": d[0], "dy_m": d[1], "dz_m": d[2]},
                motor_resources=resources,
            )
        )
    actions.append(
        Action(
            demo.funnel.action,
            ActionKind.FUNNEL,
            controller=demo.funnel.controller,
            motor_resources=resources,
        )
    )
    return ObjectModel(
        name=name,
        aspects=tuple(
            Aspect(
                a.name,
                epsilon_radius_m=a.epsilon_radius_m,
                roa_radius_m=a.roa_radius_m,
                appearance=a.appearance or a.name,
            )
            for a in demo.aspects
        ),
        actions=tuple(actions),
        edges=tuple(
            ActionEdge(
                demo.aspects[i].name,
                demo.aspects[i + 1].name,
                edge.action,
                error_bound_m=edge.error_bound_m,
            )
            for i, edge in enumerate(demo.edges)
        ),
    )

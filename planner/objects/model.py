"""The ATG model a demonstration spec describes, with the slides' demonstrated offsets."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from planner.enums import Controller
from planner.errors import InvalidValue
from planner.model import Action, ActionEdge, ActionKind, Aspect, ObjectModel
from planner.objects.spec import DemonstrationSpec, HeadView, ManualSpec

#: The controller of the look actions: turn the head to the action's (pan_rad, tilt_rad) with
#: the lens at its zoom (σ̃ "zoom", 1 when absent).
HEAD_VIEWPOINT = Controller.HEAD_VIEWPOINT


def slide_actions(demo: DemonstrationSpec) -> list[str]:
    """The demonstrated slides whose offsets demonstrated_model needs: the edges', then those
    of the chains after manual actions."""
    return [e.action for e in demo.edges] + [a for m in demo.manual for a in m.follow_actions()]


def demonstrated_model(
    name: str, demo: DemonstrationSpec, offsets_m: Mapping[str, Sequence[float]]
) -> ObjectModel:
    """The model `name` of `demo`: its aspects in order (appearance defaults to the aspect's
    name), one slide per edge with σ̃ = {dx_m, dy_m, dz_m} from offsets_m[action] (3,) m, then
    the funnel action, the views, the manual actions and the chains that follow them (their
    slides' offsets from offsets_m too); every arm action drives demo.motor_resources."""
    resources = tuple(demo.motor_resources)
    actions = [_slide(e.action, e.controller, offsets_m, resources) for e in demo.edges]
    actions.append(
        Action(
            demo.funnel.action,
            ActionKind.FUNNEL,
            controller=demo.funnel.controller,
            motor_resources=resources,
        )
    )
    aspects = [
        Aspect(
            a.name,
            epsilon_radius_m=a.epsilon_radius_m,
            roa_radius_m=a.roa_radius_m,
            appearance=a.appearance or a.name,
        )
        for a in demo.aspects
    ]
    edges = [
        ActionEdge(
            demo.aspects[i].name,
            demo.aspects[i + 1].name,
            edge.action,
            error_bound_m=edge.error_bound_m,
        )
        for i, edge in enumerate(demo.edges)
    ]
    if demo.views:
        _add_views(demo, aspects, actions, edges)
    for m in demo.manual:
        _add_manual(demo, m, (aspects, actions, edges), offsets_m, resources)
    return ObjectModel(
        name=name, aspects=tuple(aspects), actions=tuple(actions), edges=tuple(edges)
    )


def _manual_parameters(m: ManualSpec) -> dict[str, float]:
    """A manual action's σ̃: its waypoints and the approach, start and push vectors (m)."""
    params = {"waypoints": float(m.waypoints)}
    for vector, values in (
        ("approach", m.approach_m),
        ("start", m.start_m),
        ("push", m.push_m),
    ):
        for axis, value in zip(("dx", "dy", "dz"), values, strict=True):
            params[f"{vector}_{axis}_m"] = float(value)
    return params


def _add_manual(
    demo: DemonstrationSpec,
    m: ManualSpec,
    graph: tuple[list[Aspect], list[Action], list[ActionEdge]],
    offsets_m: Mapping[str, Sequence[float]],
    resources: tuple[str, ...],
) -> None:
    """A manual action's aspect, its action and edge from the first aspect (and, for a push,
    the first edge's slide on from it), then the chain of aspects that follow it, appended to
    graph = (aspects, actions, edges)."""
    aspects, actions, edges = graph
    aspects.append(
        Aspect(
            m.name,
            epsilon_radius_m=m.epsilon_radius_m,
            roa_radius_m=0.0,
            appearance=m.appearance or m.name,
        )
    )
    actions.append(
        Action(
            m.action,
            ActionKind.SLIDE,
            controller=m.controller,
            parameters=_manual_parameters(m),
            motor_resources=resources,
        )
    )
    first, second = demo.aspects[0].name, demo.aspects[1].name
    edges.append(ActionEdge(first, m.name, m.action, error_bound_m=m.error_bound_m))
    if m.controller == Controller.PUSH:
        edges.append(
            ActionEdge(
                m.name, second, demo.edges[0].action, error_bound_m=demo.edges[0].error_bound_m
            )
        )
    source = m.name
    for follow in m.then:
        aspects.append(
            Aspect(
                follow.name,
                epsilon_radius_m=follow.epsilon_radius_m,
                roa_radius_m=follow.roa_radius_m,
                appearance=follow.appearance or follow.name,
            )
        )
        actions.append(_slide(follow.action, follow.controller, offsets_m, resources))
        edges.append(
            ActionEdge(source, follow.name, follow.action, error_bound_m=follow.error_bound_m)
        )
        source = follow.name


def _head_parameters(head: HeadView) -> dict[str, float]:
    """A look's σ̃: the head's pan and tilt, and the lens's zoom when it is not the default (so
    the home look, and every look at zoom 1, carry pan and tilt only)."""
    out = {"pan_rad": float(head.pan_rad), "tilt_rad": float(head.tilt_rad)}
    if head.zoom != 1.0:
        out["zoom"] = float(head.zoom)
    return out


def _slide(
    action: str,
    controller: str,
    offsets_m: Mapping[str, Sequence[float]],
    resources: tuple[str, ...],
) -> Action:
    """A demonstrated slide with σ̃ = {dx_m, dy_m, dz_m} from offsets_m[action]."""
    if action not in offsets_m:
        raise InvalidValue(f"offsets_m[{action!r}]", None, "the slide's (dx, dy, dz) m")
    d = [float(x) for x in offsets_m[action]]
    if len(d) != 3:
        raise InvalidValue(f"offsets_m[{action!r}]", d, "three numbers (dx, dy, dz) m")
    return Action(
        action,
        ActionKind.SLIDE,
        controller=controller,
        parameters={"dx_m": d[0], "dy_m": d[1], "dz_m": d[2]},
        motor_resources=resources,
    )


def _add_views(
    demo: DemonstrationSpec, aspects: list[Aspect], actions: list[Action], edges: list[ActionEdge]
) -> None:
    """The views' aspects, their look actions (the head-viewpoint controller, σ̃ = the head's
    pan and tilt) and edges: into each view from the first aspect and every other view, and
    back to the first aspect from every view by home_view_action."""
    home = demo.aspects[0].name
    head = ("head",)
    for v in demo.views:
        aspects.append(
            Aspect(
                v.name,
                epsilon_radius_m=v.epsilon_radius_m,
                roa_radius_m=0.0,
                appearance=v.appearance or v.name,
            )
        )
        actions.append(
            Action(
                v.action,
                ActionKind.SLIDE,
                controller=HEAD_VIEWPOINT,
                parameters=_head_parameters(v.head),
                motor_resources=head,
            )
        )
        for source in [home] + [w.name for w in demo.views if w.name != v.name]:
            edges.append(ActionEdge(source, v.name, v.action, error_bound_m=v.error_bound_m))
    actions.append(
        Action(
            demo.home_view_action,
            ActionKind.SLIDE,
            controller=HEAD_VIEWPOINT,
            parameters={"pan_rad": 0.0, "tilt_rad": 0.0},
            motor_resources=head,
        )
    )
    for v in demo.views:
        edges.append(ActionEdge(v.name, home, demo.home_view_action, error_bound_m=v.error_bound_m))

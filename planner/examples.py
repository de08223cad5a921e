"""The paper's screwdriver model (section 5): three aspects, two slides, one visual servo."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.enums import Controller
from planner.errors import InvalidValue
from planner.model import Action, ActionEdge, ActionKind, Aspect, ObjectModel, OutcomeStats


def screwdriver_model() -> ObjectModel:
    """The pregrasp ATG of the paper's Robonaut-2 experiment.

    The robot starts at `tool-in-view` (no funnel converges there). `slide-to-beside` moves the
    hand to the demonstrated offset from the segmented point-cloud centre (the hand lands about
    0.07 m right of the screwdriver); `slide-to-pregrasp` moves relative to the hand. The RoA
    radii are the paper's measured ones (about 1.5 cm around the second aspect, 0.5 cm around
    the third); the offsets are in metres.
    """
    return ObjectModel(
        name="screwdriver",
        aspects=(
            Aspect("tool-in-view", epsilon_radius_m=0.002, roa_radius_m=0.0, appearance="tool"),
            Aspect(
                "hand-beside-tool",
                epsilon_radius_m=0.002,
                roa_radius_m=0.015,
                appearance="hand-beside",
            ),
            Aspect("pregrasp", epsilon_radius_m=0.002, roa_radius_m=0.005, appearance="pregrasp"),
        ),
        actions=(
            Action(
                "slide-to-beside",
                ActionKind.SLIDE,
                controller=Controller.RELATIVE_TO_CLOUD_CENTRE,
                parameters={"dx_m": 0.0, "dy_m": -0.07, "dz_m": 0.0},
                motor_resources=("right_arm",),
            ),
            Action(
                "slide-to-pregrasp",
                ActionKind.SLIDE,
                controller=Controller.RELATIVE_TO_HAND,
                parameters={"dx_m": 0.0, "dy_m": 0.07, "dz_m": 0.0},
                motor_resources=("right_arm",),
            ),
            Action(
                "servo",
                ActionKind.FUNNEL,
                controller=Controller.VISUAL_SERVO,
                motor_resources=("right_arm",),
            ),
        ),
        edges=(
            ActionEdge("tool-in-view", "hand-beside-tool", "slide-to-beside", error_bound_m=0.015),
            ActionEdge("hand-beside-tool", "pregrasp", "slide-to-pregrasp", error_bound_m=0.003),
        ),
    )


def random_model(
    rng: np.random.Generator,
    name: str,
    n_aspects: int,
    n_edges: int,
    n_actions: int,
    labels: Sequence[str] | None = None,
    max_count: int = 5,
) -> ObjectModel:
    """A seeded random ATG for tests and benchmarks.

    Aspects "x0".."x{n-1}" with ε 0.001-0.003 m and RoA 0-0.02 m; appearance labels drawn from
    `labels` (default: each aspect its own label); slide actions "a0".."a{k-1}"; `n_edges`
    distinct (source, target, action) edges with ε_u 0.001-0.02 m and successes/failures drawn
    from 0..max_count. Raises InvalidValue when more edges are asked for than can exist.
    """
    possible = n_aspects * n_aspects * n_actions
    if n_edges > possible:
        raise InvalidValue("n_edges", n_edges, f"at most {possible} for this many aspects")
    names = [f"x{i}" for i in range(n_aspects)]
    pool = list(labels) if labels is not None else [f"{name}/{n}" for n in names]
    aspects = tuple(
        Aspect(
            n,
            epsilon_radius_m=float(rng.uniform(0.001, 0.003)),
            roa_radius_m=float(rng.uniform(0.0, 0.02)),
            appearance=pool[i] if labels is None else pool[int(rng.integers(len(pool)))],
        )
        for i, n in enumerate(names)
    )
    actions = tuple(Action(f"a{k}", ActionKind.SLIDE) for k in range(n_actions))
    picks = rng.choice(possible, size=n_edges, replace=False)
    edges = []
    for flat in picks:
        s, rest = divmod(int(flat), n_aspects * n_actions)
        t, a = divmod(rest, n_actions)
        edges.append(
            ActionEdge(
                names[s],
                names[t],
                f"a{a}",
                error_bound_m=float(rng.uniform(0.001, 0.02)),
                stats=OutcomeStats(
                    successes=int(rng.integers(max_count + 1)),
                    failures=int(rng.integers(max_count + 1)),
                ),
            )
        )
    return ObjectModel(name=name, aspects=aspects, actions=actions, edges=tuple(edges))

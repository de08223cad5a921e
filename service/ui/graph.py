"""The aspect transition graph as SVG, drawn on the server: a layout (pure), then the markup.

Nodes are aspects (thumbnail, ε, RoA); edges carry action, P(target | source, action), counts
and ε_u. The drawing is made once per model version (`draw`); a plan is laid over it per
request (`svg`): its slides thick and numbered, its funnels ringed, broken steps in red.
Names are escaped here because the markup goes into the page as is.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from html import escape
from typing import overload

import numpy as np

NODE_W = 170.0
NODE_H_IMAGE = 128.0
NODE_H = 54.0
GAP_X = 190.0
GAP_Y = 40.0
MARGIN = 30.0
MAX_LAYERS = 14
MAX_LAYER_SIZE = 30
# Above these, labels and thumbnails would be unreadable: the tooltips and the tables carry them.
MAX_LABELLED_EDGES = 80
MAX_THUMBNAILS = 60


@dataclass(frozen=True, slots=True)
class Node:
    name: str
    epsilon_radius_m: float
    roa_radius_m: float
    image_url: str | None


@dataclass(frozen=True, slots=True)
class Edge:
    id: int
    source: str
    target: str
    action: str
    probability: float
    successes: int
    failures: int
    error_bound_m: float

    @property
    def key(self) -> str:
        return f"{self.source}->{self.target}:{self.action}"


class EdgeTable(Sequence[Edge]):
    """A model's edges as columns; an Edge is made only when one is read. A cached page holds
    10,000 edges as eight lists instead of 10,000 objects the garbage collector would walk."""

    def __init__(
        self,
        ids: Sequence[int],
        sources: Sequence[str],
        targets: Sequence[str],
        actions: Sequence[str],
        probabilities: Sequence[float],
        successes: Sequence[int],
        failures: Sequence[int],
        error_bounds_m: Sequence[float],
    ) -> None:
        self._columns = (
            ids,
            sources,
            targets,
            actions,
            probabilities,
            successes,
            failures,
            error_bounds_m,
        )
        if len({len(c) for c in self._columns}) > 1:
            raise ValueError("edge columns of different lengths")

    @classmethod
    def of(cls, edges: Sequence[Edge]) -> EdgeTable:
        return cls(
            [e.id for e in edges], [e.source for e in edges], [e.target for e in edges],
            [e.action for e in edges], [e.probability for e in edges],
            [e.successes for e in edges], [e.failures for e in edges],
            [e.error_bound_m for e in edges],
        )  # fmt: skip

    @property
    def columns(
        self,
    ) -> tuple[
        Sequence[int], Sequence[str], Sequence[str], Sequence[str], Sequence[float],
        Sequence[int], Sequence[int], Sequence[float],
    ]:  # fmt: skip
        return self._columns

    def __len__(self) -> int:
        return len(self._columns[0])

    @overload
    def __getitem__(self, i: int) -> Edge: ...

    @overload
    def __getitem__(self, i: slice) -> list[Edge]: ...

    def __getitem__(self, i: int | slice) -> Edge | list[Edge]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        ids, sources, targets, actions, probabilities, successes, failures, bounds = self._columns
        return Edge(
            ids[i], sources[i], targets[i], actions[i], probabilities[i], successes[i],
            failures[i], bounds[i],
        )  # fmt: skip

    def __iter__(self) -> Iterator[Edge]:
        return (self[k] for k in range(len(self)))


@dataclass(frozen=True, slots=True)
class PlanOverlay:
    """Which edges (by key) and funnels (by aspect) a plan uses, with their step indices."""

    slides: Mapping[str, int] = field(default_factory=dict)
    funnels: Mapping[str, int] = field(default_factory=dict)
    broken: Mapping[int, str] = field(default_factory=dict)
    start: str | None = None
    goal: str | None = None


def layers(names: Sequence[str], sources: Sequence[str], targets: Sequence[str]) -> list[list[str]]:
    """Breadth-first layers from the aspects nothing leads into (or the first aspect); edge i
    goes from sources[i] to targets[i]."""
    out_edges: dict[str, list[str]] = {n: [] for n in names}
    has_in: set[str] = set()
    for source, target in zip(sources, targets, strict=True):
        if source != target:
            out_edges[source].append(target)
            has_in.add(target)
    depth: dict[str, int] = {}

    def walk(starts: Sequence[str]) -> None:
        queue = deque(s for s in starts if s not in depth)
        for s in queue:
            depth[s] = 0
        while queue:
            n = queue.popleft()
            for m in out_edges[n]:
                if m not in depth:
                    depth[m] = depth[n] + 1
                    queue.append(m)

    walk([n for n in names if n not in has_in] or list(names[:1]))
    for n in names:  # on a cycle that no root reaches
        if n not in depth:
            walk([n])
    grouped: dict[int, list[str]] = {}
    for n in names:
        grouped.setdefault(depth[n], []).append(n)
    return [grouped[d] for d in sorted(grouped)]


def layout(
    names: Sequence[str], sources: Sequence[str], targets: Sequence[str], node_h: float
) -> tuple[dict[str, tuple[float, float]], float, float]:
    """Node centres (px) and the drawing's width and height. Layered left to right when the
    graph is shallow and narrow enough; otherwise a square grid in breadth-first order."""
    ls = layers(names, sources, targets)
    if len(ls) > MAX_LAYERS or max(len(layer) for layer in ls) > MAX_LAYER_SIZE:
        order = [n for layer in ls for n in layer]
        cols = max(1, math.ceil(math.sqrt(len(order))))
        ls = [order[i : i + cols] for i in range(0, len(order), cols)]
        grid = True
    else:
        grid = False
    step_x, step_y = NODE_W + GAP_X, node_h + GAP_Y
    tallest = max(len(layer) for layer in ls)
    pos: dict[str, tuple[float, float]] = {}
    for i, layer in enumerate(ls):
        offset = 0.0 if grid else (tallest - len(layer)) * step_y / 2.0
        for j, n in enumerate(layer):
            if grid:
                pos[n] = (MARGIN + NODE_W / 2 + j * step_x, MARGIN + node_h / 2 + i * step_y)
            else:
                pos[n] = (
                    MARGIN + NODE_W / 2 + i * step_x,
                    MARGIN + node_h / 2 + offset + j * step_y,
                )
    columns = max(len(layer) for layer in ls) if grid else len(ls)
    rows = len(ls) if grid else tallest
    width = 2 * MARGIN + columns * step_x - GAP_X
    height = 2 * MARGIN + rows * step_y - GAP_Y + 20.0
    return pos, width, height


def _edge_paths(
    a: np.ndarray, b: np.ndarray, hh: float
) -> tuple[list[str], list[tuple[float, float]], list[bool]]:
    """Quadratic curves from boxes a to boxes b ((E, 2) centres), each bent to its left so that
    a->b and b->a part; their midpoints, and whether each bulges downwards (its label then goes
    below it). Element-wise float maths in the scalar formula's order, so every path is the
    same string as one drawn edge by edge."""
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    dx, dy = bx - ax, by - ay
    length = np.array(
        [math.hypot(x, y) or 1.0 for x, y in zip(dx.tolist(), dy.tolist(), strict=True)]
    )
    nx, ny = -dy / length, dx / length
    bend = np.minimum(40.0, 0.15 * length)
    cx, cy = (ax + bx) / 2 + nx * bend, (ay + by) / 2 + ny * bend
    hw = NODE_W / 2 + 2
    sx, sy = _border(ax, ay, cx - ax, cy - ay, hw, hh + 2)
    ex, ey = _border(bx, by, cx - bx, cy - by, hw + 4, hh + 6)
    mx, my = 0.25 * sx + 0.5 * cx + 0.25 * ex, 0.25 * sy + 0.5 * cy + 0.25 * ey
    paths = [
        f"M{p:.1f},{q:.1f} Q{r:.1f},{s:.1f} {t:.1f},{u:.1f}"
        for p, q, r, s, t, u in zip(
            sx.tolist(),
            sy.tolist(),
            cx.tolist(),
            cy.tolist(),
            ex.tolist(),
            ey.tolist(),
            strict=True,
        )
    ]
    return paths, list(zip(mx.tolist(), my.tolist(), strict=True)), (ny > 0).tolist()


def _border(
    cx: np.ndarray, cy: np.ndarray, dx: np.ndarray, dy: np.ndarray, hw: float, hh: float
) -> tuple[np.ndarray, np.ndarray]:
    """Where the rays from boxes' centres along (dx, dy) leave the boxes."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx != 0, hw / np.abs(dx), math.inf)
        ty = np.where(dy != 0, hh / np.abs(dy), math.inf)
        t = np.where(ty < tx, ty, tx)
        return cx + dx * t, cy + dy * t


def _loop_path(c: tuple[float, float], hh: float) -> tuple[str, tuple[float, float], bool]:
    x, y = c[0] + NODE_W / 4, c[1] - hh
    return (
        f"M{x - 12:.1f},{y:.1f} C{x - 30:.1f},{y - 45:.1f} "
        f"{x + 30:.1f},{y - 45:.1f} {x + 12:.1f},{y:.1f}",
        (x, y - 38),
        False,
    )


def _numbers(probability: float, successes: int, failures: int, error_bound_m: float) -> str:
    return f"P={probability:.2f} · n={successes}/{failures} · εu={error_bound_m * 100:.2f} cm"


@dataclass(frozen=True, slots=True)
class Drawing:
    """The graph drawn once per model version; a plan is laid over it per request."""

    head: str
    edges: str
    nodes: str
    positions: Mapping[str, tuple[float, float]]
    paths: Mapping[str, str]  # edge key -> SVG path data
    mids: Mapping[str, tuple[float, float]]  # edge key -> label anchor
    node_h: float


def _node_markup(
    nodes: Sequence[Node], pos: dict[str, tuple[float, float]], thumbs: bool, node_h: float
) -> str:
    """The nodes' group: a box per aspect with its name, ε and RoA (and thumbnail)."""
    hh = node_h / 2
    node_out = ['<g class="nodes">']
    for n in nodes:
        x, y = pos[n.name]
        left, top = x - NODE_W / 2, y - hh
        name = escape(n.name)
        roa = f"RoA {n.roa_radius_m * 100:.2f} cm" if n.roa_radius_m > 0 else "no funnel"
        node_out.append(
            f'<g class="node" data-aspect="{name}"><title>{name}: ε '
            f"{n.epsilon_radius_m * 100:.2f} cm, {roa}</title>"
            f'<rect x="{left:.1f}" y="{top:.1f}" width="{NODE_W:.0f}" '
            f'height="{node_h:.0f}" rx="8"/>'
        )
        text_y = top + 18
        if thumbs and n.image_url:
            node_out.append(
                f'<image href="{escape(n.image_url)}" x="{left + 29:.1f}" y="{top + 6:.1f}" '
                f'width="112" height="84" preserveAspectRatio="xMidYMid meet"/>'
            )
        if thumbs:
            text_y = top + 104
        node_out.append(
            f'<text x="{x:.1f}" y="{text_y:.1f}" class="node-name">{name}</text>'
            f'<text x="{x:.1f}" y="{text_y + 15:.1f}" class="node-facts">'
            f"ε {n.epsilon_radius_m * 100:.2f} cm · {roa}</text></g>"
        )
    node_out.append("</g>")
    return "".join(node_out)


def draw(nodes: Sequence[Node], edges: Sequence[Edge]) -> Drawing:
    thumbs = len(nodes) <= MAX_THUMBNAILS and any(n.image_url for n in nodes)
    node_h = NODE_H_IMAGE if thumbs else NODE_H
    table = edges if isinstance(edges, EdgeTable) else EdgeTable.of(edges)
    ids, sources, targets, actions, probabilities, successes, failures, bounds = table.columns
    pos, width, height = layout([n.name for n in nodes], sources, targets, node_h)
    labelled = len(edges) <= MAX_LABELLED_EDGES
    hh = node_h / 2
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" class="atg-graph" width="{width:.0f}" '
        f'height="{height:.0f}" viewBox="0 0 {width:.0f} {height:.0f}" role="img" '
        f'aria-label="aspect transition graph: {len(nodes)} aspects, {len(edges)} edges">'
        '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" '
        'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" '
        'class="arrowhead"/></marker></defs>'
    )
    out = ['<g class="edges">']
    paths: dict[str, str] = {}
    mids: dict[str, tuple[float, float]] = {}
    # Names repeat across edges: each is escaped once. escape() works character by character,
    # so the escaped key and label are the escaped parts joined (the numbers need none).
    esc = {n.name: escape(n.name) for n in nodes}
    for action in set(actions):
        if action not in esc:
            esc[action] = escape(action)
    moving = [i for i, (s, t) in enumerate(zip(sources, targets, strict=True)) if s != t]
    curves = _edge_paths(
        np.array([pos[sources[i]] for i in moving], dtype=float).reshape(-1, 2),
        np.array([pos[targets[i]] for i in moving], dtype=float).reshape(-1, 2),
        hh,
    )
    curve_of = {i: j for j, i in enumerate(moving)}
    for i in range(len(table)):
        raw_source, raw_target, raw_action = sources[i], targets[i], actions[i]
        j = curve_of.get(i)
        if j is None:
            d, (lx, ly), below = _loop_path(pos[raw_source], hh)
        else:
            d, (lx, ly), below = curves[0][j], curves[1][j], curves[2][j]
        raw_key = f"{raw_source}->{raw_target}:{raw_action}"
        paths[raw_key], mids[raw_key] = d, (lx, ly)
        source, target, action = esc[raw_source], esc[raw_target], esc[raw_action]
        numbers = _numbers(probabilities[i], successes[i], failures[i], bounds[i])
        out.append(
            f'<g class="edge" data-edge-id="{ids[i]}" data-key="{source}-&gt;{target}:{action}">'
            f"<title>{source} → {target}: {action} · {numbers}</title>"
            f'<path d="{d}" marker-end="url(#arrow)"/>'
        )
        if labelled:
            out.append(
                f'<text x="{lx:.1f}" y="{ly + 16 if below else ly - 20:.1f}" class="edge-label">'
                f'<tspan x="{lx:.1f}">{action}</tspan>'
                f'<tspan x="{lx:.1f}" dy="13">{numbers}</tspan></text>'
            )
        out.append("</g>")
    out.append("</g>")
    node_out = _node_markup(nodes, pos, thumbs, node_h)
    return Drawing(head, "".join(out), node_out, pos, paths, mids, node_h)


def _ring(d: Drawing, aspect: str, cls: str, badge: str = "", pad: float = 3.0) -> str:
    x, y = d.positions[aspect]
    left, top = x - NODE_W / 2, y - d.node_h / 2
    text = (
        f'<text x="{left + NODE_W - 6:.1f}" y="{top + 14:.1f}" class="step-badge">{badge}</text>'
        if badge
        else ""
    )
    return (
        f'<g class="{cls}" data-aspect="{escape(aspect)}"><rect x="{left - pad:.1f}" '
        f'y="{top - pad:.1f}" width="{NODE_W + 2 * pad:.0f}" height="{d.node_h + 2 * pad:.0f}" '
        f'rx="{8 + pad:.0f}"/>'
        f"{text}</g>"
    )


def plan_layer(d: Drawing, overlay: PlanOverlay) -> tuple[str, str]:
    """(over the edges, over the nodes): the plan's slides, and its funnels, start and goal."""
    edges = ['<g class="plan-layer">']
    for key, step in sorted(overlay.slides.items(), key=lambda kv: kv[1]):
        if key not in d.paths:
            continue
        cls = "plan-edge broken" if step in overlay.broken else "plan-edge"
        lx, ly = d.mids[key]
        edges.append(
            f'<g class="{cls}" data-key="{escape(key)}" data-step="{step}">'
            f'<path d="{d.paths[key]}" marker-end="url(#arrow)"/>'
            f'<circle cx="{lx:.1f}" cy="{ly:.1f}" r="9"/>'
            f'<text x="{lx:.1f}" y="{ly + 4:.1f}">{step}</text></g>'
        )
    edges.append("</g>")
    rings = ['<g class="plan-rings">']
    for aspect, step in sorted(overlay.funnels.items(), key=lambda kv: kv[1]):
        if aspect in d.positions:
            cls = "plan-funnel broken" if step in overlay.broken else "plan-funnel"
            rings.append(_ring(d, aspect, cls, str(step)))
    for end, end_cls in ((overlay.start, "plan-start"), (overlay.goal, "plan-goal")):
        if end is not None and end in d.positions:
            rings.append(_ring(d, end, end_cls, pad=8.0))
    rings.append("</g>")
    return "".join(edges), "".join(rings)


def svg(d: Drawing, overlay: PlanOverlay | None = None) -> str:
    """The whole drawing as one <svg> element, the plan (if any) over it."""
    over_edges, over_nodes = plan_layer(d, overlay) if overlay is not None else ("", "")
    return f"{d.head}{d.edges}{over_edges}{d.nodes}{over_nodes}</svg>"

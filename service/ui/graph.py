"""The aspect transition graph as SVG, drawn on the server: a layout (pure), then the markup.

Nodes are aspects (thumbnail, ε, RoA); edges carry action, P(target | source, action), counts
and ε_u. The drawing is made once per model version (`draw`); a plan is laid over it per
request (`svg`): its slides thick and numbered, its funnels ringed, broken steps in red.
Names are escaped here because the markup goes into the page as is.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from html import escape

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


@dataclass(frozen=True, slots=True)
class PlanOverlay:
    """Which edges (by key) and funnels (by aspect) a plan uses, with their step indices."""

    slides: Mapping[str, int] = field(default_factory=dict)
    funnels: Mapping[str, int] = field(default_factory=dict)
    broken: Mapping[int, str] = field(default_factory=dict)
    start: str | None = None
    goal: str | None = None


def layers(names: Sequence[str], edges: Sequence[Edge]) -> list[list[str]]:
    """Breadth-first layers from the aspects nothing leads into (or the first aspect)."""
    out_edges: dict[str, list[str]] = {n: [] for n in names}
    has_in: set[str] = set()
    for e in edges:
        if e.source != e.target:
            out_edges[e.source].append(e.target)
            has_in.add(e.target)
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
    names: Sequence[str], edges: Sequence[Edge], node_h: float
) -> tuple[dict[str, tuple[float, float]], float, float]:
    """Node centres (px) and the drawing's width and height. Layered left to right when the
    graph is shallow and narrow enough; otherwise a square grid in breadth-first order."""
    ls = layers(names, edges)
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


def _border(
    cx: float, cy: float, dx: float, dy: float, hw: float, hh: float
) -> tuple[float, float]:
    """Where the ray from a box's centre along (dx, dy) leaves the box."""
    t = min(hw / abs(dx) if dx else math.inf, hh / abs(dy) if dy else math.inf)
    return cx + dx * t, cy + dy * t


def _edge_path(
    a: tuple[float, float], b: tuple[float, float], hh: float
) -> tuple[str, tuple[float, float], bool]:
    """A quadratic curve from box a to box b, bent to its left so that a->b and b->a part;
    its midpoint, and whether it bulges downwards (its label then goes below it)."""
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy) or 1.0
    nx, ny = -dy / length, dx / length
    bend = min(40.0, 0.15 * length)
    cx, cy = (ax + bx) / 2 + nx * bend, (ay + by) / 2 + ny * bend
    hw = NODE_W / 2 + 2
    sx, sy = _border(ax, ay, cx - ax, cy - ay, hw, hh + 2)
    ex, ey = _border(bx, by, cx - bx, cy - by, hw + 4, hh + 6)
    mid = (0.25 * sx + 0.5 * cx + 0.25 * ex, 0.25 * sy + 0.5 * cy + 0.25 * ey)
    return f"M{sx:.1f},{sy:.1f} Q{cx:.1f},{cy:.1f} {ex:.1f},{ey:.1f}", mid, ny > 0


def _loop_path(c: tuple[float, float], hh: float) -> tuple[str, tuple[float, float], bool]:
    x, y = c[0] + NODE_W / 4, c[1] - hh
    return (
        f"M{x - 12:.1f},{y:.1f} C{x - 30:.1f},{y - 45:.1f} "
        f"{x + 30:.1f},{y - 45:.1f} {x + 12:.1f},{y:.1f}",
        (x, y - 38),
        False,
    )


def edge_numbers(e: Edge) -> str:
    return (
        f"P={e.probability:.2f} · n={e.successes}/{e.failures} · εu={e.error_bound_m * 100:.2f} cm"
    )


def edge_label(e: Edge) -> str:
    return f"{e.action} · {edge_numbers(e)}"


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


def draw(nodes: Sequence[Node], edges: Sequence[Edge]) -> Drawing:
    thumbs = len(nodes) <= MAX_THUMBNAILS and any(n.image_url for n in nodes)
    node_h = NODE_H_IMAGE if thumbs else NODE_H
    pos, width, height = layout([n.name for n in nodes], edges, node_h)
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
    for e in edges:
        if e.source == e.target:
            d, (lx, ly), below = _loop_path(pos[e.source], hh)
        else:
            d, (lx, ly), below = _edge_path(pos[e.source], pos[e.target], hh)
        key = escape(e.key)
        paths[e.key], mids[e.key] = d, (lx, ly)
        label = escape(edge_label(e))
        out.append(
            f'<g class="edge" data-edge-id="{e.id}" data-key="{key}">'
            f"<title>{escape(e.source)} → {escape(e.target)}: {label}</title>"
            f'<path d="{d}" marker-end="url(#arrow)"/>'
        )
        if labelled:
            out.append(
                f'<text x="{lx:.1f}" y="{ly + 16 if below else ly - 20:.1f}" class="edge-label">'
                f'<tspan x="{lx:.1f}">{escape(e.action)}</tspan>'
                f'<tspan x="{lx:.1f}" dy="13">{escape(edge_numbers(e))}</tspan></text>'
            )
        out.append("</g>")
    out.append("</g>")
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
    return Drawing(head, "".join(out), "".join(node_out), pos, paths, mids, node_h)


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

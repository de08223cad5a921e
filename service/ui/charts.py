"""Small SVG charts for the trial page: the belief after each step, and a funnel's potential.

Pure functions from numbers to markup; every name is escaped here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape

PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
MAX_SERIES = len(PALETTE)


@dataclass(frozen=True, slots=True)
class BeliefPoint:
    """The belief after one step: a label for the x axis and P(aspect) for each hypothesis."""

    label: str
    probabilities: Mapping[str, float]


def belief_chart(points: Sequence[BeliefPoint], width: int = 640, height: int = 240) -> str:
    """One line per hypothesis (the MAX_SERIES most probable at any step), P on [0, 1]."""
    if not points:
        return '<p class="muted">no steps</p>'
    peak: dict[str, float] = {}
    for p in points:
        for name, value in p.probabilities.items():
            peak[name] = max(peak.get(name, 0.0), value)
    names = sorted(peak, key=lambda n: (-peak[n], n))[:MAX_SERIES]
    # The legend is as wide as its longest name (about 6.5 px a character at 11 px).
    right = max(120.0, 36.0 + 6.5 * max(len(n) for n in names))
    width += int(right) - 170
    left, top, bottom = 44.0, 12.0, 44.0
    plot_w, plot_h = width - left - right, height - top - bottom
    n = len(points)

    def x(i: int) -> float:
        return left + (plot_w * i / (n - 1) if n > 1 else plot_w / 2)

    def y(v: float) -> float:
        return top + plot_h * (1.0 - v)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="chart belief-chart" width="{width}" '
        f'height="{height}" viewBox="0 0 {width} {height}" role="img" '
        f'aria-label="belief after each step">'
    ]
    for v in (0.0, 0.5, 1.0):
        out.append(
            f'<line class="grid" x1="{left}" x2="{left + plot_w}" y1="{y(v):.1f}" y2="{y(v):.1f}"/>'
            f'<text class="axis" x="{left - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v:.1f}</text>'
        )
    for i, p in enumerate(points):
        # Two rows, alternating, so that neighbouring step labels do not overlap.
        out.append(
            f'<text class="axis" x="{x(i):.1f}" y="{height - 24 + 14 * (i % 2)}" '
            f'text-anchor="middle">{escape(p.label)}</text>'
        )
    for k, name in enumerate(names):
        colour = PALETTE[k]
        values = [p.probabilities.get(name, 0.0) for p in points]
        coords = [(x(i), y(v)) for i, v in enumerate(values)]
        path = " ".join(f"{cx:.1f},{cy:.1f}" for cx, cy in coords)
        out.append(
            f'<g class="series" data-aspect="{escape(name)}"><title>{escape(name)}</title>'
            f'<polyline points="{path}" fill="none" stroke="{colour}" stroke-width="2"/>'
        )
        out += [
            f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="3.5" fill="{colour}" data-p="{v:.6f}">'
            f"<title>{escape(p.label)}: P({escape(name)}) = {v:.3f}</title></circle>"
            for (cx, cy), v, p in zip(coords, values, points, strict=True)
        ]
        ly = top + 14 + 16 * k
        out.append(
            f'<rect x="{width - right + 12}" y="{ly - 9}" width="10" height="10" '
            f'fill="{colour}"/><text class="legend" x="{width - right + 28}" y="{ly}">'
            f"{escape(name)}</text></g>"
        )
    out.append("</svg>")
    return "".join(out)


def potential_chart(potentials: Sequence[float], width: int = 320, height: int = 120) -> str:
    """A funnel's potential per iteration on a log axis (inf values, too few matches, left out)."""
    values = [(i, v) for i, v in enumerate(potentials) if math.isfinite(v) and v > 0]
    if len(values) < 2:
        return '<span class="muted">no potential record</span>'
    logs = [math.log10(v) for _, v in values]
    lo, hi = min(logs), max(logs)
    span = hi - lo or 1.0
    left, top, bottom = 40.0, 8.0, 20.0
    plot_w, plot_h = width - left - 8, height - top - bottom
    last = values[-1][0] or 1
    points = " ".join(
        f"{left + plot_w * i / last:.1f},{top + plot_h * (1 - (lg - lo) / span):.1f}"
        for (i, _), lg in zip(values, logs, strict=True)
    )
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" class="chart potential-chart" width="{width}" '
        f'height="{height}" viewBox="0 0 {width} {height}" role="img" '
        f'aria-label="potential per iteration">'
        f'<text class="axis" x="{left - 4}" y="{top + 8}" text-anchor="end">1e{hi:.0f}</text>'
        f'<text class="axis" x="{left - 4}" y="{top + plot_h}" text-anchor="end">1e{lo:.0f}</text>'
        f'<text class="axis" x="{left + plot_w}" y="{height - 4}" text-anchor="end">'
        f"iteration {last}</text>"
        f'<polyline points="{points}" fill="none" stroke="#1f77b4" stroke-width="1.5"/></svg>'
    )

"""Summaries of finished experiments: pure functions over case outcomes (no I/O, no database).

Region of attraction (the paper's definition, section 5: "the set of noise positions that
corresponds to a non yellow tile connected to the origin"), made a number:

- cell (i, j) has centre c_ij = (axis[j], axis[i]) m and spacing h (planner.paper);
- the origin cell o is the cell whose centre is nearest (0, 0) (first in row-major order on ties);
- R is the 4-connected component of converged cells that contains o (empty if o did not
  converge); every other cell (not converged, or converged but not connected) blocks;
- radius = max(0, min over blocking cells b of |c_b| - h / 2): the distance from the origin to
  the nearest blocking cell's centre, less half a cell (a tile is the square of side h around its
  centre, so the disc stops at the edge of the nearest blocking tile along the axes); radius 0
  when o did not converge;
- when nothing blocks, the region reaches past the grid: radius = max|axis| + h / 2, the
  half-width of the sampled square, and `saturated` is true (a lower bound only);
- an excluded cell (its start could not be set up: the set-up moved the tool or collided,
  planner.paper.START_UNREACHABLE) is no state of the grid: it is not in the region and does
  not block it, and converged cells connect through it (it is no evidence of a failure between
  them); the summary counts it apart with its reason.

The uncertain world (every experiment, from the funnel steps' ground-truth fields):
- a false convergence is a funnel step that converged with a 3-D error `error_cm` above
  planner.paper.false_convergence_bound_m(aspect) (cm);
- a funnel started inside its region when its `start_error_xy_cm` <= the aspect's
  roa_radius_m (cm) at the time the experiment was created; a certificate violation is such a
  funnel that did not end within the bound (did not converge, or converged falsely).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from planner.contract.summaries import (
    ConvergenceCase,
    ConvergenceFigures,
    ExcludedCell,
    FailedCase,
    NoiseFigures,
    RoaGrid,
    Table1Row,
)
from planner.enums import ProfileName
from planner.model import Structure
from planner.paper import (
    PAPER_CONVERGENCE,
    PAPER_REDUCTION_PCT,
    PAPER_TABLE1_CM,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    false_convergence_bound_m,
)

CM_PER_M = 100.0


class RadiusEstimate(NamedTuple):
    radius_m: float
    saturated: bool  # nothing blocks inside the grid: radius is a lower bound
    region: np.ndarray  # (n, n) bool: the converged cells connected to the origin cell


class RoaOutcome(NamedTuple):
    """One finished region-of-attraction case (grid cell row i = y, column j = x)."""

    row: int
    col: int
    dead: bool
    converged: bool
    iterations: int | None
    final_error_xy_cm: float | None
    excluded: str | None = None  # why the cell's start could not be set up
    false_convergence: bool = False  # the case's funnel converged beyond its aspect's bound
    # the steps before the case's funnel moved the tool (post-slide: the slide pushed it)
    tool_moved_before: bool = False


class ConvergenceOutcome(NamedTuple):
    """One finished convergence case: which funnel aspects it converged into, its final error."""

    case: int
    structure: str
    slide1_xy_m: tuple[float, float]
    slide2_xy_m: tuple[float, float]
    dead: bool
    converged: Mapping[str, bool]  # aspect -> the last funnel into it converged
    final_error_xy_cm: float | None


class StepFacts(NamedTuple):
    """The ground-truth facts of one trial step that the summaries use (None: not reported)."""

    kind: str  # "slide" | "funnel"
    aspect: str
    converged: bool | None
    error_cm: float | None
    start_error_xy_cm: float | None
    max_excursion_cm: float | None
    tool_displacement_cm: float | None
    start_error_cm: float | None = None  # 3-D, where the funnel started


class TrialFacts(NamedTuple):
    """One finished (not dead) trial: its steps in order and the tool's state at the end."""

    steps: tuple[StepFacts, ...]
    tool_out_of_stand: bool | None
    start_unreachable: bool = False


def is_false_convergence(step: StepFacts) -> bool:
    """A funnel that converged with a 3-D error above its aspect's bound."""
    return (
        step.kind == "funnel"
        and bool(step.converged)
        and step.error_cm is not None
        and step.error_cm > false_convergence_bound_m(step.aspect) * CM_PER_M
    )


def started_inside_roa(step: StepFacts, radii_m: Mapping[str, float]) -> bool:
    """A funnel whose start X-Y error was within its aspect's radius at the time."""
    radius_m = radii_m.get(step.aspect)
    return (
        step.kind == "funnel"
        and radius_m is not None
        and step.start_error_xy_cm is not None
        and step.start_error_xy_cm <= radius_m * CM_PER_M
    )


def end_beyond_start_cm(step: StepFacts) -> float | None:
    """How much farther from its pose a funnel ended than it started (3-D, cm; negative when it
    ended nearer), or None when either error was not reported."""
    if step.kind != "funnel" or step.error_cm is None or step.start_error_cm is None:
        return None
    return step.error_cm - step.start_error_cm


def funnels_with_tool_motion(
    trial: TrialFacts,
) -> list[tuple[StepFacts, float | None]]:
    """Each funnel of the trial with how much (cm) the tool moved during it: its
    `tool_displacement_cm` (the tool's distance from where the reset left it, after the step)
    less the last earlier step's that reported one (0 before any), or None when the funnel
    reported none."""
    out: list[tuple[StepFacts, float | None]] = []
    before_cm = 0.0
    for step in trial.steps:
        after_cm = step.tool_displacement_cm
        if step.kind == "funnel":
            out.append((step, None if after_cm is None else after_cm - before_cm))
        if after_cm is not None:
            before_cm = after_cm
    return out


def moved_tool(moved_cm: float | None) -> bool:
    """A funnel moved the tool: by more than planner.paper.START_SETUP_TOOL_DISPLACEMENT_MAX_CM
    (a funnel that reported no displacement moved nothing known)."""
    return moved_cm is not None and moved_cm > START_SETUP_TOOL_DISPLACEMENT_MAX_CM


def _rate(numerator: int, denominator: int) -> float | None:
    return numerator / denominator if denominator else None


def _max(values: Sequence[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return max(present) if present else None


def noise_summary(
    trials: Sequence[TrialFacts], radii_m: Mapping[str, float], noise_profile: str
) -> NoiseFigures:
    """False convergences, certificate violations (module docstring), the largest excursion, how
    much farther than its start any funnel ended (`end_beyond_start_cm`; also over the funnels
    that left the tool still, and how many moved it: `moved_tool`), the largest tool
    displacement, and how many trials knocked the tool off its stand. radii_m: aspect ->
    roa_radius_m the trials ran with."""
    funnels = [s for t in trials for s in t.steps if s.kind == "funnel"]
    motion = [m for t in trials for m in funnels_with_tool_motion(t)]
    still = [s for s, moved_cm in motion if not moved_tool(moved_cm)]
    converged = [s for s in funnels if s.converged]
    false = [s for s in converged if is_false_convergence(s)]
    inside = [s for s in funnels if started_inside_roa(s, radii_m)]
    violations = [s for s in inside if not s.converged or is_false_convergence(s)]
    return NoiseFigures(
        noise_profile=ProfileName(noise_profile),
        funnels_converged=len(converged),
        false_convergences=len(false),
        false_convergence_rate=_rate(len(false), len(converged)),
        funnels_started_inside_roa=len(inside),
        certificate_violations=len(violations),
        certificate_violation_rate=_rate(len(violations), len(inside)),
        max_excursion_cm=_max([s.max_excursion_cm for s in funnels]),
        max_end_beyond_start_cm=_max([end_beyond_start_cm(s) for s in funnels]),
        max_end_beyond_start_tool_still_cm=_max([end_beyond_start_cm(s) for s in still]),
        funnels_moved_tool=len(motion) - len(still),
        max_tool_displacement_cm=_max([s.tool_displacement_cm for t in trials for s in t.steps]),
        tool_out_of_stand_trials=sum(bool(t.tool_out_of_stand) for t in trials),
        start_unreachable_trials=sum(t.start_unreachable for t in trials),
    )


def slide_slide_noise(outcomes: Sequence[ConvergenceOutcome]) -> dict[str, float | None]:
    """Mean final X-Y error of the slide-slide trials, and the mean length of the noise their
    cases injected (|slide-1 offset + slide-2 offset|), both cm: what the open loop leaves
    against what it was given."""
    ss = [o for o in outcomes if o.structure == Structure.SLIDE_SLIDE and not o.dead]
    errors = [o.final_error_xy_cm for o in ss if o.final_error_xy_cm is not None]
    injected = [
        CM_PER_M
        * float(np.hypot(o.slide1_xy_m[0] + o.slide2_xy_m[0], o.slide1_xy_m[1] + o.slide2_xy_m[1]))
        for o in ss
    ]
    return {"slide_slide_error_cm": _mean(errors), "injected_noise_cm": _mean(injected)}


def origin_cell(axis_m: np.ndarray) -> tuple[int, int]:
    """(row, col) of the cell whose centre is nearest the origin; axis_m (n,) m."""
    k = int(np.argmin(np.abs(axis_m)))
    return k, k


def connected_to_origin(
    converged: np.ndarray, axis_m: np.ndarray, passable: np.ndarray | None = None
) -> np.ndarray:
    """(n, n) bool: the 4-connected converged cells reachable from the origin cell, through
    converged cells and `passable` ones (default none)."""
    o = origin_cell(axis_m)
    if not converged[o]:
        return np.zeros_like(converged, dtype=bool)
    open_cells = converged if passable is None else converged | passable
    labels, _count = ndimage.label(open_cells, structure=ndimage.generate_binary_structure(2, 1))
    return np.asarray((labels == labels[o]) & converged)


def roa_radius(
    converged: np.ndarray,
    axis_m: np.ndarray,
    spacing_m: float,
    excluded: np.ndarray | None = None,
) -> RadiusEstimate:
    """The region-of-attraction radius (module docstring). converged (n, n) bool, rows = y;
    excluded (n, n) bool: cells that are no state of the grid (default none)."""
    converged = np.asarray(converged, dtype=bool)
    n = len(axis_m)
    if converged.shape != (n, n):
        raise ValueError(f"converged has shape {converged.shape}; expected ({n}, {n})")
    skip = np.zeros((n, n), bool) if excluded is None else np.asarray(excluded, dtype=bool)
    if skip.shape != (n, n):
        raise ValueError(f"excluded has shape {skip.shape}; expected ({n}, {n})")
    converged = converged & ~skip
    region = connected_to_origin(converged, axis_m, skip)
    if not region.any():
        return RadiusEstimate(0.0, False, region)
    gy, gx = np.meshgrid(axis_m, axis_m, indexing="ij")
    distance_m = np.hypot(gx, gy)
    blocking = ~region & ~skip
    if not blocking.any():
        return RadiusEstimate(float(np.max(np.abs(axis_m)) + spacing_m / 2.0), True, region)
    nearest_m = float(distance_m[blocking].min())
    return RadiusEstimate(max(0.0, nearest_m - spacing_m / 2.0), False, region)


def _nan_to_none(a: np.ndarray) -> list[list[float | None]]:
    return [[None if np.isnan(v) else float(v) for v in row] for row in a]


def roa_summary(
    outcomes: Sequence[RoaOutcome],
    grid_size: int,
    axis_m: np.ndarray,
    spacing_m: float,
    tolerance_cm: float = 1.0,
) -> RoaGrid:
    """Iterations per cell, the converged mask and the radius. Missing or dead cells count as
    not converged (they block the region); excluded cells (module docstring) are counted apart.

    `radius_m` is the paper's region (the funnel's own ε-test passed). `accurate_radius_m` is the
    same estimate over the cells that converged AND ended within tolerance_cm (X-Y) of the
    aspect's demonstrated pose AND did not converge falsely (3-D error within the aspect's
    false-convergence bound; ground truth, for evaluation): a visually similar but wrong pose
    (the paper's "false estimate of convergence") does not count there.
    """
    iterations = np.full((grid_size, grid_size), np.nan)
    converged = np.zeros((grid_size, grid_size), dtype=bool)
    errors = np.full((grid_size, grid_size), np.nan)
    false = np.zeros((grid_size, grid_size), dtype=bool)
    excluded = np.zeros((grid_size, grid_size), dtype=bool)
    excluded_cells: list[ExcludedCell] = []
    dead = 0
    for o in outcomes:
        dead += int(o.dead)
        if o.excluded is not None and not o.dead:
            excluded[o.row, o.col] = True
            excluded_cells.append(ExcludedCell(row=o.row, col=o.col, reason=o.excluded))
            continue
        converged[o.row, o.col] = o.converged and not o.dead
        false[o.row, o.col] = o.false_convergence and not o.dead
        if o.iterations is not None:
            iterations[o.row, o.col] = o.iterations
        if o.final_error_xy_cm is not None:
            errors[o.row, o.col] = o.final_error_xy_cm
    estimate = roa_radius(converged, axis_m, spacing_m, excluded)
    within = ~np.isnan(errors) & (np.nan_to_num(errors, nan=np.inf) <= tolerance_cm)
    accurate = converged & ~false & within
    accurate_estimate = roa_radius(accurate, axis_m, spacing_m, excluded)
    conv_iters = iterations[converged & ~np.isnan(iterations)]
    return RoaGrid(
        grid_size=grid_size,
        axis_m=[float(v) for v in axis_m],
        cell_spacing_m=spacing_m,
        iterations=_nan_to_none(iterations),
        converged=converged.astype(int).tolist(),
        connected=estimate.region.astype(int).tolist(),
        final_error_xy_cm=_nan_to_none(errors),
        converged_cases=int(converged.sum()),
        connected_cases=int(estimate.region.sum()),
        cases=len(outcomes),
        dead_cases=dead,
        excluded=excluded.astype(int).tolist(),
        excluded_cases=int(excluded.sum()),
        excluded_cells=excluded_cells,
        mean_iterations_converged=float(conv_iters.mean()) if conv_iters.size else None,
        radius_m=estimate.radius_m,
        radius_saturated=estimate.saturated,
        accuracy_tolerance_cm=tolerance_cm,
        accurate=accurate.astype(int).tolist(),
        accurate_cases=int(accurate.sum()),
        false_convergence_cells=int((converged & false).sum()),
        # counted, not excluded: in a post-slide grid the plan's own slide moved the tool
        tool_moved_before_funnel_cases=sum(
            o.tool_moved_before and not o.dead and o.excluded is None for o in outcomes
        ),
        accurate_radius_m=accurate_estimate.radius_m,
        accurate_radius_saturated=accurate_estimate.saturated,
        mean_final_error_converged_cm=(
            float(np.nanmean(errors[converged])) if np.isfinite(errors[converged]).any() else None
        ),
    )


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _reduction_pct(baseline: float | None, ours: float | None) -> float | None:
    if baseline is None or ours is None or baseline <= 0.0:
        return None
    return 100.0 * (1.0 - ours / baseline)


def convergence_summary(
    outcomes: Sequence[ConvergenceOutcome], funnel_aspects: Sequence[str]
) -> ConvergenceFigures:
    """Convergence rates of funnel-slide-funnel into each funnel aspect, and Table 1.

    The converged test set is the cases whose funnel-slide-funnel trial converged into every
    funnel aspect; both structures are averaged over those same cases (as in the paper's
    Table 1). Errors are the final hand X-Y errors, cm; dead trials count as not converged and
    have no error.
    """
    fsf = [o for o in outcomes if o.structure == Structure.FUNNEL_SLIDE_FUNNEL]
    rates = {
        a: (sum(bool(o.converged.get(a)) and not o.dead for o in fsf) / len(fsf) if fsf else None)
        for a in funnel_aspects
    }
    converged_cases = {
        o.case for o in fsf if not o.dead and all(bool(o.converged.get(a)) for a in funnel_aspects)
    }
    table: dict[str, Table1Row] = {}
    for structure in sorted({o.structure for o in outcomes}):
        rows = [o for o in outcomes if o.structure == structure and o.final_error_xy_cm is not None]
        complete = [o.final_error_xy_cm for o in rows if o.final_error_xy_cm is not None]
        conv = [
            o.final_error_xy_cm
            for o in rows
            if o.case in converged_cases and o.final_error_xy_cm is not None
        ]
        table[structure] = Table1Row(
            complete_cm=_mean(complete),
            converged_cm=_mean(conv),
            complete_cases=len(complete),
            converged_cases=len(conv),
            paper_complete_cm=PAPER_TABLE1_CM.get(structure, {}).get("complete"),
            paper_converged_cm=PAPER_TABLE1_CM.get(structure, {}).get("converged"),
        )
    ss = table.get(Structure.SLIDE_SLIDE)
    ours = table.get(Structure.FUNNEL_SLIDE_FUNNEL)
    reduction = _reduction_pct(
        None if ss is None else ss.complete_cm, None if ours is None else ours.complete_cm
    )
    reduction_conv = _reduction_pct(
        None if ss is None else ss.converged_cm, None if ours is None else ours.converged_cm
    )
    return ConvergenceFigures(
        cases=len({o.case for o in outcomes}),
        trials=len(outcomes),
        dead_trials=sum(o.dead for o in outcomes),
        convergence_rate=rates,
        paper_convergence_rate={a: PAPER_CONVERGENCE.get(a) for a in funnel_aspects},
        converged_case_indices=sorted(converged_cases),
        table1=table,
        reduction_pct=reduction,
        reduction_converged_pct=reduction_conv,
        paper_reduction_pct=PAPER_REDUCTION_PCT,
        cases_detail=[
            ConvergenceCase(
                case=o.case,
                structure=o.structure,
                slide1_xy_m=list(o.slide1_xy_m),
                slide2_xy_m=list(o.slide2_xy_m),
                dead=o.dead,
                converged=dict(o.converged),
                final_error_xy_cm=o.final_error_xy_cm,
            )
            for o in outcomes
        ],
        failed_cases=[
            FailedCase(
                case=o.case,
                slide1_xy_m=list(o.slide1_xy_m),
                slide2_xy_m=list(o.slide2_xy_m),
                converged=dict(o.converged),
            )
            for o in fsf
            if o.case not in converged_cases
        ],
    )


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} cm"


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100.0 * v:.1f}%"


def table1_markdown(summary: ConvergenceFigures) -> str:
    """Table 1 with the paper's numbers beside ours, and the convergence rates, as markdown."""
    names = {
        Structure.SLIDE_SLIDE: '"slide-slide"',
        Structure.FUNNEL_SLIDE_FUNNEL: '"slide-funnel-slide-funnel"',
    }
    lines = [
        "| structure | complete test set: ours (paper) | converged test set: ours (paper) |",
        "|---|---|---|",
    ]
    for structure in (Structure.SLIDE_SLIDE, Structure.FUNNEL_SLIDE_FUNNEL):
        row = summary.table1.get(structure)
        if row is None:
            continue
        lines.append(
            f"| {names[structure]} | {_cm(row.complete_cm)} ({_cm(row.paper_complete_cm)}, "
            f"n={row.complete_cases}) | {_cm(row.converged_cm)} "
            f"({_cm(row.paper_converged_cm)}, n={row.converged_cases}) |"
        )
    red = summary.reduction_pct
    red_c = summary.reduction_converged_pct
    lines.append("")
    lines.append(
        "Error reduction of slide-funnel-slide-funnel against slide-slide: "
        + ("-" if red is None else f"{red:.1f}%")
        + f" on the complete set (paper {summary.paper_reduction_pct}%), "
        + ("-" if red_c is None else f"{red_c:.1f}%")
        + " on the converged set."
    )
    lines.append("")
    for aspect, rate in summary.convergence_rate.items():
        paper = summary.paper_convergence_rate.get(aspect)
        lines.append(
            f"- converged to {aspect}: {_pct(rate)} of {summary.cases} cases (paper {_pct(paper)})"
        )
    return "\n".join(lines) + "\n"

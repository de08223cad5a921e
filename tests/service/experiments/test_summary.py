"""The experiment summaries on synthetic results with known answers (pure functions)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.contract.summaries import (
    ConvergenceFigures,
    ExcludedCell,
    NoiseFigures,
    RoaGrid,
    RoaSummary,
)
from planner.paper import cell_spacing_m, grid_axis_m
from service.experiments.cases import convergence_cases, roa_cases
from service.experiments.summary import (
    ConvergenceOutcome,
    RoaOutcome,
    StepFacts,
    TrialFacts,
    convergence_summary,
    end_beyond_start_cm,
    funnels_with_tool_motion,
    noise_summary,
    roa_radius,
    roa_summary,
    slide_slide_noise,
    table1_markdown,
)

AXIS_5 = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])  # spacing 1


def slow_radius(converged: np.ndarray, axis: np.ndarray, h: float) -> float:
    """Obviously right: breadth-first search from the origin cell, then every cell checked."""
    n = len(axis)
    o = int(np.argmin(np.abs(axis)))
    if not converged[o, o]:
        return 0.0
    seen = {(o, o)}
    todo = deque([(o, o)])
    while todo:
        i, j = todo.popleft()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < n and 0 <= b < n and converged[a, b] and (a, b) not in seen:
                seen.add((a, b))
                todo.append((a, b))
    blocking = [
        math.hypot(axis[j], axis[i]) for i in range(n) for j in range(n) if (i, j) not in seen
    ]
    if not blocking:
        return float(np.max(np.abs(axis)) + h / 2)
    return max(0.0, min(blocking) - h / 2)


def test_a_fully_converged_grid_reaches_the_edge_of_the_sampled_square() -> None:
    est = roa_radius(np.ones((5, 5), bool), AXIS_5, 1.0)
    assert est.radius_m == pytest.approx(2.5) and est.saturated
    assert est.region.all()


def test_one_failed_cell_on_the_x_axis_limits_the_radius_to_its_distance_less_half_a_cell() -> None:
    grid = np.ones((5, 5), bool)
    grid[2, 4] = False  # (x=2, y=0)
    assert roa_radius(grid, AXIS_5, 1.0).radius_m == pytest.approx(1.5)
    grid[3, 3] = False  # (x=1, y=1): sqrt(2) - 0.5
    assert roa_radius(grid, AXIS_5, 1.0).radius_m == pytest.approx(math.sqrt(2) - 0.5)


def test_a_failed_origin_gives_radius_zero() -> None:
    grid = np.ones((5, 5), bool)
    grid[2, 2] = False
    est = roa_radius(grid, AXIS_5, 1.0)
    assert est.radius_m == 0.0 and not est.saturated and not est.region.any()


def test_converged_cells_cut_off_from_the_origin_block_like_failures() -> None:
    grid = np.zeros((5, 5), bool)
    grid[2, 2] = True  # the origin, walled in by failures ...
    grid[0, :] = True  # ... and a converged but disconnected outer row (y = -2)
    est = roa_radius(grid, AXIS_5, 1.0)
    assert est.radius_m == pytest.approx(0.5)
    assert est.region.sum() == 1


def test_the_region_connects_along_edges_only_not_corners() -> None:
    grid = np.zeros((5, 5), bool)
    grid[2, 2] = grid[3, 3] = grid[4, 4] = True  # diagonal: not connected
    est = roa_radius(grid, AXIS_5, 1.0)
    assert est.region.sum() == 1 and est.radius_m == pytest.approx(0.5)


def test_a_single_cell_grid_spans_the_whole_square() -> None:
    axis = grid_axis_m(0.01, 1)
    h = cell_spacing_m(0.01, 1)
    assert roa_radius(np.ones((1, 1), bool), axis, h).radius_m == pytest.approx(0.01)
    assert roa_radius(np.zeros((1, 1), bool), axis, h).radius_m == 0.0


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 9),
    data=st.data(),
)
def test_the_radius_matches_a_breadth_first_reference_on_random_grids(
    n: int, data: st.DataObject
) -> None:
    cells = data.draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))
    grid = np.array(cells, bool).reshape(n, n)
    axis, h = grid_axis_m(0.02, n), cell_spacing_m(0.02, n)
    assert roa_radius(grid, axis, h).radius_m == pytest.approx(slow_radius(grid, axis, h))


def test_roa_cases_cover_the_grid_row_major_with_y_slowest() -> None:
    cases = roa_cases(0.03, 17)
    assert len(cases) == 289
    assert cases[0] == {"row": 0, "col": 0, "dx_m": -0.03, "dy_m": -0.03}
    assert cases[1]["dx_m"] > cases[0]["dx_m"] and cases[1]["dy_m"] == cases[0]["dy_m"]
    centre = cases[144]
    assert (centre["row"], centre["col"]) == (8, 8)
    assert centre["dx_m"] == pytest.approx(0.0) and centre["dy_m"] == pytest.approx(0.0)


def test_roa_summary_counts_dead_and_missing_cells_as_not_converged() -> None:
    axis, h = grid_axis_m(0.01, 3), cell_spacing_m(0.01, 3)
    outcomes = [
        RoaOutcome(i, j, dead=(i, j) == (1, 2), converged=True, iterations=5 + i + j,
                   final_error_xy_cm=0.1)
        for i in range(3) for j in range(3) if (i, j) != (0, 0)
    ]  # fmt: skip
    s = roa_summary(outcomes, 3, axis, h)
    assert s.converged == [[0, 1, 1], [1, 1, 0], [1, 1, 1]]
    assert s.dead_cases == 1 and s.cases == 8
    assert s.iterations[0][0] is None and s.iterations[2][2] == 9
    assert s.radius_m == pytest.approx(0.005)  # (x=+1 cm, y=0) is dead: 1 cm - 0.5 cm
    assert s.converged_cases == 7 and s.connected_cases == 7


def test_excluded_cells_neither_block_nor_join_the_region_and_connect_it() -> None:
    converged = np.ones((5, 5), bool)
    converged[2, 3] = False  # x = +1: would limit the radius to 0.5
    excluded = np.zeros((5, 5), bool)
    excluded[2, 3] = True
    est = roa_radius(converged, AXIS_5, 1.0, excluded)
    assert est.radius_m == pytest.approx(2.5) and est.saturated
    assert not est.region[2, 3]
    # converged cells reachable only through excluded ones join the region
    excluded = np.zeros((5, 5), bool)
    excluded[:, 3] = True  # the whole column x = +1
    est = roa_radius(np.ones((5, 5), bool), AXIS_5, 1.0, excluded)
    assert est.radius_m == pytest.approx(2.5) and est.saturated
    assert est.region[:, 4].all() and not est.region[:, 3].any()
    # but not through a failed cell: column x = +2 is cut off by x = +1 failing, and blocks
    converged = np.ones((5, 5), bool)
    converged[:, 3] = False
    converged[0, 0] = False
    excluded = np.zeros((5, 5), bool)
    excluded[0, 0] = True  # (-2, -2): 2.83 from the origin, excluded, so not the blocker
    est = roa_radius(converged, AXIS_5, 1.0, excluded)
    assert est.radius_m == pytest.approx(0.5) and not est.region[:, 4].any()


def test_roa_summary_counts_excluded_cells_apart_with_their_reason() -> None:
    outcomes = [
        RoaOutcome(i, j, dead=False, converged=(i, j) != (1, 2), iterations=3,
                   final_error_xy_cm=0.1)
        for i in range(3)
        for j in range(3)
    ]  # fmt: skip
    outcomes[5] = RoaOutcome(1, 2, False, False, None, None, excluded="start not reachable: x")
    axis = np.array([-1.0, 0.0, 1.0])
    s = roa_summary(outcomes, 3, axis, 1.0)
    assert s.excluded_cases == 1 and s.converged_cases == 8
    assert s.excluded_cells == [ExcludedCell(row=1, col=2, reason="start not reachable: x")]
    assert s.excluded[1][2] == 1 and s.converged[1][2] == 0
    assert s.radius_m == pytest.approx(1.5) and s.radius_saturated
    assert s.accurate_radius_m == pytest.approx(1.5)
    # the same cell failed, not excluded: it blocks
    outcomes[5] = RoaOutcome(1, 2, False, False, None, None)
    assert roa_summary(outcomes, 3, axis, 1.0).radius_m == pytest.approx(0.5)


def test_a_false_convergence_within_the_x_y_tolerance_is_not_accurate() -> None:
    # the cell at x = +1 converged 0.6 cm off in X-Y (inside the 1 cm tolerance) but beyond its
    # aspect's 3-D bound: it stays in the ε-test's region, and blocks the accurate one
    outcomes = [
        RoaOutcome(i, j, dead=False, converged=True, iterations=3, final_error_xy_cm=0.6,
                   false_convergence=(i, j) == (1, 2))
        for i in range(3)
        for j in range(3)
    ]  # fmt: skip
    s = roa_summary(outcomes, 3, np.array([-1.0, 0.0, 1.0]), 1.0, tolerance_cm=1.0)
    assert s.radius_m == pytest.approx(1.5) and s.radius_saturated
    assert s.accurate_radius_m == pytest.approx(0.5) and s.accurate_cases == 8
    assert s.false_convergence_cells == 1
    assert s.tool_moved_before_funnel_cases == 0
    outcomes[0] = outcomes[0]._replace(tool_moved_before=True)
    assert (
        roa_summary(outcomes, 3, np.array([-1.0, 0.0, 1.0]), 1.0).tool_moved_before_funnel_cases
        == 1
    )


def test_convergence_cases_are_the_papers_72_per_structure() -> None:
    cases = convergence_cases()
    assert len(cases) == 144
    assert [c["structure"] for c in cases[:2]] == ["funnel-slide-funnel", "slide-slide"]
    fsf = [c for c in cases if c["structure"] == "funnel-slide-funnel"]
    assert [c["case"] for c in fsf] == list(range(72))
    norms = {
        (round(float(np.hypot(*c["slide1_xy_m"])), 6), round(float(np.hypot(*c["slide2_xy_m"])), 6))
        for c in fsf
    }
    assert len(norms) == 9
    angles = sorted({round(c["direction_rad"], 6) for c in fsf})
    assert np.allclose(np.diff(angles), 2 * np.pi / 8)


def _outcome(
    case: int, structure: str, beside: bool, pregrasp: bool, err: float
) -> ConvergenceOutcome:
    converged = (
        {} if structure == "slide-slide" else {"hand-beside-tool": beside, "pregrasp": pregrasp}
    )
    return ConvergenceOutcome(case, structure, (0.01, 0.0), (0.002, 0.0), False, converged, err)


ASPECTS = ["hand-beside-tool", "pregrasp"]


def test_table1_averages_both_structures_over_the_complete_and_the_converged_set() -> None:
    outcomes = [
        _outcome(0, "funnel-slide-funnel", True, True, 0.2),
        _outcome(0, "slide-slide", False, False, 2.0),
        _outcome(1, "funnel-slide-funnel", True, True, 0.4),
        _outcome(1, "slide-slide", False, False, 3.0),
        _outcome(2, "funnel-slide-funnel", True, False, 1.2),  # not into pregrasp
        _outcome(2, "slide-slide", False, False, 1.0),
        _outcome(3, "funnel-slide-funnel", False, False, 2.0),
        _outcome(3, "slide-slide", False, False, 2.0),
    ]
    s = convergence_summary(outcomes, ASPECTS)
    assert s.convergence_rate == {"hand-beside-tool": 0.75, "pregrasp": 0.5}
    assert s.converged_case_indices == [0, 1]
    fsf, ss = s.table1["funnel-slide-funnel"], s.table1["slide-slide"]
    assert fsf.complete_cm == pytest.approx(0.95) and fsf.converged_cm == pytest.approx(0.3)
    assert ss.complete_cm == pytest.approx(2.0) and ss.converged_cm == pytest.approx(2.5)
    assert s.reduction_pct == pytest.approx(52.5)
    assert s.reduction_converged_pct == pytest.approx(88.0)
    assert [f.case for f in s.failed_cases] == [2, 3]
    md = table1_markdown(s)
    assert '| "slide-slide" | 2.00 cm (2.24 cm, n=4) | 2.50 cm (2.06 cm, n=2) |' in md
    assert '| "slide-funnel-slide-funnel" | 0.95 cm (0.99 cm, n=4) | 0.30 cm (0.75 cm, n=2) |' in md
    assert "52.5% on the complete set (paper 55.8%)" in md
    assert "- converged to pregrasp: 50.0% of 4 cases (paper 87.5%)" in md


def test_dead_trials_count_as_not_converged_and_have_no_error() -> None:
    dead = ConvergenceOutcome(0, "funnel-slide-funnel", (0, 0), (0, 0), True, {}, None)
    s = convergence_summary([dead, _outcome(0, "slide-slide", False, False, 2.0)], ASPECTS)
    assert s.convergence_rate["pregrasp"] == 0.0 and s.dead_trials == 1
    assert s.table1["funnel-slide-funnel"].complete_cm is None
    assert s.reduction_pct is None


def _funnel(
    aspect: str,
    converged: bool,
    error_cm: float | None,
    start_xy_cm: float | None,
    excursion_cm: float | None = None,
    tool_cm: float | None = None,
    start_cm: float | None = None,
) -> StepFacts:
    return StepFacts(
        "funnel", aspect, converged, error_cm, start_xy_cm, excursion_cm, tool_cm, start_cm
    )


def _slide(aspect: str, tool_cm: float | None) -> StepFacts:
    return StepFacts("slide", aspect, None, 2.0, None, None, tool_cm)


RADII_M = {"hand-beside-tool": 0.015, "pregrasp": 0.005}


def test_the_noise_summary_counts_false_convergences_and_certificate_violations() -> None:
    """Bounds: hand-beside-tool 1 cm, pregrasp 0.5 cm; radii 1.5 cm and 0.5 cm."""
    trials = [
        TrialFacts(
            (
                _slide("hand-beside-tool", 0.2),
                # converged within its bound, started inside: a kept certificate
                _funnel("hand-beside-tool", True, 0.8, 1.0, 3.0, 0.1, start_cm=1.1),
                _slide("pregrasp", 0.9),
                # converged 0.7 cm off (> 0.5 cm), started inside (0.5 <= 0.5): false + violation
                _funnel("pregrasp", True, 0.7, 0.5, 1.0, 0.4),
            ),
            tool_out_of_stand=False,
        ),
        TrialFacts(
            (
                # not converged, started inside: a violation, not a false convergence; it ended
                # 3.0 cm off from a 1.6 cm start: 1.4 cm beyond its start error
                _funnel("hand-beside-tool", False, 3.0, 1.4, 6.5, start_cm=1.6),
                _slide("pregrasp", None),
                # converged 1.2 cm off (> 0.5 cm) but started outside the 0.5 cm radius:
                # a false convergence, not a violation
                _funnel("pregrasp", True, 1.2, 0.8),
            ),
            tool_out_of_stand=True,
        ),
        # an old result without the ground-truth fields counts as converged only
        TrialFacts((_funnel("pregrasp", True, None, None),), tool_out_of_stand=None),
        # a start that could not be set up: no funnel of it counts anywhere
        TrialFacts((), tool_out_of_stand=None, start_unreachable=True),
    ]
    s = noise_summary(trials, RADII_M, "realistic")
    assert s == NoiseFigures(
        noise_profile="realistic",
        funnels_converged=4,
        false_convergences=2,
        false_convergence_rate=0.5,
        funnels_started_inside_roa=3,
        certificate_violations=2,
        certificate_violation_rate=2 / 3,
        max_excursion_cm=6.5,
        max_end_beyond_start_cm=1.4,
        # no funnel moved the tool further from its reset place than the step before had
        max_end_beyond_start_tool_still_cm=1.4,
        funnels_moved_tool=0,
        max_tool_displacement_cm=0.9,
        tool_out_of_stand_trials=1,
        start_unreachable_trials=1,
    )


def test_an_aspect_without_a_named_bound_uses_one_centimetre() -> None:
    inside = TrialFacts((_funnel("grasp", True, 1.01, 0.1),), False)
    within = TrialFacts((_funnel("grasp", True, 0.99, 0.1),), False)
    assert noise_summary([inside], {"grasp": 0.01}, "ideal").false_convergences == 1
    assert noise_summary([within], {"grasp": 0.01}, "ideal").false_convergences == 0


def test_the_noise_summary_of_nothing_has_no_rates() -> None:
    s = noise_summary([TrialFacts((_slide("pregrasp", None),), None)], RADII_M, "ideal")
    assert s.funnels_converged == s.funnels_started_inside_roa == 0
    assert s.false_convergence_rate is None and s.certificate_violation_rate is None
    assert s.max_excursion_cm is None and s.max_tool_displacement_cm is None
    assert s.max_end_beyond_start_cm is None
    assert s.max_end_beyond_start_tool_still_cm is None and s.funnels_moved_tool == 0


def test_end_beyond_start_over_the_funnels_that_left_the_tool_still() -> None:
    """A funnel moved the tool when its tool displacement exceeds the last earlier step's by
    more than START_SETUP_TOOL_DISPLACEMENT_MAX_CM (0.1 cm)."""
    knocked = TrialFacts(
        (
            _slide("hand-beside-tool", 0.05),
            # 0.05 cm more than the slide left: still; 1.0 cm beyond its start
            _funnel("hand-beside-tool", False, 2.0, 1.0, tool_cm=0.1, start_cm=1.0),
            # knocked the tool 4.9 cm: moved; 8.0 cm beyond
            _funnel("pregrasp", False, 9.0, 1.0, tool_cm=5.0, start_cm=1.0),
            _slide("pregrasp", 5.0),
            # 0.05 cm more than the slide that followed: still
            _funnel("pregrasp", True, 1.5, 1.0, tool_cm=5.05, start_cm=1.0),
        ),
        tool_out_of_stand=True,
    )
    first = TrialFacts(
        # the first step is measured from the reset: 0.3 cm is a move; 3.0 cm beyond
        (_funnel("pregrasp", False, 4.0, 1.0, tool_cm=0.3, start_cm=1.0),),
        tool_out_of_stand=False,
    )
    edge = TrialFacts(
        # exactly the allowed 0.1 cm is still; 0.7 cm beyond
        (_funnel("pregrasp", False, 1.7, 1.0, tool_cm=0.1, start_cm=1.0),),
        tool_out_of_stand=False,
    )
    s = noise_summary([knocked, first, edge], RADII_M, "realistic")
    assert s.max_end_beyond_start_cm == pytest.approx(8.0)
    assert s.max_end_beyond_start_tool_still_cm == pytest.approx(1.0)
    assert s.funnels_moved_tool == 2
    assert [
        round(m, 6) if m is not None else None for _, m in funnels_with_tool_motion(knocked)
    ] == [0.05, 4.9, 0.05]
    moved_only = noise_summary([first], RADII_M, "realistic")
    assert moved_only.max_end_beyond_start_tool_still_cm is None
    assert moved_only.funnels_moved_tool == 1


def test_end_beyond_start_is_signed_and_needs_both_errors() -> None:
    nearer = _funnel("pregrasp", True, 0.2, 0.3, start_cm=1.0)
    farther = _funnel("pregrasp", False, 2.5, 0.3, start_cm=1.0)
    assert end_beyond_start_cm(nearer) == pytest.approx(-0.8)
    assert end_beyond_start_cm(farther) == pytest.approx(1.5)
    assert end_beyond_start_cm(_funnel("pregrasp", True, 0.2, 0.3)) is None
    assert end_beyond_start_cm(_slide("pregrasp", None)) is None
    s = noise_summary([TrialFacts((nearer,), None)], RADII_M, "ideal")
    assert s.max_end_beyond_start_cm == pytest.approx(-0.8)
    assert s.tool_out_of_stand_trials == 0


def test_an_aspect_without_a_known_radius_never_starts_inside() -> None:
    s = noise_summary([TrialFacts((_funnel("pregrasp", False, 2.0, 0.0),), None)], {}, "ideal")
    assert s.funnels_started_inside_roa == 0 and s.certificate_violations == 0


def test_slide_slide_error_against_the_injected_noise() -> None:
    def ss(case: int, s1: tuple[float, float], s2: tuple[float, float], err: float | None,
           dead: bool = False, structure: str = "slide-slide") -> ConvergenceOutcome:  # fmt: skip
        return ConvergenceOutcome(case, structure, s1, s2, dead, {}, err)

    outcomes = [
        ss(0, (0.03, 0.0), (0.01, 0.0), 3.0),  # |(4, 0)| = 4 cm
        ss(1, (0.0, 0.005), (0.0, 0.025), 1.0),  # |(0, 3)| = 3 cm
        ss(2, (0.0, 0.05), (0.0, 0.05), None, dead=True),  # dead: not counted
        ss(0, (0.03, 0.0), (0.01, 0.0), 0.2, structure="funnel-slide-funnel"),
    ]
    got = slide_slide_noise(outcomes)
    assert got["slide_slide_error_cm"] == pytest.approx(2.0)
    assert got["injected_noise_cm"] == pytest.approx(3.5)


def test_the_builders_set_every_field_of_their_summary_model() -> None:
    # A field a builder forgot (or a key renamed on one side only) would be None in the JSON.
    axis = np.array([-1.0, 0.0, 1.0])
    grid = roa_summary([RoaOutcome(1, 1, False, True, 5, 0.1)], 3, axis, 1.0)
    assert grid.model_fields_set == set(RoaGrid.model_fields)
    noise = noise_summary([TrialFacts((_funnel("pregrasp", True, 0.1, 0.1),), False)], {}, "ideal")
    assert noise.model_fields_set == set(NoiseFigures.model_fields)
    outcomes = [_outcome(0, "funnel-slide-funnel", True, True, 0.5)]
    figures = convergence_summary(outcomes, ASPECTS)
    assert figures.model_fields_set == set(ConvergenceFigures.model_fields)
    stored = grid.model_dump(mode="json")
    assert set(stored) == set(RoaGrid.model_fields)
    assert RoaGrid.model_validate(stored) == grid


def test_a_summary_stored_before_the_later_keys_still_loads_with_them_unmeasured() -> None:
    grid = roa_summary([RoaOutcome(1, 1, False, True, 5, 0.1)], 3, np.array([-1.0, 0.0, 1.0]), 1.0)
    first_version = {
        k: v
        for k, v in grid.model_dump(mode="json").items()
        if RoaGrid.model_fields[k].is_required()
    }
    old = RoaSummary.model_validate(first_version)
    assert old.accurate_radius_m is None and old.false_convergence_rate is None
    assert old.radius_m == grid.radius_m

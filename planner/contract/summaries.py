"""The stored summaries of finished experiments (GET /experiments/{id} -> summary), one model per
experiment kind: region of attraction, convergence (Table 1) and identification.

The service builds them (service/experiments/summary.py, identification_summary.py) and stores
`model_dump(mode="json")`; the worker parses them and renders docs/results.md from them. Keys
that summaries gained after their first version default to None, so that older stored rows
still load (a reader treats None as "not measured"). Lengths named `_cm` are centimetres, `_m`
metres; rates are fractions in [0, 1]; grids are (grid_size, grid_size) lists, rows = y.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from planner.enums import ExperimentKind, ProfileName

Grid = list[list[int]]  # (n, n) 0/1 cells, rows = y
FloatGrid = list[list[float | None]]  # (n, n), None where a cell has no figure


class NoiseFigures(BaseModel):
    """The uncertain world's figures of a region-of-attraction or convergence experiment (ground
    truth, service/experiments/summary.py `noise_summary`). Rates are None when nothing was
    counted."""

    noise_profile: ProfileName | None = None
    funnels_converged: int | None = None
    false_convergences: int | None = None
    false_convergence_rate: float | None = None
    funnels_started_inside_roa: int | None = None
    certificate_violations: int | None = None
    certificate_violation_rate: float | None = None
    max_excursion_cm: float | None = None
    max_end_beyond_start_cm: float | None = None
    max_end_beyond_start_tool_still_cm: float | None = None
    funnels_moved_tool: int | None = None
    max_tool_displacement_cm: float | None = None
    tool_out_of_stand_trials: int | None = None
    start_unreachable_trials: int | None = None


class ExcludedCell(BaseModel):
    """A grid cell whose start could not be set up, and why."""

    row: int
    col: int
    reason: str


class RoaGrid(BaseModel):
    """A region-of-attraction grid's figures (service/experiments/summary.py `roa_summary`)."""

    grid_size: int
    axis_m: list[float]  # (n,) cell centres
    cell_spacing_m: float
    iterations: FloatGrid  # iterations of the case's funnel
    converged: Grid
    connected: Grid  # converged and connected to the origin cell
    final_error_xy_cm: FloatGrid
    converged_cases: int
    connected_cases: int
    cases: int
    dead_cases: int
    mean_iterations_converged: float | None
    radius_m: float
    radius_saturated: bool  # nothing blocks inside the grid: radius_m is a lower bound
    excluded: Grid | None = None  # start not reachable: no state of the grid
    excluded_cases: int | None = None
    excluded_cells: list[ExcludedCell] | None = None
    accuracy_tolerance_cm: float | None = None
    accurate: Grid | None = None  # converged within the tolerance, not falsely
    accurate_cases: int | None = None
    false_convergence_cells: int | None = None
    tool_moved_before_funnel_cases: int | None = None
    accurate_radius_m: float | None = None
    accurate_radius_saturated: bool | None = None
    mean_final_error_converged_cm: float | None = None


class RoaSummary(RoaGrid, NoiseFigures):
    """A finished region-of-attraction experiment: its grid, the uncertain world's figures and
    what was done with the radius (`write_back`, a sentence)."""

    write_back: str | None = None


class Table1Row(BaseModel):
    """One structure's row of Table 1: mean final X-Y errors (cm) over the complete and the
    converged test sets, ours and the paper's."""

    complete_cm: float | None
    converged_cm: float | None
    complete_cases: int
    converged_cases: int
    paper_complete_cm: float | None
    paper_converged_cm: float | None


class ConvergenceCase(BaseModel):
    """One trial of the convergence test (a case runs once per structure)."""

    case: int
    structure: str
    slide1_xy_m: list[float]  # (2,)
    slide2_xy_m: list[float]  # (2,)
    dead: bool
    converged: dict[str, bool]  # funnel aspect -> the last funnel into it converged
    final_error_xy_cm: float | None


class FailedCase(BaseModel):
    """A case whose funnel-slide-funnel trial did not converge into every funnel aspect."""

    case: int
    slide1_xy_m: list[float]
    slide2_xy_m: list[float]
    converged: dict[str, bool]


class ConvergenceFigures(BaseModel):
    """The convergence test's figures and Table 1 (summary.py `convergence_summary`)."""

    cases: int
    trials: int
    dead_trials: int
    convergence_rate: dict[str, float | None]  # funnel aspect -> rate (funnel-slide-funnel)
    paper_convergence_rate: dict[str, float | None]
    converged_case_indices: list[int]
    table1: dict[str, Table1Row]  # structure -> row
    reduction_pct: float | None
    reduction_converged_pct: float | None
    paper_reduction_pct: float
    cases_detail: list[ConvergenceCase]
    failed_cases: list[FailedCase]


class ConvergenceSummary(ConvergenceFigures, NoiseFigures):
    """A finished convergence experiment: Table 1, the uncertain world's figures, the
    slide-slide error against the noise injected (cm) and Table 1 as markdown."""

    slide_slide_error_cm: float | None = None
    injected_noise_cm: float | None = None
    table1_markdown: str


class Confusion(BaseModel):
    """Scene object (row) x identified object (column), in trials."""

    rows: list[str]
    columns: list[str]
    counts: list[list[int]]  # (rows, columns)


class PolicySummary(BaseModel):
    """One identification policy's figures (identification_summary.py `policy_summary`)."""

    cases: int
    finished: int
    dead: int
    correct: int
    accuracy: float | None
    mean_actions: float | None
    median_actions: float | None
    max_actions_seen: int | None
    actions_distribution: dict[str, int]  # actions -> trials
    stopped_by_entropy: int
    decisions: int
    median_decision_ms: float | None
    mean_decision_ms: float | None
    confusion: Confusion


class ManipulationPolicySummary(PolicySummary):
    """A policy's figures in an identify-then-manipulate experiment: also how many cases ended
    converged in the goal of the right object within MANIPULATION_ERROR_MAX_CM."""

    manipulation_success: int
    manipulation_success_rate: float | None
    median_final_error_xy_cm: float | None


class Target(BaseModel):
    """One of the identification issue's targets: its figure and whether it was met (None: a
    policy it compares with did not run). unit: "fraction" or "ratio"."""

    target: str
    value: float | None
    met: bool | None
    unit: str


class IdentificationCase(BaseModel):
    """One identification trial: what it identified and P(true object) after the initial
    observation (index 0) and after each action."""

    trial_id: int
    policy: str
    scene_object: str
    seed_index: int
    dead: bool
    identified_object: str | None
    correct: bool
    actions: int
    stop_reason: str | None
    true_object_p: list[float]


class IdentificationSummary(BaseModel):
    """A finished identification experiment: per policy, ratios, targets and every case."""

    cases: int
    dead_cases: int
    # Validation picks the member with the most fields set: the manipulation figures when a
    # stored summary has them.
    policies: dict[str, ManipulationPolicySummary | PolicySummary]
    ratios: dict[str, float | None]
    targets: list[Target]
    objects: list[str]
    cases_detail: list[IdentificationCase]


class Rate(BaseModel):
    """`count` of `n` trials, their fraction and its Wilson 95 % interval [low, high]."""

    count: int
    n: int
    rate: float | None
    low: float | None
    high: float | None


class GraspObjectSummary(BaseModel):
    """One model's grasp trials (ground truth's judgement, evaluation only; a dead trial or one
    that reported no grasp counts as failing every test but `dropped` and `knocked_out`).
    `grasp_lift_hold`: grasped, lifted and held without a drop; `placed`: set back upright in
    its socket (or on the table, a tin); `verdict_agreement`: the trials whose robot verdicts
    (grasped, lifted, placed) all match ground truth's, of those that reported a grasp."""

    object: str
    model_id: int
    trials: int
    dead: int
    no_grasp_result: int
    grasp_lift_hold: Rate
    placed: Rate
    dropped: Rate
    knocked_out: Rate
    verdict_agreement: Rate
    mean_slip_cm: float | None
    mean_max_grip_force_n: float | None


class GraspSummary(BaseModel):
    """A finished grasp experiment: one row per model, in the order of its params, and every
    object's trials together."""

    cases: int
    dead_cases: int
    objects: list[GraspObjectSummary]
    total: GraspObjectSummary


Summary = RoaSummary | ConvergenceSummary | IdentificationSummary | GraspSummary
#: The summary model of each experiment kind.
SUMMARIES: dict[
    str,
    type[RoaSummary] | type[ConvergenceSummary] | type[IdentificationSummary] | type[GraspSummary],
] = {
    ExperimentKind.ROA: RoaSummary,
    ExperimentKind.CONVERGENCE: ConvergenceSummary,
    ExperimentKind.IDENTIFICATION: IdentificationSummary,
    ExperimentKind.GRASP: GraspSummary,
}


def parse_summary(kind: str, summary: Any) -> Any:
    """`summary` as the model of the experiment kind `kind` (anything else is left as it is,
    for pydantic to reject)."""
    model = SUMMARIES.get(kind)
    if model is None or not isinstance(summary, dict):
        return summary
    return model.model_validate(summary)

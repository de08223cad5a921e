"""The grasp experiment's section of docs/results.md and its line for the terminal (decision
0046): per object, grasp-lift-hold, placed upright, dropped and knocked out with Wilson 95 %
intervals, beside the issue's targets and how often the robot's own verdicts agreed with
ground truth."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import MappingProxyType

from planner.contract.experiments import ExperimentIn, GraspParams
from planner.contract.summaries import GraspSummary, Rate
from planner.enums import ExperimentKind
from sim_worker.experiments.formatting import NA, pct
from sim_worker.experiments.naming import Experiment, experiment_slug
from sim_worker.experiments.render import render
from sim_worker.experiments.results import latest_per_slug, splice_section
from sim_worker.experiments.submit import _body, _checked
from sim_worker.remote.client import ServiceClient

GRASP_SECTION = "grasp"
#: Issue 26's grasp targets (realistic profile, the Fetch): (figure, bound, at least?).
GRASP_TARGETS = MappingProxyType(
    {
        "grasp_lift_hold": ("grasp, lift and hold", 0.95, True),
        "placed": ("placed upright", 0.90, True),
        "dropped": ("dropped", 0.01, False),
        "knocked_out": ("knocked out of the stand", 0.01, False),
    }
)


def grasp_body(
    models: Sequence[int] | None, trials: int, noise_profile: str, seed: int = 0
) -> ExperimentIn:
    """The POST /experiments body of a grasp experiment (models None: the service's newest
    grasping model of each library object)."""
    chosen = {} if models is None else {"models": list(models)}
    params = _checked(GraspParams, trials_per_model=trials, noise_profile=noise_profile, **chosen)
    return _body(ExperimentKind.GRASP, params, seed=seed)


def rate_ci(r: Rate) -> str:
    """'97.0% [91.5, 99.0] (97 of 100)'; n/a without trials."""
    if r.rate is None or r.low is None or r.high is None:
        return f"{NA} (0 trials)"
    return f"{pct(r.rate)} [{100 * r.low:.1f}, {100 * r.high:.1f}] ({r.count} of {r.n})"


def target_met(r: Rate, bound: float, at_least: bool) -> str:
    """The verdict on a rate's point estimate against its target."""
    if r.rate is None:
        return "not measured"
    met = r.rate >= bound if at_least else r.rate <= bound
    return "met" if met else "MISSED"


def _summary(e: Experiment) -> GraspSummary | None:
    return e.summary if isinstance(e.summary, GraspSummary) else None


def grasp_section(
    experiments: Sequence[Experiment],
    command: str | None = None,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
) -> list[str]:
    """The newest grasp experiment per profile, between the section's markers; [] when none."""
    found = [
        e for e in latest_per_slug(experiments) if e.kind == ExperimentKind.GRASP and _summary(e)
    ]
    if not found:
        return []
    from sim_worker.experiments.results import section_markers

    start, end = section_markers(GRASP_SECTION)
    text = render(
        "grasp.md.j2",
        experiments=sorted(found, key=experiment_slug),
        summaries={e.id: _summary(e) for e in found},
        command=command,
        wall_s=wall_s,
        notes=notes,
        start=start,
        end=end,
        TARGETS=GRASP_TARGETS,
        rate_ci=rate_ci,
        target_met=target_met,
    )
    return text.split("\n")[:-1]


def write_grasp_report(
    client: ServiceClient,
    docs: Path,
    experiments: Sequence[Experiment],
    command: str,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
) -> Path:
    """Replace (or add) the grasp section of docs/results.md, leaving the rest as it is."""
    path = docs / "results.md"
    before = path.read_text() if path.exists() else "# Results\n"
    section = grasp_section(experiments, command, wall_s, notes)
    docs.mkdir(parents=True, exist_ok=True)
    path.write_text(splice_section(before, section, GRASP_SECTION))
    return path


def describe_grasp(e: Experiment) -> str:
    """One grasp experiment's figures, a line per object, for the terminal."""
    s = _summary(e)
    if s is None:
        return f"experiment {e.id} {experiment_slug(e)}: no summary"
    lines = [f"experiment {e.id} {experiment_slug(e)}: {s.cases} trials, {s.dead_cases} dead"]
    for row in [*s.objects, s.total]:
        lines.append(
            f"  {row.object}: grasp-lift-hold {rate_ci(row.grasp_lift_hold)}; placed "
            f"{rate_ci(row.placed)}; dropped {rate_ci(row.dropped)}; knocked out "
            f"{rate_ci(row.knocked_out)}; verdicts agree {rate_ci(row.verdict_agreement)}"
        )
    return "\n".join(lines)

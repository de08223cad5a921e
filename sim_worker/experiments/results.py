"""docs/results.md as markdown, from finished experiments (pure: no I/O): the paper's figures
beside ours, each noise profile in its own column, and every target of the uncertain world
(realistic profile, probe-gn) marked met, MISSED or not measured.

The layout is in the Jinja2 templates (sim_worker/experiments/templates); this module chooses
what they show: the newest experiment of each slug, the profiles' columns, and the figures the
targets are judged by.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

from planner import Structure
from planner.contract.summaries import (
    ConvergenceSummary,
    IdentificationSummary,
    NoiseFigures,
    RoaSummary,
)
from planner.enums import ExperimentKind, Policy, ProfileName, RoaNoise, TrialKind
from planner.paper import (
    FALSE_CONVERGENCE_BOUND_M,
    PAPER_ROA_RADIUS_M,
    PAPER_TABLE1_CM,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    TARGETS,
)
from sim_worker.experiments.formatting import (
    NA,
    cm,
    false_convergences,
    rate_text,
    verdict,
    violations,
)
from sim_worker.experiments.naming import (
    Experiment,
    experiment_profile,
    experiment_slug,
    roa_params,
)
from sim_worker.experiments.render import render
from sim_worker.experiments.submit import NOISE_PROFILES, ROA_ASPECTS

__all__ = [
    "IDENTIFICATION_END",
    "IDENTIFICATION_START",
    "OBJECTS_SECTION",
    "existing_section",
    "false_convergences",
    "identification_section",
    "latest_per_slug",
    "rate_text",
    "report_markdown",
    "report_profiles",
    "section_markers",
    "splice_section",
    "violations",
]

#: The uncertain world's targets (realistic profile, probe-gn), beside planner.paper.TARGETS.
#: Radii are sums of grid coordinates (a radius of 1 cm comes out as 0.009999999999999997 m):
#: a radius is compared with its target to this, m.
RADIUS_RESOLUTION_M = 1e-9
WORLD_TARGETS = MappingProxyType(
    {
        "false_convergence_rate_max": 0.02,
        "certificate_violation_rate_max": 0.02,
        "roa_radius_paper_factor_min": 2.0,
        "excursion_max_cm": 3.0,
    }
)
TARGET_PROFILE = ProfileName.REALISTIC
TARGET_MODE = "probe-gn"
STRUCTURE_NAMES = MappingProxyType(
    {
        Structure.SLIDE_SLIDE: '"slide-slide"',
        Structure.FUNNEL_SLIDE_FUNNEL: '"slide-funnel-slide-funnel"',
    }
)
POLICY_LABELS = MappingProxyType(
    {
        Policy.ENTROPY: "entropy (greedy expected model entropy)",
        Policy.RANDOM: "random",
        Policy.POUCT: "POUCT (pomdp_py)",
    }
)
#: The constants the templates quote.
CONSTANTS = MappingProxyType(
    {
        "NA": NA,
        "TARGETS": TARGETS,
        "WORLD_TARGETS": WORLD_TARGETS,
        "TARGET_PROFILE": TARGET_PROFILE,
        "TARGET_MODE": TARGET_MODE,
        "FALSE_CONVERGENCE_BOUND_M": FALSE_CONVERGENCE_BOUND_M,
        "PAPER_TABLE1_CM": PAPER_TABLE1_CM,
        "STILL_CM": START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
        "STRUCTURES": STRUCTURE_NAMES,
        "FSF": Structure.FUNNEL_SLIDE_FUNNEL,
        "POLICY_LABELS": POLICY_LABELS,
        "IDENTIFY_THEN_MANIPULATE": TrialKind.IDENTIFY_THEN_MANIPULATE,
    }
)

# --- grouping ---------------------------------------------------------------------------------


def latest_per_slug(experiments: Sequence[Experiment]) -> list[Experiment]:
    """The newest experiment of every slug (a rerun replaces the older one in the report)."""
    latest: dict[str, Experiment] = {}
    for e in sorted(experiments, key=lambda e: e.id):
        latest[experiment_slug(e)] = e
    return list(latest.values())


def report_profiles(experiments: Sequence[Experiment], profiles: Sequence[str] = ()) -> list[str]:
    """The profiles to show as columns: the ones asked for, then any other that ran."""
    seen = [experiment_profile(e) for e in experiments]
    order = {p: i for i, p in enumerate(NOISE_PROFILES)}
    rest = sorted(set(seen) - set(profiles), key=lambda p: (order.get(p, len(order)), p))
    return list(dict.fromkeys([*profiles, *rest]))


def _roa_key(e: Experiment) -> tuple[str, str, str]:
    p = roa_params(e)
    return p.aspect, str(p.noise), e.servo_mode


#: The report's row order: the paper's relative noise, then the state a plan produces.
_NOISE_ORDER: tuple[str, ...] = (RoaNoise.RELATIVE, RoaNoise.POST_SLIDE, RoaNoise.OBJECT)


def _noise_order(noise: str) -> int:
    return _NOISE_ORDER.index(noise) if noise in _NOISE_ORDER else len(_NOISE_ORDER)


def _find(
    experiments: Sequence[Experiment], kind: str, profile: str, mode: str, **params: str
) -> Experiment | None:
    """The newest matching experiment, or None."""
    found = [
        e
        for e in experiments
        if e.kind == kind
        and experiment_profile(e) == profile
        and e.servo_mode == mode
        and all(getattr(e.resolved, k, None) == v for k, v in params.items())
    ]
    return max(found, key=lambda e: e.id) if found else None


def _noise_figures(e: Experiment) -> NoiseFigures | None:
    return e.summary if isinstance(e.summary, NoiseFigures) else None


# --- the targets of the uncertain world -------------------------------------------------------


def _worst_rate_line(experiments: Sequence[Experiment], label: str, key: str, bound: float) -> str:
    """The worst of one rate over every experiment that has it, against its bound."""
    rated = [
        (e, s)
        for e in experiments
        if (s := _noise_figures(e)) is not None and getattr(s, key) is not None
    ]
    head = f"- {label} <= {100 * bound:g}% in every experiment"
    if not rated:
        return f"{head}: {NA} in all {len(experiments)} experiments (not measured)"
    worst_e, worst = max(rated, key=lambda es: float(getattr(es[1], key)))
    over = [experiment_slug(e) for e, s in rated if float(getattr(s, key)) > bound]
    shown = false_convergences(worst) if key == "false_convergence_rate" else violations(worst)
    result = "met" if not over else f"MISSED in {len(over)}: {', '.join(over)}"
    unrated = len(experiments) - len(rated)
    return (
        f"{head}: worst {shown} in {experiment_slug(worst_e)}"
        + (f"; {NA} in {unrated} (nothing to count)" if unrated else "")
        + f" ({result})"
    )


def _radius_line(experiments: Sequence[Experiment], aspect: str) -> str:
    """The radius written back (the post-slide grid's accurate radius, else the relative
    grid's) against twice the paper's."""
    factor = WORLD_TARGETS["roa_radius_paper_factor_min"]
    target_m = factor * PAPER_ROA_RADIUS_M[aspect]
    head = (
        f"- region of attraction of {aspect} >= {100 * target_m:.1f} cm ({factor:g}x the "
        "paper's), the radius written back"
    )
    roa = ExperimentKind.ROA
    post = _find(experiments, roa, TARGET_PROFILE, TARGET_MODE, aspect=aspect, noise="post-slide")
    rel = _find(experiments, roa, TARGET_PROFILE, TARGET_MODE, aspect=aspect, noise="relative")
    source = post or rel
    if source is None or not isinstance(source.summary, RoaSummary):
        return f"{head}: {NA} (no {TARGET_PROFILE} relative or post-slide grid)"
    s = source.summary
    written = source.written_roa_radius_m
    accurate_m = s.accurate_radius_m if s.accurate_radius_m is not None else 0.0
    radius_m = float(written if written is not None else accurate_m)
    whence = f"accurate radius of the {roa_params(source).noise} grid" + (
        "" if written is not None else ", not written"
    )
    also = ""
    if post is not None and rel is not None and isinstance(rel.summary, RoaSummary):
        also = f"; relative grid: {cm(rel.summary.accurate_radius_m)}"
    met = radius_m >= target_m - RADIUS_RESOLUTION_M
    return (
        f"{head}: {cm(radius_m, bool(s.accurate_radius_saturated))} ({whence}{also}) "
        f"({verdict(met)})"
    )


def _worst(experiments: Sequence[Experiment], key: str) -> tuple[float, str] | None:
    found = [
        (float(getattr(s, key)), experiment_slug(e))
        for e in experiments
        if (s := _noise_figures(e)) is not None and getattr(s, key) is not None
    ]
    return max(found) if found else None


def _end_beyond_start_line(experiments: Sequence[Experiment]) -> str:
    """The excursion target, read from the funnels' own final-minus-start errors (ground truth);
    experiments without that figure fall back on the max excursion, which bounds it."""
    bound = WORLD_TARGETS["excursion_max_cm"]
    label = f"- no funnel ends more than {bound:g} cm beyond its start error"
    beyond = _worst(experiments, "max_end_beyond_start_cm")
    excursion = _worst(experiments, "max_excursion_cm")
    if beyond is not None:
        result = "met" if beyond[0] <= bound else "MISSED"
        shown = f"the worst funnel ended {beyond[0]:.2f} cm beyond its start error, {beyond[1]}"
        still = _worst(experiments, "max_end_beyond_start_tool_still_cm")
        moved = [
            int(s.funnels_moved_tool)
            for e in experiments
            if (s := _noise_figures(e)) is not None and s.funnels_moved_tool is not None
        ]
        if still is not None or moved:
            still_shown = NA if still is None else f"{still[0]:.2f} cm, {still[1]}"
            shown += (
                f"; with the tool still (it moved at most {START_SETUP_TOOL_DISPLACEMENT_MAX_CM:g} "
                f"cm during the funnel) {still_shown}; {sum(moved)} funnels moved the tool more"
            )
        if excursion is not None:
            shown += f"; max excursion {excursion[0]:.2f} cm, {excursion[1]}"
        return f"{label}: {shown} ({result})"
    if excursion is not None:
        result = "met" if excursion[0] <= bound else "NOT SHOWN by this bound"
        return (
            f"{label} (the max excursion from the start bounds it): max excursion "
            f"{excursion[0]:.2f} cm, {excursion[1]} ({result})"
        )
    return f"{label}: {NA} (not measured)"


def _targets(experiments: Sequence[Experiment]) -> dict[str, Any]:
    """What the targets section shows (templates/targets.md.j2)."""
    ours = [
        e
        for e in experiments
        if experiment_profile(e) == TARGET_PROFILE and e.servo_mode == TARGET_MODE
    ]
    conv = _find(ours, ExperimentKind.CONVERGENCE, TARGET_PROFILE, TARGET_MODE)
    s = conv.summary if conv is not None and isinstance(conv.summary, ConvergenceSummary) else None
    fsf = None if s is None else s.table1.get(str(Structure.FUNNEL_SLIDE_FUNNEL))
    worst = [
        _worst_rate_line(
            ours,
            "false convergences",
            "false_convergence_rate",
            WORLD_TARGETS["false_convergence_rate_max"],
        ),
        _worst_rate_line(
            ours,
            "certificate violations",
            "certificate_violation_rate",
            WORLD_TARGETS["certificate_violation_rate_max"],
        ),
    ]
    return {
        "pregrasp_rate": None if s is None else s.convergence_rate.get("pregrasp"),
        "fsf_error_cm": None if fsf is None else fsf.complete_cm,
        "reduction_pct": None if s is None else s.reduction_pct,
        "lines": [
            *worst,
            *(_radius_line(ours, aspect) for aspect in ROA_ASPECTS),
            _end_beyond_start_line(ours),
        ],
    }


# --- the sections -----------------------------------------------------------------------------


def _roa(experiments: Sequence[Experiment], columns: Sequence[str]) -> dict[str, Any]:
    """The region-of-attraction rows in order, and their figure groups."""
    order = {p: i for i, p in enumerate(columns)}

    def key(e: Experiment) -> tuple[str, int, str, int]:
        a, n, m = _roa_key(e)
        return a, _noise_order(n), m, order.get(experiment_profile(e), len(order))

    roa = sorted((e for e in experiments if e.kind == ExperimentKind.ROA), key=key)
    groups: dict[tuple[str, str, str], dict[str, Experiment]] = {}
    for e in roa:
        groups.setdefault(_roa_key(e), {})[experiment_profile(e)] = e
    return {"experiments": roa, "groups": groups}


def _convergence(experiments: Sequence[Experiment], columns: Sequence[str]) -> list[Any]:
    """Per servo mode: (mode, experiments by profile, the profiles shown)."""
    conv = [e for e in experiments if e.kind == ExperimentKind.CONVERGENCE]
    out = []
    for mode in sorted({e.servo_mode for e in conv}):
        by_profile = {experiment_profile(e): e for e in conv if e.servo_mode == mode}
        out.append((mode, by_profile, [p for p in columns if p in by_profile]))
    return out


def _rate_aspects(by_profile: Mapping[str, Experiment], shown: Sequence[str]) -> list[str]:
    """Every funnel aspect with a convergence rate in a shown profile's summary, sorted."""
    summaries = [by_profile[p].summary for p in shown]
    return sorted(
        {a for s in summaries if isinstance(s, ConvergenceSummary) for a in s.convergence_rate}
    )


def report_markdown(
    experiments: Sequence[Experiment],
    images: Mapping[int, list[str]],
    command: str,
    info: Mapping[str, str],
    wall_s: float | None,
    notes: Sequence[str] = (),
    profiles: Sequence[str] = (),
) -> str:
    """docs/results.md: the latest results of every finished experiment (newest per slug), each
    noise profile in its own column."""
    latest = latest_per_slug(experiments)
    columns = report_profiles(latest, profiles)
    text = render(
        "results.md.j2",
        now=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        command=command,
        info=info,
        wall_s=wall_s,
        notes=notes,
        columns=columns,
        images=images,
        targets=_targets(latest),
        roa=_roa(latest, columns),
        convergence=_convergence(latest, columns),
        rate_aspects=_rate_aspects,
        identification=identification_section(latest, images),
        **CONSTANTS,
    )
    return text.rstrip() + "\n"


# --- identification (issue 14) ---------------------------------------------------------------

IDENTIFICATION_START = "<!-- identification: start -->"
IDENTIFICATION_END = "<!-- identification: end -->"
#: The object library's targets (issue 13), written by `atg-worker object-targets --docs`.
OBJECTS_SECTION = "objects"


def identification_section(
    experiments: Sequence[Experiment],
    images: Mapping[int, list[str]],
    command: str | None = None,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
) -> list[str]:
    """The identification experiments' section (newest per trial kind and profile), between
    markers so that a later run can replace it alone; [] when none ran."""
    found = [e for e in latest_per_slug(experiments) if e.kind == ExperimentKind.IDENTIFICATION]
    if not found:
        return []
    text = render(
        "identification.md.j2",
        experiments=sorted(found, key=experiment_slug),
        summaries={e.id: _identification_summary(e) for e in found},
        images=images,
        command=command,
        wall_s=wall_s,
        notes=notes,
        start=IDENTIFICATION_START,
        end=IDENTIFICATION_END,
        **CONSTANTS,
    )
    # The section's lines, its last one blank (it is spliced in as lines).
    return text.split("\n")[:-1]


def _identification_summary(e: Experiment) -> IdentificationSummary:
    if isinstance(e.summary, IdentificationSummary):
        return e.summary
    return IdentificationSummary(
        cases=0, dead_cases=0, policies={}, ratios={}, targets=[], objects=[], cases_detail=[]
    )


def section_markers(name: str) -> tuple[str, str]:
    """The start and end comments of results.md's section `name` (written by its own command)."""
    return f"<!-- {name}: start -->", f"<!-- {name}: end -->"


def splice_section(text: str, section: Sequence[str], name: str = "identification") -> str:
    """`text` with its section `name` (between the markers) replaced by `section`, or with
    `section` appended when it has none."""
    body = "\n".join(section).rstrip() + "\n" if section else ""
    start_mark, end_mark = section_markers(name)
    start, end = text.find(start_mark), text.find(end_mark)
    if start >= 0 and end > start:
        after = text[end + len(end_mark) :].lstrip("\n")
        merged = text[:start] + body + ("\n" + after if after else "")
        return merged.rstrip() + "\n"
    if not body:
        return text
    return text.rstrip() + "\n\n" + body


def existing_section(text: str, name: str = "identification") -> list[str]:
    """The section `name` of a results.md, markers included ([] when it has none)."""
    start_mark, end_mark = section_markers(name)
    start, end = text.find(start_mark), text.find(end_mark)
    if start < 0 or end < start:
        return []
    return text[start : end + len(end_mark)].splitlines()

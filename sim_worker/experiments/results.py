"""docs/results.md as markdown, from finished experiments (pure: no I/O): the paper's figures
beside ours, each noise profile in its own column, and every target of the uncertain world
(realistic profile, probe-gn) marked met, MISSED or not measured."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

from planner import Structure
from planner.enums import Policy, ProfileName, RoaNoise, TrialKind
from planner.paper import (
    FALSE_CONVERGENCE_BOUND_M,
    PAPER_ROA_RADIUS_M,
    PAPER_TABLE1_CM,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    TARGETS,
)
from sim_worker.experiments.naming import Experiment, experiment_profile, experiment_slug
from sim_worker.experiments.submit import NOISE_PROFILES, POST_SLIDE, ROA_ASPECTS

#: A figure read from a summary (None: the summary has none).
Figure = Callable[[Mapping[str, Any]], float | None]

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
NA = "n/a"

# --- formatting -------------------------------------------------------------------------------


def _cm(v: float | None, bound: bool = False) -> str:
    """A length given in metres, shown in cm."""
    return NA if v is None else ((">= " if bound else "") + f"{100 * v:.2f} cm")


def _in_cm(v: float | None) -> str:
    """A length already in cm."""
    return NA if v is None else f"{v:.2f} cm"


def _count(v: int | None) -> str:
    return NA if v is None else str(int(v))


def _num(v: float | None, unit: str = "", digits: int = 0) -> str:
    return NA if v is None else f"{v:.{digits}f}{unit}"


def _pct(fraction: float | None) -> str:
    return NA if fraction is None else f"{100 * fraction:.1f}%"


def rate_text(rate: float | None, count: int | None, total: int | None) -> str:
    """'2.5% (3 of 120)'; a rate the summary does not have (None: nothing to count) is 'n/a',
    never 0."""
    of = "" if count is None or total is None else f" ({count} of {total})"
    return (NA if rate is None else _pct(rate)) + of


def false_convergences(s: Mapping[str, Any]) -> str:
    return rate_text(
        s.get("false_convergence_rate"), s.get("false_convergences"), s.get("funnels_converged")
    )


def violations(s: Mapping[str, Any]) -> str:
    return rate_text(
        s.get("certificate_violation_rate"),
        s.get("certificate_violations"),
        s.get("funnels_started_inside_roa"),
    )


def _out_of_stand(s: Mapping[str, Any]) -> str:
    n = s.get("tool_out_of_stand_trials")
    total = s.get("trials", s.get("cases"))
    return NA if n is None else (f"{n} of {total}" if total is not None else str(n))


def _dead_and_excluded(s: Mapping[str, Any]) -> str:
    """'2 dead' and, when the summary counts them, ', 5 start not reachable'."""
    excluded = s.get("excluded_cases")
    return f"{s['dead_cases']} dead" + (
        "" if excluded is None else f", {excluded} start not reachable"
    )


def _verdict(met: bool | None) -> str:
    return "not measured" if met is None else ("met" if met else "MISSED")


def _paper_roa(aspect: str, noise: str) -> str:
    """The paper's region of attraction, as the report words it (it gives relative noise's)."""
    radius_m = PAPER_ROA_RADIUS_M.get(aspect) if noise == RoaNoise.RELATIVE else None
    if noise == POST_SLIDE:
        return "not measured"
    return "larger than relative" if radius_m is None else f"about {100 * radius_m:.1f} cm"


def _image(path: str) -> str:
    return f"![{Path(path).stem}](images/{Path(path).name})"


# --- grouping ---------------------------------------------------------------------------------


def latest_per_slug(experiments: Sequence[Experiment]) -> list[Experiment]:
    """The newest experiment of every slug (a rerun replaces the older one in the report)."""
    latest: dict[str, Experiment] = {}
    for e in sorted(experiments, key=lambda e: int(e["id"])):
        latest[experiment_slug(e)] = e
    return list(latest.values())


def report_profiles(experiments: Sequence[Experiment], profiles: Sequence[str] = ()) -> list[str]:
    """The profiles to show as columns: the ones asked for, then any other that ran."""
    seen = [experiment_profile(e) for e in experiments]
    order = {p: i for i, p in enumerate(NOISE_PROFILES)}
    rest = sorted(set(seen) - set(profiles), key=lambda p: (order.get(p, len(order)), p))
    return list(dict.fromkeys([*profiles, *rest]))


def _roa_key(e: Experiment) -> tuple[str, str, str]:
    p = e["params"]
    return str(p["aspect"]), str(p["noise"]), str(e["servo_mode"])


#: The report's row order: the paper's relative noise, then the state a plan produces.
_NOISE_ORDER = (RoaNoise.RELATIVE, RoaNoise.POST_SLIDE, RoaNoise.OBJECT)


def _noise_order(noise: str) -> int:
    return _NOISE_ORDER.index(noise) if noise in _NOISE_ORDER else len(_NOISE_ORDER)


def _find(
    experiments: Sequence[Experiment], kind: str, profile: str, mode: str, **params: str
) -> Experiment | None:
    """The newest matching experiment, or None."""
    found = [
        e
        for e in experiments
        if e["kind"] == kind
        and experiment_profile(e) == profile
        and e["servo_mode"] == mode
        and all(e["params"].get(k) == v for k, v in params.items())
    ]
    return max(found, key=lambda e: int(e["id"])) if found else None


# --- the report -------------------------------------------------------------------------------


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
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Results: regions of attraction, convergence and accuracy (paper, section 5)",
        "",
        f"Generated {now} by `{command}`"
        + (f" in {wall_s / 60:.1f} min" if wall_s is not None else "")
        + ".",
        "",
        f"Machine: {info['nproc']} CPUs ({info['cpu']}); MuJoCo {info['mujoco']}, "
        f"OpenCV {info['opencv']}, Python {info['python']}. Each servo mode and noise profile "
        "has its own model (built by `atg-worker demo-build`), so neither the visuomotor "
        "Jacobians learned online nor the radii written back in one reach another.",
        "",
        "Noise profiles (`params.noise_profile`, one column each): "
        + ", ".join(f"`{p}`" for p in columns)
        + ". `ideal` is the world without error; `realistic` adds contacts, a physical arm and "
        "every sensor and robot error source of [noise.md](noise.md).",
        "",
    ]
    lines += [f"- {n}" for n in notes]
    lines += ["", *_targets_section(latest), ""]
    lines += _roa_section(latest, images, columns)
    lines += _convergence_section(latest, images, columns)
    lines += identification_section(latest, images)
    return "\n".join(lines).rstrip() + "\n"


def _targets_section(experiments: Sequence[Experiment]) -> list[str]:
    """One line per target of the uncertain world (realistic profile, probe-gn): met, MISSED
    or not measured, with the figure."""
    ours = [
        e
        for e in experiments
        if experiment_profile(e) == TARGET_PROFILE and e["servo_mode"] == TARGET_MODE
    ]
    conv = _find(ours, "convergence", TARGET_PROFILE, TARGET_MODE)
    s = (conv or {}).get("summary") or {}
    out = [
        f"## Targets ({TARGET_PROFILE} profile, {TARGET_MODE})",
        "",
        "Every target of the uncertain world, measured by this run; a missed target is marked "
        "MISSED.",
        "",
    ]
    pregrasp_min = TARGETS["convergence_pregrasp_min"]
    rate = (s.get("convergence_rate") or {}).get("pregrasp")
    out.append(
        f"- 72-case test: >= {100 * pregrasp_min:.0f}% converge into pregrasp: {_pct(rate)} "
        f"({_verdict(None if rate is None else rate >= pregrasp_min)})"
    )
    fsf = (s.get("table1") or {}).get(str(Structure.FUNNEL_SLIDE_FUNNEL), {})
    err, err_max = fsf.get("complete_cm"), TARGETS["fsf_complete_error_max_cm"]
    out.append(
        f"- mean X-Y error of slide-funnel-slide-funnel <= {err_max:g} cm (complete set): "
        f"{_in_cm(err)} ({_verdict(None if err is None else err <= err_max)})"
    )
    red, red_min = s.get("reduction_pct"), TARGETS["reduction_min_pct"]
    out.append(
        f"- ... and >= {red_min:g}% below slide-slide: {_num(red, '%', 1)} "
        f"({_verdict(None if red is None else red >= red_min)})"
    )
    out.append(
        _worst_rate_line(
            ours,
            "false convergences",
            "false_convergence_rate",
            WORLD_TARGETS["false_convergence_rate_max"],
            false_convergences,
        )
    )
    out.append(
        _worst_rate_line(
            ours,
            "certificate violations",
            "certificate_violation_rate",
            WORLD_TARGETS["certificate_violation_rate_max"],
            violations,
        )
    )
    for aspect in ROA_ASPECTS:
        out.append(_radius_line(ours, aspect))
    out.append(_end_beyond_start_line(ours))
    out += [
        "- `python -m benchmarks.servo` under realistic >= 60 iterations/s at 320x240 and "
        "`python -m benchmarks.roa` (289 cases, 2 workers) <= 600 s: not measured by this "
        "command (`make bench`)",
    ]
    return out


def _end_beyond_start_line(experiments: Sequence[Experiment]) -> str:
    """The excursion target, read from the funnels' own final-minus-start errors (ground truth);
    experiments without that figure fall back on the max excursion, which bounds it."""
    bound = WORLD_TARGETS["excursion_max_cm"]
    label = f"- no funnel ends more than {bound:g} cm beyond its start error"

    def worst(key: str) -> tuple[float, str] | None:
        found = [
            (float(e["summary"][key]), experiment_slug(e))
            for e in experiments
            if (e.get("summary") or {}).get(key) is not None
        ]
        return max(found) if found else None

    beyond, excursion = worst("max_end_beyond_start_cm"), worst("max_excursion_cm")
    if beyond is not None:
        verdict = "met" if beyond[0] <= bound else "MISSED"
        shown = f"the worst funnel ended {beyond[0]:.2f} cm beyond its start error, {beyond[1]}"
        still = worst("max_end_beyond_start_tool_still_cm")
        moved = [
            int(e["summary"]["funnels_moved_tool"])
            for e in experiments
            if (e.get("summary") or {}).get("funnels_moved_tool") is not None
        ]
        if still is not None or moved:
            still_shown = NA if still is None else f"{still[0]:.2f} cm, {still[1]}"
            shown += (
                f"; with the tool still (it moved at most {START_SETUP_TOOL_DISPLACEMENT_MAX_CM:g} "
                f"cm during the funnel) {still_shown}; {sum(moved)} funnels moved the tool more"
            )
        if excursion is not None:
            shown += f"; max excursion {excursion[0]:.2f} cm, {excursion[1]}"
        return f"{label}: {shown} ({verdict})"
    if excursion is not None:
        verdict = "met" if excursion[0] <= bound else "NOT SHOWN by this bound"
        return (
            f"{label} (the max excursion from the start bounds it): max excursion "
            f"{excursion[0]:.2f} cm, {excursion[1]} ({verdict})"
        )
    return f"{label}: {NA} (not measured)"


def _worst_rate_line(
    experiments: Sequence[Experiment],
    label: str,
    key: str,
    bound: float,
    shown: Callable[[Mapping[str, Any]], str],
) -> str:
    rated = [e for e in experiments if (e.get("summary") or {}).get(key) is not None]
    head = f"- {label} <= {100 * bound:g}% in every experiment"
    if not rated:
        return f"{head}: {NA} in all {len(experiments)} experiments (not measured)"
    worst = max(rated, key=lambda e: float(e["summary"][key]))
    over = [experiment_slug(e) for e in rated if float(e["summary"][key]) > bound]
    verdict = "met" if not over else f"MISSED in {len(over)}: {', '.join(over)}"
    unrated = len(experiments) - len(rated)
    return (
        f"{head}: worst {shown(worst['summary'])} in {experiment_slug(worst)}"
        + (f"; {NA} in {unrated} (nothing to count)" if unrated else "")
        + f" ({verdict})"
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
    post = _find(experiments, "roa", TARGET_PROFILE, TARGET_MODE, aspect=aspect, noise=POST_SLIDE)
    rel = _find(
        experiments, "roa", TARGET_PROFILE, TARGET_MODE, aspect=aspect, noise=RoaNoise.RELATIVE
    )
    source = post or rel
    if source is None:
        return f"{head}: {NA} (no {TARGET_PROFILE} relative or post-slide grid)"
    s = source["summary"]
    written = source.get("written_roa_radius_m")
    radius_m = float(written if written is not None else s.get("accurate_radius_m", 0.0))
    saturated = bool(s.get("accurate_radius_saturated"))
    whence = f"accurate radius of the {source['params']['noise']} grid" + (
        "" if written is not None else ", not written"
    )
    also = ""
    if post is not None and rel is not None:
        also = f"; relative grid: {_cm(rel['summary'].get('accurate_radius_m'))}"
    met = radius_m >= target_m - RADIUS_RESOLUTION_M
    return f"{head}: {_cm(radius_m, saturated)} ({whence}{also}) ({_verdict(met)})"


def _roa_section(
    experiments: Sequence[Experiment], images: Mapping[int, list[str]], columns: Sequence[str]
) -> list[str]:
    roa = [e for e in experiments if e["kind"] == "roa"]
    order = {p: i for i, p in enumerate(columns)}

    def key(e: Experiment) -> tuple[str, int, str, int]:
        a, n, m = _roa_key(e)
        return a, _noise_order(n), m, order.get(experiment_profile(e), len(order))

    roa.sort(key=key)
    lines = [
        "## Regions of attraction (Figures 7-9)",
        "",
        "The radius is the distance from the origin to the nearest grid cell that did not "
        "converge or is not connected (4-neighbours) to the origin's converged region, less half "
        "a cell (`service/experiments/summary.py`). `>=` means the whole grid converged.",
        "",
        "`accurate` repeats the estimate over the cells that converged, ended within the "
        "tolerance (X-Y, ground truth) of the demonstrated pose and did not converge falsely "
        "(3-D, the bound below). Noise `relative` displaces the hand at the aspect's demonstrated"
        " joints, `object` moves the tool, `post-slide` offsets the slide into the aspect from "
        "its predecessor (a funnel-slide-funnel trial run as planned, whatever the filter "
        "believes after the slide; the case is the last funnel), the state a plan produces. An "
        "experiment's landings are not booked on the model's edges, so no case's prior depends on"
        " the cases before it. The radius written back to the aspect's roa_radius_m is the "
        "post-slide grid's accurate radius (else the relative grid's). A cell whose start could "
        "not be set up (the set-up, backing out along the demonstrated approach, moving over and "
        "coming in, moved the tool or pressed on something, or the arm cannot reach it) is no "
        "state of the grid: `start not reachable`, neither in the region nor blocking it, and no "
        "funnel case.",
        "",
        "| aspect | noise | servo mode | profile | grid | half-range | iteration cap "
        "| converged cells | mean iterations (converged) | mean final error (converged) "
        "| radius (ours) | accurate radius | paper | written back |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in roa:
        p, s = e["params"], e["summary"]
        lines.append(
            f"| {p['aspect']} | {p['noise']} | {e['servo_mode']} | {experiment_profile(e)} | "
            f"{p['grid_size']}x{p['grid_size']} | {100 * p['half_range_m']:.1f} cm | "
            f"{p['max_iterations']} | "
            f"{s['converged_cases']}/{s['cases']} ({_dead_and_excluded(s)}) | "
            f"{_num(s.get('mean_iterations_converged'))} | "
            f"{_in_cm(s.get('mean_final_error_converged_cm'))} | "
            f"{_cm(s['radius_m'], s['radius_saturated'])} | "
            f"{_cm(s.get('accurate_radius_m'), bool(s.get('accurate_radius_saturated')))} "
            f"(tol {s.get('accuracy_tolerance_cm')} cm, {s.get('accurate_cases')} cells) | "
            f"{_paper_roa(p['aspect'], p['noise'])} | {_cm(e.get('written_roa_radius_m'))} |"
        )
    lines += [
        "",
        "The uncertain world's figures (ground truth, evaluation only). A false convergence is a "
        "funnel that passed its ε-test more than "
        + " or ".join(f"{100 * b:g} cm ({a})" for a, b in FALSE_CONVERGENCE_BOUND_M.items())
        + " "
        "from the demonstrated pose relative to the tool; a certificate violation, a funnel that "
        "started inside the aspect's radius at the time (shown) and did not end within that "
        "bound. Rates are over the funnels that converged and over those that started inside; "
        f"`{NA}` means there was nothing to count. A funnel moved the tool when the tool's "
        "distance from where the reset left it grew by more than "
        f'{START_SETUP_TOOL_DISPLACEMENT_MAX_CM:g} cm during it; "tool still" is over the '
        "other funnels.",
        "",
        "| aspect | noise | servo mode | profile | false convergences | certificate violations "
        "| radius at the time | max excursion | max end beyond start "
        "| max end beyond start, tool still | funnels that moved the tool | max tool displacement "
        "| tools out of stand |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in roa:
        p, s = e["params"], e["summary"]
        lines.append(
            f"| {p['aspect']} | {p['noise']} | {e['servo_mode']} | {experiment_profile(e)} | "
            f"{false_convergences(s)} | {violations(s)} | "
            f"{_cm(p.get('previous_roa_radius_m'))} | {_in_cm(s.get('max_excursion_cm'))} | "
            f"{_in_cm(s.get('max_end_beyond_start_cm'))} | "
            f"{_in_cm(s.get('max_end_beyond_start_tool_still_cm'))} | "
            f"{_count(s.get('funnels_moved_tool'))} | "
            f"{_in_cm(s.get('max_tool_displacement_cm'))} | {_out_of_stand(s)} |"
        )
    lines.append("")
    groups: dict[tuple[str, str, str], dict[str, Experiment]] = {}
    for e in roa:
        groups.setdefault(_roa_key(e), {})[experiment_profile(e)] = e
    for (aspect, noise, mode), by_profile in groups.items():
        lines += _figures(f"roa {aspect}, {noise} noise, {mode}", by_profile, images, columns)
    return lines


def _figures(
    title: str,
    by_profile: Mapping[str, Experiment],
    images: Mapping[int, list[str]],
    columns: Sequence[str],
) -> list[str]:
    """The group's figures in a table, one column per profile, one row per plot kind."""
    shown = [p for p in columns if p in by_profile and images.get(int(by_profile[p]["id"]))]
    if not shown:
        return []
    per_profile = {p: images[int(by_profile[p]["id"])] for p in shown}
    rows = max(len(v) for v in per_profile.values())
    lines = [
        f"**{title}** (" + ", ".join(f"{p}: experiment {by_profile[p]['id']}" for p in shown) + ")",
        "",
        "| " + " | ".join(shown) + " |",
        "|" + "---|" * len(shown),
    ]
    for i in range(rows):
        cells = [_image(v[i]) if i < len(v) else "" for v in per_profile.values()]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _convergence_section(
    experiments: Sequence[Experiment], images: Mapping[int, list[str]], columns: Sequence[str]
) -> list[str]:
    conv = [e for e in experiments if e["kind"] == "convergence"]
    lines = ["## Convergence and accuracy (Figure 10, Table 1)", ""]
    for mode in sorted({str(e["servo_mode"]) for e in conv}):
        by_profile = {experiment_profile(e): e for e in conv if e["servo_mode"] == mode}
        shown = [p for p in columns if p in by_profile]
        lines += [f"### servo mode `{mode}`", ""]
        lines += _convergence_table(by_profile, shown)
        lines += ["", *_project_targets(by_profile, shown), ""]
        lines += _figures(f"Figure 10, {mode}", by_profile, images, columns)
    return lines


def _convergence_table(by_profile: Mapping[str, Experiment], shown: Sequence[str]) -> list[str]:
    """Table 1 and the uncertain world's figures, one column per profile and the paper's."""
    summaries = {p: by_profile[p]["summary"] for p in shown}
    names = {
        Structure.SLIDE_SLIDE: '"slide-slide"',
        Structure.FUNNEL_SLIDE_FUNNEL: '"slide-funnel-slide-funnel"',
    }
    header = "| | " + " | ".join(shown) + " | paper |"
    rows = [header, "|---|" + "---|" * (len(shown) + 1)]

    def row(label: str, cell: Callable[[Mapping[str, Any]], str], paper: str = "-") -> None:
        rows.append(
            f"| {label} | " + " | ".join(cell(summaries[p]) for p in shown) + f" | {paper} |"
        )

    rows.append(
        "| experiment | "
        + " | ".join(
            f"{by_profile[p]['id']}: cap {by_profile[p]['params']['max_iterations']}, "
            f"{summaries[p]['trials']} trials, {summaries[p]['dead_trials']} dead"
            for p in shown
        )
        + " | - |"
    )
    for structure in (Structure.SLIDE_SLIDE, Structure.FUNNEL_SLIDE_FUNNEL):
        paper = PAPER_TABLE1_CM.get(structure, {})
        for test_set in ("complete", "converged"):

            def cell(s: Mapping[str, Any], st: str = structure, ts: str = test_set) -> str:
                r = (s.get("table1") or {}).get(st)
                if r is None:
                    return NA
                return f"{_in_cm(r.get(f'{ts}_cm'))} (n={r.get(f'{ts}_cases')})"

            row(
                f"Table 1: {names[structure]}, {test_set} test set",
                cell,
                _in_cm(paper.get(test_set)),
            )
    first = summaries[shown[0]] if shown else {}
    row(
        "error reduction against slide-slide, complete set",
        lambda s: _num(s.get("reduction_pct"), "%", 1),
        _num(first.get("paper_reduction_pct"), "%", 1),
    )
    row(
        "error reduction against slide-slide, converged set",
        lambda s: _num(s.get("reduction_converged_pct"), "%", 1),
    )
    for aspect in sorted({a for s in summaries.values() for a in s.get("convergence_rate", {})}):

        def rate(s: Mapping[str, Any], a: str = aspect) -> str:
            return _pct(s.get("convergence_rate", {}).get(a))

        row(
            f"converged to {aspect} (funnel-slide-funnel)",
            rate,
            _pct(first.get("paper_convergence_rate", {}).get(aspect)),
        )
    row("false convergences", false_convergences)
    row("certificate violations", violations)
    row("max excursion", lambda s: _in_cm(s.get("max_excursion_cm")))
    row(
        "max end beyond start (final - start 3-D error)",
        lambda s: _in_cm(s.get("max_end_beyond_start_cm")),
    )
    still_cm = f"{START_SETUP_TOOL_DISPLACEMENT_MAX_CM:g} cm"
    row(
        f"max end beyond start, funnels that moved the tool at most {still_cm}",
        lambda s: _in_cm(s.get("max_end_beyond_start_tool_still_cm")),
    )
    row(
        f"funnels that moved the tool more than {still_cm}",
        lambda s: _count(s.get("funnels_moved_tool")),
    )
    row("max tool displacement", lambda s: _in_cm(s.get("max_tool_displacement_cm")))
    row("tools out of stand (trials)", _out_of_stand)
    row(
        "slide-slide error against the injected noise (mean length of slide 1 + slide 2)",
        lambda s: (
            f"{_in_cm(s.get('slide_slide_error_cm'))} vs {_in_cm(s.get('injected_noise_cm'))}"
        ),
        "2.24 cm vs -",
    )
    return rows


def _project_targets(by_profile: Mapping[str, Experiment], shown: Sequence[str]) -> list[str]:
    """The convergence test against this project's targets (planner.paper.TARGETS), per
    profile."""
    pregrasp_min = TARGETS["convergence_pregrasp_min"]
    beside_min = TARGETS["convergence_beside_min"]
    err_max = TARGETS["fsf_complete_error_max_cm"]
    red_min = TARGETS["reduction_min_pct"]

    def fsf_error(s: Mapping[str, Any]) -> float | None:
        return (
            (s.get("table1") or {}).get(str(Structure.FUNNEL_SLIDE_FUNNEL), {}).get("complete_cm")
        )

    checks: list[tuple[str, Figure, Callable[[float], bool], Callable[[float | None], str]]] = [
        (
            f"converged to pregrasp >= {100 * pregrasp_min:.0f}%",
            lambda s: s.get("convergence_rate", {}).get("pregrasp"),
            lambda v: v >= pregrasp_min,
            _pct,
        ),
        (
            f"converged to hand-beside-tool >= {100 * beside_min:.0f}%",
            lambda s: s.get("convergence_rate", {}).get("hand-beside-tool"),
            lambda v: v >= beside_min,
            _pct,
        ),
        (
            f"slide-funnel-slide-funnel mean error <= {err_max:g} cm (complete set)",
            fsf_error,
            lambda v: v <= err_max,
            _in_cm,
        ),
        (
            f"reduction against slide-slide >= {red_min:g}%",
            lambda s: s.get("reduction_pct"),
            lambda v: v >= red_min,
            lambda v: _num(v, "%", 1),
        ),
    ]
    out = ["Targets (our scene, planner.paper.TARGETS):", ""]
    for label, value, ok, fmt in checks:
        parts = []
        for p in shown:
            v = value(by_profile[p]["summary"])
            parts.append(f"{p} {fmt(v)} ({_verdict(None if v is None else ok(v))})")
        out.append(f"- {label}: " + "; ".join(parts))
    return out


# --- identification (issue 14) ---------------------------------------------------------------

IDENTIFICATION_START = "<!-- identification: start -->"
IDENTIFICATION_END = "<!-- identification: end -->"
#: The object library's targets (issue 13), written by `atg-worker object-targets --docs`.
OBJECTS_SECTION = "objects"
POLICY_LABELS = MappingProxyType(
    {
        Policy.ENTROPY: "entropy (greedy expected model entropy)",
        Policy.RANDOM: "random",
        Policy.POUCT: "POUCT (pomdp_py)",
    }
)


def _ms(v: float | None) -> str:
    return NA if v is None else (f"{v:.3g} ms" if v < 100 else f"{v:.0f} ms")


def _distribution(d: Mapping[str, int]) -> str:
    return ", ".join(f"{n}: {k}" for n, k in sorted(d.items(), key=lambda kv: int(kv[0]))) or NA


def _target_value(target: Mapping[str, Any]) -> str:
    v = target.get("value")
    if v is None:
        return NA
    return _pct(float(v)) if target.get("unit") == "fraction" else f"{float(v):.2f}x"


def identification_section(
    experiments: Sequence[Experiment],
    images: Mapping[int, list[str]],
    command: str | None = None,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
) -> list[str]:
    """The identification experiments' section (newest per trial kind and profile), between
    markers so that a later run can replace it alone; [] when none ran."""
    found = [e for e in latest_per_slug(experiments) if e["kind"] == "identification"]
    if not found:
        return []
    lines = [IDENTIFICATION_START, "## Identification: active belief over the object library", ""]
    if command is not None:
        lines += [
            f"Generated by `{command}`"
            + (f" in {wall_s / 60:.1f} min" if wall_s is not None else "")
            + ".",
            "",
        ]
    lines += [f"- {n}" for n in notes]
    if notes:
        lines.append("")
    for e in sorted(found, key=experiment_slug):
        lines += _identification_experiment(e, images)
    lines += [IDENTIFICATION_END, ""]
    return lines


def _identification_experiment(e: Experiment, images: Mapping[int, list[str]]) -> list[str]:
    p, s = e["params"], e.get("summary") or {}
    objects = p.get("candidate_objects", {})
    candidates = ", ".join(f"{name} (model {mid})" for mid, name in objects.items())
    lines = [
        f"### {p.get('trial_kind')} trials, `{experiment_profile(e)}` profile "
        f"(experiment {e['id']})",
        "",
        f"Candidates (every one in each trial's belief): {candidates}. On the stand: "
        + ", ".join(p.get("scene_objects", []))
        + f", {p.get('seeds_per_object')} seeded trials each per policy (the same seeds for "
        f"every policy). Stop below {p.get('stop_entropy_bits')} bits of model entropy or at "
        f"{p.get('max_actions')} actions; entropy horizon {p.get('horizon')}. "
        f"{s.get('cases', 0)} trials, {s.get('dead_cases', 0)} dead (a dead trial counts as "
        "not identified).",
        "",
        "| target | figure | verdict |",
        "|---|---|---|",
    ]
    for target in s.get("targets", []):
        lines.append(
            f"| {target['target']} | {_target_value(target)} | {_verdict(target.get('met'))} |"
        )
    manipulate = p.get("trial_kind") == TrialKind.IDENTIFY_THEN_MANIPULATE
    head = (
        "| policy | accuracy | mean actions | median actions | actions: trials | "
        "stopped by entropy | median decision | mean decision |"
    )
    lines += ["", head + (" manipulated right, <= 0.5 cm |" if manipulate else ""),
              "|---" * (8 + int(manipulate)) + "|"]  # fmt: skip
    for policy, ps in s.get("policies", {}).items():
        row = (
            f"| {POLICY_LABELS.get(policy, policy)} | "
            f"{rate_text(ps.get('accuracy'), ps.get('correct'), ps.get('cases'))} | "
            f"{_num(ps.get('mean_actions'), digits=2)} | "
            f"{_num(ps.get('median_actions'), digits=1)} | "
            f"{_distribution(ps.get('actions_distribution', {}))} | "
            f"{ps.get('stopped_by_entropy')} of {ps.get('finished')} | "
            f"{_ms(ps.get('median_decision_ms'))} | {_ms(ps.get('mean_decision_ms'))} |"
        )
        if manipulate:
            row += (
                " "
                + rate_text(
                    ps.get("manipulation_success_rate"),
                    ps.get("manipulation_success"),
                    ps.get("cases"),
                )
                + " |"
            )
        lines.append(row)
    lines += [
        "",
        "Decision time is the policy's own (the next-action reply's `decision_ms`, measured in "
        "the service), per executed action.",
        "",
    ]
    lines += [_image(path) for path in images.get(int(e["id"]), [])]
    lines.append("")
    return lines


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

"""The report's small formatting filters (Jinja2 filters of sim_worker.experiments.render): a
figure in, its text out, `n/a` where the summary has none (never 0)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from planner.contract.summaries import NoiseFigures, RoaSummary
from planner.enums import RoaNoise
from planner.paper import PAPER_ROA_RADIUS_M

NA = "n/a"


def cm(v: float | None, bound: bool = False) -> str:
    """A length given in metres, shown in cm (`>= ` before a lower bound)."""
    return NA if v is None else ((">= " if bound else "") + f"{100 * v:.2f} cm")


def in_cm(v: float | None) -> str:
    """A length already in cm."""
    return NA if v is None else f"{v:.2f} cm"


def count(v: int | None) -> str:
    return NA if v is None else str(int(v))


def num(v: float | None, unit: str = "", digits: int = 0) -> str:
    return NA if v is None else f"{v:.{digits}f}{unit}"


def pct(fraction: float | None) -> str:
    return NA if fraction is None else f"{100 * fraction:.1f}%"


def ms(v: float | None) -> str:
    return NA if v is None else (f"{v:.3g} ms" if v < 100 else f"{v:.0f} ms")


def rate_text(rate: float | None, n: int | None, total: int | None) -> str:
    """'2.5% (3 of 120)'; a rate the summary does not have (None: nothing to count) is 'n/a',
    never 0."""
    of = "" if n is None or total is None else f" ({n} of {total})"
    return (NA if rate is None else pct(rate)) + of


def verdict(met: bool | None) -> str:
    return "not measured" if met is None else ("met" if met else "MISSED")


def false_convergences(s: NoiseFigures) -> str:
    return rate_text(s.false_convergence_rate, s.false_convergences, s.funnels_converged)


def violations(s: NoiseFigures) -> str:
    return rate_text(
        s.certificate_violation_rate, s.certificate_violations, s.funnels_started_inside_roa
    )


def out_of_stand(s: NoiseFigures, total: int | None) -> str:
    """'1 of 144': trials that knocked the tool off its stand, of `total`."""
    n = s.tool_out_of_stand_trials
    return NA if n is None else (f"{n} of {total}" if total is not None else str(n))


def dead_and_excluded(s: RoaSummary) -> str:
    """'2 dead' and, when the summary counts them, ', 5 start not reachable'."""
    excluded = s.excluded_cases
    return f"{s.dead_cases} dead" + (
        "" if excluded is None else f", {excluded} start not reachable"
    )


def paper_roa(aspect: str, noise: str) -> str:
    """The paper's region of attraction, as the report words it (it gives relative noise's)."""
    radius_m = PAPER_ROA_RADIUS_M.get(aspect) if noise == RoaNoise.RELATIVE else None
    if noise == RoaNoise.POST_SLIDE:
        return "not measured"
    return "larger than relative" if radius_m is None else f"about {100 * radius_m:.1f} cm"


def image(path: str) -> str:
    return f"![{Path(path).stem}](images/{Path(path).name})"


def distribution(d: Mapping[str, int]) -> str:
    """{actions: trials} as '1: 3, 2: 5', in order of actions."""
    return ", ".join(f"{n}: {k}" for n, k in sorted(d.items(), key=lambda kv: int(kv[0]))) or NA


def fmt(v: object, spec: str) -> str:
    """`format(v, spec)`: an f-string's `{v:spec}`."""
    return format(v, spec)


def target_value(value: float | None, unit: str) -> str:
    """An identification target's figure: a fraction as a percentage, a ratio as '2.50x'."""
    if value is None:
        return NA
    return pct(float(value)) if unit == "fraction" else f"{float(value):.2f}x"


FILTERS = {
    "fmt": fmt,
    "target_value": target_value,
    "cm": cm,
    "in_cm": in_cm,
    "count": count,
    "num": num,
    "pct": pct,
    "ms": ms,
    "rate_text": rate_text,
    "verdict": verdict,
    "false_convergences": false_convergences,
    "violations": violations,
    "out_of_stand": out_of_stand,
    "dead_and_excluded": dead_and_excluded,
    "paper_roa": paper_roa,
    "image": image,
    "distribution": distribution,
}

"""What an experiment is called: the noise profile it ran under and a file-name stem."""

from __future__ import annotations

from planner.contract.experiments import ExperimentOut
from planner.contract.summaries import NoiseFigures
from planner.enums import ExperimentKind

Experiment = ExperimentOut


def experiment_profile(e: Experiment) -> str:
    """The noise profile an experiment ran under (an experiment that names none ran in the
    API's default world, ideal)."""
    named = e.params.get("noise_profile") or (
        e.summary.noise_profile if isinstance(e.summary, NoiseFigures) else None
    )
    return str(named) if named else "ideal"


def experiment_slug(e: Experiment) -> str:
    """A file-name stem that tells experiments apart (kind, aspect, noise, mode, profile,
    grid)."""
    profile = experiment_profile(e)
    if e.kind == ExperimentKind.ROA:
        p = e.params
        size, half_cm = p["grid_size"], 100.0 * float(p["half_range_m"])
        return (
            f"roa-{p['aspect']}-{p['noise']}-{e.servo_mode}-{profile}-{size}x{size}-{half_cm:g}cm"
        )
    if e.kind == ExperimentKind.IDENTIFICATION:
        kind = str(e.params.get("trial_kind", "identify"))
        return f"identification-{kind}-{profile}"
    return f"convergence-{e.servo_mode}-{profile}"

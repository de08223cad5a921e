"""What an experiment is called: the noise profile it ran under and a file-name stem; and its
params as the model of its kind."""

from __future__ import annotations

from planner.contract.experiments import (
    ExperimentOut,
    GraspParamsOut,
    IdentificationParamsOut,
    RoaParamsOut,
)
from planner.contract.summaries import NoiseFigures
from planner.enums import ExperimentKind, TrialKind

Experiment = ExperimentOut


def roa_params(e: Experiment) -> RoaParamsOut:
    """The params of a region-of-attraction experiment (ValueError for another kind)."""
    p = e.resolved
    if not isinstance(p, RoaParamsOut):
        raise ValueError(f"experiment {e.id} is a {e.kind} experiment, not {ExperimentKind.ROA}")
    return p


def experiment_profile(e: Experiment) -> str:
    """The noise profile an experiment ran under (an experiment that names none ran in the
    API's default world, ideal)."""
    named = e.resolved.noise_profile or (
        e.summary.noise_profile if isinstance(e.summary, NoiseFigures) else None
    )
    return str(named) if named else "ideal"


def experiment_slug(e: Experiment) -> str:
    """A file-name stem that tells experiments apart (kind, aspect, noise, mode, profile,
    grid)."""
    profile = experiment_profile(e)
    p = e.resolved
    if isinstance(p, RoaParamsOut):
        size, half_cm = p.grid_size, 100.0 * p.half_range_m
        return f"roa-{p.aspect}-{p.noise}-{e.servo_mode}-{profile}-{size}x{size}-{half_cm:g}cm"
    if isinstance(p, GraspParamsOut):
        return f"grasp-{profile}"
    if isinstance(p, IdentificationParamsOut):
        return f"identification-{p.trial_kind or TrialKind.IDENTIFY}-{profile}"
    return f"convergence-{e.servo_mode}-{profile}"

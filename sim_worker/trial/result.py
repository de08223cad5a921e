"""What a trial did, as frozen records, and the one place they become the result body the worker
posts (`POST /trials/{id}/result`, docs/contract.md), the failure case included."""

from __future__ import annotations

import base64
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner import contract
from planner.contract import JacobianValues, ReplansIn, StepResult, TrialResultIn
from planner.enums import FunnelStop, Outcome, ProfileName
from planner.model import ActionKind
from sim_worker.servo import IterationRecord
from sim_worker.vision.observation import rgb_png

#: One servo iteration in the contract: [potential, matched keypoints, joint step norm rad];
#: None where the iteration had no value (no keypoints matched, so no potential).
ServoRow = tuple[float | None, float | None, float | None]


def servo_rows(records: Sequence[IterationRecord]) -> tuple[ServoRow, ...]:
    """A funnel's per-iteration records as contract rows (the one adapter from the servo's
    record type; rounded to 6 digits, non-finite values as None)."""
    values = [(r.potential, r.matched, r.step_norm_rad) for r in records]
    rows = np.array(values, np.float64).reshape(-1, 3).round(6)
    return tuple((_finite(row[0]), _finite(row[1]), _finite(row[2])) for row in rows)


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


@dataclass(frozen=True, slots=True)
class SlideRecord:
    """One executed slide.

    planned_aspect: where the plan expected the slide to land.
    most_likely_aspect: where the Bayesian filter placed the hand from the observation.
    noise_xy_m: the kinematic noise added to the slide's target (X-Y, m).
    error_xy_cm: hand X-Y distance from the planned aspect's demonstrated pose relative to the
        tool (ground truth, evaluation only), None without a demonstrated pose; error_cm: the
        same in 3-D.
    replanned: whether the executor replaced the rest of the plan because of where it landed.
    max_contact_force_n: the largest robot-vs-world normal contact force during the step;
    tool_displacement_cm: the handle's distance from where the trial's reset put it, after the
        step (both ground truth; None when not measured).
    guard_stopped: the guarded move stopped on a contact its load cell sensed (then backed
        off), short of the slide's target; None when not reported. guard_retries: how often a
        stopped slide tried again by another route (`slides.execute_slide`); None when not
        reported.
    """

    index: int
    action: str
    planned_aspect: str
    most_likely_aspect: str
    noise_xy_m: tuple[float, float]
    error_xy_cm: float | None
    replanned: bool = False
    error_cm: float | None = None
    max_contact_force_n: float | None = None
    tool_displacement_cm: float | None = None
    guard_stopped: bool | None = None
    guard_retries: int | None = None

    @property
    def landed_as_planned(self) -> bool:
        return self.most_likely_aspect == self.planned_aspect


@dataclass(frozen=True, slots=True)
class EdgeOutcome:
    """Where a planned slide `source -> target` landed: `landed_in`, the most likely aspect of
    the trial's belief after the observation that followed it (the planned target, the source
    for a stay, or another aspect), whatever the steps after it did. When the next step was a
    funnel into `landed_in`: whether it converged (`landed_in_roa`) and, if it did, how far it
    moved the hand (`error_m`, X-Y m, forward kinematics); otherwise False and None. A funnel
    that failed is the funnel's failure, not the slide's."""

    source: str
    target: str
    action: str
    landed_in: str
    landed_in_roa: bool = False
    error_m: float | None = None


@dataclass(frozen=True, slots=True)
class FunnelRecord:
    """One executed funnel into `aspect`.

    reason: why the funnel stopped unconverged (the servo's words), None when it converged;
        stop: which of the servo's tests stopped it (FunnelStop.CONVERGED when it converged).
    error_xy_cm: as SlideRecord's, against `aspect`.
    records: the servo's per-iteration rows.
    learned_jacobian: the J_v (4 T, 7) to post back for the aspect, None when not memorised.
    pictures: (label, RGB (H, W', 3) uint8) match pictures, "start" and "final"/"converged".
    error_cm, max_contact_force_n, tool_displacement_cm: as SlideRecord's.
    start_error_cm, start_error_xy_cm: the hand's distances from the aspect's demonstrated pose
        when the funnel started; max_excursion_cm: the largest distance of the hand from where
        the funnel started, over the funnel (all ground truth).
    diverged: the funnel stopped by its divergence or excursion test (`stop` says which).
    guard_stopped: the robot's load cell stopped one of its steps (undone; `stop` "contact").
    most_likely_aspect: where the trial's belief put the hand after the funnel (its
        observation), None when not filtered.
    """

    index: int
    action: str
    aspect: str
    converged: bool
    iterations: int
    reason: str | None
    stop: FunnelStop
    error_xy_cm: float | None
    records: tuple[ServoRow, ...]
    learned_jacobian: np.ndarray | None
    pictures: tuple[tuple[str, np.ndarray], ...]
    error_cm: float | None = None
    max_contact_force_n: float | None = None
    tool_displacement_cm: float | None = None
    start_error_cm: float | None = None
    start_error_xy_cm: float | None = None
    max_excursion_cm: float | None = None
    diverged: bool = False
    most_likely_aspect: str | None = None
    guard_stopped: bool = False


StepRecord = SlideRecord | FunnelRecord


@dataclass(frozen=True, slots=True)
class TrialRecord:
    """A whole trial: its steps in order, why it failed (empty when it did not), whether it
    ended in the goal aspect, the final hand X-Y error against the goal (cm, ground truth), the
    name of the noise profile it ran under and whether the tool ended out of its stand (ground
    truth); the last two are None when the trial could not run. `edge_outcomes`: where each
    slide landed, in order; `max_replans`: the bound the executor held its replans to (None when
    the trial could not run); `start_unreachable`: its start state could not be set up (an
    experiment's judgement, planner.paper.START_UNREACHABLE), so it is no case of its funnel."""

    steps: tuple[StepRecord, ...]
    failures: tuple[str, ...]
    reached_goal: bool
    final_error_xy_cm: float | None
    noise_profile: str | None = None
    tool_out_of_stand: bool | None = None
    edge_outcomes: tuple[EdgeOutcome, ...] = ()
    max_replans: int | None = None
    start_unreachable: bool = False

    @classmethod
    def failed(cls, reason: str) -> TrialRecord:
        """A trial that could not run (bad input, an unknown aspect, a worker error)."""
        return cls(steps=(), failures=(reason,), reached_goal=False, final_error_xy_cm=None)

    @classmethod
    def unreachable_start(cls, reason: str) -> TrialRecord:
        """A trial whose start state could not be set up: reason says why."""
        return dataclasses.replace(cls.failed(reason), start_unreachable=True)

    @property
    def succeeded(self) -> bool:
        return self.reached_goal and not self.failures

    @property
    def replans(self) -> int:
        return sum(1 for s in self.steps if isinstance(s, SlideRecord) and s.replanned)


def result_body(trial: TrialRecord) -> TrialResultIn:
    """The `result` of `POST /trials/{id}/result`, as the contract's model (`model_dump(mode=
    "json")` is the JSON body)."""
    funnels = [s for s in trial.steps if isinstance(s, FunnelRecord)]
    return TrialResultIn(
        outcome=Outcome.SUCCEEDED if trial.succeeded else Outcome.FAILED,
        reason="; ".join(trial.failures) or None,
        final_error_xy_cm=trial.final_error_xy_cm,
        noise_profile=None if trial.noise_profile is None else ProfileName(trial.noise_profile),
        tool_out_of_stand=trial.tool_out_of_stand,
        steps=[_step_body(s) for s in trial.steps],
        edge_outcomes=[
            contract.EdgeOutcome(
                source=o.source,
                target=o.target,
                action=o.action,
                landed_in=o.landed_in,
                landed_in_roa=o.landed_in_roa,
                error_m=o.error_m,
            )
            for o in trial.edge_outcomes
        ],
        jacobians={
            f.aspect: JacobianValues(
                rows=int(f.learned_jacobian.shape[0]),
                cols=int(f.learned_jacobian.shape[1]),
                values=f.learned_jacobian.tolist(),
            )
            for f in funnels
            if f.learned_jacobian is not None
        },
        images={
            f"step{f.index}-{f.aspect}-{label}": base64.b64encode(rgb_png(rgb)).decode("ascii")
            for f in funnels
            for label, rgb in f.pictures
        },
        **_optional(trial),
    )


def _optional(trial: TrialRecord) -> dict[str, Any]:
    """The fields a result carries only when they apply (left unset, not null, otherwise)."""
    extra: dict[str, Any] = {}
    if trial.start_unreachable:
        extra["start_unreachable"] = True
    if trial.max_replans is not None:
        extra["replans"] = ReplansIn(count=trial.replans, max=trial.max_replans)
    return extra


def failed_body(reason: str) -> TrialResultIn:
    return result_body(TrialRecord.failed(reason))


def _step_body(step: StepRecord) -> StepResult:
    if isinstance(step, SlideRecord):
        return StepResult(
            index=step.index,
            kind=ActionKind.SLIDE,
            action=step.action,
            aspect=step.planned_aspect,
            error_xy_cm=step.error_xy_cm,
            most_likely_aspect=step.most_likely_aspect,
            error_cm=step.error_cm,
            max_contact_force_n=step.max_contact_force_n,
            tool_displacement_cm=step.tool_displacement_cm,
            guard_stopped=step.guard_stopped,
            guard_retries=step.guard_retries,
        )
    return StepResult(
        index=step.index,
        kind=ActionKind.FUNNEL,
        action=step.action,
        aspect=step.aspect,
        converged=step.converged,
        iterations=step.iterations,
        error_xy_cm=step.error_xy_cm,
        most_likely_aspect=step.most_likely_aspect,
        records=[list(row) for row in step.records],
        error_cm=step.error_cm,
        max_contact_force_n=step.max_contact_force_n,
        tool_displacement_cm=step.tool_displacement_cm,
        start_error_cm=step.start_error_cm,
        start_error_xy_cm=step.start_error_xy_cm,
        max_excursion_cm=step.max_excursion_cm,
        diverged=step.diverged,
        guard_stopped=step.guard_stopped,
        stop=step.stop,
    )

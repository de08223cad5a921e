"""Trials and the worker protocol (claim, heartbeat, release, result)."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Response, status

from db import repo
from planner.contract import (
    MAX_INT,
    NAME_PATTERN,
    ClaimIn,
    ClaimOut,
    HeartbeatOut,
    LeaseIn,
    TrialIn,
    TrialList,
    TrialOut,
)
from planner.contract.beliefs import BeliefOut, NextActionOut
from planner.contract.trials import (
    VIDEO_MEDIA_TYPE,
    ClaimedTrialOut,
    TrialPredictIn,
    TrialUpdateIn,
)
from planner.enums import TrialStatus
from service import convert
from service import operations as ops
from service.deps import (
    CacheDep,
    NowDep,
    ReadAuth,
    ReadSessionDep,
    SessionDep,
    SettingsDep,
    WriteAuth,
)
from service.experiments import cancel as xcancel
from service.media import CheckedResultDep
from service.operations import trials as ops_trials
from service.routers import PNG_RESPONSE, READ, WRITE, errors

VIDEO_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {VIDEO_MEDIA_TYPE: {}}, "description": "A WebM/VP9 video"}
}

router = APIRouter(tags=["trials"])
TrialId = Annotated[int, Path(ge=1, le=MAX_INT)]
ImageName = Annotated[str, Path(pattern=NAME_PATTERN, max_length=128)]


@router.post(
    "/trials",
    status_code=status.HTTP_201_CREATED,
    response_model=TrialOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_trial(body: TrialIn, session: SessionDep, cache: CacheDep, now: NowDep) -> TrialOut:
    return ops_trials.trial_detail(session, ops.create_trial(session, cache, body, now).id)


@router.get("/trials", response_model=TrialList, responses=errors(*READ), dependencies=[ReadAuth])
def list_trials(
    session: ReadSessionDep,
    status: TrialStatus | None = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
) -> TrialList:
    """Summaries (no plan, no result): GET /trials/{id} has the whole trial."""
    rows, total = repo.list_trials(session, status, limit, offset)
    return TrialList(items=[convert.trial_summary(t, o) for t, o in rows], total=total)


@router.get(
    "/trials/{trial_id}", response_model=TrialOut, responses=errors(*READ), dependencies=[ReadAuth]
)
def get_trial(trial_id: TrialId, session: ReadSessionDep) -> TrialOut:
    return ops_trials.trial_detail(session, trial_id)


@router.delete(
    "/trials/{trial_id}",
    response_model=TrialOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def cancel_trial(trial_id: TrialId, session: SessionDep, now: NowDep) -> TrialOut:
    """Cancel a queued trial (it stays listed, as `cancelled`); 409 naming any other status."""
    xcancel.cancel_trial(session, trial_id, now)
    return ops_trials.trial_detail(session, trial_id)


@router.get(
    "/trials/{trial_id}/images/{name}.png",
    response_class=Response,
    responses=errors(*READ, extra=PNG_RESPONSE),
    dependencies=[ReadAuth],
)
def get_trial_image(trial_id: TrialId, name: ImageName, session: ReadSessionDep) -> Response:
    return Response(repo.get_trial_image(session, trial_id, name), media_type="image/png")


@router.get(
    "/trials/{trial_id}/video",
    response_class=Response,
    responses=errors(*READ, extra=VIDEO_RESPONSE),
    dependencies=[ReadAuth],
)
def get_trial_video(trial_id: TrialId, session: ReadSessionDep) -> Response:
    """The trial's head-camera video (WebM/VP9); 404 when the trial has none."""
    media_type, data = repo.get_trial_video(session, trial_id)
    return Response(data, media_type=media_type)


# --- the worker protocol ----------------------------------------------------------------------


@router.post(
    "/workers/claim",
    response_model=ClaimOut,
    responses=errors(*WRITE, extra={204: {"description": "Nothing is claimable"}}),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def claim(body: ClaimIn, session: SessionDep, cache: CacheDep, now: NowDep) -> ClaimOut | Response:
    claimed = ops_trials.claim_trial(session, cache, body.worker_id, body.lease_s, now)
    if claimed is None:
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    trial, token = claimed
    return ClaimOut(
        trial=ClaimedTrialOut(**convert.trial_out(trial).model_dump(), lease_token=token),
        lease_token=token,
        lease_expires_at=convert.utc(now + timedelta(seconds=body.lease_s)),
    )


@router.post(
    "/trials/{trial_id}/heartbeat",
    response_model=HeartbeatOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def heartbeat(trial_id: TrialId, body: LeaseIn, session: SessionDep, now: NowDep) -> HeartbeatOut:
    expires = repo.heartbeat(session, trial_id, body.lease_token, now)
    return HeartbeatOut(lease_expires_at=convert.utc(expires))


@router.post(
    "/trials/{trial_id}/release",
    response_model=TrialOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def release(trial_id: TrialId, body: LeaseIn, session: SessionDep, now: NowDep) -> TrialOut:
    return convert.trial_out(repo.release(session, trial_id, body.lease_token, now))


@router.post(
    "/trials/{trial_id}/result",
    response_model=TrialOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def post_result(
    trial_id: TrialId, checked: CheckedResultDep, session: SessionDep, now: NowDep
) -> TrialOut:
    # checked before session: its images are decoded outside the write gate.
    return convert.trial_out(
        ops.accept_result(session, trial_id, checked.body, now, checked.images, checked.video)
    )


@router.post(
    "/trials/{trial_id}/belief/predict",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def predict_trial_belief(
    trial_id: TrialId, body: TrialPredictIn, session: SessionDep, cache: CacheDep, now: NowDep
) -> BeliefOut:
    row, b, ctx = ops_trials.predict_trial_belief(session, cache, trial_id, body, now)
    return convert.belief_out(row, b, ctx.ids)


@router.post(
    "/trials/{trial_id}/belief/update",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def update_trial_belief(
    trial_id: TrialId, body: TrialUpdateIn, session: SessionDep, cache: CacheDep, now: NowDep
) -> BeliefOut:
    row, b, ctx = ops_trials.update_trial_belief(session, cache, trial_id, body, now)
    return convert.belief_out(row, b, ctx.ids)


@router.post(
    "/trials/{trial_id}/next-action",
    response_model=NextActionOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
    tags=["workers"],
)
def next_trial_action(
    trial_id: TrialId, body: LeaseIn, session: SessionDep, cache: CacheDep, settings: SettingsDep
) -> NextActionOut:
    return ops_trials.next_trial_action(
        session, cache, trial_id, body, settings.decision_deadline_s
    )

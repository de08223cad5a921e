"""Experiments (the paper's section 5): fan out one trial per case, track, summarise, plot."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request, Response, status

from db.repo import experiments as xrepo
from planner.contract import MAX_INT
from planner.contract.experiments import CaseList, ExperimentIn, ExperimentList, ExperimentOut
from service.deps import NowDep, ReadAuth, ReadSessionDep, SessionDep, WriteAuth
from service.experiments import cancel as xcancel
from service.experiments import operations as xops
from service.routers import PNG_RESPONSE, READ, WRITE, errors

router = APIRouter(prefix="/experiments", tags=["experiments"])
ExperimentId = Annotated[int, Path(ge=1, le=MAX_INT)]
PlotName = Annotated[str, Path(pattern=r"^[a-z0-9-]{1,64}$")]


def plot_cache(request: Request) -> xops.PlotCache:
    cache: xops.PlotCache | None = getattr(request.app.state, "experiment_plots", None)
    if cache is None:
        cache = xops.PlotCache()
        request.app.state.experiment_plots = cache
    return cache


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ExperimentOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_experiment(body: ExperimentIn, session: SessionDep, now: NowDep) -> ExperimentOut:
    xcancel.check_case_cap(body)
    return xops.experiment_out(session, xops.create_experiment(session, body, now))


@router.post(
    "/{experiment_id}/cancel",
    response_model=ExperimentOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def cancel_experiment(
    experiment_id: ExperimentId, session: SessionDep, now: NowDep
) -> ExperimentOut:
    """Cancel the queued trials; leased ones finish (or are abandoned by the lease rules). The
    experiment completes, its summary over what finished, once none is left running."""
    return xops.experiment_out(session, xcancel.cancel_experiment(session, experiment_id, now))


@router.get("", response_model=ExperimentList, responses=errors(*READ), dependencies=[ReadAuth])
def list_experiments(
    session: ReadSessionDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
) -> ExperimentList:
    rows, total = xrepo.list_experiments(session, limit, offset)
    items = [xops.experiment_out(session, r, with_summary=False) for r in rows]
    return ExperimentList(items=items, total=total)


@router.get(
    "/{experiment_id}",
    response_model=ExperimentOut,
    responses=errors(*READ, 503),
    dependencies=[ReadAuth],
)
def get_experiment(experiment_id: ExperimentId, session: SessionDep, now: NowDep) -> ExperimentOut:
    # A write session: the first GET after the last trial died completes the experiment.
    row = xrepo.get_experiment(session, experiment_id)
    xops.complete_if_finished(session, row, now)
    return xops.experiment_out(session, row)


@router.get(
    "/{experiment_id}/cases",
    response_model=CaseList,
    responses=errors(*READ),
    dependencies=[ReadAuth],
)
def list_cases(experiment_id: ExperimentId, session: ReadSessionDep) -> CaseList:
    items = xops.case_outs(session, xrepo.get_experiment(session, experiment_id))
    return CaseList(items=items, total=len(items))


@router.get(
    "/{experiment_id}/plots/{name}.png",
    response_class=Response,
    responses=errors(*READ, 409, extra=PNG_RESPONSE),
    dependencies=[ReadAuth],
)
def get_plot(
    experiment_id: ExperimentId, name: PlotName, session: ReadSessionDep, request: Request
) -> Response:
    row = xrepo.get_experiment(session, experiment_id)
    finished = xops.progress(session, row).finished
    png = xops.plot_png(row, name, finished, plot_cache(request))
    return Response(png, media_type="image/png")

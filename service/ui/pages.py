"""The /ui routes: check who may look, run the read (or write) off the event loop, render.

Every failure becomes a page: an unknown id a 404 page, a refused form a 403 page, bad input
a 422 page naming the field. Routes are thin; what a page shows is built in views.py.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse, RedirectResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

import planner
from db import NotFound, Sessions, repo
from db.errors import DbError
from db.repo import experiments as xrepo
from planner.contract import PlanIn, TrialIn
from planner.enums import ExperimentStatus, TrialStatus
from service import operations as ops
from service.cache import ModelCache
from service.deps import now_utc, write_gate
from service.errors import ServiceError
from service.experiments import operations as xops
from service.routers.experiments import plot_cache
from service.ui import access, queries, render, views
from service.ui import session as sess
from service.ui.access import UiDenied, Viewer

router = APIRouter(prefix="/ui", include_in_schema=False)
PAGE_SIZE = 50
# A drawn 10,000-edge graph is a few MB of markup: keep only the last few models.
MODEL_PAGES_CACHED = 8
MAX_ID = 2**31 - 1
# Ids and offsets fit in 10 digits (MAX_ID, seeds below 2**32): longer text is refused unread.
ASCII_NUMBER = re.compile(r"[0-9]{1,10}")
STRUCTURES = ("funnel-slide-funnel", "slide-slide")
SERVO_MODES = ("probe-gn", "paper", "oracle-gn")
STATUSES = tuple(s.value for s in TrialStatus)
NOT_FOUND = "{kind} {value!r} not found"
BAD_NUMBER = "{field} must be a whole number from {low} to {high}, not {value!r}"
BAD_CHOICE = "{field} must be one of {choices}, not {value!r}"
BAD_BELIEF = "belief must be 'aspect: p' pairs separated by commas, such as 'a: 0.7, b: 0.3'"
WRONG_TOKEN = "that is not the service's API token"
NO_TOKEN = "the service has no API token: there is nothing to log into"
TOO_MANY_LOGINS = "too many wrong tokens from this address: try again in {s:.0f} s"


def _sessions(request: Request) -> Sessions:
    sessions: Sessions = request.app.state.sessions
    return sessions


def _cache(request: Request) -> ModelCache:
    cache: ModelCache = request.app.state.model_cache
    return cache


def _pages(request: Request) -> views.ModelPageCache:
    state = request.app.state
    pages: views.ModelPageCache | None = getattr(state, "ui_model_pages", None)
    if pages is None:
        pages = state.ui_model_pages = views.ModelPageCache(MODEL_PAGES_CACHED)
    return pages


def _facts(request: Request) -> views.FinishedTrialFacts:
    state = request.app.state
    facts: views.FinishedTrialFacts | None = getattr(state, "ui_trial_facts", None)
    if facts is None:
        facts = state.ui_trial_facts = views.FinishedTrialFacts()
    return facts


def _digits(text: str) -> bool:
    # ASCII digits only: str.isdigit() takes '²' and '٣', which int() refuses or reads.
    return ASCII_NUMBER.fullmatch(text) is not None


def _id(kind: str, text: str) -> int:
    if not _digits(text) or not 1 <= int(text) <= MAX_ID:
        raise UiDenied(404, NOT_FOUND.format(kind=kind, value=text))
    return int(text)


def _int(field: str, text: str | None, default: int, low: int = 0, high: int = MAX_ID) -> int:
    if text is None or text == "":
        return default
    if not _digits(text) or not low <= int(text) <= high:
        raise UiDenied(422, BAD_NUMBER.format(field=field, low=low, high=high, value=text))
    return int(text)


def _choice(field: str, value: str | None, choices: tuple[str, ...]) -> str | None:
    if value is None or value == "":
        return None
    if value not in choices:
        raise UiDenied(422, BAD_CHOICE.format(field=field, choices=", ".join(choices), value=value))
    return value


def _login_redirect(request: Request) -> Response:
    return RedirectResponse(f"/ui/login?next={request.url.path}", status_code=303)


def _failure(request: Request, who: Viewer, exc: Exception) -> Response:
    if isinstance(exc, UiDenied):
        status, message = exc.status_code, exc.message
    elif isinstance(exc, NotFound):
        status, message = 404, str(exc)
    elif isinstance(exc, planner.PlannerError):
        status, message = 422, str(exc)
    elif isinstance(exc, ServiceError):
        status, message = exc.status_code, str(exc)
    elif isinstance(exc, ValidationError):
        issue = exc.errors()[0]
        where = ".".join(str(p) for p in issue.get("loc", ()))
        status, message = 422, f"{where}: {issue.get('msg', 'invalid')}"
    elif isinstance(exc, DbError):
        status, message = 409, str(exc)
    else:
        raise exc
    return render.page(request, who, "error.html", status, status=status, message=message)


FAILURES = (UiDenied, NotFound, planner.PlannerError, ServiceError, ValidationError, DbError)


async def _read(request: Request, build: Callable[[Viewer], Response]) -> Response:
    """A page that reads: the login first when this viewer may not read."""
    if _needs_bounce(request):
        return render.bounce(request)
    who = access.viewer(request)
    if not who.can_read:
        return _login_redirect(request)
    try:
        return await run_in_threadpool(build, who)
    except FAILURES as exc:
        return _failure(request, who, exc)


def _needs_bounce(request: Request) -> bool:
    return access.cross_site(request) and sess.COOKIE not in request.cookies


def _in_read(request: Request, work: Callable[[Any], Any]) -> Any:
    with _sessions(request).read.begin() as session:
        return work(session)


# --- access -----------------------------------------------------------------------------------


@router.get("")
async def home() -> Response:
    return RedirectResponse("/ui/models", status_code=303)


def _safe_next(target: str | None) -> str:
    # Only a path inside the view: never an absolute or protocol-relative URL.
    if target and target.startswith("/ui/") and not target.startswith("//") and "\\" not in target:
        return target
    return "/ui/models"


@router.get("/login")
async def login_page(request: Request, next: str | None = None) -> Response:
    if _needs_bounce(request):
        return render.bounce(request)
    who = access.viewer(request)
    if not who.token_set:
        return RedirectResponse("/ui/models", status_code=303)
    return render.page(request, who, "login.html", next=_safe_next(next), message=None)


@router.post("/login")
async def login(request: Request) -> Response:
    who = access.viewer(request)
    throttle = access.login_throttle(request)
    address = access.client_address(request)
    try:
        form = await access.read_form(request)
        access.check_csrf(who, form)
        settings = request.app.state.settings
        if settings.api_token is None:
            raise UiDenied(400, NO_TOKEN)
        wait_s = throttle.retry_after_s(address)
        if wait_s > 0:
            response = _failure(request, who, UiDenied(429, TOO_MANY_LOGINS.format(s=wait_s)))
            response.headers["Retry-After"] = str(math.ceil(wait_s))
            return response
        if not sess.same_token(form.get("token", ""), settings.api_token.get_secret_value()):
            throttle.failed(address)
            return render.page(
                request, who, "login.html", 403, next=_safe_next(form.get("next")),
                message=WRONG_TOKEN,
            )  # fmt: skip
    except UiDenied as exc:
        return _failure(request, who, exc)
    response = RedirectResponse(_safe_next(form.get("next")), status_code=303)
    session = sess.new_session(authenticated=True)
    access.live_sessions(request).add(session.csrf, session.issued_s)
    access.set_cookie(request, response, session)
    return response


@router.post("/logout")
async def logout(request: Request) -> Response:
    who = access.viewer(request)
    try:
        access.check_csrf(who, await access.read_form(request))
    except UiDenied as exc:
        return _failure(request, who, exc)
    access.live_sessions(request).revoke(who.csrf)  # the old cookie is no login any more
    response = RedirectResponse("/ui/login", status_code=303)
    access.set_cookie(request, response, sess.new_session())
    return response


# --- models -----------------------------------------------------------------------------------


@router.get("/models")
async def models_page(request: Request, offset: str | None = None) -> Response:
    def build(who: Viewer) -> Response:
        start = _int("offset", offset, 0)
        lines, total = _in_read(request, lambda s: queries.model_lines(s, PAGE_SIZE, start))
        return render.page(
            request, who, "models.html", models=lines, total=total, offset=start, size=PAGE_SIZE
        )

    return await _read(request, build)


def _model_page(
    request: Request,
    who: Viewer,
    model_id: int,
    *,
    plan: planner.Plan | None = None,
    form: dict[str, str] | None = None,
    edges_offset: int = 0,
    message: str | None = None,
    status: int = 200,
) -> Response:
    view = _in_read(
        request,
        lambda s: views.model_view(s, _pages(request), model_id, plan, edges_offset),
    )
    return render.page(
        request, who, "model.html", status, m=view, form=form or {}, message=message,
        structures=STRUCTURES, servo_modes=SERVO_MODES,
    )  # fmt: skip


@router.get("/models/{model_id}")
async def model_page(request: Request, model_id: str, edges_offset: str | None = None) -> Response:
    def build(who: Viewer) -> Response:
        mid = _id("model", model_id)
        return _model_page(request, who, mid, edges_offset=_int("edges_offset", edges_offset, 0))

    return await _read(request, build)


def parse_belief(text: str) -> dict[str, float]:
    """'a: 0.7, b: 0.3' -> {"a": 0.7, "b": 0.3}."""
    out: dict[str, float] = {}
    for part in text.split(","):
        if not part.strip():
            continue
        name, sep, value = part.partition(":")
        if not sep:
            raise UiDenied(422, BAD_BELIEF)
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise UiDenied(422, BAD_BELIEF) from None
    if not out:
        raise UiDenied(422, BAD_BELIEF)
    return out


def plan_body(form: dict[str, str]) -> PlanIn:
    """The plan form as the REST body: a start aspect, or a belief when start is '(belief)'."""
    start = form.get("start") or None
    belief = parse_belief(form.get("belief", "")) if start == "(belief)" else None
    return PlanIn.model_validate(
        {
            "goal": form.get("goal", ""),
            "structure": form.get("structure", ""),
            "start": None if belief is not None else start,
            "belief": belief,
        }
    )


@router.post("/models/{model_id}/plan")
async def plan_form(request: Request, model_id: str) -> Response:
    # A read (as POST /models/{id}/plan is), posted so that the CSRF token travels with it.
    who = access.viewer(request)
    if not who.can_read:
        return _login_redirect(request)
    form: dict[str, str] = {}
    try:
        mid = _id("model", model_id)
        form = await access.read_form(request)
        access.check_csrf(who, form)
    except FAILURES as exc:
        return _failure(request, who, exc)

    def build(_who: Viewer) -> Response:
        try:
            body = plan_body(form)
            p = _in_read(request, lambda s: ops.plan(s, _cache(request), mid, body))
        except (UiDenied, planner.PlannerError, ValidationError) as exc:
            text = exc.message if isinstance(exc, UiDenied) else _message(exc)
            return _model_page(request, who, mid, form=form, message=text, status=422)
        return _model_page(request, who, mid, plan=p, form=form)

    try:
        return await run_in_threadpool(build, who)
    except FAILURES as exc:
        return _failure(request, who, exc)


def _message(exc: Exception) -> str:
    if isinstance(exc, ValidationError):
        issue = exc.errors()[0]
        return f"{'.'.join(str(p) for p in issue.get('loc', ()))}: {issue.get('msg', 'invalid')}"
    return str(exc)


@router.post("/models/{model_id}/trials")
async def queue_trial(request: Request, model_id: str) -> Response:
    """The one form that writes: queue a trial of this model (needs the token when one is set)."""
    who = access.viewer(request)
    if not who.can_read:
        return _login_redirect(request)
    try:
        mid = _id("model", model_id)
        form = await access.read_form(request)
        access.check_csrf(who, form)
        access.check_write(who)
        body = TrialIn.model_validate(
            {
                "model_id": mid,
                "start": form.get("start", ""),
                "goal": form.get("goal", ""),
                "structure": form.get("structure", ""),
                "servo_mode": form.get("servo_mode", "probe-gn"),
                "seed": _int("seed", form.get("seed"), 0, 0, 2**32 - 1),
            }
        )
        now = await now_utc(request)
        sessions = _sessions(request)

        def create() -> int:
            with sessions.write.begin() as session:
                return ops.create_trial(session, _cache(request), body, now).id

        async with write_gate(sessions):
            trial_id = await run_in_threadpool(create)
    except FAILURES as exc:
        return _failure(request, who, exc)
    return RedirectResponse(f"/ui/trials/{trial_id}", status_code=303)


@router.get("/models/{model_id}/aspects/{aspect}/image.png")
async def aspect_image(request: Request, model_id: str, aspect: str) -> Response:
    def build(_who: Viewer) -> Response:
        mid = _id("model", model_id)

        def png(session: Any) -> bytes:
            row = repo.get_aspect(repo.get_model(session, mid), aspect)
            return bytes(repo.get_observation(session, row).rgb_png)

        return _png(_in_read(request, png))

    return await _read(request, build)


PRIVATE_CACHE = "private, max-age=60"


def _png(data: bytes) -> Response:
    return Response(data, media_type="image/png", headers={"Cache-Control": PRIVATE_CACHE})


# --- trials -----------------------------------------------------------------------------------


@router.get("/trials")
async def trials_page(
    request: Request,
    status: str | None = None,
    model_id: str | None = None,
    offset: str | None = None,
) -> Response:
    def build(who: Viewer) -> Response:
        chosen = _choice("status", status, STATUSES)
        mid = None if not model_id else _id("model", model_id)
        start = _int("offset", offset, 0)

        def read(session: Any) -> Any:
            rows, total = queries.trials(session, chosen, mid, PAGE_SIZE, start)
            return rows, total, queries.model_names(session)

        rows, total, names = _in_read(request, read)
        return render.page(
            request, who, "trials.html", trials=rows, total=total, offset=start, size=PAGE_SIZE,
            status=chosen or "", model_id=mid, statuses=STATUSES, model_names=names,
        )  # fmt: skip

    return await _read(request, build)


@router.get("/trials/{trial_id}")
async def trial_page(request: Request, trial_id: str) -> Response:
    def build(who: Viewer) -> Response:
        tid = _id("trial", trial_id)
        return render.page(
            request, who, "trial.html", t=_in_read(request, lambda s: views.trial_view(s, tid))
        )

    return await _read(request, build)


@router.get("/trials/{trial_id}/images/{name}.png")
async def trial_image(request: Request, trial_id: str, name: str) -> Response:
    def build(_who: Viewer) -> Response:
        tid = _id("trial", trial_id)
        return _png(_in_read(request, lambda s: bytes(repo.get_trial_image(s, tid, name))))

    return await _read(request, build)


@router.get("/trials/{trial_id}/video")
async def trial_video(request: Request, trial_id: str) -> Response:
    def build(_who: Viewer) -> Response:
        tid = _id("trial", trial_id)
        media_type, data = _in_read(request, lambda s: repo.get_trial_video(s, tid))
        return Response(data, media_type=media_type, headers={"Cache-Control": PRIVATE_CACHE})

    return await _read(request, build)


# --- experiments ------------------------------------------------------------------------------


@router.get("/experiments")
async def experiments_page(request: Request, offset: str | None = None) -> Response:
    def build(who: Viewer) -> Response:
        start = _int("offset", offset, 0)

        def read(session: Any) -> Any:
            rows, total = xrepo.list_experiments(session, PAGE_SIZE, start)
            return [(r, xops.progress(session, r)) for r in rows], total

        rows, total = _in_read(request, read)
        return render.page(
            request, who, "experiments.html", rows=rows, total=total, offset=start, size=PAGE_SIZE
        )

    return await _read(request, build)


async def _complete_if_finished(request: Request, experiment_id: int) -> None:
    """As GET /experiments/{id} does: the first look after the last trial died completes it."""
    sessions = _sessions(request)

    def due() -> bool:
        with sessions.read.begin() as session:
            row = xrepo.get_experiment(session, experiment_id)
            return row.status == ExperimentStatus.RUNNING and (
                xops.progress(session, row).finished >= row.cases_total
            )

    if not await run_in_threadpool(due):
        return
    now = await now_utc(request)

    def complete() -> None:
        with sessions.write.begin() as session:
            xops.complete_if_finished(session, xrepo.get_experiment(session, experiment_id), now)

    async with write_gate(sessions):
        await run_in_threadpool(complete)


@router.get("/experiments/{experiment_id}")
async def experiment_page(request: Request, experiment_id: str) -> Response:
    if _needs_bounce(request):
        return render.bounce(request)
    who = access.viewer(request)
    if not who.can_read:
        return _login_redirect(request)
    try:
        eid = _id("experiment", experiment_id)
        await _complete_if_finished(request, eid)
        view = await run_in_threadpool(
            _in_read, request, lambda s: views.experiment_view(s, eid, _facts(request))
        )
    except FAILURES as exc:
        return _failure(request, who, exc)
    return render.page(request, who, "experiment.html", x=view)


@router.get("/experiments/{experiment_id}/progress.json")
async def experiment_progress(request: Request, experiment_id: str) -> Response:
    """What the experiment page polls while it runs."""
    who = access.viewer(request)
    if not who.can_read:
        return JSONResponse({"detail": "log in first"}, status_code=401)
    try:
        eid = _id("experiment", experiment_id)
        await _complete_if_finished(request, eid)
        body = await run_in_threadpool(
            _in_read, request, lambda s: views.experiment_progress(s, eid, _facts(request))
        )
    except (UiDenied, NotFound) as exc:
        return JSONResponse({"detail": str(exc)}, status_code=404)
    return JSONResponse(body, headers={"Cache-Control": "no-store"})


@router.get("/experiments/{experiment_id}/plots/{name}.png")
async def experiment_plot(request: Request, experiment_id: str, name: str) -> Response:
    def build(_who: Viewer) -> Response:
        eid = _id("experiment", experiment_id)

        def png(session: Any) -> bytes:
            row = xrepo.get_experiment(session, eid)
            finished = xops.progress(session, row).finished
            return xops.plot_png(row, name, finished, plot_cache(request))

        return _png(_in_read(request, png))

    return await _read(request, build)


# Last: any other path under /ui is a 404 page, not the API's JSON.
@router.get("/{rest:path}")
async def unknown_page(request: Request, rest: str) -> Response:
    who = access.viewer(request)
    message = NOT_FOUND.format(kind="page", value="/ui/" + rest)
    return render.page(request, who, "error.html", 404, status=404, message=message)

"""Who is looking: what the request's session may read and write, and the checks on forms.

With ATG_API_TOKEN unset everyone may read and write (as over REST). With it set, a session that
gave the token may do both; any other only reads, and only when ATG_OPEN_READS=true.
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass
from urllib.parse import parse_qsl

from fastapi import Request, Response

from service.settings import Settings
from service.ui import session as sess
from service.ui.guard import LiveSessions, LoginThrottle

MAX_FORM_BYTES = 64 * 1024


class UiDenied(Exception):
    """A request the view refuses: rendered as a page with this status and message."""

    def __init__(self, status_code: int, message: str) -> None:
        super().__init__(message)
        self.status_code = status_code
        self.message = message


CSRF_FAILED = "the form's CSRF token does not match this session: reload the page and try again"
WRITE_NEEDS_TOKEN = "this form writes to the service, which needs the API token: log in first"
FORM_TOO_BIG = "the form is larger than {limit} bytes"
FORM_TYPE = "a form must be sent as application/x-www-form-urlencoded"


@dataclass(frozen=True, slots=True)
class Viewer:
    session: sess.UiSession
    new_cookie: bool  # the session was made for this request: set its cookie on the response
    token_set: bool
    can_read: bool
    can_write: bool

    @property
    def csrf(self) -> str:
        return self.session.csrf


def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def _token(settings: Settings) -> str | None:
    return None if settings.api_token is None else settings.api_token.get_secret_value()


def session_key(request: Request) -> bytes:
    state = request.app.state
    key: bytes | None = getattr(state, "ui_process_key", None)
    if key is None:
        key = state.ui_process_key = secrets.token_bytes(32)
    return sess.signing_key(_token(_settings(request)), key)


def live_sessions(request: Request) -> LiveSessions:
    state = request.app.state
    live: LiveSessions | None = getattr(state, "ui_live_sessions", None)
    if live is None:
        live = state.ui_live_sessions = LiveSessions(sess.MAX_AGE_S)
    return live


def login_throttle(request: Request) -> LoginThrottle:
    state = request.app.state
    throttle: LoginThrottle | None = getattr(state, "ui_login_throttle", None)
    if throttle is None:
        throttle = state.ui_login_throttle = LoginThrottle()
    return throttle


def client_address(request: Request) -> str:
    return request.client.host if request.client is not None else "(unknown)"


def cross_site(request: Request) -> bool:
    """A request the browser says another site started (a link, a form): it carries no
    SameSite=strict cookie, which is why it must not be given a new one."""
    return request.headers.get("sec-fetch-site") == "cross-site"


def viewer(request: Request, session: sess.UiSession | None = None) -> Viewer:
    settings = _settings(request)
    new = session is not None
    if session is None:
        session = sess.decode(request.cookies.get(sess.COOKIE), session_key(request))
        # A signed login is a login only while the server holds it: logout revokes it.
        if (
            session is not None
            and session.authenticated
            and not live_sessions(request).alive(session.csrf, time.time())
        ):
            session = None
    if session is None:
        session, new = sess.new_session(), True
    if settings.api_token is None:
        return Viewer(session, new, False, True, True)
    authed = session.authenticated
    return Viewer(session, new, True, authed or settings.open_reads, authed)


def set_cookie(request: Request, response: Response, session: sess.UiSession) -> None:
    if cross_site(request):
        return  # the browser's live session cookie was withheld, not absent: keep it
    response.set_cookie(
        sess.COOKIE,
        sess.encode(session, session_key(request)),
        max_age=sess.MAX_AGE_S,
        path="/ui",
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )


async def read_form(request: Request) -> dict[str, str]:
    """The urlencoded form of a POST (the last value of each name); an empty body is {}."""
    body = await request.body()
    if not body:
        return {}
    if request.headers.get("content-type", "").split(";")[0].strip() != (
        "application/x-www-form-urlencoded"
    ):
        raise UiDenied(415, FORM_TYPE)
    if len(body) > MAX_FORM_BYTES:
        raise UiDenied(413, FORM_TOO_BIG.format(limit=MAX_FORM_BYTES))
    return dict(parse_qsl(body.decode("utf-8", "replace"), keep_blank_values=True))


def check_csrf(who: Viewer, form: dict[str, str]) -> None:
    if who.new_cookie or not sess.same_token(form.get("csrf", ""), who.csrf):
        raise UiDenied(403, CSRF_FAILED)


def check_write(who: Viewer) -> None:
    if not who.can_write:
        raise UiDenied(403, WRITE_NEEDS_TOKEN)

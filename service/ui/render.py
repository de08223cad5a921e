"""Jinja2 over the package's templates (autoescaped), and the HTML response every page uses."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from jinja2 import Environment, PackageLoader, StrictUndefined

from service.ui.access import Viewer, set_cookie

# Every asset is the service's own: the browser is told to load nothing from anywhere else.
CSP = (
    "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'"
)

ENV = Environment(
    loader=PackageLoader("service.ui", "templates"),
    autoescape=True,
    undefined=StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
)


def _cm(value_m: float | None, digits: int = 2) -> str:
    return "-" if value_m is None else f"{value_m * 100.0:.{digits}f} cm"


def _num(value: Any, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


ENV.filters["cm"] = _cm
ENV.filters["num"] = _num


def page(
    request: Request, who: Viewer, template: str, status_code: int = 200, **context: Any
) -> HTMLResponse:
    html = ENV.get_template(template).render(who=who, path=request.url.path, **context)
    response = HTMLResponse(html, status_code=status_code)
    response.headers["Content-Security-Policy"] = CSP
    response.headers["X-Content-Type-Options"] = "nosniff"
    response.headers["Referrer-Policy"] = "same-origin"
    response.headers["Cache-Control"] = "no-store"
    if who.new_cookie:
        set_cookie(request, response, who.session)
    return response


def bounce(request: Request) -> HTMLResponse:
    """A page that reloads itself at once. A navigation another site started carries no
    SameSite=strict cookie; the reload is this site's own, so the browser sends it."""
    response = HTMLResponse(
        '<!doctype html><meta charset="utf-8"><meta http-equiv="refresh" content="0">'
        "<title>atg</title><p>Loading…</p>"
    )
    response.headers["Content-Security-Policy"] = CSP
    response.headers["Cache-Control"] = "no-store"
    response.headers["Referrer-Policy"] = "same-origin"
    return response

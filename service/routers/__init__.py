"""Routers per resource. Each route: parse, call service.operations or db.repo, return a schema."""

from __future__ import annotations

from typing import Any

from fastapi import Response

from planner.contract import ErrorBody

DESCRIPTIONS = {
    400: "Bad request",
    401: "Missing bearer token",
    403: "Wrong bearer token",
    404: "Unknown id or name",
    409: "Conflict with the stored state",
    413: "Body over ATG_MAX_BODY_BYTES",
    422: "Invalid input (names the field and the valid choices)",
    503: "Database busy, or no answer within a deadline (ATG_DECISION_DEADLINE_S)",
}


def errors(
    *codes: int, extra: dict[int | str, dict[str, Any]] | None = None
) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for the error responses a route can give (all share ErrorBody)."""
    out: dict[int | str, dict[str, Any]] = dict(extra or {})
    out.update({c: {"model": ErrorBody, "description": DESCRIPTIONS[c]} for c in codes})
    return out


PNG_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {}}, "description": "A PNG image"}
}


READ = (401, 403, 404, 422)
WRITE = (400, 401, 403, 404, 409, 413, 422, 503)


def json_response(body: bytes) -> Response:
    """A 200 with an already serialised JSON body, as FastAPI would send the route's
    response_model (pydantic's JSON): hot routes serialise once, off the event loop, and skip
    FastAPI's re-validation of the response (response_model still documents it)."""
    return Response(body, media_type="application/json")

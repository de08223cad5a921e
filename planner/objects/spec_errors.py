"""SpecError, the one error of a bad object or demonstration spec, and its short messages.

A message names the file and the field and quotes at most an excerpt of the input: a spec can be
megabytes, and an error that embeds it (in a 422 or a terminal) is its own denial of service.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from planner.errors import PlannerError

#: The longest excerpt of an input, a field path or a message part quoted in an error, chars.
MAX_EXCERPT_CHARS = 80
#: At most this many further validation errors are listed after the first.
MAX_OTHER_ERRORS = 3


class SpecError(PlannerError):
    """A bad object or demonstration spec: names the file (or wire source) and the field."""

    def __init__(self, file: str, field: str, message: str) -> None:
        self.file = file
        self.field = field
        self.message = message
        super().__init__(f"{file}: {field}: {message}")


def excerpt(text: str, limit: int = MAX_EXCERPT_CHARS) -> str:
    """`text` cut to `limit` characters, saying how long it was when cut."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} chars)"


def _loc(loc: tuple[int | str, ...]) -> str:
    return excerpt(".".join(str(p) for p in loc)) or "(top level)"


def _input_excerpt(value: Any) -> str:
    # repr of a huge container is itself huge: describe containers by their size.
    if isinstance(value, dict | list | tuple):
        return f"a {type(value).__name__} of {len(value)} items"
    return excerpt(repr(value))


def spec_error_from(exc: ValidationError, file: str) -> SpecError:
    """The first of pydantic's errors as a SpecError naming `file` and the field (its loc); the
    next few are appended to the message. Inputs are quoted as short excerpts only."""
    errors = exc.errors(include_url=False)
    first = errors[0]
    message = excerpt(str(first["msg"]), 4 * MAX_EXCERPT_CHARS)
    if "input" in first and first["type"] != "missing":
        message += f" (got {_input_excerpt(first['input'])})"
    others = [
        f"{_loc(tuple(e['loc']))}: {excerpt(str(e['msg']))}"
        for e in errors[1 : 1 + MAX_OTHER_ERRORS]
    ]
    if others:
        more = len(errors) - 1 - len(others)
        message += "; also " + "; ".join(others) + (f"; and {more} more" if more else "")
    return SpecError(file, _loc(tuple(first["loc"])), message)

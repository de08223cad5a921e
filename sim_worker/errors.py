"""The sim_worker's exceptions: one root, `SimError`, so each CLI has one `except`.

Messages name the offending value and the valid choices.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class SimError(Exception):
    """Root of every error the sim_worker raises on purpose."""


class InvalidArgument(SimError):
    """A value outside what the worker accepts."""

    def __init__(self, field: str, value: object, expected: str) -> None:
        super().__init__(f"{field}: got {value!r}; expected {expected}")
        self.field = field
        self.value = value
        self.expected = expected


class UnknownChoice(SimError):
    """A name that is not one of the known ones (detector kind, controller, aspect ...)."""

    def __init__(self, field: str, value: str, known: Iterable[str], hint: str = "") -> None:
        known_sorted = sorted(known)
        message = f"{field}: unknown {value!r}; known: {', '.join(known_sorted)}"
        if hint:
            message += f" ({hint})"
        super().__init__(message)
        self.field = field
        self.value = value
        self.known = tuple(known_sorted)


class UnknownController(UnknownChoice):
    """A slide whose controller the worker does not implement."""

    def __init__(self, value: str, known: Iterable[str]) -> None:
        super().__init__("action.controller", value, known)


class SceneError(SimError):
    """The MuJoCo scene could not be loaded, rendered or driven as asked."""


class PhysicsUnstable(SceneError):
    """The simulation reached a state no physical world can be in (MuJoCo's instability warnings,
    a non-finite or absurd state): the trial's figures would be meaningless."""


class DemonstrationError(SimError):
    """A scripted demonstration did not reach a marked moment."""


class InvalidRequest(SimError):
    """A request body the client refused to send: it does not validate as the contract's model
    (the first error's field and message, not the whole input)."""

    def __init__(self, model: str, exc: Exception) -> None:
        errors: list[dict[str, Any]] = getattr(exc, "errors", list)()
        first = errors[0] if errors else {}
        field = ".".join(str(p) for p in first.get("loc", ())) or "(body)"
        super().__init__(f"{model}.{field}: {first.get('msg', exc)}")
        self.field = field


class ServiceUnavailable(SimError):
    """The service did not answer (down, refused, timed out) after the client's retries."""

    def __init__(self, url: str, detail: str) -> None:
        super().__init__(f"service at {url} is not reachable: {detail}")
        self.url = url


class ServiceRejected(SimError):
    """The service answered with an error status; `detail` is its message."""

    def __init__(self, method: str, path: str, status: int, detail: str) -> None:
        hint = ""
        if status == 401:
            hint = " (the service needs a token: pass --token or set ATG_API_TOKEN)"
        elif status == 403:
            hint = " (the token was refused: check --token / ATG_API_TOKEN)"
        super().__init__(f"{method} {path} -> {status}: {detail}{hint}")
        self.method = method
        self.path = path
        self.status = status
        self.detail = detail


class LeaseLost(SimError):
    """The service gave this worker's trial to someone else (409 on heartbeat or result)."""

    def __init__(self, trial_id: int, detail: str) -> None:
        super().__init__(f"trial {trial_id}: lease lost ({detail})")
        self.trial_id = trial_id

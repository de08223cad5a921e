"""The browser view's session: an HMAC-signed cookie holding a CSRF token and whether the user
gave the service's token. The server also holds the logged-in sessions' CSRF tokens (as their ids,
service.ui.guard.LiveSessions), so that logout revokes a cookie before it expires.

The signing key is derived from ATG_API_TOKEN, so changing the token logs everybody out. Without a
token there is nothing to log into, and a per-process random key only protects the CSRF token.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import json
import secrets
import time
from dataclasses import dataclass

COOKIE = "atg_ui"
MAX_AGE_S = 12 * 3600


@dataclass(frozen=True, slots=True)
class UiSession:
    csrf: str
    authenticated: bool
    issued_s: int


def new_session(authenticated: bool = False) -> UiSession:
    return UiSession(secrets.token_urlsafe(24), authenticated, int(time.time()))


def signing_key(api_token: str | None, process_key: bytes) -> bytes:
    if api_token is None:
        return process_key
    return hashlib.sha256(b"atg-ui-session\0" + api_token.encode()).digest()


def _sign(key: bytes, payload: bytes) -> str:
    return base64.urlsafe_b64encode(hmac.new(key, payload, hashlib.sha256).digest()).decode()


def encode(session: UiSession, key: bytes) -> str:
    payload = json.dumps(
        {"c": session.csrf, "a": session.authenticated, "t": session.issued_s},
        separators=(",", ":"),
    ).encode()
    return base64.urlsafe_b64encode(payload).decode() + "." + _sign(key, payload)


def decode(value: str | None, key: bytes, now_s: float | None = None) -> UiSession | None:
    """The session in a cookie value, or None when it is missing, forged, malformed or old."""
    if not value or value.count(".") != 1:
        return None
    body, signature = value.split(".")
    try:
        payload = base64.urlsafe_b64decode(body.encode())
    except (binascii.Error, ValueError):
        return None
    if not hmac.compare_digest(_sign(key, payload), signature):
        return None
    try:
        data = json.loads(payload)
        session = UiSession(str(data["c"]), data["a"] is True, int(data["t"]))
    except (ValueError, KeyError, TypeError):
        return None
    now_s = time.time() if now_s is None else now_s
    if not 0 <= now_s - session.issued_s <= MAX_AGE_S:
        return None
    return session


def same_token(given: str, expected: str) -> bool:
    return hmac.compare_digest(given.encode(), expected.encode())

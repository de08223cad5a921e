"""Service settings: one BaseSettings read through a cached get_settings() (env prefix ATG_)."""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict

MIB = 1024 * 1024


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ATG_", extra="ignore")

    database_url: str = "sqlite:///./atg.db"
    api_token: SecretStr | None = None
    # With a token set, reads need it too unless the operator opens them (ATG_OPEN_READS=true).
    open_reads: bool = False
    max_body_bytes: int = Field(default=16 * MIB, ge=1)
    migrate_on_start: bool = True
    model_cache_size: int = Field(default=256, ge=1)
    # Wall-time bound of one next-action decision (entropy look-ahead, POUCT), seconds, from the
    # start of the request: past it the best action so far is returned, marked `truncated`.
    # It also bounds how long a shutdown waits on a decision.
    decision_deadline_s: float = Field(default=3.0, gt=0.0, le=600.0)
    # How long SIGTERM waits for requests in flight before cancelling them, seconds.
    shutdown_grace_s: int = Field(default=5, ge=1, le=60)
    # Host headers the service answers (Starlette's TrustedHostMiddleware; others get 400): a
    # DNS-rebinding page cannot reach a service bound to loopback. A JSON list, e.g.
    # ATG_TRUSTED_HOSTS='["localhost", "127.0.0.1", "[::1]", "atg.example.org"]'; "*" allows any.
    trusted_hosts: list[str] = Field(
        default_factory=lambda: ["localhost", "127.0.0.1", "[::1]"], min_length=1
    )


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()

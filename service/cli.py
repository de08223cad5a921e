"""`atg-service serve [--host] [--port] [--database-url]` and `atg-service db upgrade`."""

from __future__ import annotations

import argparse
import gc
import os
import sys
import threading
from collections.abc import Sequence
from types import FrameType

from db import DbError, upgrade
from service.settings import Settings


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="atg-service", description="The atg planning service.")
    sub = p.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="run the HTTP service (uvicorn)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000, help="0 picks a free port")
    serve.add_argument("--database-url", default=None, help="overrides ATG_DATABASE_URL")
    serve.add_argument("--log-level", default="info")
    db = sub.add_parser("db", help="database maintenance")
    db_sub = db.add_subparsers(dest="db_command", required=True)
    up = db_sub.add_parser("upgrade", help="apply the migrations up to head")
    up.add_argument("--database-url", default=None, help="overrides ATG_DATABASE_URL")
    return p


#: After SIGTERM's grace period, this much longer before the process exits regardless.
HARD_STOP_MARGIN_S = 2.0


def _hard_stop() -> None:
    print("atg-service: still busy after the shutdown grace period; exiting", file=sys.stderr)
    os._exit(1)


def _server_class() -> type:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server with a bound on shutdown. Cancelling a sync route's task does not
        stop its thread (it runs to completion, and the interpreter waits for it at exit), so
        a timer ends the process once the grace period and HARD_STOP_MARGIN_S have passed.
        Decisions stop sooner by their own deadline (ATG_DECISION_DEADLINE_S); an abandoned
        SQLite transaction is rolled back as after a crash."""

        def handle_exit(self, sig: int, frame: FrameType | None) -> None:
            if not self.should_exit:
                grace_s = float(self.config.timeout_graceful_shutdown or 0)
                timer = threading.Timer(grace_s + HARD_STOP_MARGIN_S, _hard_stop)
                timer.daemon = True  # a clean exit does not wait for it
                timer.start()
            super().handle_exit(sig, frame)

    return Server


def _settings(database_url: str | None) -> Settings:
    settings = Settings()
    if database_url is not None:
        settings = settings.model_copy(update={"database_url": database_url})
    return settings


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        settings = _settings(args.database_url)
        if args.command == "db":
            upgrade(settings.database_url)
            print(f"database at {settings.database_url} is at head")
            return 0
        import uvicorn

        from service.app import create_app

        BoundedShutdownServer = _server_class()

        app = create_app(settings)
        # The imported libraries and the app are long-lived: keep them out of the collector's
        # full passes, which otherwise stall requests under load.
        gc.freeze()
        config = uvicorn.Config(
            app,
            host=args.host,
            port=args.port,
            log_level=args.log_level,
            access_log=False,
            # uvloop and httptools (dependencies) where installed: less CPU per request than
            # asyncio's own loop and the pure-Python h11 parser.
            loop="auto",
            http="auto",
            # SIGTERM cancels what still runs after this long (ATG_SHUTDOWN_GRACE_S).
            timeout_graceful_shutdown=settings.shutdown_grace_s,
        )
        BoundedShutdownServer(config).run()
        return 0
    except (DbError, OSError, ValueError) as exc:
        print(f"atg-service: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # sqlalchemy / alembic failures at start: no traceback for users
        if type(exc).__module__.startswith(("sqlalchemy", "alembic")):
            print(f"atg-service: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())

"""The browser view under /ui: server-rendered pages over the operations layer (issue 15)."""

from __future__ import annotations

from starlette.staticfiles import StaticFiles

from service.ui.pages import router
from service.ui.render import STATIC_DIR


def static_files() -> StaticFiles:
    return StaticFiles(directory=STATIC_DIR)


__all__ = ["router", "static_files"]

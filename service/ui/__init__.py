"""The browser view under /ui: server-rendered pages over the operations layer (issue 15)."""

from __future__ import annotations

from service.ui.pages import router
from service.ui.static import router as static_router

__all__ = ["router", "static_router"]

"""The browser view's own scripts and styles, read once at import and served from memory, so no
request ever names a file the service opens."""

from __future__ import annotations

from importlib import resources
from types import MappingProxyType

from fastapi import APIRouter
from fastapi.responses import Response

MEDIA_TYPES = MappingProxyType({".css": "text/css", ".js": "text/javascript"})


def _load() -> MappingProxyType[str, tuple[str, str]]:
    assets = {}
    for entry in resources.files("service.ui").joinpath("static").iterdir():
        suffix = "." + entry.name.rsplit(".", 1)[-1]
        if entry.is_file() and suffix in MEDIA_TYPES:
            assets[entry.name] = (entry.read_text(encoding="utf-8"), MEDIA_TYPES[suffix])
    return MappingProxyType(assets)


ASSETS = _load()

router = APIRouter(include_in_schema=False)


@router.get("/ui/static/{name}")
def static_asset(name: str) -> Response:
    if name not in ASSETS:
        return Response("not found", status_code=404, media_type="text/plain")
    text, media_type = ASSETS[name]
    return Response(
        text,
        media_type=media_type,
        headers={"Cache-Control": "max-age=3600", "X-Content-Type-Options": "nosniff"},
    )

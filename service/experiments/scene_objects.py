"""Which library object a model is of: what the worker places in the scene for it, and what an
identification is judged by."""

from __future__ import annotations

from typing import Any

from planner.objects import library_names

#: The object of a model that declares none (models posted before objects were specs).
DEFAULT_OBJECT = "screwdriver"


def declared_object(row: Any) -> str | None:
    """The library object a model row declares: its object spec's name, else its name when that
    is a library object's; None when it declares none."""
    spec = row.object
    if spec is not None and spec.get("name"):
        return str(spec["name"])
    return str(row.name) if row.name in library_names() else None


def object_of(row: Any) -> str:
    """The object the worker places for a model: the one it declares, else the screwdriver."""
    return declared_object(row) or DEFAULT_OBJECT

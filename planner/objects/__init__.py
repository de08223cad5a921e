"""Objects and demonstrations as data: pydantic specs, their wire form and the library (pure)."""

from planner.objects.library import (
    library_names,
    load_demonstration,
    load_object,
    load_pair,
)
from planner.objects.model import HEAD_VIEWPOINT, demonstrated_model, slide_actions
from planner.objects.spec import (
    DemonstrationSpec,
    InlineFile,
    ObjectSpec,
    SpecError,
    demonstration_from_wire,
    demonstration_to_wire,
    object_from_wire,
    object_to_wire,
)

__all__ = [
    "HEAD_VIEWPOINT",
    "DemonstrationSpec",
    "InlineFile",
    "ObjectSpec",
    "SpecError",
    "demonstrated_model",
    "demonstration_from_wire",
    "demonstration_to_wire",
    "library_names",
    "load_demonstration",
    "load_object",
    "load_pair",
    "object_from_wire",
    "object_to_wire",
    "slide_actions",
]

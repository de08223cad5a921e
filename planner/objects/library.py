"""The object library (planner/objects/library/<name>/{object.yaml, demo.yaml, mesh files}) and
loading specs from YAML files.

A spec file names its mesh or texture image by a file name beside it; loading reads and inlines
the file (planner.objects.spec.InlineFile), so the loaded spec no longer depends on the
directory. Every bad spec raises SpecError naming the file and the field.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from planner.objects.spec import (
    MAX_FILE_BYTES,
    DemonstrationSpec,
    InlineFile,
    ObjectSpec,
    SpecError,
    spec_error_from,
)

OBJECT_FILE = "object.yaml"
DEMO_FILE = "demo.yaml"


def _library_root() -> Path:
    return Path(str(resources.files("planner.objects").joinpath("library")))


@lru_cache(maxsize=1)
def library_names() -> tuple[str, ...]:
    """The library's object names, sorted."""
    root = _library_root()
    return tuple(sorted(p.name for p in root.iterdir() if (p / OBJECT_FILE).is_file()))


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(str(path), "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(str(path), "(file)", f"cannot read it: {exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError(str(path), "(file)", f"not valid YAML: {exc}") from None


def _inline(path: Path, field: str, value: Any) -> Any:
    """A file name beside the spec -> its InlineFile form; anything else is left to pydantic."""
    if not isinstance(value, str):
        return value
    name = Path(value)
    if name.name != value:
        raise SpecError(str(path), field, f"{value!r}: name a file beside the spec, no directories")
    target = path.parent / value
    if not target.is_file():
        raise SpecError(str(path), field, f"no such file {value!r} beside the spec ({target})")
    data = target.read_bytes()
    if len(data) > MAX_FILE_BYTES:
        raise SpecError(str(path), field, f"{value} is {len(data)} bytes; at most {MAX_FILE_BYTES}")
    return InlineFile.of(value, data).model_dump()


def _resolve(name_or_path: str | Path, file_name: str) -> Path:
    text = str(name_or_path)
    if text in library_names():
        return _library_root() / text / file_name
    path = Path(text)
    return path / file_name if path.is_dir() else path


def load_object(name_or_path: str | Path) -> ObjectSpec:
    """A library object by name, or an object spec file (or a directory holding object.yaml)."""
    path = _resolve(name_or_path, OBJECT_FILE)
    raw = _read_yaml(path)
    if not isinstance(raw, dict):
        raise SpecError(str(path), "(top level)", "an object spec is a mapping of fields")
    raw = dict(raw)
    parts = raw.get("parts")
    if isinstance(parts, list):
        raw["parts"] = [
            {**p, "mesh": _inline(path, f"parts.{i}.mesh", p["mesh"])}
            if isinstance(p, dict) and "mesh" in p
            else p
            for i, p in enumerate(parts)
        ]
    textures = raw.get("textures")
    if isinstance(textures, dict):
        raw["textures"] = {
            k: {**t, "image": _inline(path, f"textures.{k}.image", t["image"])}
            if isinstance(t, dict) and "image" in t
            else t
            for k, t in textures.items()
        }
    try:
        return ObjectSpec.model_validate(raw)
    except ValidationError as exc:
        raise spec_error_from(exc, str(path)) from None


def load_demonstration(name_or_path: str | Path) -> DemonstrationSpec:
    """A library object's demonstration by the object's name, or a demonstration spec file (or
    a directory holding demo.yaml)."""
    path = _resolve(name_or_path, DEMO_FILE)
    raw = _read_yaml(path)
    if not isinstance(raw, dict):
        raise SpecError(str(path), "(top level)", "a demonstration spec is a mapping of fields")
    try:
        return DemonstrationSpec.model_validate(raw)
    except ValidationError as exc:
        raise spec_error_from(exc, str(path)) from None


def load_pair(
    name_or_path: str | Path, demo: str | Path | None = None
) -> tuple[ObjectSpec, DemonstrationSpec]:
    """An object and its demonstration: `demo` when given, else the demo.yaml beside the object
    spec (a library object's own)."""
    obj = load_object(name_or_path)
    if demo is None:
        path = _resolve(name_or_path, OBJECT_FILE)
        demo = path.parent / DEMO_FILE
    return obj, load_demonstration(demo)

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

from pydantic import ValidationError

from planner.objects.bounded_yaml import MAX_SPEC_BYTES, load_bounded
from planner.objects.spec import (
    MAX_FILE_BYTES,
    DemonstrationSpec,
    InlineFile,
    ObjectSpec,
    SpecError,
    spec_error_from,
)
from planner.objects.spec_errors import excerpt

OBJECT_FILE = "object.yaml"
DEMO_FILE = "demo.yaml"


def _library_root() -> Path:
    return Path(str(resources.files("planner.objects").joinpath("library")))


@lru_cache(maxsize=1)
def library_names() -> tuple[str, ...]:
    """The library's object names, sorted."""
    root = _library_root()
    return tuple(sorted(p.name for p in root.iterdir() if (p / OBJECT_FILE).is_file()))


def _read_capped(path: Path, limit: int) -> bytes | None:
    """The bytes of a regular file, or None when it holds more than `limit` (read no further)."""
    with path.open("rb") as f:
        data = f.read(limit + 1)
    return None if len(data) > limit else data


def _read_yaml(path: Path) -> Any:
    try:
        if not path.is_file():
            raise FileNotFoundError(path)
        data = _read_capped(path, MAX_SPEC_BYTES)
        if data is None:
            raise SpecError(str(path), "(file)", f"a spec file is at most {MAX_SPEC_BYTES} bytes")
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise SpecError(str(path), "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(str(path), "(file)", f"cannot read it: {excerpt(str(exc))}") from None
    return load_bounded(text, str(path))


def _inline(path: Path, field: str, value: Any) -> Any:
    """A file name beside the spec -> its InlineFile form; anything else is left to pydantic.
    The file must resolve inside the spec's directory after following symlinks."""
    if not isinstance(value, str):
        return value
    shown = excerpt(value)
    name = Path(value)
    if name.name != value:
        raise SpecError(str(path), field, f"{shown!r}: name a file beside the spec, no directories")
    folder = path.parent.resolve()
    target = (path.parent / value).resolve()
    if target.parent != folder:
        raise SpecError(
            str(path), field, f"{shown!r} is a link to a file outside the spec's directory"
        )
    if not target.is_file():
        raise SpecError(str(path), field, f"no such file {shown!r} beside the spec")
    data = _read_capped(target, MAX_FILE_BYTES)
    if data is None:
        raise SpecError(str(path), field, f"{shown} is over {MAX_FILE_BYTES} bytes")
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

"""A bounded YAML loader for spec files: no aliases, capped size, depth and node count.

YAML aliases let a 1.3 KB file expand to gigabytes ("billion laughs"), and PyYAML's composer
recurses once per level, so 50,000 nested brackets end in a RecursionError. A spec needs neither:
the file's events are walked first (PyYAML's parser is iterative, so this costs little and stops
at the first problem), and only a file within the bounds is composed. Every refusal is a
SpecError naming the file and the field where the problem starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from planner.objects.spec_errors import SpecError, excerpt

#: The largest spec file, bytes (the library's largest is under 4 KB).
MAX_SPEC_BYTES = 64 * 1024
#: The deepest nesting of mappings and sequences (the specs use 5 levels).
MAX_DEPTH = 32
#: The most nodes (scalars, mappings, sequences) in one file.
MAX_NODES = 20_000

# yaml.safe_load's own loader, so that a spec within the bounds loads exactly as before.
_Loader = yaml.SafeLoader


@dataclass(slots=True)
class _Frame:
    """An open mapping or sequence: its label in the path and where its next node goes."""

    label: str
    is_map: bool
    position: int = 0  # a sequence: the next item's index; a mapping: 0 key next, 1 value next
    key: str = "?"


def _path(stack: list[_Frame], label: str | None) -> str:
    parts = [f.label for f in stack[1:]] + ([label] if label is not None else [])
    return excerpt(".".join(parts), 120) or "(top level)"


def _label(stack: list[_Frame], event: yaml.Event) -> str | None:
    """This node's label in the path, or None when it is a mapping's key (or the root)."""
    if not stack:
        return None
    parent = stack[-1]
    if not parent.is_map:
        return str(parent.position)
    if parent.position == 0:
        if isinstance(event, yaml.ScalarEvent):
            parent.key = excerpt(str(event.value), 40)
        return None
    return parent.key


def _done(stack: list[_Frame]) -> None:
    """A node ended: its parent moves on to its next key, value or item."""
    if stack:
        parent = stack[-1]
        parent.position = 1 - parent.position if parent.is_map else parent.position + 1


def check_events(text: str, file: str) -> None:
    """Raise SpecError at the first alias, the first node deeper than MAX_DEPTH, or once the
    file has more than MAX_NODES nodes; syntax errors are left to the loader."""
    stack: list[_Frame] = []
    nodes = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.CollectionEndEvent):
            stack.pop()
            _done(stack)
            continue
        if not isinstance(event, yaml.NodeEvent):
            continue
        label = _label(stack, event)
        nodes += 1
        if nodes > MAX_NODES:
            raise SpecError(file, _path(stack, label), f"more than {MAX_NODES} YAML nodes")
        if isinstance(event, yaml.AliasEvent):
            raise SpecError(
                file, _path(stack, label), "YAML aliases (*name) are not allowed in a spec"
            )
        if isinstance(event, yaml.CollectionStartEvent):
            if len(stack) >= MAX_DEPTH:
                raise SpecError(file, _path(stack, label), f"nested deeper than {MAX_DEPTH} levels")
            own = label if label is not None else "(key)" if stack else ""
            stack.append(_Frame(own, isinstance(event, yaml.MappingStartEvent)))
            continue
        _done(stack)  # a scalar


def load_bounded(text: str, file: str) -> Any:
    """The YAML document in `text` (a spec file named `file`), within the bounds above.
    Tags other than YAML's own are refused, as by yaml.safe_load."""
    size = len(text.encode("utf-8"))
    if size > MAX_SPEC_BYTES:
        raise SpecError(file, "(file)", f"{size} bytes; a spec file is at most {MAX_SPEC_BYTES}")
    try:
        check_events(text, file)
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise SpecError(file, "(file)", f"not valid YAML: {excerpt(str(exc), 300)}") from None

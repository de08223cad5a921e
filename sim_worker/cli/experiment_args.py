"""The `atg-worker experiment` flags that take a list: servo modes, grid half-ranges and the
grid sizes a profile's grids get (each refusal names the flag and the valid choices)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from planner import ServoMode
from planner.enums import ProfileName
from sim_worker.errors import InvalidArgument
from sim_worker.experiments.submit import POST_SLIDE, ROA_ASPECTS, ROA_NOISE_KINDS


def parse_half_ranges(items: Sequence[str] | None) -> dict[str, float]:
    """['hand-beside-tool=0.12', 'pregrasp/object=0.04'] ->
    {'hand-beside-tool': 0.12, 'pregrasp/object': 0.04}."""
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        aspect, slash, noise = key.partition("/")
        try:
            if not sep or aspect not in ROA_ASPECTS or (slash and noise not in ROA_NOISE_KINDS):
                raise ValueError
            metres = float(value)
            if not (math.isfinite(metres) and metres > 0.0):
                raise ValueError
            out[key] = metres
        except ValueError:
            raise InvalidArgument(
                "--half-range",
                item,
                "ASPECT[/NOISE]=METRES (> 0) with ASPECT one of "
                + ", ".join(ROA_ASPECTS)
                + " and NOISE one of "
                + ", ".join(ROA_NOISE_KINDS),
            ) from None
    return out


def parse_modes(text: str) -> list[ServoMode]:
    """'probe-gn,paper' -> [ServoMode.PROBE_GN, ServoMode.PAPER]."""
    modes = []
    for m in (m for m in text.split(",") if m):
        try:
            modes.append(ServoMode(m))
        except ValueError:
            raise InvalidArgument(
                "--modes", m, "a comma-separated list of " + ", ".join(s.value for s in ServoMode)
            ) from None
    return modes


def grid_sizes_for(
    profile: str, realistic_grid_size: int, post_slide_grid_size: int
) -> dict[str, int]:
    """Cells per side per noise kind of a probe-gn profile's grids, where they differ from
    --grid-size: every realistic grid, and the post-slide grids of every profile (the smaller
    of the two when both apply)."""
    sizes: dict[str, int] = {POST_SLIDE: post_slide_grid_size}
    if profile == ProfileName.REALISTIC:
        sizes = {noise: realistic_grid_size for noise in ROA_NOISE_KINDS}
        sizes[POST_SLIDE] = min(realistic_grid_size, post_slide_grid_size)
    return sizes

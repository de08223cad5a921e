"""The cases of the paper's experiments (section 5), as plain data: pure functions, no I/O.

- Region of attraction (Figures 7-9): a grid_size x grid_size grid of X-Y offsets spanning
  [-half_range_m, half_range_m]², row-major with y slowest (row i is y, column j is x), added
  either to the hand relative to the object (noise "relative": the trial's start_offset_m) or to
  the object position (noise "object": object_offset_m), or to the slide into the aspect from
  its predecessor (noise "post-slide": slide_offsets_m of that slide). One trial per cell.
- Convergence (Figure 10, Table 1): the slide-1 magnitudes x slide-2 magnitudes x `directions`
  uniformly spread directions (both slides of a case pushed the same way), each run with every
  structure on the same trial seed.
The design's constants live in planner.paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.enums import ProfileName, RoaNoise
from planner.paper import (
    CONVERGENCE_STRUCTURES,
    PAPER_DIRECTIONS,
    PAPER_SLIDE1_MAGNITUDES_M,
    PAPER_SLIDE2_MAGNITUDES_M,
    grid_axis_m,
)


def roa_cases(half_range_m: float, grid_size: int) -> list[dict[str, Any]]:
    """One case per grid cell: {"row", "col", "dx_m", "dy_m"}, row-major with y slowest."""
    axis = grid_axis_m(half_range_m, grid_size)
    return [
        {"row": i, "col": j, "dx_m": float(axis[j]), "dy_m": float(axis[i])}
        for i in range(grid_size)
        for j in range(grid_size)
    ]


def roa_trial_noise(
    case: dict[str, Any],
    noise: RoaNoise,
    profile: ProfileName = ProfileName.IDEAL,
    slide: str | None = None,
) -> dict[str, Any]:
    """The trial noise of one region-of-attraction case (docs/contract.md's Noise) in the noise
    profile `profile`; `slide` is the slide into the aspect (noise "post-slide" only)."""
    xy = [case["dx_m"], case["dy_m"]]
    zero = [0.0, 0.0]
    if noise == RoaNoise.POST_SLIDE and slide is None:
        raise ValueError("post-slide noise needs the slide into the aspect")
    return {
        "profile": profile,
        "slide_offsets_m": {slide: xy}
        if noise == RoaNoise.POST_SLIDE and slide is not None
        else {},
        "object_offset_m": xy if noise == RoaNoise.OBJECT else zero,
        "start_offset_m": xy if noise == RoaNoise.RELATIVE else zero,
    }


def convergence_cases(
    slide1_magnitudes_m: Sequence[float] = PAPER_SLIDE1_MAGNITUDES_M,
    slide2_magnitudes_m: Sequence[float] = PAPER_SLIDE2_MAGNITUDES_M,
    directions: int = PAPER_DIRECTIONS,
    phase_rad: float = 0.0,
    structures: Sequence[str] = CONVERGENCE_STRUCTURES,
) -> list[dict[str, Any]]:
    """Every (magnitude 1, magnitude 2, direction) case once per structure, interleaved so that
    case k of every structure is adjacent: {"case", "structure", "slide1_xy_m", "slide2_xy_m",
    "slide1_magnitude_m", "slide2_magnitude_m", "direction_rad"}."""
    out: list[dict[str, Any]] = []
    k = 0
    for m1 in slide1_magnitudes_m:
        for m2 in slide2_magnitudes_m:
            for d in range(directions):
                angle = phase_rad + 2.0 * np.pi * d / directions
                unit = np.array([np.cos(angle), np.sin(angle)])
                for structure in structures:
                    out.append(
                        {
                            "case": k,
                            "structure": structure,
                            "slide1_xy_m": [float(v) for v in m1 * unit],
                            "slide2_xy_m": [float(v) for v in m2 * unit],
                            "slide1_magnitude_m": float(m1),
                            "slide2_magnitude_m": float(m2),
                            "direction_rad": float(angle),
                        }
                    )
                k += 1
    return out


def convergence_trial_noise(
    case: dict[str, Any], slide_actions: Sequence[str], profile: ProfileName = ProfileName.IDEAL
) -> dict[str, Any]:
    """The trial noise of one convergence case in the noise profile `profile`: slide_actions
    are the plan's two slides."""
    first, second = slide_actions
    return {
        "profile": profile,
        "slide_offsets_m": {first: case["slide1_xy_m"], second: case["slide2_xy_m"]},
        "object_offset_m": [0.0, 0.0],
        "start_offset_m": [0.0, 0.0],
    }

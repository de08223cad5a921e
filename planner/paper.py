"""The paper's experiment design and published figures (section 5), as constants: one source.

- Convergence test (Figure 10, Table 1), kinematic noise: every slide-1 magnitude x every
  slide-2 magnitude x `PAPER_DIRECTIONS` uniformly spread directions (both slides of a case
  pushed the same way, angle phase + 2πk/directions): 3 x 3 x 8 = 72 cases.
- Region of attraction (Figures 7-9): a `PAPER_GRID_SIZE` x `PAPER_GRID_SIZE` grid of X-Y offsets
  spanning [-half_range_m, half_range_m]², row-major with y slowest, added either to the hand
  relative to the object ("relative") or to the object position ("object").
  A third kind, "post-slide", is this project's: the offset is added to the slide into the
  aspect from its predecessor (a funnel-slide-funnel trial), the error a slide really leaves.
- The paper's published figures (Table 1, convergence rates, radii) and this project's targets.
- False convergence (evaluation only): a funnel whose ε-test passed but whose hand ended
  farther than the aspect's bound from its demonstrated pose (ground truth).
Pure: numpy only.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from planner.enums import RoaNoise
from planner.model import Structure

#: A funnel's iteration cap, as in the paper's experiments (a trial may set its own).
DEFAULT_MAX_ITERATIONS = 1000

#: Kinematic noise of the convergence test: offset lengths added to each slide's target, m.
PAPER_SLIDE1_MAGNITUDES_M = (0.005, 0.010, 0.015)
PAPER_SLIDE2_MAGNITUDES_M = (0.001, 0.002, 0.003)
PAPER_DIRECTIONS = 8
#: Every structure the convergence test compares, funnel-slide-funnel first.
CONVERGENCE_STRUCTURES = (Structure.FUNNEL_SLIDE_FUNNEL, Structure.SLIDE_SLIDE)

#: Region-of-attraction grid: cells per side, and where the offset goes.
PAPER_GRID_SIZE = 17
ROA_NOISE_KINDS: tuple[RoaNoise, ...] = tuple(RoaNoise)
#: Grid half-ranges that show the edge of each aspect's region in our scene, m.
DEFAULT_HALF_RANGE_M = MappingProxyType({"hand-beside-tool": 0.06, "pregrasp": 0.06})

#: The paper's regions of attraction (relative noise), which are also this project's targets, m.
PAPER_ROA_RADIUS_M = MappingProxyType({"hand-beside-tool": 0.015, "pregrasp": 0.005})
#: Table 1: mean final hand X-Y error against the demonstrated pregrasp, cm, over all trials
#: ("complete") and over converged trials only.
PAPER_TABLE1_CM: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {
        Structure.SLIDE_SLIDE: MappingProxyType({"complete": 2.24, "converged": 2.06}),
        Structure.FUNNEL_SLIDE_FUNNEL: MappingProxyType({"complete": 0.99, "converged": 0.75}),
    }
)
#: The paper's funnel convergence rates of funnel-slide-funnel, per funnel aspect.
PAPER_CONVERGENCE = MappingProxyType({"hand-beside-tool": 1.0, "pregrasp": 0.875})
#: Table 1's error reduction of funnel-slide-funnel over slide-slide, percent.
PAPER_REDUCTION_PCT = 55.8
#: This project's targets for the convergence test in our scene.
TARGETS = MappingProxyType(
    {
        "convergence_pregrasp_min": 0.95,
        "convergence_beside_min": 1.0,
        "fsf_complete_error_max_cm": 0.5,
        "reduction_min_pct": 70.0,
    }
)


#: Ground-truth 3-D distance from the demonstrated pose beyond which a converged funnel is a
#: false convergence, per aspect, m.
FALSE_CONVERGENCE_BOUND_M = MappingProxyType({"hand-beside-tool": 0.01, "pregrasp": 0.005})
#: The bound of any other aspect, m.
DEFAULT_FALSE_CONVERGENCE_BOUND_M = 0.01


#: A start set-up that moved the tool further than this (cm, twice the stand socket's 0.5 mm
#: clearance) or pressed on anything harder than this (N) did not reach a state of the grid
#: (the hand relative to a tool at rest).
START_SETUP_TOOL_DISPLACEMENT_MAX_CM = 0.1
START_SETUP_CONTACT_FORCE_MAX_N = 5.0
#: How a trial's failure reason starts when its start state could not be set up physically
#: (the set-up moved the tool or collided); its result also says `start_unreachable: true`.
START_UNREACHABLE = "start not reachable: "


def false_convergence_bound_m(aspect: str) -> float:
    """The aspect's false-convergence bound, m (FALSE_CONVERGENCE_BOUND_M, else 0.01)."""
    return FALSE_CONVERGENCE_BOUND_M.get(aspect, DEFAULT_FALSE_CONVERGENCE_BOUND_M)


def default_half_range_m(aspect: str, roa_radius_m: float) -> float:
    """An aspect's grid half-range, m: the tuned default, else four times its stored radius."""
    if aspect in DEFAULT_HALF_RANGE_M:
        return DEFAULT_HALF_RANGE_M[aspect]
    return 4.0 * roa_radius_m if roa_radius_m > 0.0 else 0.02


def grid_axis_m(half_range_m: float, grid_size: int) -> np.ndarray:
    """The grid's offsets along one axis (grid_size,) m; a single cell sits at 0."""
    if grid_size == 1:
        return np.zeros(1)
    return np.linspace(-half_range_m, half_range_m, grid_size)


def cell_spacing_m(half_range_m: float, grid_size: int) -> float:
    """Distance between neighbouring cell centres, m (a single cell spans the whole square)."""
    if grid_size == 1:
        return 2.0 * half_range_m
    return 2.0 * half_range_m / (grid_size - 1)

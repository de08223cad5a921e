"""What an inspection sees of a lifted object, and how well it fits each candidate (pure maths).

The `inspect` action (sim_worker/actions/inspect.py) turns the lifted object in front of the
head camera and reads, at each turn, the part the stand hides (a tool's tip) or an upright
tin's foot with its label: the band's visible width across the camera's view, and its colour
as chromaticity (each channel's share of the sum, so a brighter or dimmer light cancels). A
candidate's signature is what its demonstration read; the log-likelihood of a reading under it
is Gaussian in each difference, with spreads measured across trials (decision 0048).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from planner.errors import InvalidValue

#: The spreads of one view's reading across trials under the realistic profile (decision 0048):
#: the width's σ from the depth's lateral noise at half a metre (a pixel is about a millimetre),
#: the chromaticity's from the lighting and RGB noise.
WIDTH_SIGMA_M = 0.001
CHROMA_SIGMA = 0.02


@dataclass(frozen=True, slots=True)
class BandView:
    """One turn's reading of the band: its width across the view (m; 0 when the band showed
    too few points to measure, as a needle thinner than a pixel does), its chromaticity
    (r, g, b) summing to 1 (None when not measured), and how many points it had."""

    width_m: float
    chroma: tuple[float, float, float] | None
    points: int


@dataclass(frozen=True, slots=True)
class Signature:
    """An inspection's views, one per turn of the hand (radians about the vertical, relative
    to the grasp), in the order they were taken."""

    turns_rad: tuple[float, ...]
    views: tuple[BandView, ...]

    def __post_init__(self) -> None:
        if len(self.turns_rad) != len(self.views):
            raise InvalidValue(
                "views", f"{len(self.views)} views", f"one per turn ({len(self.turns_rad)})"
            )


def view_log_likelihood(
    seen: BandView,
    stored: BandView,
    width_sigma_m: float = WIDTH_SIGMA_M,
    chroma_sigma: float = CHROMA_SIGMA,
) -> float:
    """log p(seen | stored) up to a constant shared by every candidate: Gaussian in the width
    and in each chromaticity channel; the colour counts only when both views measured it."""
    if width_sigma_m <= 0.0 or chroma_sigma <= 0.0:
        raise InvalidValue("width_sigma_m, chroma_sigma", (width_sigma_m, chroma_sigma), "> 0")
    total = -0.5 * ((seen.width_m - stored.width_m) / width_sigma_m) ** 2
    if seen.chroma is not None and stored.chroma is not None:
        total -= 0.5 * sum(
            ((a - b) / chroma_sigma) ** 2 for a, b in zip(seen.chroma, stored.chroma, strict=True)
        )
    return total


def signature_log_likelihood(seen: Signature, stored: Signature) -> float:
    """log p(seen | stored): the views' log-likelihoods summed (independent readings at the
    same turns; InvalidValue when the turns differ)."""
    if not _same_turns(seen.turns_rad, stored.turns_rad):
        raise InvalidValue(
            "turns_rad", list(seen.turns_rad), f"the stored {list(stored.turns_rad)}"
        )
    return sum(view_log_likelihood(a, b) for a, b in zip(seen.views, stored.views, strict=True))


def posterior(seen: Signature, candidates: Mapping[str, Signature]) -> dict[str, float]:
    """{candidate: probability} of a reading under a uniform prior over `candidates`."""
    if not candidates:
        raise InvalidValue("candidates", {}, "at least one signature")
    logs = {name: signature_log_likelihood(seen, sig) for name, sig in candidates.items()}
    top = max(logs.values())
    weights = {name: math.exp(v - top) for name, v in logs.items()}
    total = sum(weights.values())
    return {name: w / total for name, w in weights.items()}


def _same_turns(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and all(abs(x - y) < 1e-9 for x, y in zip(a, b, strict=True))

"""What an inspection sees of a lifted object, and how well it fits each candidate (pure maths).

The `inspect` action (sim_worker/actions/inspect.py) turns the lifted object in front of the
head camera and reads, at each turn, the part the stand hides (a tool's tip) or an upright
tin's foot with its label: the band's visible width across the camera's view, and its colour
as chromaticity (each channel's share of the sum, so a brighter or dimmer light cancels). A
candidate's signature is what its demonstration read; the log-likelihood of a reading under it
is Gaussian in each difference, with spreads measured across trials (decision 0048).

On the wire a model's signature is its inspect action's parameters (decision 0050): per turn i,
`turn_i_rad` (what the controller turns the hand by), `width_i_m`, `points_i` and, when the
colour was measured, `chroma_i_r`, `chroma_i_g`, `chroma_i_b` (what it read there).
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


#: The widest band a reading can give, m: twice BAND_RADIUS_M of the controller (a tin's 4 cm
#: half-diagonal each side of its axis), rounded up; a wider value is no reading.
MAX_WIDTH_M = 0.1
#: How far a chromaticity may sum from 1 (its channels are rounded by JSON's decimal floats).
CHROMA_SUM_TOLERANCE = 1e-6
CHANNELS = ("r", "g", "b")


def signature_parameters(signature: Signature) -> dict[str, float]:
    """The signature as an inspect action's parameters (the module docstring's keys)."""
    out: dict[str, float] = {}
    for i, (turn, view) in enumerate(zip(signature.turns_rad, signature.views, strict=True)):
        out[f"turn_{i}_rad"] = float(turn)
        out[f"width_{i}_m"] = float(view.width_m)
        out[f"points_{i}"] = float(view.points)
        if view.chroma is not None:
            for channel, value in zip(CHANNELS, view.chroma, strict=True):
                out[f"chroma_{i}_{channel}"] = float(value)
    return out


def signature_from_parameters(parameters: Mapping[str, float]) -> Signature:
    """The signature an inspect action's parameters carry; InvalidValue naming the first bad
    parameter (an unknown or missing key, a width outside [0, MAX_WIDTH_M], a chromaticity
    outside [0, 1] or not summing to 1, a negative or fractional point count)."""
    turns = sum(1 for key in parameters if key.startswith("turn_"))
    if turns == 0:
        raise InvalidValue("parameters", dict(parameters), "turn_0_rad, width_0_m, points_0 ...")
    known = {f"{k}_{i}{u}" for i in range(turns) for k, u in _KEYS} | {
        f"chroma_{i}_{c}" for i in range(turns) for c in CHANNELS
    }
    for key in parameters:
        if key not in known:
            raise InvalidValue(key, parameters[key], "one of " + ", ".join(sorted(known)))
    views = []
    turns_rad = []
    for i in range(turns):
        turns_rad.append(_number(parameters, f"turn_{i}_rad", -math.pi, math.pi))
        width_m = _number(parameters, f"width_{i}_m", 0.0, MAX_WIDTH_M)
        points = _number(parameters, f"points_{i}", 0.0, 1e7)
        if points != int(points):
            raise InvalidValue(f"points_{i}", points, "a whole number of points")
        views.append(BandView(width_m, _chroma(parameters, i), int(points)))
    return Signature(tuple(turns_rad), tuple(views))


_KEYS = (("turn", "_rad"), ("width", "_m"), ("points", ""))


def _number(parameters: Mapping[str, float], key: str, lo: float, hi: float) -> float:
    if key not in parameters:
        raise InvalidValue(key, None, f"a number in [{lo:g}, {hi:g}] (missing)")
    value = float(parameters[key])
    if not lo <= value <= hi:
        raise InvalidValue(key, value, f"a number in [{lo:g}, {hi:g}]")
    return value


def _chroma(parameters: Mapping[str, float], i: int) -> tuple[float, float, float] | None:
    keys = [f"chroma_{i}_{c}" for c in CHANNELS]
    present = [k in parameters for k in keys]
    if not any(present):
        return None
    if not all(present):
        missing = keys[present.index(False)]
        raise InvalidValue(missing, None, "all three of " + ", ".join(keys) + " or none")
    r, g, b = (_number(parameters, k, 0.0, 1.0) for k in keys)
    if abs(r + g + b - 1.0) > CHROMA_SUM_TOLERANCE:
        raise InvalidValue(keys[0], (r, g, b), f"{', '.join(keys)} summing to 1")
    return r, g, b


def _same_turns(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and all(abs(x - y) < 1e-9 for x, y in zip(a, b, strict=True))

"""Confidence intervals of measured rates (pure maths)."""

from __future__ import annotations

import math

#: The normal quantile of a two-sided 95 % interval.
Z_95 = 1.959963984540054


def wilson_interval_95(successes: int, n: int) -> tuple[float, float]:
    """The Wilson score 95 % interval (low, high) of `successes` in `n` trials, n > 0."""
    if n <= 0:
        raise ValueError(f"n: a trial count > 0, got {n}")
    p = successes / n
    z2 = Z_95 * Z_95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z_95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)

"""The inspection's signature likelihood and posterior (pure maths)."""

from __future__ import annotations

import math

import pytest

from planner.errors import InvalidValue
from planner.inspection import (
    CHROMA_SIGMA,
    WIDTH_SIGMA_M,
    BandView,
    Signature,
    posterior,
    signature_log_likelihood,
    view_log_likelihood,
)

TURNS = (-math.pi / 2, -math.pi / 3)
GREY = (0.33, 0.33, 0.34)


def sig(*widths_mm: float, chroma: tuple[float, float, float] | None = GREY) -> Signature:
    return Signature(TURNS, tuple(BandView(w / 1000, chroma, 100) for w in widths_mm))


def test_a_view_one_sigma_off_in_width_costs_half_a_nat() -> None:
    seen = BandView(0.006 + WIDTH_SIGMA_M, GREY, 50)
    assert view_log_likelihood(seen, BandView(0.006, GREY, 80)) == pytest.approx(-0.5)


def test_colour_counts_only_when_both_views_measured_it() -> None:
    red, blue = (0.54, 0.27, 0.19), (0.13, 0.29, 0.58)
    assert view_log_likelihood(BandView(0.03, red, 900), BandView(0.03, blue, 900)) < -100
    assert view_log_likelihood(BandView(0.0, None, 3), BandView(0.0, blue, 900)) == 0.0
    one_sigma = (red[0] + CHROMA_SIGMA, red[1], red[2])
    assert view_log_likelihood(BandView(0.03, one_sigma, 9), BandView(0.03, red, 9)) == (
        pytest.approx(-0.5)
    )


def test_the_posterior_prefers_the_nearest_signature_and_sums_to_one() -> None:
    candidates = {"screwdriver": sig(6.4, 6.3), "awl": sig(2.1, 1.9), "chisel": sig(3.3, 4.0)}
    p = posterior(sig(2.4, 1.7), candidates)
    assert max(p, key=lambda k: p[k]) == "awl"
    assert sum(p.values()) == pytest.approx(1.0)
    # log-likelihoods -0.065 (awl) and -3.05 (chisel): e^-2.99 = 0.05 of the awl's
    assert p["awl"] == pytest.approx(
        1 / (1 + math.exp(-2.985) + math.exp(-0.5 * (16.0 + 21.16 - 0.13)))
    )
    # halfway between two candidates: an even split between them
    p = posterior(sig(4.35, 5.15), {"screwdriver": sig(6.4, 6.3), "chisel": sig(2.3, 4.0)})
    assert p["screwdriver"] == pytest.approx(0.5, abs=1e-9)


def test_readings_that_cannot_be_compared_are_refused_naming_the_field() -> None:
    with pytest.raises(InvalidValue, match="views"):
        Signature(TURNS, (BandView(0.006, GREY, 10),))
    other = Signature((0.0, 0.5), sig(6.0, 6.0).views)
    with pytest.raises(InvalidValue, match="turns_rad"):
        signature_log_likelihood(other, sig(6.0, 6.0))
    with pytest.raises(InvalidValue, match="candidates"):
        posterior(sig(6.0, 6.0), {})
    with pytest.raises(InvalidValue, match="width_sigma_m"):
        view_log_likelihood(BandView(0.0, None, 0), BandView(0.0, None, 0), width_sigma_m=0.0)

import pytest

from planner.intervals import wilson_interval_95


def test_the_wilson_interval_has_its_textbook_values() -> None:
    # 100 of 100: the lower bound is n / (n + z^2) = 0.96296...
    low, high = wilson_interval_95(100, 100)
    assert low == pytest.approx(100 / (100 + 1.959963984540054**2), rel=1e-12) and high == 1.0
    low, high = wilson_interval_95(0, 100)
    assert low == pytest.approx(0.0, abs=1e-12) and high == pytest.approx(
        1 - 100 / (100 + 1.959963984540054**2)
    )
    low, high = wilson_interval_95(42, 100)  # docs/results.md's hex driver: [32.8, 51.8] %
    assert (round(100 * low, 1), round(100 * high, 1)) == (32.8, 51.8)


def test_an_interval_needs_trials() -> None:
    with pytest.raises(ValueError, match="n: a trial count > 0"):
        wilson_interval_95(0, 0)

"""The inspection's weight on each candidate's belief rows (decision 0050): relative to the best
candidate, never zero, and no evidence for a candidate without a comparable signature."""

from __future__ import annotations

import math

from planner.inspection import BandView, Signature, signature_log_likelihood
from sim_worker.trial.fetch_identify import inspection_weights

TURNS = (-1.5, -1.0)


def _sig(width_m: float, red: float) -> Signature:
    chroma = (red, (1.0 - red) / 2, (1.0 - red) / 2)
    return Signature(TURNS, (BandView(width_m, chroma, 50), BandView(width_m, chroma, 50)))


def test_the_best_candidate_weighs_1_and_the_others_by_their_likelihood_ratio() -> None:
    seen = _sig(0.006, 0.33)
    stored = {1: _sig(0.006, 0.33), 2: _sig(0.0065, 0.33), 3: _sig(0.002, 0.33)}
    w = inspection_weights(seen, stored)
    assert w[1] == 1.0
    ratio = math.exp(signature_log_likelihood(seen, stored[2]))
    assert math.isclose(w[2], ratio) and 0.0 < w[2] < 1.0  # 0.5 mm off: exp(-0.25) per view
    assert w[3] < w[2]


def test_a_label_far_off_is_floored_above_zero_and_a_foreign_signature_is_no_evidence() -> None:
    seen = _sig(0.03, 0.54)
    other_turns = Signature((0.0, -1.0), (BandView(0.03, None, 50), BandView(0.03, None, 50)))
    stored = {5: _sig(0.03, 0.54), 6: _sig(0.03, 0.13), 7: other_turns, 8: _sig(0.0, 0.13)}
    w = inspection_weights(seen, stored)
    assert w[5] == 1.0 and 0.0 < w[6] < 1e-200  # the other tin's label: about e^-630
    assert w[8] == 1e-300  # beyond a double's range: floored, so its update is never all zero
    assert 7 not in w  # weighed as 1 by keypoint_rows: a reading it cannot be compared with

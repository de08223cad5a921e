"""The funnel's stop tests one by one: each is None until its condition holds, then a typed Stop
whose detail is the reason in the words results store."""

from __future__ import annotations

from planner import ServoMode
from planner.enums import FunnelStop
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.stops import (
    LostKeypoints,
    Stop,
    contact,
    diverged,
    divergence_watch,
    excursion,
    iteration_cap,
    potential_not_finite,
)


def test_lost_keypoints_stops_after_its_patience_and_a_good_frame_resets_it() -> None:
    lost = LostKeypoints(min_matched=6, patience=3)
    assert [lost.update(k) for k in (5, 5)] == [None, None]
    assert lost.update(9) is None  # enough again: the count starts over
    assert [lost.update(k) for k in (2, 5)] == [None, None]
    assert lost.update(4) == Stop(FunnelStop.LOST_KEYPOINTS, "lost keypoints: 4 matched < 6")
    none = LostKeypoints(min_matched=6, patience=1)
    assert none.update(0) == Stop(FunnelStop.LOST_KEYPOINTS, "lost all keypoints")


def test_a_non_finite_potential_stops_only_with_two_or_more_matches() -> None:
    assert potential_not_finite(float("inf"), 1) is None  # inf by definition below 2 matches
    assert potential_not_finite(12.5, 40) is None
    for value in (float("inf"), float("nan")):
        stop = potential_not_finite(value, 2)
        assert stop == Stop(FunnelStop.POTENTIAL_NOT_FINITE, "potential is not finite")


def test_divergence_is_watched_on_frames_with_enough_matches_and_named_by_the_error() -> None:
    config = FunnelConfig(divergence_window=2, divergence_factor=2.0)
    watch = divergence_watch(ServoMode.PROBE_GN, config)
    floor_px = config.epsilon.residual_px
    errors = [10.0 * floor_px, 30.0 * floor_px, 40.0 * floor_px]
    assert diverged(watch, errors[0], 10, 6, "hand px") is None
    # a frame with too few matches is not watched: it neither counts nor resets
    assert diverged(watch, 1e9, 3, 6, "hand px") is None
    assert diverged(watch, errors[1], 10, 6, "hand px") is None
    stop = diverged(watch, errors[2], 10, 6, "hand px")
    assert stop is not None and stop.kind is FunnelStop.DIVERGED
    assert stop.detail.startswith("diverged: hand px median of the last 2 ")
    # paper mode watches the potential, a squared distance: the factor is squared
    assert divergence_watch(ServoMode.PAPER, config).factor == 4.0


def test_the_iteration_cap_stops_the_last_allowed_observation() -> None:
    assert iteration_cap(8, 10) is None
    assert iteration_cap(9, 10) == Stop(
        FunnelStop.MAX_ITERATIONS, "not converged within 10 iterations"
    )


def test_the_excursion_bound_stops_a_step_beyond_it_and_says_by_how_much() -> None:
    assert excursion(0.03, 0.03) is None
    stop = excursion(0.0312, 0.03)
    assert stop == Stop(
        FunnelStop.EXCURSION,
        "excursion: the next step would take the hand 3.12 cm from where the funnel started "
        "> 3.00 cm",
    )


def test_a_contact_stop_names_the_undone_step_and_where_the_hand_is() -> None:
    assert contact(12, 0.0041) == Stop(
        FunnelStop.CONTACT,
        "contact: the load cell stopped step 12, which was undone (the hand 0.41 cm from where "
        "the funnel started)",
    )

"""Noise profiles: the two named ones, overrides from a trial body, and bad bodies."""

from __future__ import annotations

import dataclasses
import math

import pytest

from planner.errors import InvalidValue, PlannerError, UnknownName
from planner.noise_profile import (
    DEFAULT_PROFILE,
    IDEAL,
    PARAMETERS,
    PROFILES,
    REALISTIC,
    SOURCE_MAGNITUDES,
    NoiseProfile,
    UnknownNoiseParameter,
    UnknownNoiseProfile,
    profile_from_body,
)

TRIAL_KEYS = ("slide_offsets_m", "object_offset_m", "start_offset_m")


def test_ideal_turns_every_source_off_and_realistic_turns_every_source_on() -> None:
    assert IDEAL.is_ideal()
    assert not REALISTIC.is_ideal()
    assert all(getattr(IDEAL, key) == 0 for key in SOURCE_MAGNITUDES)
    assert all(getattr(REALISTIC, key) > 0 for key in SOURCE_MAGNITUDES)
    assert set(PROFILES) == {"ideal", "realistic"}
    assert DEFAULT_PROFILE == "ideal"


def test_realistic_depth_model_is_nguyen_izadi_lovell_2012() -> None:
    assert REALISTIC.depth_sigma_scale == 1.0
    assert REALISTIC.depth_axial_a_m == 0.0012
    assert REALISTIC.depth_axial_b_per_m == 0.0019
    assert REALISTIC.depth_axial_z0_m == 0.4
    assert REALISTIC.depth_lateral_px == 0.8


def test_camera_error_is_millimetres_and_tenths_of_a_degree() -> None:
    assert 0.0005 <= REALISTIC.camera_position_sigma_m <= 0.005
    assert math.radians(0.05) <= REALISTIC.camera_rotation_sigma_rad <= math.radians(0.5)


def test_load_cell_noise_is_a_fraction_of_a_newton() -> None:
    # ATI Mini45 (SI-580-20): 1/4 N force resolution per axis (docs/noise.md)
    assert REALISTIC.wrist_force_sigma_n == 0.25
    assert IDEAL.wrist_force_sigma_n == 0.0


def test_a_negative_load_cell_sigma_is_refused_naming_the_field() -> None:
    with pytest.raises(InvalidValue, match=r"^noise\.wrist_force_sigma_n"):
        profile_from_body({"profile": "realistic", "wrist_force_sigma_n": -0.1})


@pytest.mark.parametrize("profile", [IDEAL, REALISTIC])
def test_to_body_reads_back_to_an_equal_profile(profile: NoiseProfile) -> None:
    body = profile.to_body()
    assert body["profile"] == profile.name
    assert set(body) == {"profile", *PARAMETERS}
    assert profile_from_body(body) == profile


def test_a_body_overrides_the_named_profile() -> None:
    profile = profile_from_body(
        {"profile": "realistic", "depth_sigma_scale": 2.5, "rgb_sigma_levels": 0}
    )
    assert profile.depth_sigma_scale == 2.5
    assert profile.rgb_sigma_levels == 0
    assert profile.depth_lateral_px == REALISTIC.depth_lateral_px
    assert profile.name == "realistic"


def test_a_body_without_a_profile_is_the_default_one() -> None:
    assert profile_from_body({}) == PROFILES[DEFAULT_PROFILE]
    assert profile_from_body({"camera_position_sigma_m": 0.001}).camera_position_sigma_m == 0.001


def test_the_trial_s_other_keys_are_skipped_when_named() -> None:
    body = {"profile": "realistic", "slide_offsets_m": {"slide-to-beside": [0.01, 0.0]}}
    assert profile_from_body(body, other_keys=TRIAL_KEYS) == REALISTIC
    with pytest.raises(UnknownNoiseParameter):
        profile_from_body(body)


def test_an_unknown_profile_names_the_field_and_the_profiles() -> None:
    with pytest.raises(UnknownNoiseProfile) as info:
        profile_from_body({"profile": "noisy"})
    message = str(info.value)
    assert "noise.profile" in message and "'noisy'" in message
    assert "ideal, realistic" in message
    assert isinstance(info.value, UnknownName) and isinstance(info.value, PlannerError)
    assert info.value.field == "noise.profile"
    assert info.value.known == ["ideal", "realistic"]


def test_a_profile_that_is_not_a_string_is_an_unknown_profile() -> None:
    with pytest.raises(UnknownNoiseProfile, match=r"noise\.profile"):
        profile_from_body({"profile": 3})


def test_an_unknown_key_names_the_field_and_the_valid_keys() -> None:
    with pytest.raises(UnknownNoiseParameter) as info:
        profile_from_body({"profile": "realistic", "depth_sigma": 1.0}, other_keys=TRIAL_KEYS)
    message = str(info.value)
    assert "noise.depth_sigma" in message
    assert "depth_sigma_scale" in message and "slide_offsets_m" in message
    assert info.value.field == "noise.depth_sigma"


@pytest.mark.parametrize("key", [k for k in PARAMETERS if k != "depth_edge_width_px"])
def test_a_negative_value_names_the_field(key: str) -> None:
    with pytest.raises(InvalidValue) as info:
        profile_from_body({"profile": "realistic", key: -0.1})
    assert info.value.field == f"noise.{key}"
    assert f"noise.{key}" in str(info.value) and ">" in str(info.value)


@pytest.mark.parametrize("value", ["1.0", None, True, [1.0], math.nan, math.inf])
def test_a_value_that_is_not_a_finite_number_names_the_field(value: object) -> None:
    with pytest.raises(InvalidValue) as info:
        profile_from_body({"profile": "ideal", "rgb_sigma_levels": value})
    assert info.value.field == "noise.rgb_sigma_levels"
    assert "finite number" in str(info.value)


def test_the_edge_width_is_a_whole_number_of_pixels() -> None:
    assert profile_from_body({"depth_edge_width_px": 2.0}).depth_edge_width_px == 2
    assert isinstance(profile_from_body({"depth_edge_width_px": 2.0}).depth_edge_width_px, int)
    with pytest.raises(InvalidValue, match=r"noise.depth_edge_width_px.*whole number"):
        profile_from_body({"depth_edge_width_px": 1.5})
    with pytest.raises(InvalidValue, match=r"noise\.depth_edge_width_px"):
        profile_from_body({"depth_edge_width_px": -1})


def test_the_edge_jump_threshold_must_be_positive() -> None:
    with pytest.raises(InvalidValue, match=r"noise.depth_edge_jump_m.*> 0"):
        profile_from_body({"depth_edge_jump_m": 0.0})


def test_a_body_that_is_not_an_object_is_rejected() -> None:
    with pytest.raises(InvalidValue, match="noise"):
        profile_from_body([("profile", "ideal")])  # type: ignore[arg-type]


def test_the_field_prefix_is_the_caller_s() -> None:
    with pytest.raises(InvalidValue, match=r"^params\.noise\.tool_yaw_jitter_rad"):
        profile_from_body({"tool_yaw_jitter_rad": -1}, field_prefix="params.noise")


def test_profiles_are_frozen_and_validated_when_built_directly() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        REALISTIC.rgb_sigma_levels = 5.0  # type: ignore[misc]
    with pytest.raises(InvalidValue, match="camera_position_sigma_m"):
        dataclasses.replace(REALISTIC, camera_position_sigma_m=-0.001)


def test_an_integer_too_large_for_a_float_names_the_field() -> None:
    with pytest.raises(InvalidValue) as e:
        profile_from_body({"profile": "realistic", "depth_sigma_scale": 10**400})
    assert e.value.field == "noise.depth_sigma_scale"

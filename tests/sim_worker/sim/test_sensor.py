"""The sensor model's fast paths give the same numbers as the plain ones: the 16-bit uniforms
from raw PCG64 outputs, and a realistic frame pinned to the draws it made before them.

Sensor and robot error models: each source's statistics measured against its model.

Images are synthetic (flat planes, ramps, steps), so the truth is known exactly; every
generator is seeded.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner.noise_profile import IDEAL, REALISTIC, NoiseProfile
from sim_worker.errors import InvalidArgument
from sim_worker.sim import sensor
from sim_worker.sim.camera import CameraPose
from sim_worker.sim.sensor import (
    INVALID_DEPTH_M,
    apply_depth_noise,
    apply_rgb_noise,
    believed_camera_pose,
    depth_edge_mask,
    draw_trial_errors,
    frame_generator,
    jitter_sampling_grid,
    noisy_frame,
    rotation_from_rotvec,
    standard_normal_f32,
    uniform_uint16,
)
from sim_worker.vision.keypoints import foreground_mask

# Shapes in the order drawn: the frame's own (multiples of 4), odd counts that leave a 32-bit
# half buffered in the generator, and the frame's shapes again after them.
SHAPES = [(2, 240, 320), (240, 320), (240, 320, 3), (3,), (5, 7), (2, 240, 320), (1,), (8,), (4, 4)]

# Three successive realistic frames of the synthetic scene below, frame seed 7, as the sensor
# model drew them with Generator.integers (commit bdcc02c), kept as per-row and per-column sums
# (the frames themselves are 1.2 MB of noise); recorded from frames that gave bdcc02c's sha256.
RECORDED_FRAMES = Path(__file__).with_name("recorded") / "realistic_frames.npz"


def test_uniform_uint16_is_generator_integers_and_leaves_the_stream_where_it_would() -> None:
    fast, plain = np.random.default_rng([11, 3]), np.random.default_rng([11, 3])
    for shape in SHAPES:
        a = uniform_uint16(fast, shape)
        b = plain.integers(0, 1 << 16, shape, dtype=np.uint16)
        assert a.shape == b.shape and a.dtype == b.dtype == np.uint16
        np.testing.assert_array_equal(a, b)
    # what comes next, of every kind, is the same too
    np.testing.assert_array_equal(fast.standard_normal(5), plain.standard_normal(5))
    np.testing.assert_array_equal(
        fast.integers(0, 1 << 32, 5, dtype=np.uint32),
        plain.integers(0, 1 << 32, 5, dtype=np.uint32),
    )
    np.testing.assert_array_equal(standard_normal_f32(fast, (6,)), standard_normal_f32(plain, (6,)))


def realistic_frame_sums() -> dict[str, np.ndarray]:
    """Per-row and per-column sums of three realistic frames: rgb int64 (3, H, 3), (3, W, 3);
    depth float64 (3, H), (3, W) m (missing as 0); missing depth pixels (3, H), (3, W)."""
    h, w = 240, 320
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    depth = (0.6 + 0.001 * xx + 0.0005 * yy).astype(np.float32)
    depth[60:140, 100:220] -= 0.1  # a box: depth edges
    depth[200:, :40] = 0.0  # missing input
    depth[10:12, 300:] = np.inf
    rgb = np.random.default_rng(5).integers(0, 256, (h, w, 3), dtype=np.uint8)
    rng = frame_generator(7)
    sums: dict[str, list[np.ndarray]] = {}
    for _ in range(3):
        noisy_rgb, noisy_depth = noisy_frame(
            rgb, depth, REALISTIC, draw_trial_errors(REALISTIC, 7), rng
        )
        missing = ~np.isfinite(noisy_depth) | (noisy_depth <= 0.0)
        metres = np.where(missing, 0.0, noisy_depth).astype(np.float64)
        for axis, name in ((1, "row"), (0, "column")):
            sums.setdefault(f"rgb_{name}", []).append(noisy_rgb.astype(np.int64).sum(axis=axis))
            sums.setdefault(f"depth_{name}_m", []).append(metres.sum(axis=axis))
            sums.setdefault(f"missing_{name}", []).append(missing.sum(axis=axis))
    return {k: np.stack(v) for k, v in sums.items()}


@pytest.mark.recorded
def test_realistic_frames_are_the_frames_drawn_before() -> None:
    got = realistic_frame_sums()
    with np.load(RECORDED_FRAMES) as recorded:
        assert sorted(recorded.files) == sorted(got)
        # numpy may pick other SIMD kernels for float32 maths on another CPU: a last-bit change
        # can move a pixel by one level when rounded. A row or column may differ by 3 levels;
        # another draw moves each by tens of levels (960 or 720 pixels of sigma 2-level noise).
        np.testing.assert_allclose(got["rgb_row"], recorded["rgb_row"], rtol=0, atol=3)
        np.testing.assert_allclose(got["rgb_column"], recorded["rgb_column"], rtol=0, atol=3)
        # a float32 metre carries 7 digits: 1e-6 m over a 320-pixel row is far below any noise
        for name in ("depth_row_m", "depth_column_m"):
            np.testing.assert_allclose(got[name], recorded[name], rtol=0, atol=1e-6)
        # a pixel goes missing when a depth difference passes a threshold: a last-bit change
        # flips one only at the threshold itself, so a row or column may differ by one pixel
        for name in ("missing_row", "missing_column"):
            np.testing.assert_allclose(got[name], recorded[name], rtol=0, atol=1)


def test_the_jitters_integer_index_path_for_huge_images_gives_the_same_samples(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Beyond 2^24 pixels the flat index is built in integers: forced here on a small image."""
    depth = np.random.default_rng(9).uniform(0.5, 1.5, (60, 80)).astype(np.float32)
    fast = sensor.jitter_sampling_grid(depth, 0.8, np.random.default_rng(1))
    monkeypatch.setattr(sensor, "_FLOAT32_EXACT_INT", 0)
    integer = sensor.jitter_sampling_grid(depth, 0.8, np.random.default_rng(1))
    for a, b in zip(fast, integer, strict=True):
        np.testing.assert_array_equal(a, b)


H, W = 240, 320
AXIAL_ONLY = dataclasses.replace(
    IDEAL, name="axial", depth_sigma_scale=1.0
)  # the Nguyen coefficients are kept in IDEAL
LATERAL_ONLY = dataclasses.replace(IDEAL, name="lateral", depth_lateral_px=0.8)


def flat(depth_m: float) -> np.ndarray:
    return np.full((H, W), depth_m, np.float32)


def nguyen_sigma_m(z_m: float) -> float:
    """The published model written out: 0.0012 + 0.0019 (z - 0.4)² m."""
    return 0.0012 + 0.0019 * (z_m - 0.4) ** 2


# -- axial depth noise


@pytest.mark.parametrize("z_m", [0.7, 1.0])
def test_axial_sigma_on_a_flat_plane_follows_nguyen_2012(z_m: float) -> None:
    noisy = apply_depth_noise(flat(z_m), REALISTIC, frame_generator(11))
    error = (noisy - z_m).astype(np.float64)
    assert error.size >= 10_000
    assert np.all(noisy > 0.0)  # a flat plane has no discontinuity, so nothing is missing
    assert error.std() == pytest.approx(nguyen_sigma_m(z_m), rel=0.15)
    assert abs(error.mean()) < 4 * nguyen_sigma_m(z_m) / np.sqrt(error.size)


def test_axial_sigma_grows_with_depth_and_scales_with_depth_sigma_scale() -> None:
    near = apply_depth_noise(flat(0.7), AXIAL_ONLY, frame_generator(1)) - 0.7
    far = apply_depth_noise(flat(1.0), AXIAL_ONLY, frame_generator(1)) - 1.0
    doubled = dataclasses.replace(AXIAL_ONLY, depth_sigma_scale=2.0)
    far2 = apply_depth_noise(flat(1.0), doubled, frame_generator(2)) - 1.0
    assert far.std() / near.std() == pytest.approx(
        nguyen_sigma_m(1.0) / nguyen_sigma_m(0.7), rel=0.05
    )
    assert far2.std() == pytest.approx(2.0 * nguyen_sigma_m(1.0), rel=0.05)


# -- lateral depth noise


@pytest.mark.parametrize("axis", [0, 1])
def test_lateral_noise_moves_samples_by_its_sigma_in_pixels(axis: int) -> None:
    # On a ramp of g m/px a sample moved by δ px reads g·δ off its pixel's depth.
    g_m_per_px = 0.001
    ramp = 0.6 + g_m_per_px * np.arange(W if axis == 1 else H, dtype=np.float32)
    depth = np.tile(ramp, (H, 1)) if axis == 1 else np.tile(ramp[:, None], (1, W))
    noisy = apply_depth_noise(depth, LATERAL_ONLY, frame_generator(5))
    shift_px = ((noisy - depth) / g_m_per_px)[5:-5, 5:-5]  # away from the clamped border
    assert shift_px.size >= 10_000
    assert shift_px.std() == pytest.approx(0.8, rel=0.1)
    assert abs(shift_px.mean()) < 0.05


def test_lateral_noise_leaves_a_flat_plane_unchanged() -> None:
    noisy = apply_depth_noise(flat(0.8), LATERAL_ONLY, frame_generator(3))
    np.testing.assert_allclose(noisy, 0.8, atol=1e-6)


def test_lateral_noise_displaces_an_edge_instead_of_blurring_it() -> None:
    depth = flat(0.7)
    depth[:, W // 2 :] = 1.0
    jittered, corner_min, corner_max = jitter_sampling_grid(depth, 0.8, frame_generator(4))
    # Samples interpolated across the edge are the ones the edge test marks missing.
    across = (corner_max - corner_min) > 0.02
    on_one_side = jittered[~across]
    assert np.all(np.isclose(on_one_side, 0.7) | np.isclose(on_one_side, 1.0))
    # The pixel beside the edge reads the far side when its sample moved by >= 1 px towards
    # it: P(N(0, 0.8²) >= 1) = 0.106.
    beside = jittered[:, W // 2 - 1]
    assert np.mean(np.isclose(beside, 1.0)) == pytest.approx(0.106, abs=0.06)
    assert np.mean(np.isclose(beside, 0.7)) == pytest.approx(0.5, abs=0.1)


# -- missing depth at discontinuities


def test_missing_depth_appears_at_a_discontinuity_and_not_on_flat_areas() -> None:
    depth = flat(0.7)
    depth[:, W // 2 :] = 1.0
    noisy = apply_depth_noise(depth, REALISTIC, frame_generator(7))
    missing = noisy == INVALID_DEPTH_M
    columns = missing.mean(axis=0)
    # Both pixels of the jump are always missing; a few jittered samples beside them too.
    assert columns[W // 2 - 1] == 1.0 and columns[W // 2] == 1.0
    far_from_edge = np.r_[0 : W // 2 - 5, W // 2 + 5 : W]
    assert not missing[:, far_from_edge].any()
    assert 0.0 < columns[W // 2 - 2] < 0.5


def test_a_slope_below_the_jump_threshold_is_not_a_discontinuity() -> None:
    # 5 mm between neighbours: a surface about 60 degrees from the view axis at 1 m.
    depth = np.tile(0.8 + 0.005 * np.arange(W, dtype=np.float32), (H, 1))
    noisy = apply_depth_noise(depth, REALISTIC, frame_generator(8))
    assert not (noisy == INVALID_DEPTH_M).any()


def test_the_edge_band_has_the_profile_s_width() -> None:
    depth = flat(0.7)
    depth[H // 2 :, :] = 1.2
    for width_px in (1, 3):
        mask = depth_edge_mask(depth, 0.02, width_px)
        rows = np.flatnonzero(mask.any(axis=1))
        assert rows.tolist() == list(range(H // 2 - width_px, H // 2 + width_px))
        assert mask[rows].all()
    assert not depth_edge_mask(depth, 0.02, 0).any()


def test_missing_depth_reads_zero_which_the_keypoint_filter_rejects() -> None:
    depth = flat(0.7)
    depth[:, W // 2 :] = 1.0
    depth[10:20, 10:20] = np.nan
    depth[30:40, 30:40] = 0.0
    noisy = apply_depth_noise(depth, REALISTIC, frame_generator(9))
    assert noisy.dtype == np.float32 and np.isfinite(noisy).all() and (noisy >= 0).all()
    assert (noisy[10:20, 10:20] == INVALID_DEPTH_M).all()
    assert (noisy[30:40, 30:40] == INVALID_DEPTH_M).all()
    assert not foreground_mask(noisy)[noisy == INVALID_DEPTH_M].any()


def test_without_an_edge_band_samples_next_to_a_hole_are_missing_not_mixed_with_zero() -> None:
    depth = flat(0.9)
    depth[100:140, 100:140] = 0.0
    noisy = apply_depth_noise(depth, LATERAL_ONLY, frame_generator(10))
    valid = noisy != INVALID_DEPTH_M
    np.testing.assert_allclose(noisy[valid], 0.9, atol=1e-6)
    assert (noisy[100:140, 100:140] == INVALID_DEPTH_M).all()


def test_depth_noise_rejects_an_image_that_is_not_two_dimensional() -> None:
    with pytest.raises(InvalidArgument, match=r"depth_m\.shape"):
        apply_depth_noise(np.zeros((4, 4, 1), np.float32), REALISTIC, frame_generator(0))


# -- RGB


def test_rgb_sensor_noise_has_its_sigma_in_levels() -> None:
    rgb = np.full((H, W, 3), 128, np.uint8)
    noisy = apply_rgb_noise(rgb, 2.0, frame_generator(12))
    error = noisy.astype(np.float64) - 128.0
    # Rounding to whole levels adds 1/12 level² of variance.
    assert error.std() == pytest.approx(np.sqrt(4.0 + 1.0 / 12.0), rel=0.05)
    assert abs(error.mean()) < 0.02
    assert noisy.dtype == np.uint8 and noisy.shape == rgb.shape


def test_lighting_gain_and_offset_are_applied_rounded_and_clipped() -> None:
    rgb = np.array([[[100, 0, 250]]], np.uint8)
    out = apply_rgb_noise(rgb, 0.0, frame_generator(0), gain=1.1, offset_levels=5.0)
    assert out.tolist() == [[[115, 5, 255]]]
    dark = apply_rgb_noise(rgb, 0.0, frame_generator(0), gain=0.5, offset_levels=-60.0)
    assert dark.tolist() == [[[0, 0, 65]]]


def test_rgb_noise_rejects_an_image_that_is_not_uint8_rgb() -> None:
    with pytest.raises(InvalidArgument, match="rgb"):
        apply_rgb_noise(np.zeros((4, 4, 3), np.float32), 2.0, frame_generator(0))


# -- the ideal profile and reproducibility


def test_the_ideal_profile_returns_the_frame_unchanged() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = flat(0.7)
    depth[:, W // 2 :] = 1.0
    errors = draw_trial_errors(IDEAL, 3)
    out_rgb, out_depth = noisy_frame(rgb, depth, IDEAL, errors, frame_generator(3))
    np.testing.assert_array_equal(out_rgb, rgb)
    np.testing.assert_array_equal(out_depth, depth)


def test_the_same_seed_gives_the_same_frames_and_another_seed_other_frames() -> None:
    rgb = np.full((H, W, 3), 90, np.uint8)
    depth = flat(0.85)
    errors = draw_trial_errors(REALISTIC, 21)
    a = noisy_frame(rgb, depth, REALISTIC, errors, frame_generator(21))
    b = noisy_frame(rgb, depth, REALISTIC, errors, frame_generator(21))
    c = noisy_frame(rgb, depth, REALISTIC, errors, frame_generator(22))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1]) and not np.array_equal(a[0], c[0])


def test_table_normals_have_a_standard_normal_distribution() -> None:
    z = standard_normal_f32(np.random.default_rng(13), (200_000,)).astype(np.float64)
    assert abs(z.mean()) < 0.01
    assert z.std() == pytest.approx(1.0, rel=0.01)
    assert np.mean(np.abs(z) > 1.0) == pytest.approx(0.3173, abs=0.005)
    assert np.mean(np.abs(z) > 2.0) == pytest.approx(0.0455, abs=0.002)


# -- per-trial draws

SEEDS = range(2000)


@pytest.fixture(scope="module")
def realistic_draws() -> list:
    return [draw_trial_errors(REALISTIC, seed) for seed in SEEDS]


@pytest.mark.parametrize(
    ("attribute", "sigma_key"),
    [
        ("camera_position_error_m", "camera_position_sigma_m"),
        ("camera_rotation_error_rad", "camera_rotation_sigma_rad"),
        ("joint_encoder_offsets_rad", "joint_encoder_offset_sigma_rad"),
        ("tool_xy_jitter_m", "tool_position_jitter_m"),
        ("tool_yaw_jitter_rad", "tool_yaw_jitter_rad"),
        ("lighting_offset_levels", "lighting_offset_sigma_levels"),
    ],
)
def test_per_trial_draws_have_the_profile_s_sigma_over_many_seeds(
    realistic_draws: list, attribute: str, sigma_key: str
) -> None:
    values = np.array([np.atleast_1d(getattr(e, attribute)) for e in realistic_draws])
    sigma = getattr(REALISTIC, sigma_key)
    for column in values.T:  # each axis or joint on its own
        assert column.std() == pytest.approx(sigma, rel=0.1)
        assert abs(column.mean()) < 4 * sigma / np.sqrt(len(column))


def test_lighting_gain_varies_around_one_by_its_sigma(realistic_draws: list) -> None:
    gains = np.array([e.lighting_gain for e in realistic_draws])
    assert gains.std() == pytest.approx(REALISTIC.lighting_gain_sigma, rel=0.1)
    assert abs(gains.mean() - 1.0) < 4 * REALISTIC.lighting_gain_sigma / np.sqrt(len(gains))


def test_per_trial_draws_are_reproducible_from_the_seed() -> None:
    assert draw_trial_errors(REALISTIC, 42) == draw_trial_errors(REALISTIC, 42)
    assert draw_trial_errors(REALISTIC, 42) != draw_trial_errors(REALISTIC, 43)
    assert draw_trial_errors(REALISTIC, 42).to_body() == draw_trial_errors(REALISTIC, 42).to_body()


def test_the_ideal_profile_draws_no_error() -> None:
    e = draw_trial_errors(IDEAL, 5)
    assert e.camera_position_error_m == (0.0, 0.0, 0.0)
    assert e.camera_rotation_error_rad == (0.0, 0.0, 0.0)
    assert e.joint_encoder_offsets_rad == (0.0,) * 7
    assert e.tool_xy_jitter_m == (0.0, 0.0) and e.tool_yaw_jitter_rad == 0.0
    assert e.lighting_gain == 1.0 and e.lighting_offset_levels == 0.0


def test_switching_one_source_off_leaves_the_others_draws_unchanged() -> None:
    no_camera = dataclasses.replace(REALISTIC, camera_position_sigma_m=0.0)
    a, b = draw_trial_errors(REALISTIC, 9), draw_trial_errors(no_camera, 9)
    assert b.camera_position_error_m == (0.0, 0.0, 0.0)
    assert a.joint_encoder_offsets_rad == b.joint_encoder_offsets_rad
    assert a.tool_xy_jitter_m == b.tool_xy_jitter_m
    fewer = draw_trial_errors(REALISTIC, 9, joint_count=6)
    assert fewer.joint_encoder_offsets_rad == a.joint_encoder_offsets_rad[:6]
    assert fewer.camera_rotation_error_rad == a.camera_rotation_error_rad


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_a_seed_that_is_not_a_whole_number_is_rejected(seed: object) -> None:
    with pytest.raises(InvalidArgument, match="seed"):
        draw_trial_errors(REALISTIC, seed)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgument, match="seed"):
        frame_generator(seed)  # type: ignore[arg-type]


# -- believed camera pose


def test_rotation_from_rotvec_matches_scipy() -> None:
    rng = np.random.default_rng(14)
    for rotvec in [*rng.normal(0.0, 1.0, (20, 3)), np.zeros(3), np.array([1e-14, 0.0, 0.0])]:
        np.testing.assert_allclose(
            rotation_from_rotvec(rotvec), Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-12
        )


def test_the_believed_camera_pose_is_the_true_one_moved_by_the_trial_s_error() -> None:
    true_rotation = Rotation.from_euler("xyz", [2.0, -0.3, 0.7]).as_matrix()
    true_pose = CameraPose(np.array([0.1, -0.2, 1.4]), true_rotation)
    errors = draw_trial_errors(REALISTIC, 17)
    believed = believed_camera_pose(true_pose, errors)
    np.testing.assert_allclose(
        believed.position_m - true_pose.position_m, errors.camera_position_error_m, atol=1e-15
    )
    relative = true_rotation.T @ believed.rotation  # the error, in the optical frame
    np.testing.assert_allclose(
        Rotation.from_matrix(relative).as_rotvec(), errors.camera_rotation_error_rad, atol=1e-12
    )
    np.testing.assert_allclose(believed.rotation @ believed.rotation.T, np.eye(3), atol=1e-12)


def test_camera_rotation_error_is_tenths_of_a_degree(realistic_draws: list) -> None:
    angles_deg = np.degrees([np.linalg.norm(e.camera_rotation_error_rad) for e in realistic_draws])
    # The norm of three N(0, σ²) axes has mean σ·sqrt(8/π).
    expected = np.degrees(REALISTIC.camera_rotation_sigma_rad) * np.sqrt(8.0 / np.pi)
    assert angles_deg.mean() == pytest.approx(expected, rel=0.05)
    assert 0.1 < angles_deg.mean() < 1.0


def test_noise_profile_type_is_the_planner_s() -> None:
    assert isinstance(REALISTIC, NoiseProfile)

"""The sensor model's fast paths give the same numbers as the plain ones: the 16-bit uniforms
from raw PCG64 outputs, and a realistic frame pinned to the draws it made before them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from sim_worker.sim import sensor
from sim_worker.sim.sensor import (
    draw_trial_errors,
    frame_generator,
    noisy_frame,
    standard_normal_f32,
    uniform_uint16,
)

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

"""The sensor model's fast paths give the same numbers as the plain ones: the 16-bit uniforms
from raw PCG64 outputs, and a realistic frame pinned to the draws it made before them."""

from __future__ import annotations

import hashlib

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

# sha256 of three successive realistic frames of the synthetic scene below, frame seed 7, as
# the sensor model drew them with Generator.integers (commit bdcc02c).
FRAMES_SHA256 = "db1c7de9318e5711102756405fcf6ee5bd5e7160953cf3ad5d2e20e83ea9e59b"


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


def test_realistic_frames_are_the_frames_drawn_before() -> None:
    h, w = 240, 320
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    depth = (0.6 + 0.001 * xx + 0.0005 * yy).astype(np.float32)
    depth[60:140, 100:220] -= 0.1  # a box: depth edges
    depth[200:, :40] = 0.0  # missing input
    depth[10:12, 300:] = np.inf
    rgb = np.random.default_rng(5).integers(0, 256, (h, w, 3), dtype=np.uint8)
    rng = frame_generator(7)
    digest = hashlib.sha256()
    for _ in range(3):
        noisy_rgb, noisy_depth = noisy_frame(
            rgb, depth, REALISTIC, draw_trial_errors(REALISTIC, 7), rng
        )
        digest.update(noisy_rgb.tobytes())
        digest.update(noisy_depth.tobytes())
    assert digest.hexdigest() == FRAMES_SHA256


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

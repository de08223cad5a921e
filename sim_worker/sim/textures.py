"""Seeded high-frequency textures for the parts the visual servo must see.

Flat-coloured primitives give almost no keypoints, so every part the servo looks at
carries an image of random blobs. The images are generated at load time from a seeded numpy
generator, so every process (and every machine) builds exactly the same scene.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

TEXTURE_SIZE_PX = 256

# One seed and one base colour per textured part of the robot and the stand (objects carry their
# own in their specs); distinct so descriptors differ between parts.
PART_TEXTURES: dict[str, tuple[int, tuple[int, int, int]]] = {
    "palm": (101, (200, 170, 140)),
    "thumb": (102, (150, 110, 200)),
    "index": (103, (110, 190, 120)),
    "middle": (104, (210, 120, 110)),
    "forearm": (105, (170, 170, 180)),
    "stand": (108, (90, 120, 200)),
}


def blob_texture(
    seed: int, base_rgb: tuple[int, int, int], size_px: int = TEXTURE_SIZE_PX
) -> np.ndarray:
    """Random filled ellipses on a coloured background.

    Blob radii span 2-14 texels so that, whatever the part's size on screen, a few scales of
    corners survive. Returns (size_px, size_px, 3) uint8 RGB.
    """
    rng = np.random.default_rng(seed)
    image = np.empty((size_px, size_px, 3), np.uint8)
    image[:] = np.asarray(base_rgb, np.uint8)
    n_blobs = size_px * size_px // 90
    centres = rng.integers(0, size_px, size=(n_blobs, 2))
    axes = rng.integers(2, 15, size=(n_blobs, 2))
    angles = rng.uniform(0.0, 180.0, size=n_blobs)
    # Colours: dark or bright variations of the base colour, so contrast is high but the part
    # keeps a recognisable hue.
    shade = rng.uniform(0.0, 1.6, size=(n_blobs, 1))
    colours = np.clip(np.asarray(base_rgb, float)[None, :] * shade, 0, 255).astype(np.uint8)
    for (cx, cy), (ax, ay), angle, colour in zip(centres, axes, angles, colours, strict=True):
        cv2.ellipse(
            image,
            (int(cx), int(cy)),
            (int(ax), int(ay)),
            float(angle),
            0.0,
            360.0,
            tuple(int(c) for c in colour),
            thickness=-1,
            lineType=cv2.LINE_8,
        )
    return image


def png_bytes(image_rgb: np.ndarray) -> bytes:
    """Encode an (H, W, 3) uint8 RGB image as PNG bytes."""
    ok, buffer = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - cv2 fails only on invalid arrays
        raise ValueError("PNG encoding failed")
    return bytes(buffer.tobytes())


@lru_cache(maxsize=1)
def texture_assets() -> dict[str, bytes]:
    """The MJCF asset dictionary: `"<part>.png"` -> PNG bytes, for every part in PART_TEXTURES."""
    return {
        f"{part}.png": png_bytes(blob_texture(seed, rgb))
        for part, (seed, rgb) in PART_TEXTURES.items()
    }

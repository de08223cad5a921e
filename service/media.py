"""Validation of the binary payloads in observations and results (base64, PNG, raw buffers)."""

from __future__ import annotations

import base64
import binascii
import io
import warnings

import numpy as np
from PIL import Image

from planner.objects.png import MAX_PIXELS, PngRefused, check_header
from service.errors import (
    BAD_BASE64,
    DEPTH_SIZE,
    DEPTH_VALUES,
    DESCRIPTOR_VALUES,
    DESCRIPTORS_SIZE,
    NOT_PNG,
    PNG_SIZE,
    InvalidInput,
)

__all__ = ["MAX_PIXELS", "check_depth", "check_descriptors", "check_png", "decode_b64"]

DESCRIPTOR_ROW_BYTES = {"orb": 32, "sift": 128 * 4}


def decode_b64(field: str, text: str) -> bytes:
    try:
        return base64.b64decode(text.encode("ascii"), validate=True)
    except (binascii.Error, ValueError, UnicodeEncodeError):
        raise InvalidInput(field, BAD_BASE64) from None


def check_png(
    field: str, data: bytes, width: int | None = None, height: int | None = None
) -> tuple[int, int]:
    """The header (planner.objects.png: format, size, decoded size, nothing after IEND) before
    any pixel is decoded, then a full decode with Pillow. Returns (width, height)."""
    try:
        check_header(data)
    except PngRefused as exc:
        raise InvalidInput(field, NOT_PNG.format(reason=str(exc))) from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data), formats=["PNG"]) as im:
                w, h = im.size
                if w * h > MAX_PIXELS:
                    raise InvalidInput(field, NOT_PNG.format(reason=f"{w}x{h} is too large"))
                mode = im.mode
                if width is not None and (w, h, mode) != (width, height, "RGB"):
                    raise InvalidInput(
                        field,
                        PNG_SIZE.format(got_w=w, got_h=h, mode=mode, want_w=width, want_h=height),
                    )
                im.load()
    except InvalidInput:
        raise
    except (
        OSError,
        ValueError,
        SyntaxError,
        Image.DecompressionBombError,
        Image.DecompressionBombWarning,
    ) as exc:
        raise InvalidInput(field, NOT_PNG.format(reason=type(exc).__name__)) from None
    return w, h


def check_depth(field: str, data: bytes, width: int, height: int) -> None:
    want = width * height * 4
    if len(data) != want:
        raise InvalidInput(field, DEPTH_SIZE.format(got=len(data), want=want))
    depth = np.frombuffer(data, dtype="<f4")
    if not bool(np.all(np.isfinite(depth))) or bool(np.any(depth < 0)):
        raise InvalidInput(field, DEPTH_VALUES)


def check_descriptors(field: str, data: bytes, kind: str, n: int) -> None:
    row = DESCRIPTOR_ROW_BYTES[kind]
    if len(data) != n * row:
        raise InvalidInput(
            field, DESCRIPTORS_SIZE.format(got=len(data), n=n, row=row, want=n * row, kind=kind)
        )
    if kind == "sift" and not bool(np.all(np.isfinite(np.frombuffer(data, dtype="<f4")))):
        raise InvalidInput(field, DESCRIPTOR_VALUES)

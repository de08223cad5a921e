"""Validation of the binary payloads in observations and results (base64, PNG, raw buffers,
the trial video's WebM)."""

from __future__ import annotations

import base64
import binascii
import io
import warnings
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from fastapi import Depends
from PIL import Image

from planner.contract import ObservationIn, ResultIn
from planner.contract.trials import VIDEO_MAX_BYTES, VIDEO_MEDIA_TYPE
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
    ServiceError,
)

__all__ = [
    "MAX_PIXELS",
    "CheckedObservationDep",
    "CheckedResultDep",
    "check_depth",
    "check_descriptors",
    "check_png",
    "check_webm",
    "decode_b64",
]

DESCRIPTOR_ROW_BYTES = {"orb": 32, "sift": 128 * 4}

NOT_WEBM = "is not a WebM video ({reason}); a trial video is WebM/VP9 (decision 0044)"
VIDEO_TOO_LARGE = "is {got} bytes decoded; a trial video may be at most {limit} bytes"
#: An EBML document starts with its header element's ID; a WebM one names its DocType "webm".
EBML_MAGIC = b"\x1a\x45\xdf\xa3"
DOCTYPE_ID = b"\x42\x82"
#: Where the DocType must be: the EBML header is a few dozen bytes.
EBML_HEADER_BYTES = 64


class PayloadTooLarge(ServiceError):
    """A decoded payload over its own cap (the body as a whole is capped by BodyLimit)."""

    status_code = 413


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


def check_webm(field: str, data: bytes) -> None:
    """A trial video: at most VIDEO_MAX_BYTES (413), and a WebM file by its EBML header (422).
    The frames are not decoded here: the browser does, sandboxed."""
    if len(data) > VIDEO_MAX_BYTES:
        raise PayloadTooLarge(field, VIDEO_TOO_LARGE.format(got=len(data), limit=VIDEO_MAX_BYTES))
    if not data.startswith(EBML_MAGIC):
        raise InvalidInput(field, NOT_WEBM.format(reason="no EBML header"))
    doctype = _ebml_doctype(data[:EBML_HEADER_BYTES])
    if doctype != b"webm":
        raise InvalidInput(field, NOT_WEBM.format(reason=f"DocType {doctype!r}"))


def _ebml_doctype(header: bytes) -> bytes | None:
    """The DocType string of an EBML header (its first bytes), None when it names none."""
    at = header.find(DOCTYPE_ID, len(EBML_MAGIC))
    if at < 0 or at + 2 >= len(header):
        return None
    first = header[at + 2]
    width = 9 - first.bit_length() if first else 9  # an EBML variable-size integer's bytes
    if width > 8 or at + 2 + width > len(header):
        return None
    size = int.from_bytes(header[at + 2 : at + 2 + width], "big") & ((1 << (7 * width)) - 1)
    start = at + 2 + width
    return header[start : start + size]


# --- checked before the write gate ------------------------------------------------------------
# A route takes one of these dependencies before its SessionDep: FastAPI solves dependencies in
# the order of the parameters, so the decoding (seconds for 40 large images) runs in the thread
# pool while other writers use the database, and only the checked bytes enter the transaction.


@dataclass(frozen=True, slots=True)
class CheckedResult:
    body: ResultIn
    images: dict[str, bytes]  # name -> PNG bytes, each checked
    video: tuple[str, bytes] | None = None  # (media type, checked WebM bytes)


def checked_result(body: ResultIn) -> CheckedResult:
    """A posted result with its images and video decoded from base64 and checked (check_png,
    check_webm)."""
    images: dict[str, bytes] = {}
    for name, text in body.result.images.items():
        data = decode_b64(f"result.images.{name}", text)
        check_png(f"result.images.{name}", data)
        images[name] = data
    video = None
    if body.result.video is not None:
        data = decode_b64("result.video", body.result.video)
        check_webm("result.video", data)
        video = (VIDEO_MEDIA_TYPE, data)
    return CheckedResult(body, images, video)


@dataclass(frozen=True, slots=True)
class CheckedObservation:
    body: ObservationIn
    descriptors: bytes
    png: bytes
    depth: bytes


def checked_observation(body: ObservationIn) -> CheckedObservation:
    """An observation with its descriptors, RGB image and depth decoded and checked."""
    descriptors = decode_b64("descriptors_b64", body.descriptors_b64)
    check_descriptors("descriptors_b64", descriptors, body.descriptor_kind, len(body.keypoints))
    png = decode_b64("rgb_png_b64", body.rgb_png_b64)
    check_png("rgb_png_b64", png, body.width, body.height)
    depth = decode_b64("depth_b64", body.depth_b64)
    check_depth("depth_b64", depth, body.width, body.height)
    return CheckedObservation(body, descriptors, png, depth)


CheckedResultDep = Annotated[CheckedResult, Depends(checked_result)]
CheckedObservationDep = Annotated[CheckedObservation, Depends(checked_observation)]
